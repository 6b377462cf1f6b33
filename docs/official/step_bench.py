"""The official SLR-SFS stage-3 training iteration on PyTorch's CPU backend: the PyTorch side of
`slr bench --only train`.

The official code's own model, losses and step: `get_model` with the options of
`train_animating_scripts/train_alpha_finetuneBG_finetuneFluid_v1.sh` (batch 1 instead of 16),
wrapped in `BaseModel`, whose `__call__` is one iteration (the generator's forward, L1 + 10 x VGG19
perceptual + the alpha terms + hinge GAN with feature matching, backward and Adam step, then the
discriminator's step). Random init (VGG19 included: timing only), W = 256, a synthetic batch of
uniform noise images, a random flow and rock mask, indices (0, 30, 59).

What had to change for a machine without CUDA, nothing else:
- the softmax-splatting kernel (`models/softsplat.py`, CUDA through cupy) is replaced by the same
  summation splat written with `scatter_add` (bilinear weights from the floor of the target
  position, targets outside the image dropped), which autograd differentiates; two splats forward
  and backward take about 0.16 s of an iteration here;
- `.cuda()` and `device='cuda'` become no-ops, `torch.cuda.is_available()` answers True while the
  model is built (the loss modules are only made "if torch.cuda.is_available()"), and
  `torch.cuda.FloatTensor` is the CPU one;
- torchvision's VGG19 is built with `weights=None` (no download); `cv2`, `ipdb`, `av` and
  `lz4framed`, imported but unused by the step, are empty modules; Adam's betas are floats (the
  options' `--beta1` default is the int 0, which torch >= 2 refuses).

    git clone https://github.com/simon3dv/SLR-SFS
    python3 docs/official/step_bench.py SLR-SFS [--threads 2] [--iters 10]

Prints each iteration's seconds and loss values on stderr and one JSON line with the median of
the timed iterations (after one untimed). PyTorch's iterations get faster for about six
iterations (21 s to 11 s on the machine of docs/benchmarks.md), so time at least ten.
"""
import argparse, json, statistics, sys, time, types

p = argparse.ArgumentParser()
p.add_argument("repo", help="a checkout of the official SLR-SFS code")
p.add_argument("--threads", type=int, default=2)
p.add_argument("--iters", type=int, default=10)
p.add_argument("--size", type=int, default=256)
a = p.parse_args()
sys.path.insert(0, a.repo)

import torch, torch.nn as nn, torchvision

torch.set_num_threads(a.threads); torch.manual_seed(0)
torch.Tensor.cuda = lambda self, *x, **k: self
nn.Module.cuda = lambda self, *x, **k: self
_cuda_available = torch.cuda.is_available
torch.cuda.is_available = lambda: True  # the loss modules are built only "if torch.cuda.is_available()"
torch.cuda.FloatTensor = torch.FloatTensor
for name in ("linspace", "zeros", "ones"):
    f = getattr(torch, name)
    def wrap(*x, _f=f, **k):
        if str(k.get("device", "")) == "cuda":
            k["device"] = "cpu"
        return _f(*x, **k)
    setattr(torch, name, wrap)
_vgg19 = torchvision.models.vgg19
torchvision.models.vgg19 = lambda *x, **k: _vgg19(weights=None)

def splat_sum(inp, flow):
    B, C, H, W = inp.shape
    gx = torch.arange(W, dtype=inp.dtype).view(1, 1, W) + flow[:, 0]
    gy = torch.arange(H, dtype=inp.dtype).view(1, H, 1) + flow[:, 1]
    x0, y0 = gx.floor(), gy.floor()
    out = inp.new_zeros(B, C, H * W)
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        xi, yi = x0 + dx, y0 + dy
        w = (1 - (gx - xi).abs()) * (1 - (gy - yi).abs())
        valid = ((xi >= 0) & (xi < W) & (yi >= 0) & (yi < H)).to(inp.dtype)
        idx = (yi.clamp(0, H - 1) * W + xi.clamp(0, W - 1)).long().view(B, 1, -1).expand(-1, C, -1)
        out = out.scatter_add(2, idx, (inp * (w * valid).unsqueeze(1)).reshape(B, C, -1))
    return out.view(B, C, H, W)

