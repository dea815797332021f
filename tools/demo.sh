#!/usr/bin/env bash
# The README's demo command: installs what is missing, builds, then shows the current state of
# the pipeline on the bundled real YCB-Video frame (assets/ycbv-real): the Vulkan devices; the
# tiled renderer's atlas of the ground-truth poses with perturbed copies, with per object the
# fraction of ground-truth-pose pixels whose rendered depth is within 1 cm of the real depth;
# and stage 2, the particle filter, from ground-truth boxes (the detector of stage 1 is not
# there yet), printing each pose against the ground truth and writing an overlay PNG.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${SAND_BUILD_DIR:-$root/build}
"$root/tools/build.sh"
export GLIBC_TUNABLES=${GLIBC_TUNABLES:-glibc.malloc.trim_threshold=2147483647:glibc.malloc.mmap_threshold=33554432}
out=${SAND_DEMO_OUT:-$root/out}
mkdir -p "$out"
cd "$root"
echo "== sand info"
"$build/sand/sand" info
echo
echo "== sand render (real YCB-Video frame 1, ground truth + 8 perturbed poses per object)"
"$build/sand/sand" render --dataset assets/ycbv-real --scene 0 --frame 1 --perturb 8 --tile 128 \
  --out "$out/atlas.png"
echo
echo "== sand estimate (stage 2 from ground-truth boxes: 625 particles, up to 200 iterations)"
"$build/sand/sand" estimate --dataset assets/ycbv-real --scene 0 --frame 1 --boxes gt \
  --overlay "$out/overlay.png" --out-json "$out/estimate.json" --out-csv "$out/estimate.csv"
echo
echo "atlas PNG: $out/atlas.png"
echo "overlay PNG: $out/overlay.png (estimated outlines and refined boxes on the RGB image)"
