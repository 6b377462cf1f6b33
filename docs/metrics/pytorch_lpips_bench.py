"""The PyTorch side of `slr bench --only lpips`: the reference `lpips` package (0.1.x,
`LPIPS(net='alex')`) on one 384x512 pair, as slr's figure times it. Random weights, timing only:
the AlexNet backbone with `pnet_rand=True` (torchvision's download is not reachable here) and the
linear heads with `pretrained=False` (the package's `alex.pth` does not load with torch >= 2.6's
`weights_only` default).

    pip install torch torchvision lpips
    python3 docs/metrics/pytorch_lpips_bench.py [--threads 2] [--repeats 11]

One untimed warm-up, then `--repeats` timed distances under `torch.inference_mode()`; prints one
JSON line with the median and the range.
"""

import argparse
import json
import statistics
import time

import lpips
import torch


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=11)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    net = lpips.LPIPS(net="alex", pretrained=False, pnet_rand=True, verbose=False).eval()
    a = torch.rand(1, 3, 384, 512) * 2 - 1
    b = torch.rand(1, 3, 384, 512) * 2 - 1
    with torch.inference_mode():
        net(a, b)
        runs = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            net(a, b)
            runs.append(time.perf_counter() - start)
    print(json.dumps({"figure": "lpips", "size": "384x512", "median_s": statistics.median(runs),
                      "min_s": min(runs), "max_s": max(runs), "runs": args.repeats,
                      "torch": torch.__version__, "threads": args.threads}))


if __name__ == "__main__":
    main()
