#!/usr/bin/env bash
# Reproduces the shipped stage-1 model, assets/detector/sand_fcn.{onnx,json}, for the default
# object set (the 14 real models: YCB-V ids 5 8 9 10 14 21, LM-O ids 101..112): renders the
# training crops with `sand make-train-data` (half of the positives cropped from 300 synthetic
# scenes of `sand make-scenes --seed 2`, a seed the benchmark (seed 1) and the tests do not use),
# then trains with detector/train/train.py on the CPU
# (Debian's /usr/bin/python3 with python3-torch). Deterministic given the seed and the same torch
# build; measured on the 2-core development machine: about 40 minutes in all (see the model's
# JSON, "training" and "total_seconds", and the README).
#
#   tools/train_detector.sh [OUT.onnx]       default: assets/detector/sand_fcn.onnx
#
# Environment: SAND_BUILD_DIR (default build/; built by tools/build.sh if sand is missing),
# SAND_TRAIN_DATA (crop folder, default a fresh temporary folder, deleted afterwards),
# SAND_TRAIN_THREADS (torch threads, default the number of cores).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${SAND_BUILD_DIR:-$root/build}
out=${1:-$root/assets/detector/sand_fcn.onnx}
[ -x "$build/sand/sand" ] || "$root/tools/build.sh"
if ! /usr/bin/python3 -c "import torch, torchvision" 2>/dev/null; then
  echo "train_detector.sh: /usr/bin/python3 lacks torch/torchvision; run tools/deps.sh (python3-torch, python3-torchvision)" >&2
  exit 2
fi
# The shipped configuration. Input 128 px at width 0.125: 225 training images/s on 2 cores, where
# 224 px at width 0.0625 gave 11 and 128 px at width 0.25 gave 95 (measured, see the README).
seed=1 size=128 per_class=2000 background=4000 width=0.125 epochs=14
scene_seed=2 scenes=300 scene_fraction=0.5
data=${SAND_TRAIN_DATA:-}
cleanup=
if [ -z "$data" ]; then
  data=$(mktemp -d /tmp/sand_train_data.XXXXXX)
  rmdir "$data"
  cleanup=$data
fi
scene_dir=$(mktemp -d /tmp/sand_train_scenes.XXXXXX)
rmdir "$scene_dir"
trap 'rm -rf "$scene_dir"; [ -n "$cleanup" ] && rm -rf "$cleanup"' EXIT
mkdir -p "$(dirname "$out")"
start=$(date +%s)
echo "== sand make-scenes: $scenes scenes, seed $scene_seed -> $scene_dir"
"$build/sand/sand" make-scenes --out "$scene_dir" --seed "$scene_seed" --scenes "$scenes"
echo "== sand make-train-data: $per_class crops per class ($scene_fraction of them from the scenes) + $background backgrounds, ${size}x${size}, seed $seed -> $data"
"$build/sand/sand" make-train-data --out "$data" --per-class "$per_class" --background "$background" \
  --size "$size" --seed "$seed" --scenes "$scene_dir" --scene-fraction "$scene_fraction"
echo "== train.py: width $width, $epochs epochs, AdamW -> $out"
/usr/bin/python3 "$root/detector/train/train.py" --data "$data" --out "$out" --width "$width" \
  --epochs "$epochs" --optimizer adam --dropout 0.1 --seed "$seed" --threads "${SAND_TRAIN_THREADS:-$(nproc)}"
echo "== done in $(( $(date +%s) - start )) s: $out and ${out%.onnx}.json"
