#!/usr/bin/env bash
# Soak run (issue 26 item 5): `sand estimate --all-frames` over many small generated frames with
# the process's resident memory sampled, to show that memory stays flat over hours of frames.
#
#   tools/soak.sh [--frames N] [--out DIR] [--sand BIN]
#
# Makes N one-object scenes (`sand make-scenes --seed 7 --width 160 --height 120`, default N =
# 1000), runs `sand estimate --dataset ... --all-frames --boxes gt` on them with the default
# weight and search scaled down (32 particles, 256 proposals, at most 10 iterations; FPFH seeds
# on), and samples VmRSS of the sand process twice a second beside the frame it is on. Writes
# DIR/rss.csv (seconds, frame, rss_kib) and prints RSS at frames 100 and N and the growth over the
# last 90 % of the frames. Exits 1 when that growth exceeds 16 MiB + 2 % of RSS at frame N/10
# (noise: the allocator's arenas and the results the run keeps for its output files, about 1 KiB
# per frame). Not part of CI: about 1 s per frame on 2 cores with lavapipe.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
frames=1000
out=""
sand="$root/build/sand/sand"
while [ $# -gt 0 ]; do
  case "$1" in
    --frames) frames=${2:?--frames needs a number}; shift 2 ;;
    --out) out=${2:?--out needs a folder}; shift 2 ;;
    --sand) sand=${2:?--sand needs a binary}; shift 2 ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "tools/soak.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case "$frames" in ''|*[!0-9]*) echo "tools/soak.sh: --frames must be a whole number, got '$frames'" >&2; exit 2 ;; esac
[ "$frames" -ge 20 ] || { echo "tools/soak.sh: --frames must be at least 20" >&2; exit 2; }
[ -x "$sand" ] || { echo "tools/soak.sh: $sand is not built (tools/build.sh)" >&2; exit 2; }
[ -n "$out" ] || out=$(mktemp -d /tmp/sand-soak.XXXXXX)
mkdir -p "$out"
export SAND_DEVICE=${SAND_DEVICE:-cpu}
[ -n "${VK_ICD_FILENAMES:-}" ] || [ "$SAND_DEVICE" != cpu ] || export VK_ICD_FILENAMES=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json

echo "tools/soak.sh: making $frames scenes in $out/ds"
"$sand" make-scenes --quiet --seed 7 --scenes "$frames" --width 160 --height 120 --min-objects 1 --max-objects 1 \
  --out "$out/ds" >/dev/null
cat > "$out/config.json" <<'EOF'
{"filter": {"particles": 32, "proposals": 256, "max_iterations": 10}}
EOF

log="$out/estimate.log"
csv="$out/rss.csv"
echo "seconds,frame,rss_kib" > "$csv"
t0=$(date +%s.%N)
"$sand" estimate --dataset "$out/ds" --all-frames --boxes gt --config "$out/config.json" --out-csv "$out/results.csv" \
  > "$log" 2>&1 &
pid=$!
while kill -0 "$pid" 2>/dev/null; do
  rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2>/dev/null || true)
  frame=$(grep -o '^== frame [0-9]*' "$log" 2>/dev/null | tail -n 1 | awk '{print $3}' || true)
  if [ -n "$rss" ] && [ -n "$frame" ]; then
    awk -v now="$(date +%s.%N)" -v t0="$t0" -v f="$frame" -v r="$rss" 'BEGIN { printf "%.1f,%s,%s\n", now - t0, f, r }' >> "$csv"
  fi
  sleep 0.5
done
status=0
wait "$pid" || status=$?
if [ "$status" -ne 0 ]; then
  echo "tools/soak.sh: sand estimate failed ($status); the last lines of $log:" >&2
  tail -n 20 "$log" >&2
  exit 1
fi
/usr/bin/python3 - "$csv" "$frames" <<'EOF'
import csv, sys
rows = [(float(r["seconds"]), int(r["frame"]), int(r["rss_kib"])) for r in csv.DictReader(open(sys.argv[1]))]
n = int(sys.argv[2])
def at(k):  # the last sample taken while frame k ran (or the nearest frame before it)
    s = [r for r in rows if r[1] <= k]
    return s[-1][2] if s else rows[0][2]
warm = max(1, n // 10)
tail = [r[2] for r in rows if r[1] >= warm]
base, end, peak = at(warm), at(n), max(tail)
growth = end - base
limit = 16 * 1024 + 0.02 * base
print(f"tools/soak.sh: {n} frames in {rows[-1][0]:.0f} s, {len(rows)} samples")
marks = sorted({100, warm, n})
print("  RSS " + "; ".join(f"at frame {k}: {at(k) / 1024:.1f} MiB" for k in marks if k <= n) +
      f"; peak after frame {warm}: {peak / 1024:.1f} MiB")
print(f"  growth over frames {warm}-{n}: {growth / 1024:+.1f} MiB (limit {limit / 1024:.1f} MiB)")
sys.exit(0 if growth <= limit else 1)
EOF
