#pragma once
// Pieces shared by the `sand` subcommands.
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>

#include "sand/engine/context.hpp"
#include "sand/flips.hpp"
#include "sand/verify.hpp"

namespace sand::app {

struct DeviceFlags {
  std::string device;       // --device; empty = $SAND_DEVICE or auto
  bool validation = false;  // --validation
  bool verbose = false;     // --verbose
};

// Adds --device, --validation and --verbose to a subcommand.
void add_device_flags(CLI::App& cmd, DeviceFlags& flags);
ContextOptions context_options(const DeviceFlags& flags);

// A colour map of depth tiles for people: turbo over [z_min, z_max] metres, black where empty.
cv::Mat colorize_depth(const cv::Mat& depth_m, double z_min, double z_max);

// A comma-separated list of object ids ("8,14,21"); an item that is not an integer throws
// sand::Error naming `option` and the item. An empty list gives no ids.
std::vector<int> parse_id_list(const std::string& list, const std::string& option);

// Writes an image, throwing sand::Error naming the path if OpenCV cannot.
void write_image(const std::string& path, const cv::Mat& image);

void register_info(CLI::App& app);
void register_render(CLI::App& app);
void register_bench(CLI::App& app);
void register_estimate(CLI::App& app);
void register_scan_turns(CLI::App& app);
void register_make_train_data(CLI::App& app);
void register_detect(CLI::App& app);
void register_make_scenes(CLI::App& app);
void register_eval(CLI::App& app);
void register_verify(CLI::App& app);

// The presence-verification options (--verify-colour, --colour-angle, ...) of estimate and verify.
void add_verify_options(CLI::App& cmd, VerifyParams& params);
// The flip disambiguation's options (sand/flips.hpp): --flips, --flip-min-gain. Its evidence
// parameters are the verification's (flip_params_from).
void add_flip_options(CLI::App& cmd, FlipParams& params);
void flip_params_from(const VerifyParams& verify, FlipParams& flips);

}  // namespace sand::app
