#!/usr/bin/env bash
# Reproduces the shipped stage-1 model, assets/detector/sand_fcn.{onnx,json}, for the default
# object set (the 14 real models: YCB-V ids 5 8 9 10 14 21, LM-O ids 101..112): renders the
# training crops with `sand make-train-data` (35 % of the positives cropped from 300 synthetic
# scenes of `sand make-scenes --seed 2`, a seed the benchmark (seed 1) and the tests do not use;
# backgrounds and occluding patches from photographs), a held-out calibration set (another seed,
# other photographs), then trains and calibrates with detector/train/train.py on the CPU
# (Debian's /usr/bin/python3 with python3-torch). Deterministic given the seeds and the same torch
# build. The JSON records the recipe below, the commit, the data folders (relative to the run
# folder) and their SHA-256; time in its "training" and "total_seconds" (and the README).
#
#   tools/train_detector.sh [OUT.onnx]       default: assets/detector/sand_fcn.onnx
#
# Environment: SAND_BUILD_DIR (default build/; built by tools/build.sh if sand is missing),
# SAND_TRAIN_RUN (run folder for scenes/, train_data/, calib_data/; default a fresh temporary
# folder, deleted afterwards),
# SAND_TRAIN_THREADS (torch threads, default the number of cores; give 1 when another process
# keeps a core busy: two threads then ran at 9 images/s on the 2-core machine, one at 126).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${SAND_BUILD_DIR:-$root/build}
out=${1:-$root/assets/detector/sand_fcn.onnx}
[ -x "$build/sand/sand" ] || "$root/tools/build.sh"
"$root/tools/deps.sh" --train  # torch, torchvision and the photograph packages (needs root when missing)
# --- recipe: the shipped model's settings (tests/test_detector.cpp checks the shipped JSON's
# "provenance" -> "recipe" against these lines; change both together by retraining) ---
seed=1 size=128 per_class=2000 background=9000 width=0.125 epochs=12
fill_min=0.55 fill_max=0.9 jitter=0.125
scene_seed=2 scenes=300 scene_fraction=0.35 photo_fraction=0.7 patch_fraction=0.3
calib_seed=7 calib_per_class=150 calib_background=1500
# --- end recipe ---
# Photographs (Debian packages, installed by tools/deps.sh --train; assets/ATTRIBUTION.md): the
# training crops take their backgrounds and occluder textures from MATE's backgrounds and GIMP's
# patterns, the calibration crops from another set (UKUI's and Lomiri's wallpapers).
train_photos=(/usr/share/backgrounds/mate /usr/share/gimp/2.0/patterns)
mapfile -t calib_photos < <(dpkg -L ukui-wallpapers lomiri-wallpapers-20.04 | grep -E '\.(jpg|png)$' | sort)
[ ${#calib_photos[@]} -gt 0 ] || { echo "train_detector.sh: no calibration photographs (run tools/deps.sh --train)" >&2; exit 2; }
run=${SAND_TRAIN_RUN:-}
cleanup=
if [ -z "$run" ]; then
  run=$(mktemp -d /tmp/sand_train_run.XXXXXX)
  cleanup=$run
fi
mkdir -p "$run"
trap '[ -n "$cleanup" ] && rm -rf "$cleanup"' EXIT
for d in scenes train_data calib_data; do
  [ ! -e "$run/$d" ] || { echo "train_detector.sh: $run/$d exists; give a fresh SAND_TRAIN_RUN" >&2; exit 2; }
done
mkdir -p "$(dirname "$out")"
out=$(cd "$(dirname "$out")" && pwd)/$(basename "$out")
cd "$run"  # the configuration records the data folders relative to the run folder
start=$(date +%s)
commit=$(git -C "$root" rev-parse HEAD 2>/dev/null || echo unknown)
[ -z "$(git -C "$root" status --porcelain --untracked-files=no 2>/dev/null)" ] || commit="$commit-dirty"
echo "== sand make-scenes: $scenes scenes, seed $scene_seed -> $run/scenes"
"$build/sand/sand" make-scenes --out scenes --seed "$scene_seed" --scenes "$scenes"
echo "== sand make-train-data: $per_class crops per class ($scene_fraction of them from the scenes) + $background backgrounds, ${size}x${size}, seed $seed -> $run/train_data"
"$build/sand/sand" make-train-data --out train_data --per-class "$per_class" --background "$background" \
  --size "$size" --seed "$seed" --scenes scenes --scene-fraction "$scene_fraction" \
  --fill-min "$fill_min" --fill-max "$fill_max" --jitter "$jitter" \
  --photos "${train_photos[@]}" --photo-fraction "$photo_fraction" --patch-fraction "$patch_fraction"
echo "== sand make-train-data (calibration, held out): $calib_per_class per class + $calib_background backgrounds, seed $calib_seed, other photographs -> $run/calib_data"
"$build/sand/sand" make-train-data --out calib_data --per-class "$calib_per_class" --background "$calib_background" \
  --size "$size" --seed "$calib_seed" --fill-min "$fill_min" --fill-max "$fill_max" --jitter "$jitter" --photos "${calib_photos[@]}" --photo-fraction "$photo_fraction" \
  --patch-fraction "$patch_fraction" --quiet
recipe=$(printf '{"seed": "%s", "size": "%s", "per_class": "%s", "background": "%s", "width": "%s", "epochs": "%s", "fill_min": "%s", "fill_max": "%s", "jitter": "%s", "scene_seed": "%s", "scenes": "%s", "scene_fraction": "%s", "photo_fraction": "%s", "patch_fraction": "%s", "calib_seed": "%s", "calib_per_class": "%s", "calib_background": "%s"}' \
  "$seed" "$size" "$per_class" "$background" "$width" "$epochs" "$fill_min" "$fill_max" "$jitter" "$scene_seed" "$scenes" "$scene_fraction" \
  "$photo_fraction" "$patch_fraction" "$calib_seed" "$calib_per_class" "$calib_background")
echo "== train.py: width $width, $epochs epochs, AdamW, calibrated on calib_data -> $out"
/usr/bin/python3 "$root/detector/train/train.py" --data train_data --calib calib_data --out "$out" --width "$width" \
  --epochs "$epochs" --optimizer adam --dropout 0.1 --seed "$seed" --threads "${SAND_TRAIN_THREADS:-$(nproc)}" \
  --recipe "$recipe" --commit "$commit"
echo "== done in $(( $(date +%s) - start )) s: $out and ${out%.onnx}.json"
