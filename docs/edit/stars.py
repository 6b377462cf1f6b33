"""stars.py OUT.mp4 [N]: a looping starry-sky video (N frames, default 60, 30 fps, 512x384) for
`--replace-fluid`: a dark blue gradient with stars that twinkle with whole periods per loop, so
frame N would equal frame 0. Procedural (seed 0); needs numpy, Pillow and ffmpeg."""
import subprocess, sys, tempfile
import numpy as np
from PIL import Image

out = sys.argv[1]; n = int(sys.argv[2]) if len(sys.argv) > 2 else 60
w, h = 512, 384
rng = np.random.default_rng(0)
y = np.linspace(0, 1, h)[:, None, None]
sky = (1 - y) * np.array([0.02, 0.03, 0.10]) + y * np.array([0.10, 0.07, 0.22])
sky = np.broadcast_to(sky, (h, w, 3)).copy()
k = 260
sx, sy = rng.uniform(0, w, k), rng.uniform(0, h, k)
size = rng.uniform(1.2, 2.6, k) ** 2  # sigma^2 / 0.5 px^2: big enough to survive W = 256
bright = rng.uniform(0.6, 1.2, k)
cycles = rng.integers(1, 4, k)       # whole twinkle periods per loop
phase = rng.uniform(0, 2 * np.pi, k)
tint = np.stack([rng.uniform(0.8, 1.0, k), rng.uniform(0.85, 1.0, k), np.ones(k)], 1)
yy, xx = np.mgrid[0:h, 0:w]
with tempfile.TemporaryDirectory() as d:
    for t in range(n):
        f = sky.copy()
        a = bright * (0.55 + 0.45 * np.sin(2 * np.pi * cycles * t / n + phase))
        for i in range(k):
            x0, y0 = int(sx[i]), int(sy[i]); r = 4
            xs, ys = slice(max(x0 - r, 0), min(x0 + r + 1, w)), slice(max(y0 - r, 0), min(y0 + r + 1, h))
            g = np.exp(-((xx[ys, xs] - sx[i]) ** 2 + (yy[ys, xs] - sy[i]) ** 2) / (2 * 0.5 * size[i]))
            f[ys, xs] += a[i] * g[..., None] * tint[i]
        Image.fromarray((np.clip(f, 0, 1) * 255).round().astype(np.uint8)).save(f"{d}/{t:06d}.png")
    subprocess.run(["ffmpeg", "-y", "-loglevel", "error", "-framerate", "30", "-i", f"{d}/%06d.png",
                    "-c:v", "libx264", "-crf", "16", "-pix_fmt", "yuv420p", out], check=True)
