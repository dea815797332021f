#!/usr/bin/env bash
# Configures and builds sand into build/ (or $SAND_BUILD_DIR). Used by test.sh and demo.sh.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${SAND_BUILD_DIR:-$root/build}
"$root/tools/deps.sh"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=${SAND_BUILD_TYPE:-RelWithDebInfo} >/dev/null
cmake --build "$build" -j "$(nproc)"
