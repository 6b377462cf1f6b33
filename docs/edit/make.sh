#!/usr/bin/env bash
# make.sh SLR [WORK]: the README's layer-replacement picture, docs/edit_replace.jpg, with the slr
# binary SLR, working in WORK (default /tmp/slr-edit). See README.md here for what each step is.
# 1. Training clips: three photos animated by the weight-free pixel renderer (60 frames, the
#    surface simulation from each photo's mask and hints) at speeds 1 and 0.6, with their motion
#    as flow.npy (the folder layout), then `slr prepare`.
# 2. The three training stages with demo-*.toml (52 minutes on a 2-core CPU; a stage whose
#    run folder exists is skipped).
# 3. The textures: a night photo, and a looping starry sky made by stars.py.
# 4. The example's loop with the trained checkpoint: as it is, with --replace-background, with
#    --replace-fluid; frame 30 of each, side by side; and frame 30 of the plain loop's layers
#    (docs/edit/layers.jpg).
set -euo pipefail
slr=$(realpath "$1"); work=${2:-/tmp/slr-edit}
here=$(cd "$(dirname "$0")" && pwd); main=$here/../..; ex=$main/examples; seam=$main/docs/seam
ph=${SLR_SHARED:-$main/../shared}/data/photos
mkdir -p "$work"; cd "$work"

source "$seam/scenes.sh"
if [ ! -f scenes/index.json ]; then
  mkdir -p scenes motions
  for s in cher sea lake; do
    extra=(); [ $s = cher ] && extra=(--obstacles $ex/chenonceau_obstacles.png)
    "$slr" motion --image ${IMG[$s]} --mask ${MASK[$s]} --hints ${HINTS[$s]} "${extra[@]}" --out motions/$s.npy > /dev/null
    for sp in 1 0.6; do
      d=scenes/${s}_$sp; mkdir -p $d
      "$slr" animate --image ${IMG[$s]} --flow motions/$s.npy --mask ${MASK[$s]} --speed $sp --frames 60 \
        --renderer pixel --format png --out $d/frames > /dev/null
      python3 -c "import numpy as np; np.save('$d/flow.npy', (np.load('motions/$s.npy')[0] * $sp).astype(np.float32))"
    done
  done
  "$slr" prepare --dataset folder --root scenes
fi

train() { [ -d runs/$1 ] || "$slr" train --stage $2 --config $here/demo-$2.toml --dataset folder --root scenes --out runs/$1 "${@:3}"; }
train fluid fluid
train bg background
train joint joint --init runs/fluid/checkpoints/best/generator.safetensors runs/bg/checkpoints/best/generator.safetensors

[ -f stars.mp4 ] || python3 $here/stars.py stars.mp4
common=(--image $ex/chenonceau.jpg --mask $ex/chenonceau_mask.png --hints $ex/chenonceau_hints.json
        --obstacles $ex/chenonceau_obstacles.png --checkpoint runs/joint --size 256 --format png)
rm -rf plain plain_background plain_fluid plain_alpha night stars
"$slr" animate "${common[@]}" --layers --out plain
"$slr" animate "${common[@]}" --replace-background $ph/river_bridge_night_reflections.jpg --out night
"$slr" animate "${common[@]}" --replace-fluid stars.mp4 --out stars
python3 $here/compose.py $main/docs/edit_replace.jpg 30 plain night stars
python3 $here/compose.py $here/layers.jpg 30 plain plain_background plain_fluid plain_alpha
