#!/usr/bin/env bash
# The README's test command: installs what is missing, builds, and runs every test with ctest on
# lavapipe with the Vulkan validation layer on (tests/CMakeLists.txt sets the environment).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${SAND_BUILD_DIR:-$root/build}
"$root/tools/build.sh"
cd "$build"
ctest --output-on-failure -j "$(nproc)" "$@"
