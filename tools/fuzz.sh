#!/usr/bin/env bash
# Fuzzes the readers of untrusted files with libFuzzer (clang, AddressSanitizer + UBSan):
#   mesh_ply     PLY models and models_eval .xyz points     (load_mesh, load_model_points)
#   mesh_gltf    glTF / GLB models, embedded textures        (load_mesh)
#   bop_json     models_info, scene_camera, scene_gt, scene_gt_info (BopDataset, read_gt_info_boxes)
#   io_json      boxes JSON (--boxes), camera JSON (--camera), results JSON (sand eval)
#   results_csv  BOP results CSV (sand eval)
#   image        depth / RGB / mask image decoding as the readers do it (sand/io/image.hpp)
# Each harness starts from a seed corpus: real files from assets/ (copied to a temporary folder at
# run time), the small broken ones in fuzz/corpus/<harness>/ and the inputs that once broke a
# reader, fuzz/regressions/<harness>/ (tests/test_fuzz_regressions.cpp replays those in the
# suite: add each new crashing input there, with its case), and runs for --seconds N
# (default 20). Any crash, hang (an input over 10 s), out-of-memory, sanitizer report or escaped
# non-sand::Error exception fails the script; the input is kept in <build>/artifacts/.
#
# Usage: tools/fuzz.sh [--seconds N] [harness ...]
# Environment: SAND_FUZZ_BUILD_DIR (default build-fuzz), SAND_FUZZ_JOBS (build jobs, default nproc).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
seconds=20
harnesses=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds=${2:?--seconds needs a number}; shift 2 ;;
    --seconds=*) seconds=${1#--seconds=}; shift ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    *) harnesses+=("$1"); shift ;;
  esac
done
case "$seconds" in ''|*[!0-9]*) echo "tools/fuzz.sh: --seconds must be a whole number, got '$seconds'" >&2; exit 2 ;; esac
[ ${#harnesses[@]} -gt 0 ] || harnesses=(mesh_ply mesh_gltf bop_json io_json results_csv image)

# The project's packages, then what only the fuzzers need (clang's libFuzzer and sanitizer
# runtimes; stb_image's header, to compile tinygltf with instrumentation).
"$root/tools/deps.sh"
extra=()
for p in clang-14 libclang-rt-14-dev libstb-dev; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || extra+=("$p")
done
if [ ${#extra[@]} -gt 0 ]; then
  echo "tools/fuzz.sh: installing ${extra[*]}"
  sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends "${extra[@]}" >/dev/null
fi

build=${SAND_FUZZ_BUILD_DIR:-$root/build-fuzz}
jobs=${SAND_FUZZ_JOBS:-$(nproc)}
t0=$(date +%s)
CXX=clang++-14 cmake -S "$root/fuzz" -B "$build" -G Ninja -DCMAKE_CXX_FLAGS="-O1 -g" >/dev/null
cmake --build "$build" -j "$jobs"
t1=$(date +%s)
echo "tools/fuzz.sh: built in $((t1 - t0)) s"

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
artifacts="$build/artifacts"
mkdir -p "$artifacts"

a="$root/assets"
seeds() {  # the real files each harness starts from
  case "$1" in
    mesh_ply) echo "$a/lmo-models/models_eval/obj_000001.ply $a/ycbv-real/models_eval/obj_000008.xyz" ;;  # binary; ASCII: fuzz/corpus
    mesh_gltf) echo "$a/ycbv-real/models/obj_000008.glb $a/ycbv-real/models/obj_000010.glb" ;;  # 10 has a PNG texture
    bop_json) echo "$a/ycbv-real/models/models_info.json $a/lmo-models/models/models_info.json $a/ycbv-real/test/000000/scene_camera.json $a/ycbv-real/test/000000/scene_gt.json $a/ycbv-real/test/000000/scene_gt_info.json" ;;
    image) echo "$a/ycbv-real/test/000000/depth/000001.png $a/ycbv-real/test/000000/rgb/000001.png $a/ycbv-real/test/000000/mask_visib/000001_000000.png" ;;
    *) echo "" ;;
  esac
}

failed=()
for h in "${harnesses[@]}"; do
  bin="$build/fuzz_$h"
  [ -x "$bin" ] || { echo "tools/fuzz.sh: no harness '$h'" >&2; exit 2; }
  corpus="$tmp/corpus/$h"
  mkdir -p "$corpus"
  for f in $(seeds "$h"); do cp "$f" "$corpus/seed_$(basename "$(dirname "$f")")_$(basename "$f")"; done
  for d in corpus regressions; do  # the broken seeds, and every input that once broke a reader
    [ -d "$root/fuzz/$d/$h" ] && cp "$root/fuzz/$d/$h"/* "$corpus/"
  done
  echo "tools/fuzz.sh: $h for $seconds s ($(ls "$corpus" | wc -l) seeds)"
  dict=()
  case "$h" in bop_json|io_json|results_csv|mesh_gltf) dict=(-dict="$root/fuzz/json.dict") ;; esac
  log="$tmp/$h.log"
  # -timeout: one input running longer is a hang; -rss_limit_mb / -malloc_limit_mb: out of memory.
  if TMPDIR="$tmp" "$bin" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=2048 \
      -max_len=2097152 -print_final_stats=1 "${dict[@]}" -artifact_prefix="$artifacts/$h-" "$corpus" </dev/null >"$log" 2>&1; then
    grep -E "^stat::number_of_executed_units|^stat::new_units_added" "$log" | tr '\n' ' ' | sed "s/^/  /"; echo
  else
    echo "tools/fuzz.sh: $h FAILED; the last lines of its log:" >&2
    tail -n 40 "$log" >&2
    failed+=("$h")
  fi
done
t2=$(date +%s)
echo "tools/fuzz.sh: fuzzed in $((t2 - t1)) s, $((t2 - t0)) s with the build"
if [ ${#failed[@]} -gt 0 ]; then
  echo "tools/fuzz.sh: FAILED: ${failed[*]} (inputs in $artifacts)" >&2
  exit 1
fi
echo "tools/fuzz.sh: no crash, hang or sanitizer report"
