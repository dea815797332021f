#include "sand/io/frame_files.hpp"

#include <cmath>
#include <limits>
#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "sand/core/json_file.hpp"
#include "sand/engine/error.hpp"
#include "sand/io/image.hpp"

namespace sand {

namespace fs = std::filesystem;

Intrinsics read_camera_file(const fs::path& file, double& depth_scale, cv::Size fallback) {
  const nlohmann::json j = read_json_file(file);
  const auto num = [&](const char* key, double dflt, bool required) {
    if (!j.is_object() || !j.contains(key)) {
      if (required) throw Error(file.string() + ": no \"" + key + "\"");
      return dflt;
    }
    if (!j[key].is_number() || !std::isfinite(j[key].get<double>()))
      throw Error(file.string() + ": \"" + key + "\" must be a finite number, got " + j[key].dump());
    return j[key].get<double>();
  };
  if (!j.is_object() || !j.contains("cam_K") || !j["cam_K"].is_array() || j["cam_K"].size() != 9)
    throw Error(file.string() + ": \"cam_K\" must be 9 numbers [fx, 0, cx, 0, fy, cy, 0, 0, 1]");
  double k[9];
  for (size_t i = 0; i < 9; ++i) {
    if (!j["cam_K"][i].is_number() || !std::isfinite(j["cam_K"][i].get<double>()))
      throw Error(file.string() + ": \"cam_K\" must hold finite numbers, got " + j["cam_K"].dump());
    k[i] = j["cam_K"][i].get<double>();
  }
  if (k[1] != 0 || k[3] != 0 || k[6] != 0 || k[7] != 0 || k[8] != 1 || !(k[0] > 0) || !(k[4] > 0))
    throw Error(file.string() + ": \"cam_K\" is not [fx, 0, cx, 0, fy, cy, 0, 0, 1] with fx, fy > 0");
  depth_scale = num("depth_scale", 1.0, false);
  if (!(depth_scale > 0)) throw Error(file.string() + ": \"depth_scale\" must be > 0");
  Intrinsics K;
  K.cam = PinholeCamera{k[0], k[4], k[2], k[5]};
  // A pixel count: a whole number > 0 that an int holds (casting 1e30 or 479.5 would be wrong).
  const auto pixels = [&](const char* key, int dflt) {
    const double v = num(key, dflt, dflt <= 0);
    if (!(v >= 1 && v <= std::numeric_limits<int>::max() && v == std::floor(v)))
      throw Error(file.string() + ": \"" + key + "\" must be a whole number of pixels > 0, got " +
                  (j.contains(key) ? j[key].dump() : std::to_string(dflt)));
    return static_cast<int>(v);
  };
  K.width = pixels("width", fallback.width);
  K.height = pixels("height", fallback.height);
  return K;
}

namespace {

// The first value that is not finite and >= 0, as "pixel (x, y) is v", or "".
std::string bad_depth(const DepthImage& d) {
  for (size_t i = 0; i < d.depth.size(); ++i)
    if (!std::isfinite(d.depth[i]) || d.depth[i] < 0)
      return "depth at pixel (" + std::to_string(i % size_t(d.width)) + ", " + std::to_string(i / size_t(d.width)) +
             ") is " + std::to_string(d.depth[i]) + ", not a finite value >= 0";
  return "";
}

void check_size(const std::string& what, int w, int h, const Intrinsics& K, const std::string& camera) {
  if (w != K.width || h != K.height)
    throw Error(what + " is " + std::to_string(w) + "x" + std::to_string(h) + ", the camera" + camera + " is " +
                std::to_string(K.width) + "x" + std::to_string(K.height));
}

}  // namespace

DepthImage read_depth_file(const fs::path& file, double depth_scale) {
  // IMREAD_UNCHANGED keeps the channels: IMREAD_ANYDEPTH would make a 3-channel image grey and pass it.
  const cv::Mat raw = read_image(file, cv::IMREAD_UNCHANGED);
  if (raw.channels() != 1 || (raw.depth() != CV_16U && raw.depth() != CV_32F))
    throw Error(file.string() + ": depth must be a 16-bit PNG (depth_scale mm) or a 32-bit float image (metres)");
  // 16-bit: the BOP reader's conversion, so explicit files and datasets give identical metres.
  if (raw.depth() == CV_16U) return depth_from_u16(raw, depth_scale);
  DepthImage d{raw.cols, raw.rows, {}};
  d.depth.assign(raw.begin<float>(), raw.end<float>());
  if (const std::string bad = bad_depth(d); !bad.empty()) throw Error(file.string() + ": " + bad);
  return d;
}

Frame load_frame_files(const fs::path& depth, const fs::path& camera, const fs::path& rgb) {
  Frame f;
  cv::Mat colour;
  if (!rgb.empty()) {
    colour = read_image(rgb, cv::IMREAD_COLOR);
  }
  f.K = read_camera_file(camera, f.depth_scale, colour.size());
  f.depth = read_depth_file(depth, f.depth_scale);
  const std::string cam = " (" + camera.string() + ")";
  check_size(depth.string() + ": depth", f.depth.width, f.depth.height, f.K, cam);
  if (!colour.empty()) check_size(rgb.string() + ": image", colour.cols, colour.rows, f.K, cam);
  f.rgb = colour;
  return f;
}

Frame make_frame(DepthImage depth, const Intrinsics& K, cv::Mat rgb_bgr) {
  if (!(K.cam.fx > 0) || !(K.cam.fy > 0) || !std::isfinite(K.cam.cx) || !std::isfinite(K.cam.cy))
    throw Error("intrinsics: fx and fy must be > 0 and cx, cy finite");
  if (depth.depth.size() != static_cast<size_t>(depth.width) * static_cast<size_t>(std::max(depth.height, 0)))
    throw Error("depth: " + std::to_string(depth.depth.size()) + " values for " + std::to_string(depth.width) + "x" +
                std::to_string(depth.height));
  check_size("depth", depth.width, depth.height, K, "");
  if (const std::string bad = bad_depth(depth); !bad.empty()) throw Error(bad);
  if (!rgb_bgr.empty()) {
    if (rgb_bgr.type() != CV_8UC3) throw Error("colour image: must be 8-bit with 3 channels");
    check_size("colour image", rgb_bgr.cols, rgb_bgr.rows, K, "");
  }
  Frame f;
  f.K = K;
  f.depth = std::move(depth);
  f.rgb = std::move(rgb_bgr);
  return f;
}

}  // namespace sand
