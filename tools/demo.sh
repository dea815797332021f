#!/usr/bin/env bash
# The README's demo command: installs what is missing, builds, then runs both stages of the SAND
# filter from RGB-D alone on a bundled real YCB-Video frame (assets/ycbv-real, frame 1): stage 1,
# the FCN pyramid detector (the shipped model assets/detector/sand_fcn.onnx), proposes boxes for
# every class; stage 2, the GPU particle filter, decides which objects are there and estimates
# their poses. Prints the detected objects and their poses against the ground truth (ADD, or
# ADD-S for symmetric objects), and writes the overlay and heatmap PNGs.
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
echo "== sand detect (stage 1 alone: the best box per class; stage 2 gets the 100 best per class)"
"$build/sand/sand" detect --dataset assets/ycbv-real --scene 0 --frame 1 --top-k 100 \
  --out "$out/boxes.json" --heatmaps "$out/heatmaps.png"
echo
echo "== sand estimate (both stages from RGB-D: detector boxes, then the sand weight and search, SPEC 3b)"
"$build/sand/sand" estimate --dataset assets/ycbv-real --scene 0 --frame 1 --boxes detector \
  --overlay "$out/overlay.png" --out-json "$out/estimate.json" --out-csv "$out/estimate.csv"
echo
echo "ground truth of this frame: objects 8 (gelatin box), 14 (mug), 21 (foam brick); the table above"
echo "gives each looked-for object's presence and, where it is in the ground truth, its ADD / ADD-S"
echo "heatmap PNG: $out/heatmaps.png (stage 1's pyramid)"
echo "overlay PNG: $out/overlay.png (estimated outlines and refined boxes on the RGB image)"
