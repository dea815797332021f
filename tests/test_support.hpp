#pragma once
// Shared helpers of the test suite.
#include <filesystem>
#include <functional>
#include <string>

#include <opencv2/core.hpp>

#include "sand/engine/context.hpp"
#include "sand/io/results.hpp"
#include "sand/stage2/filter.hpp"

namespace sand::test {

// assets/ of the source tree (real models and frames, see assets/ATTRIBUTION.md).
std::filesystem::path assets();

// One Vulkan context per test process, on $SAND_DEVICE (the ctest environment sets "cpu") with
// the validation layer on. tests/main.cpp fails the process if it reported any error.
Context& gpu();
bool gpu_created();

// Runs the sand executable with `args` (shell-quoted by the caller), with `env` (e.g.
// "VAR=value ...") prefixed; returns the exit code and captures stdout+stderr into `output`.
int run_sand(const std::string& args, std::string& output, const std::string& env = "");

// A fresh empty folder under the system temp dir, removed at exit of the process.
std::filesystem::path temp_dir(const std::string& tag);

// assets/ycbv-real (the bundled real frames) as a string, and a copy of it a test may damage.
std::string ycbv();
std::filesystem::path dataset_copy(const std::string& tag);

// Whole-file text I/O for fixtures (write truncates; read returns "" for a missing file).
void write_file(const std::filesystem::path& file, const std::string& text);
std::string read_file(const std::filesystem::path& file);

// Checks (doctest CHECKs) that folder b holds every regular file under folder a, byte for byte;
// returns the number of files under a.
size_t check_same_files(const std::filesystem::path& a, const std::filesystem::path& b);

// The message of the sand::Error f throws ("" when it throws none).
std::string error_of(const std::function<void()>& f);

// " --config FILE" for `sand estimate`: writes {"filter": {<filter_keys>}} (e.g.
// "\"max_iterations\": 2, \"tile_size\": 16", sand/estimate_config.hpp) to a fresh file.
std::string filter_config(const std::string& filter_keys);

// Runs `sand args` and CHECKs the contract of bad input: exit code 2, one "sand: error: "
// message containing `needle`, no internal error.
void expect_sand_error(const std::string& args, const std::string& needle, const std::string& env = "");

// A results-file entry as sand estimate writes it for a present estimate after 50 iterations.
ObjectResult present_result(int obj_id, const glm::mat4& T_cam_obj, double best_weight);

// A closed box mesh centred at the origin with the given half extents (metres), 12 triangles.
Mesh box_mesh(glm::vec3 half);

// Every field equal, confidence included (exact: for boxes copied or read back, not recomputed).
bool same_box(const Box& a, const Box& b);

// Bounding rectangle of a mask: pixel (i, j) inside when xmin <= i < xmax, ymin <= j < ymax.
Box mask_box(const cv::Mat& mask, double c = 1.0);

}  // namespace sand::test
