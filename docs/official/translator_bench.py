"""The official motion translator's test-mode forward on PyTorch's CPU backend: the PyTorch side of
`slr bench --only motion`.

`SPADEUnet4MaskMotion` from the official SLR-SFS code (`models/networks/architectures.py`), built as
the released motion config builds it (`train_motion_EPE_MotionGAN.sh`: `--norm_G
sync:spectral_batch`, so spectral-normed convolutions, and `--motion_norm_G sync:spectral_instance`,
so instance-norm SPADE layers), 6 input channels (image, mask, hint: the SPADE condition), random
init, `eval()`, one `[1, 6, W, W]` input under `torch.inference_mode()`.

    git clone https://github.com/simon3dv/SLR-SFS
    python3 docs/official/translator_bench.py SLR-SFS [--threads 2] [--repeats 21] [--size 256]

Three untimed warm-ups, then `--repeats` timed forwards; prints one JSON line with the median and
the range.
"""
import argparse
import json
import statistics
import sys
import time
from types import SimpleNamespace

import torch

p = argparse.ArgumentParser()
p.add_argument("repo", help="a checkout of the official SLR-SFS code")
p.add_argument("--threads", type=int, default=2)
p.add_argument("--repeats", type=int, default=21)
p.add_argument("--size", type=int, default=256)
a = p.parse_args()
sys.path.insert(0, a.repo)
from models.networks.architectures import SPADEUnet4MaskMotion  # noqa: E402

torch.set_num_threads(a.threads)
torch.manual_seed(0)


class Opt(SimpleNamespace):
    """The official code tests options with `"name" in opt`."""

    def __contains__(self, k):
        return hasattr(self, k)


opt = Opt(norm_G="sync:spectral_batch", motion_norm_G="sync:spectral_instance")
net = SPADEUnet4MaskMotion(channels_in=6, channels_out=2, opt=opt).eval()
x = torch.randn(1, 6, a.size, a.size)
with torch.inference_mode():
    for _ in range(3):
        net(x)
    runs = []
    for _ in range(a.repeats):
        t = time.perf_counter()
        net(x)
        runs.append(time.perf_counter() - t)
print(json.dumps({"figure": "motion_translator", "size": a.size, "median_s": statistics.median(runs),
                  "min_s": min(runs), "max_s": max(runs), "runs": a.repeats,
                  "torch": torch.__version__, "threads": a.threads}))
