#pragma once
// Pieces shared by the `sand` subcommands.
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>

#include "sand/engine/context.hpp"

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
void register_baseline(CLI::App& app);

}  // namespace sand::app
