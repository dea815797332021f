#pragma once
// Shared helpers of the test suite.
#include <filesystem>
#include <string>

#include "sand/engine/context.hpp"

namespace sand::test {

// assets/ of the source tree (real models and frames, see assets/ATTRIBUTION.md).
std::filesystem::path assets();

// One Vulkan context per test process, on $SAND_DEVICE (the ctest environment sets "cpu") with
// the validation layer on. tests/main.cpp fails the process if it reported any error.
Context& gpu();
bool gpu_created();

// Runs the sand executable with `args` (shell-quoted by the caller); returns exit code and
// captures stdout+stderr into `output`.
int run_sand(const std::string& args, std::string& output);

}  // namespace sand::test
