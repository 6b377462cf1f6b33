#!/usr/bin/env bash
# run.sh SLR TAG [WORK]: renders the three scenes of measure.py and ghost.py with the slr binary
# SLR (60 frames, default surface simulation): the photo as npy and mp4, and a uniform-noise image
# (made here once, seed 0) with the same motion, into WORK (default /tmp/seam) as
# <scene>_{photo,noise}_TAG.npy and <scene>_TAG.mp4; and the motion once, <scene>_motion.npy.
set -euo pipefail
slr=$(realpath "$1"); tag=$2; work=${3:-/tmp/seam}
here=$(cd "$(dirname "$0")" && pwd); ex=$here/../../examples
ph=${SLR_SHARED:-$here/../../../shared}/data/photos
mkdir -p "$work"; cd "$work"
seam=$here; source "$here/scenes.sh"
for s in cher sea lake; do
  [ -f ${s}_noise.npy ] || python3 -c "
import numpy as np; from PIL import Image
w, h = Image.open('${IMG[$s]}').size
np.save('${s}_noise.npy', np.random.default_rng(0).random((3, h, w), dtype=np.float32))"
  extra=(); [ $s = cher ] && extra=(--obstacles $ex/chenonceau_obstacles.png)
  [ -f ${s}_motion.npy ] || "$slr" motion --image ${IMG[$s]} --mask ${MASK[$s]} --hints ${HINTS[$s]} "${extra[@]}" --out ${s}_motion.npy > /dev/null
  common=(--mask ${MASK[$s]} --hints ${HINTS[$s]} "${extra[@]}" --frames 60)
  "$slr" animate --image ${IMG[$s]} "${common[@]}" --out ${s}_photo_${tag}.npy > /dev/null
  "$slr" animate --image ${s}_noise.npy "${common[@]}" --out ${s}_noise_${tag}.npy > /dev/null
  "$slr" animate --image ${IMG[$s]} "${common[@]}" --out ${s}_${tag}.mp4 > /dev/null
done
