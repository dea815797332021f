#!/usr/bin/env bash
# The paper's comparisons (section V, Figures 5 and 6) on a BOP dataset, from one command:
#   fig5_sand_vs_topbox_icp.png   SAND (both stages) against hard-filtered detection + ICP
#   fig6_stage2_vs_icp_fpfh.png   SAND's stage 2 against ICP and FPFH on the same heatmap boxes
# plus each method's accuracy by visible fraction and time per frame (sand eval's tables, also in
# fig5.json / fig6.json). Plots are generated, not committed.
#
#   tools/paper_figures.sh --dataset DIR --out DIR [--boxes detector|gt] [--sand-config FILE]
#                          [--reuse] [--validation] [--sand BINARY]
#
# --boxes: detector (default: stage 1 on the RGB images, as the paper) or gt (ground-truth boxes:
# the second stages alone). --sand-config: a `sand estimate --config` file for SAND's run.
# --reuse: keep result files already in --out (a long run can be resumed). --validation: the
# Vulkan validation layer on in every run (the tests). Progress goes to OUT/*.log; the summary
# tables to stdout.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
dataset="" out="" boxes=detector config="" reuse=0 validation=() sand="${SAND:-$root/build/sand/sand}"
usage() { sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-2}"; }
while [ $# -gt 0 ]; do
  case "$1" in
    --dataset) dataset=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --boxes) boxes=$2; shift 2 ;;
    --sand-config) config=$2; shift 2 ;;
    --reuse) reuse=1; shift ;;
    --validation) validation=(--validation); shift ;;
    --sand) sand=$2; shift 2 ;;
    -h|--help) usage 0 ;;
    *) echo "paper_figures.sh: unknown argument $1" >&2; usage ;;
  esac
done
[ -n "$dataset" ] && [ -n "$out" ] || { echo "paper_figures.sh: give --dataset and --out" >&2; usage; }
[ -d "$dataset" ] || { echo "paper_figures.sh: --dataset $dataset: no such folder" >&2; exit 2; }
case "$boxes" in detector|gt) ;; *) echo "paper_figures.sh: --boxes is detector or gt, not $boxes" >&2; exit 2 ;; esac
[ -x "$sand" ] || "$root/tools/build.sh"
mkdir -p "$out"

run() {  # run NAME RESULT COMMAND...: skips with --reuse when RESULT exists
  local name=$1 result=$2; shift 2
  if [ "$reuse" = 1 ] && [ -s "$result" ]; then echo "$name: reusing $result"; return; fi
  echo "$name: running (log $out/$name.log)"
  local t0=$SECONDS
  "$@" > "$out/$name.log" 2>&1 || { echo "$name failed; the end of $out/$name.log:" >&2; tail -5 "$out/$name.log" >&2; exit 1; }
  echo "$name: $((SECONDS - t0)) s"
}

sand_args=(estimate --dataset "$dataset" --all-frames --boxes "$boxes" --quiet --out-json "$out/sand.json" "${validation[@]}")
[ -n "$config" ] && sand_args+=(--config "$config")
run sand "$out/sand.json" "$sand" "${sand_args[@]}"
for m in topbox-icp heatmap-icp heatmap-fpfh; do
  run "$m" "$out/$m.csv" "$sand" baseline --method "$m" --dataset "$dataset" --all-frames --boxes "$boxes" --out-csv "$out/$m.csv" "${validation[@]}"
done

echo "== Figure 5: SAND against hard-filtered detection + ICP =="
"$sand" eval --dataset "$dataset" --results "$out/sand.json" --results "$out/topbox-icp.csv" --label sand \
  --label topbox-icp --plot "$out/fig5_sand_vs_topbox_icp.png" --out-json "$out/fig5.json"
echo "== Figure 6: SAND's stage 2 against ICP and FPFH on the same boxes =="
"$sand" eval --dataset "$dataset" --results "$out/sand.json" --results "$out/heatmap-icp.csv" \
  --results "$out/heatmap-fpfh.csv" --label sand --label heatmap-icp --label heatmap-fpfh \
  --plot "$out/fig6_stage2_vs_icp_fpfh.png" --out-json "$out/fig6.json"
echo "wrote $out/fig5_sand_vs_topbox_icp.png, $out/fig6_stage2_vs_icp_fpfh.png, $out/fig5.json, $out/fig6.json"
