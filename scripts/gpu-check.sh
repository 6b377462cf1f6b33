#!/usr/bin/env bash
# The GPU check (issue 26): on a machine with one NVIDIA GPU and a fresh checkout, build with the
# cuda and wgpu backends, run the official parity tests on both (W = 64 and 256, max |diff| <=
# 1e-3), a 20-iteration stage-3 run of the official config at W = 256, batch 16 (losses finite
# and decreasing; VGG19 with random weights), and `slr bench --device cuda --size 768 --json`.
#
#   scripts/gpu-check.sh [OUT]      (OUT: where everything is written; default $OUT, else
#                                    target/gpu-check)
#
# Needs: the NVIDIA driver (libcuda.so.1) and CUDA's NVRTC (libnvrtc.so) at run time, no CUDA
# toolkit at build time; ffmpeg is not needed. A *first* cuda build downloads the LLVM bundle
# that CubeCL's CUDA runtime links (tracel-llvm 23.1.0-4, from github.com/tracel-ai/tracel-llvm,
# into ~/.local/share/tracel): a machine without network access needs that folder copied in.
# SLR_GPU_FEATURES (default cuda,wgpu) and SLR_GPU_DEVICE (default cuda) change what is built
# and run: `SLR_GPU_FEATURES=wgpu SLR_GPU_DEVICE=wgpu` runs the same check on wgpu alone (a CPU
# machine with Mesa's lavapipe runs it, slowly). SLR_GPU_CHECK_QUICK=1 shrinks the training run
# and the benchmark to W = 64 (a dry run of the script itself on a CPU machine), and
# SLR_GPU_CHECK_PROFILE=dev uses the dev profile's build instead of a release build. Exit status:
# the number of failed steps.
set -uo pipefail
cd "$(dirname "$0")/.."

out="${1:-${OUT:-target/gpu-check}}"
mkdir -p "$out"
out="$(cd "$out" && pwd)"
features="${SLR_GPU_FEATURES:-cuda,wgpu}"
device="${SLR_GPU_DEVICE:-cuda}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/slr-target}"
export CARGO_TERM_COLOR=never
# The shared folder (fixtures), absolute: the tests run in their package's folder.
shared="$(cd "${SLR_SHARED:-../shared}" 2>/dev/null && pwd)" || {
    echo "error: shared folder not found at ${SLR_SHARED:-../shared} (set SLR_SHARED)" >&2
    exit 1
}
profile="${SLR_GPU_CHECK_PROFILE:-release}"
case "$profile" in
    release) cargo_profile=(--release) slr="$CARGO_TARGET_DIR/release/slr" ;;
    dev) cargo_profile=() slr="$CARGO_TARGET_DIR/debug/slr" ;;
    *) echo "SLR_GPU_CHECK_PROFILE must be release or dev" >&2; exit 1 ;;
esac
if [ -n "${SLR_GPU_CHECK_QUICK:-}" ]; then
    train_size=64 train_batch=2 bench_args=(--size 64 --train-size 64 --batch 1 --repeats 1)
else
    train_size=256 train_batch=16 bench_args=(--size 768)
fi
summary="$out/summary.txt"
: >"$summary"
failed=0
started=$(date +%s)

# step NAME COMMAND...: runs COMMAND with its output in $out/NAME.log, one line in summary.txt.
step() {
    local name=$1
    shift
    local t0
    t0=$(date +%s)
    if "$@" >"$out/$name.log" 2>&1; then
        echo "ok     $name ($(($(date +%s) - t0)) s)" | tee -a "$summary"
    else
        echo "FAILED $name ($(($(date +%s) - t0)) s): see $name.log" | tee -a "$summary"
        failed=$((failed + 1))
    fi
}

{
    echo "slr gpu check, $(date -u +%FT%TZ), features $features, device $device"
    git rev-parse --short HEAD 2>/dev/null || true
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>/dev/null || echo "(no nvidia-smi)"
    echo "cores: $(nproc)"
} | tee -a "$summary"

# Every cargo command builds the workspace with the same features, so Burn is built once (a
# command for one package would unify other features and build it again).
model_features="$(echo "$features" | sed 's/\([a-z0-9_-]*\)/model\/\1/g')"
cargo_args=("${cargo_profile[@]}" --locked --workspace --features "$model_features")
step build cargo build "${cargo_args[@]}" --bins
step build-tests cargo test "${cargo_args[@]}" --test parity --no-run

# The parity tests on each GPU backend built (the fixtures are in the shared folder).
for backend in ${features//,/ }; do
    [ "$backend" = cuda ] || [ "$backend" = wgpu ] || continue
    step "parity-$backend" env SLR_SHARED="$shared" SLR_TEST_DEVICE="$backend" CI=1 \
        cargo test "${cargo_args[@]}" --test parity -- --test-threads 1
done

# Twenty stage-3 iterations with the official config at W = 256, batch 16 (the config's size
# and batch replaced by a copy of it that says otherwise only in the quick dry run).
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
train_run() {
    sed -e "s/^size = .*/size = $train_size/" -e "s/^batch = .*/batch = $train_batch/" \
        configs/joint.toml >"$work/joint.toml" &&
        "$slr" synth --out "$work/clips" --clips 4 --size "$train_size" --frames 12 &&
        "$slr" prepare --dataset folder --root "$work/clips" &&
        "$slr" train --stage joint --config "$work/joint.toml" --dataset folder --root "$work/clips" \
            --perceptual random --device "$device" --max-iters 20 --log-every 1 --out "$work/run" &&
        cp "$work/run/log.jsonl" "$out/train-log.jsonl" &&
        python3 - "$work/run/log.jsonl" <<'PY'
import json, math, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
assert len(rows) == 20, f"{len(rows)} iterations logged, 20 expected"
for r in rows:
    for k, v in r.items():
        if isinstance(v, float):
            assert math.isfinite(v), f"iteration {r.get('iteration')}: {k} = {v}"
total = [r["total"] for r in rows]
first, last = sum(total[:5]) / 5, sum(total[-5:]) / 5
print(f"total loss: first five {first:.4f}, last five {last:.4f}; seconds per iteration "
      f"(median of 2..20) {sorted(r['seconds'] for r in rows[1:])[9]:.3f}")
assert last < first, "the loss did not decrease"
PY
}
step "train-w$train_size-b$train_batch" train_run

bench_run() { "$slr" bench --device "$device" "${bench_args[@]}" --json >"$out/bench.json"; }
step bench bench_run

echo "done in $(($(date +%s) - started)) s, $failed failed step(s)" | tee -a "$summary"
exit "$failed"
