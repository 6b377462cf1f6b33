# enc.py NPY MASK: encodes the rendered loop with x264 variants; prints the loop-closing step over the mean
# step (decoded) and the mean error against the render
import sys, subprocess, numpy as np
from PIL import Image
f = np.load(sys.argv[1]); n, _, h, w = f.shape
mask = np.asarray(Image.open(sys.argv[2]).convert('L').resize((w, h), Image.NEAREST)) >= 128
raw = (np.clip(f, 0, 1) * 255 + 0.5).astype(np.uint8).transpose(0, 2, 3, 1)
variants = {
  'crf18': ['-crf', '18'],
  'crf18 i_qfactor1': ['-crf', '18', '-i_qfactor', '1'],
  'crf18 x264opts ipratio1': ['-crf', '18', '-x264opts', 'ipratio=1.0'],
  'crf18 no-mbtree': ['-crf', '18', '-x264-params', 'mbtree=0'],
  'crf18 no-mbtree i_qf1': ['-crf', '18', '-i_qfactor', '1', '-x264-params', 'mbtree=0'],
  'crf16 no-mbtree': ['-crf', '16', '-x264-params', 'mbtree=0'],
}
for name, args in variants.items():
    enc = subprocess.run(['ffmpeg', '-v', 'error', '-y', '-f', 'rawvideo', '-pix_fmt', 'rgb24', '-s', f'{w}x{h}', '-r', '30', '-i', '-', '-c:v', 'libx264', '-pix_fmt', 'yuv420p', *args, '-f', 'mp4', '/tmp/enc.mp4'], input=raw.tobytes())
    dec = subprocess.run(['ffmpeg', '-v', 'error', '-i', '/tmp/enc.mp4', '-f', 'rawvideo', '-pix_fmt', 'rgb24', '-'], capture_output=True).stdout
    v = np.frombuffer(dec, np.uint8).reshape(n, h, w, 3).astype(np.float32)
    steps = [np.abs(v[(t + 1) % n] - v[t]).sum(2)[mask].mean() for t in range(n)]
    err = [np.abs(v[t] - raw[t]).sum(2)[mask].mean() for t in range(n)]
    import os
    print(f'{name:26s} close/mean {steps[-1] / np.mean(steps[:-1]):.2f}  step0 {steps[0]/np.mean(steps[1:-1]):.2f} err frame0 {err[0]:.2f} others {np.mean(err[1:]):.2f}  size {os.path.getsize("/tmp/enc.mp4")//1024} KiB')
