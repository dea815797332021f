#pragma once
// A tiny BOP dataset in the harness's folder (4 x 4 pixel frames), made once, whose scenes the
// harnesses fill with the fuzzer's bytes where they fuzz and with valid files elsewhere.
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common.hpp"
#include "sand/io/bop.hpp"

namespace fuzz {

inline constexpr int kSize = 4;

inline std::string camera_json() {
  return R"({"1": {"cam_K": [4.0, 0.0, 2.0, 0.0, 4.0, 2.0, 0.0, 0.0, 1.0], "depth_scale": 0.1}})";
}
inline std::string gt_json() {
  return R"({"1": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500], "obj_id": 1}]})";
}

inline void write_png(const fs::path& p, const cv::Mat& m) {
  fs::create_directories(p.parent_path());
  if (!cv::imwrite(p.string(), m)) std::abort();
}

// Scene `scene`'s folder with a valid frame 1 (RGB, 16-bit depth, one mask) and no JSON files.
inline fs::path valid_scene(const fs::path& root, int scene) {
  const fs::path dir = root / "test" / sand::bop_id6(scene);
  write_png(dir / "rgb" / "000001.png", cv::Mat(kSize, kSize, CV_8UC3, cv::Scalar(10, 20, 30)));
  write_png(dir / "depth" / "000001.png", cv::Mat(kSize, kSize, CV_16UC1, cv::Scalar(5000)));
  write_png(dir / "mask_visib" / "000001_000000.png", cv::Mat(kSize, kSize, CV_8UC1, cv::Scalar(255)));
  return dir;
}

// The dataset root with models/models_info.json (object 1), made on first use.
inline const fs::path& dataset_root() {
  static const fs::path root = [] {
    const fs::path r = work_dir() / "ds";
    write_file(r / "models" / "models_info.json", std::string(R"({"1": {"diameter": 100.0}})"));
    fs::create_directories(r / "test");
    return r;
  }();
  return root;
}

}  // namespace fuzz