class ModuleSoftsplat(nn.Module):
    def __init__(self, strType):
        super().__init__(); assert strType == "summation"
    def forward(self, tenInput, tenFlow, tenMetric=None):
        return splat_sum(tenInput, tenFlow)

softsplat = types.ModuleType("models.softsplat")
softsplat.ModuleSoftsplat = ModuleSoftsplat
softsplat.FunctionSoftsplat = lambda tenInput, tenFlow, tenMetric, strType: splat_sum(tenInput, tenFlow)
sys.modules["models.softsplat"] = softsplat
for m in ("cv2", "ipdb", "av", "lz4framed"):
    sys.modules.setdefault(m, types.ModuleType(m))

import models
models.softsplat = softsplat
from options.train_options import ArgumentParser
from options.options import get_model
from models.base_model import BaseModel

W = a.size
args = ("--batch-size 1 --dataset eulerian_data_balanced1_mask --use_inverse_depth --accumulation wsum "
        "--bg_refine_model_type resnet_256W8UpDown64BG_nonorm "
        "--alpha_refine_model_type resnet_256W8UpDown64Layers_de_resnet_pconv2_nonorm "
        "--model_type softmax_splating_2layers_alpha_seperate "
        "--refine_model_type resnet_256W8UpDown64_de_resnet_pconv2_nonorm --pconv pconv_pbn_woresbias "
        "--out_channel 65 --ngf 64 --norm_G sync:spectral_batch --normalize_image --lr 0.0001 --train_Z "
        "--lr_g 0.00025 --lr_d 0.001 --W %d --ATVloss 0.3 --AKLloss 0.0 --ADCloss 1.0 "
        "--FluidRegionloss 3 --balanced_weight 10 --RockRegionloss 30 --RockRegionlossDecay 20 "
        "--train_bg --train_alpha --MVloss 1.0 --niter 2 --niter_decay 20 --RockRegionlosstarget 0.25 "
        "--use_alpha0_as_blending_weight" % W)
opts, _ = ArgumentParser().parse(args)
opts.isTrain = True
opts.beta1, opts.beta2 = float(opts.beta1), float(opts.beta2)  # int 0 default: torch >= 2.x wants floats
model = BaseModel(get_model(opts), opts)
model.train()
torch.cuda.is_available = _cuda_available  # autograd must not look for a GPU
print("parameters:", sum(p.numel() for p in model.model.parameters()), file=sys.stderr)

def batch():
    imgs = [torch.rand(1, 3, W, W) * 2 - 1 for _ in range(3)]
    return {
        "images": imgs,
        "mean_video": [torch.rand(1, 3, W, W) * 2 - 1],
        "index": torch.tensor([[0, 30, 59]]),
        "motions": torch.randn(1, 2, W, W) * 2,
        "mask_rock": (torch.rand(1, 1, W, W) > 0.8).float(),
        "isval": [False],
    }

class Loader:
    def __next__(self):
        return batch()

runs = []
for i in range(a.iters + 1):
    t = time.perf_counter()
    losses = model(Loader(), isval=False, num_steps=1)
    losses = losses[0] if isinstance(losses, tuple) else losses
    dt = time.perf_counter() - t
    tl = {k: round(float(v.mean()), 4) for k, v in losses.items() if torch.is_tensor(v)}
    print(f"iteration {i}: {dt:.2f} s, losses {tl}", file=sys.stderr)
    if i > 0:
        runs.append(dt)
print(json.dumps({"figure": "train_step_official", "size": W, "batch": 1, "median_s": statistics.median(runs),
                  "min_s": min(runs), "max_s": max(runs), "runs": len(runs), "torch": torch.__version__, "threads": a.threads}))
