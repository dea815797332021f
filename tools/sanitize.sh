#!/usr/bin/env bash
# The test suite under AddressSanitizer + UndefinedBehaviorSanitizer (issue 26 item 1): builds
# sand and its tests with gcc -fsanitize=address,undefined in build-asan/ (or
# $SAND_ASAN_BUILD_DIR) and runs every C++ test there with ctest on lavapipe, validation on, as
# tools/test.sh does. Any sanitizer report fails the test that made it (UBSan does not recover;
# ASan and LeakSanitizer exit non-zero), and so the script. Arguments go to ctest (e.g. -R cli).
#
# What differs from tools/test.sh, and why:
#   - No Python module: an instrumented extension inside an uninstrumented python3 needs libasan
#     preloaded into the interpreter; the module's test runs in tools/test.sh.
#   - detect_container_overflow=0: Open3D, OpenCV and the driver are not instrumented, and
#     std::vectors that cross into them (Open3D point clouds) give false container-overflow
#     reports when only one side annotates them.
#   - -Wno-maybe-uninitialized (below): gcc's false positives under the sanitizers.
#   - detect_leaks=0: LeakSanitizer's reports here are all in libraries outside sand. Most are
#     allocations of the Vulkan ICD and layers, which the loader has unloaded by the time
#     LeakSanitizer runs at exit, so their frames read "<unknown module>" and no suppression
#     can name them; the rest are one-off allocations of GDAL's dependencies (xerces, ICU,
#     proj), which OpenCV pulls in. sand's own memory over many frames is checked by
#     tools/soak.sh (resident memory flat over 1,000 frames).
# Usage: tools/sanitize.sh [ctest arguments]. Environment: SAND_ASAN_JOBS (build jobs, default nproc).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${SAND_ASAN_BUILD_DIR:-$root/build-asan}
jobs=${SAND_ASAN_JOBS:-$(nproc)}
"$root/tools/deps.sh"
t0=$(date +%s)
# -Wno-maybe-uninitialized: with the sanitizers gcc 12 warns of uninitialised members inside
# libstdc++'s std::regex and std::function (false positives; -Werror would stop the build).
flags="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -Wno-maybe-uninitialized"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSAND_BUILD_PYTHON=OFF \
  -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_C_FLAGS="$flags" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null
cmake --build "$build" -j "$jobs"
t1=$(date +%s)
echo "tools/sanitize.sh: built in $((t1 - t0)) s"
export ASAN_OPTIONS="detect_container_overflow=0:detect_leaks=0:strict_string_checks=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
cd "$build"
status=0
ctest --output-on-failure -j "$(nproc)" "$@" || status=$?
t2=$(date +%s)
echo "tools/sanitize.sh: tests in $((t2 - t1)) s, $((t2 - t0)) s with the build"
exit "$status"
