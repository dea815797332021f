// `sand`: the command line of the SAND filter. Each subcommand lives in its own cmd_*.cpp.
#include <malloc.h>

#include <cstdio>
#include <filesystem>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common.hpp"
#include "sand/engine/error.hpp"

namespace sand::app {

void add_device_flags(CLI::App& cmd, DeviceFlags& flags) {
  cmd.add_option("--device", flags.device,
                 "Vulkan device: auto (discrete GPU, then integrated, then CPU), cpu, gpu, or an index "
                 "from `sand info`. Default: $SAND_DEVICE, else auto");
  cmd.add_flag("--validation", flags.validation, "Enable the Vulkan validation layer and print its messages (also: SAND_VALIDATION=1)");
  cmd.add_flag("--verbose", flags.verbose, "Log device selection");
}

ContextOptions context_options(const DeviceFlags& flags) {
  ContextOptions o;
  o.device = resolve_device_request(flags.device);
  o.validation = resolve_validation_request(flags.validation);
  o.verbose = flags.verbose;
  return o;
}

cv::Mat colorize_depth(const cv::Mat& depth_m, double z_min, double z_max) {
  cv::Mat scaled;
  const double span = std::max(z_max - z_min, 1e-6);
  depth_m.convertTo(scaled, CV_8U, 255.0 / span, -255.0 * z_min / span);
  cv::Mat colour;
  cv::applyColorMap(scaled, colour, cv::COLORMAP_TURBO);
  colour.setTo(cv::Scalar(0, 0, 0), depth_m <= 0.0f);
  return colour;
}

std::vector<int> parse_id_list(const std::string& list, const std::string& option) {
  std::vector<int> ids;
  std::stringstream ss(list);
  for (std::string item; std::getline(ss, item, ',');) {
    size_t used = 0;
    int id = 0;
    try {
      id = std::stoi(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size()) throw Error(option + ": \"" + item + "\" is not an object id");
    ids.push_back(id);
  }
  return ids;
}

void write_image(const std::string& path, const cv::Mat& image) {
  const auto parent = std::filesystem::path(path).parent_path();
  if (!parent.empty() && !std::filesystem::exists(parent))
    throw Error("cannot write " + path + ": folder " + parent.string() + " does not exist");
  bool ok = false;
  try {
    ok = cv::imwrite(path, image);
  } catch (const cv::Exception& e) {
    throw Error("cannot write " + path + ": " + e.what());
  }
  if (!ok) throw Error("cannot write " + path + " (unknown image extension or unwritable)");
}

}  // namespace sand::app

int main(int argc, char** argv) {
  // lavapipe allocates per-draw scratch memory; glibc's default trimming returns it to the OS
  // every pass and page-faults it back in, which makes the same run 4x slower at random
  // (../shared/LAVAPIPE.md). Keep freed memory in the process.
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_MMAP_THRESHOLD, 32 << 20);

  CLI::App app{"sand: the SAND filter, an FCN-pyramid detector and a GPU particle-filter 6-DoF pose "
               "estimator on any Vulkan device (lavapipe included).\nUnits: metres, pixels; BOP files "
               "keep their millimetres on disk."};
  app.require_subcommand(1);
  app.set_help_all_flag("--help-all", "Help for every subcommand");
  sand::app::register_info(app);
  sand::app::register_render(app);
  sand::app::register_bench(app);
  sand::app::register_estimate(app);
  sand::app::register_scan_turns(app);
  sand::app::register_make_train_data(app);
  sand::app::register_detect(app);
  sand::app::register_make_scenes(app);
  sand::app::register_eval(app);
  sand::app::register_baseline(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const sand::Error& e) {
    std::fprintf(stderr, "sand: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sand: internal error: %s\n", e.what());
    return 3;
  }
  return 0;
}
