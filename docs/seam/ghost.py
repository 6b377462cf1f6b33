# The double-image figure: python3 ghost.py WORK TAG... (after run.sh SLR TAG WORK, which also
# writes each scene's motion, <scene>_motion.npy). At frame t the forward and backward
# directions show a source pixel at two places, `E(x) = Euler(-M, N)(x)` apart (x the forward
# place). In the uniform-noise render the high-pass part Y (luminance minus its 5x5 mean) is then
# correlated between x and x + E(x) by the share shown twice: corr = sum Y(x) Y(x + E) / sum Y^2
# over the water where |E| >= 6 px (beyond the window's own correlation). 0 = every source shown
# once; the plain linear blend gives a(1-a) / (a^2 + (1-a)^2): 0.5 at t = N/2, 0.22 at t = N/4.
import os, sys, numpy as np
from PIL import Image
here = os.path.dirname(os.path.abspath(__file__))
masks = {'cher': f'{here}/../../examples/chenonceau_mask.png', 'sea': f'{here}/sea_mask.png', 'lake': f'{here}/lake_mask.png'}
os.chdir(sys.argv[1])
def box(x, r=2):
    c = np.cumsum(np.cumsum(np.pad(x, ((r + 1, r), (r + 1, r)), mode='edge'), 0), 1)
    k = 2 * r + 1
    return (c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]) / k ** 2
def bilinear(f, x, y):
    h, w = f.shape
    x = np.clip(x, 0, w - 1); y = np.clip(y, 0, h - 1)
    x0 = np.minimum(np.floor(x).astype(int), w - 2); y0 = np.minimum(np.floor(y).astype(int), h - 2)
    fx, fy = x - x0, y - y0
    return (f[y0, x0] * (1 - fx) * (1 - fy) + f[y0, x0 + 1] * fx * (1 - fy)
            + f[y0 + 1, x0] * (1 - fx) * fy + f[y0 + 1, x0 + 1] * fx * fy)
for s in ['cher', 'sea', 'lake']:
    m = np.load(f'{s}_motion.npy')[0]
    h, w = m.shape[1:]
    water = np.asarray(Image.open(masks[s]).convert('L').resize((w, h), Image.NEAREST)) >= 128
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    px, py = xx.copy(), yy.copy()
    for tag in sys.argv[2:]:
        o = np.load(f'{s}_noise_{tag}.npy', mmap_mode='r'); n = o.shape[0]
        if tag == sys.argv[2]:
            px, py = xx.copy(), yy.copy()
            for _ in range(n):  # Euler(-M, n): the backward place of the forward one
                u, v = bilinear(m[0], px, py), bilinear(m[1], px, py)
                px, py = px - u, py - v
            ex, ey = np.rint(px).astype(int), np.rint(py).astype(int)
            far = water & (np.hypot(px - xx, py - yy) >= 6) & (ex >= 0) & (ex < w) & (ey >= 0) & (ey < h)
            far &= water[np.clip(ey, 0, h - 1), np.clip(ex, 0, w - 1)]
        corr = []
        for t in range(0, n, 5):
            f = np.asarray(o[t])
            l = 0.299 * f[0] + 0.587 * f[1] + 0.114 * f[2]
            y = l - box(l)
            a, b = y[far], y[ey[far], ex[far]]
            corr.append(float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum())))
        print(f"{s:5s} {tag:6s}: double-image correlation t=0,5..{n-5}: {' '.join(f'{c:.2f}' for c in corr)}; mean {np.mean(corr):.3f}, max {max(corr):.2f} ({far.mean():.0%} of the image)")
