# The pixel renderer's loop figures: python3 measure.py WORK TAG... (after run.sh SLR TAG WORK).
# Still share: the photo's weight in the moving water (a noise image rendered with the same motion,
# each frame regressed on it; frames 10, 20, ..., 50). Sharpness: mean |Laplacian| in the water of
# frames 10..50 over the photo's. Loop-closing step: mean |frame 0 - frame N-1| in the water over the
# mean of the other frame-to-frame steps (1 = no pop), of the render and of the decoded mp4.
import os, sys, subprocess, numpy as np
from PIL import Image
here = os.path.dirname(os.path.abspath(__file__))
masks = {'cher': f'{here}/../../examples/chenonceau_mask.png', 'sea': f'{here}/sea_mask.png', 'lake': f'{here}/lake_mask.png'}
os.chdir(sys.argv[1])
def lap(x): return np.abs(4*x[:,1:-1,1:-1]-x[:,:-2,1:-1]-x[:,2:,1:-1]-x[:,1:-1,:-2]-x[:,1:-1,2:]).sum(0)
def decode(p, w, h):
    raw = subprocess.run(["ffmpeg", "-v", "error", "-i", p, "-f", "rawvideo", "-pix_fmt", "rgb24", "-"], capture_output=True).stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, h, w, 3).transpose(0, 3, 1, 2).astype(np.float32) / 255
for s in ['cher', 'sea', 'lake']:
    R = np.load(f'{s}_noise.npy') - 0.5
    h, w = R.shape[1:]
    m = np.asarray(Image.open(masks[s]).convert('L').resize((w, h), Image.NEAREST)) >= 128
    mm = m[1:-1, 1:-1]
    for tag in sys.argv[2:]:
        o = np.load(f'{s}_noise_{tag}.npy', mmap_mode='r'); n = o.shape[0]
        shares = []
        for t in range(10, n - 9, 10):
            y = np.asarray(o[t]) - 0.5
            shares.append(float((y * R).sum(0)[m].sum() / (R * R).sum(0)[m].sum()))
        p = np.load(f'{s}_photo_{tag}.npy', mmap_mode='r')
        ref = lap(np.asarray(p[0]))[mm].mean()
        sharp = [float(lap(np.asarray(p[t]))[mm].mean() / ref) for t in range(10, n - 9, 10)]
        steps = [float(np.abs(np.asarray(p[(t + 1) % n]) - np.asarray(p[t])).sum(0)[m].mean()) for t in range(n)]
        close = steps[-1] / np.mean(steps[:-1])
        v = decode(f'{s}_{tag}.mp4', w, h)
        vs = [float(np.abs(v[(t + 1) % n] - v[t]).sum(0)[m].mean()) for t in range(n)]
        vclose = vs[-1] / np.mean(vs[:-1])
        print(f"{s:5s} {tag:4s}: still share {np.mean(shares):.3f}; sharpness t=10..50 {' '.join(f'{x:.3f}' for x in sharp)} (mean {np.mean(sharp):.3f}, t=30 {sharp[2]:.3f}); loop-closing step / mean step: render {close:.2f}, mp4 {vclose:.2f}")
