"""The PyTorch side of `slr bench --only depth,flow`: the same two networks, sizes and
random weights on PyTorch's CPU backend.

    python3 docs/perception/pytorch_bench.py SHARED_FIXTURES [--threads 2] [--repeats 3]

Depth Anything V2 Small (transformers' `DepthAnythingForDepthEstimation`, built from the
released Small `config.json`, random weights) on a 518x518 input, and torchvision's
`raft_large(weights=None)` on a 256x448 pair with 12 flow updates. One untimed warm-up, then
`--repeats` timed forwards under `torch.inference_mode()`; prints one JSON line per figure with the
median and the range, as `slr bench --json` names them.
"""

import argparse
import json
import statistics
import time
from pathlib import Path

import torch


def timed(fn, repeats):
    fn()
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - start)
    return {"median_s": statistics.median(runs), "min_s": min(runs), "max_s": max(runs), "runs": repeats}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("fixtures", type=Path, help="shared/fixtures (holds depth/small_config.json)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only", default="depth,flow")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    only = set(args.only.split(","))
    meta = {"torch": torch.__version__, "threads": torch.get_num_threads()}

    if "depth" in only:
        import transformers
        from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation

        config = DepthAnythingConfig.from_json_file(str(args.fixtures / "depth" / "small_config.json"))
        net = DepthAnythingForDepthEstimation(config).eval()
        x = torch.rand(1, 3, 518, 518) * 4.0 - 2.0
        with torch.inference_mode():
            figure = timed(lambda: net(pixel_values=x).predicted_depth, args.repeats)
        print(json.dumps({"name": "depth_anything_v2_small", "size": "518x518", **figure,
                          **meta, "transformers": transformers.__version__}), flush=True)

    if "flow" in only:
        import torchvision
        from torchvision.models.optical_flow import raft_large

        net = raft_large(weights=None).eval()
        a = torch.rand(1, 3, 256, 448) * 2.0 - 1.0
        b = torch.flip(a, dims=[3])
        with torch.inference_mode():
            figure = timed(lambda: net(a, b, num_flow_updates=12)[-1], args.repeats)
        print(json.dumps({"name": "raft_large_12_updates", "size": "256x448", **figure,
                          **meta, "torchvision": torchvision.__version__}), flush=True)


if __name__ == "__main__":
    main()
