#include "sand/core/json_file.hpp"
#include "sand/io/bop.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "sand/engine/error.hpp"
#include "sand/io/image.hpp"

namespace sand {
namespace fs = std::filesystem;
using nlohmann::json;

std::string bop_id6(int id) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%06d", id);
  return buf;
}

namespace {

json read_json(const fs::path& file) { return read_json_file(file); }

// BOP files key objects and frames by decimal strings ("8", "1"); anything else is corrupt.
int parse_key(const std::string& key, const fs::path& file) {
  int value = 0;
  const auto [end, ec] = std::from_chars(key.data(), key.data() + key.size(), value);
  if (ec != std::errc() || end != key.data() + key.size() || key.empty()) {
    throw Error(file.string() + ": key \"" + key + "\" is not an integer id");
  }
  return value;
}

const json& member(const json& obj, const std::string& key, const fs::path& file,
                   const std::string& where) {
  if (!obj.is_object() || !obj.contains(key)) {
    throw Error(file.string() + ": " + where + " has no \"" + key + "\"");
  }
  return obj[key];
}

double number(const json& v, const std::string& key, const fs::path& file,
              const std::string& where) {
  if (!v.is_number() || !std::isfinite(v.get<double>())) {
    throw Error(file.string() + ": " + where + " \"" + key + "\" must be a finite number, got " +
                v.dump());
  }
  return v.get<double>();
}

std::vector<double> numbers(const json& v, size_t n, const std::string& key, const fs::path& file,
                            const std::string& where) {
  if (!v.is_array() || v.size() != n) {
    throw Error(file.string() + ": " + where + " \"" + key + "\" must be " + std::to_string(n) +
                " numbers, got " + v.dump());
  }
  std::vector<double> out;
  for (const json& x : v) out.push_back(number(x, key, file, where));
  return out;
}

// An id or count stored as a JSON number: a whole number that an int holds (a cast of 8.5 or 1e12
// would silently give another id, or be undefined).
int whole_number(const json& v, const std::string& key, const fs::path& file, const std::string& where) {
  const double x = number(v, key, file, where);
  if (x != std::floor(x) || x < 0 || x > std::numeric_limits<int>::max())
    throw Error(file.string() + ": " + where + " \"" + key + "\" must be a whole number >= 0, got " + v.dump());
  return static_cast<int>(x);
}

double optional_number(const json& obj, const std::string& key, double fallback,
                       const fs::path& file, const std::string& where) {
  return obj.contains(key) ? number(obj[key], key, file, where) : fallback;
}

ModelInfo parse_model_info(int obj_id, const json& e, const fs::path& file) {
  const std::string where = "object " + std::to_string(obj_id);
  ModelInfo info;
  info.obj_id = obj_id;
  if (!e.is_object()) throw Error(file.string() + ": " + where + " is not an object");
  if (e.contains("name") && e["name"].is_string()) info.name = e["name"].get<std::string>();
  info.diameter = number(member(e, "diameter", file, where), "diameter", file, where) / 1000.0;
  const char* axes[] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a) {
    const std::string ax = axes[a];
    info.min[a] = optional_number(e, "min_" + ax, 0.0, file, where) / 1000.0;
    info.size[a] = optional_number(e, "size_" + ax, 0.0, file, where) / 1000.0;
  }
  const auto non_empty = [&](const char* key) {
    return e.contains(key) && e[key].is_array() && !e[key].empty();
  };
  const bool flagged =
      e.contains("symmetric") && e["symmetric"].is_boolean() && e["symmetric"].get<bool>();
  info.symmetric =
      flagged || non_empty("symmetries_discrete") || non_empty("symmetries_continuous");
  return info;
}

glm::mat4 pose_from_bop(const std::vector<double>& R, const std::vector<double>& t_mm,
                        const fs::path& file, const std::string& where) {
  return bop_pose(R, t_mm, file.string() + ": " + where + " \"cam_R_m2c\"", file.string() + ": " + where + " \"cam_t_m2c\"");
}

Intrinsics parse_camera(const json& cam, const fs::path& file, const std::string& where) {
  const std::vector<double> k = numbers(member(cam, "cam_K", file, where), 9, "cam_K", file, where);
  // The pinhole model has no skew; a K with skew or a wrong last row would be silently wrong.
  if (k[1] != 0.0 || k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 || k[0] <= 0.0 ||
      k[4] <= 0.0) {
    throw Error(file.string() + ": " + where +
                " \"cam_K\" is not [fx, 0, cx, 0, fy, cy, 0, 0, 1] with fx, fy > 0");
  }
  Intrinsics K;
  K.cam = PinholeCamera{k[0], k[4], k[2], k[5]};
  return K;
}

fs::path find_rgb(const fs::path& scene_dir, int im_id) {
  for (const char* ext : {".png", ".jpg"}) {
    fs::path p = scene_dir / "rgb" / (bop_id6(im_id) + ext);
    if (fs::exists(p)) return p;
  }
  throw Error((scene_dir / "rgb" / (bop_id6(im_id) + ".png")).string() + ": no such file (nor .jpg)");
}

// uint16 depth PNG -> metres; 0 stays 0 (invalid).

GtPose parse_gt_entry(const json& e, const fs::path& file, const std::string& where) {
  GtPose g;
  g.obj_id = whole_number(member(e, "obj_id", file, where), "obj_id", file, where);
  const auto R = numbers(member(e, "cam_R_m2c", file, where), 9, "cam_R_m2c", file, where);
  const auto t = numbers(member(e, "cam_t_m2c", file, where), 3, "cam_t_m2c", file, where);
  g.T_cam_obj = pose_from_bop(R, t, file, where);
  return g;
}

std::vector<GtPose> parse_gt(const json& list, const fs::path& file, const std::string& where) {
  if (!list.is_array()) throw Error(file.string() + ": " + where + " is not a list");
  std::vector<GtPose> gt;
  for (size_t i = 0; i < list.size(); ++i) gt.push_back(parse_gt_entry(list[i], file, where + " entry " + std::to_string(i)));
  return gt;
}

std::vector<cv::Mat> read_masks(const fs::path& scene_dir, int im_id, size_t count, int width,
                                int height) {
  std::vector<cv::Mat> masks(count);
  for (size_t i = 0; i < count; ++i) {
    const fs::path p =
        scene_dir / "mask_visib" / (bop_id6(im_id) + "_" + bop_id6(static_cast<int>(i)) + ".png");
    if (!fs::exists(p)) continue;
    masks[i] = read_image(p, cv::IMREAD_GRAYSCALE);
    if (masks[i].cols != width || masks[i].rows != height) {
      throw Error(p.string() + ": mask is " + std::to_string(masks[i].cols) + "x" +
                  std::to_string(masks[i].rows) + ", the frame is " + std::to_string(width) + "x" +
                  std::to_string(height));
    }
  }
  return masks;
}

GtInfo parse_gt_info(const json& e, const fs::path& file, const std::string& where) {
  GtInfo g;
  const auto box = [&](const char* key) {
    const auto v = numbers(member(e, key, file, where), 4, key, file, where);
    return glm::dvec4(v[0], v[1], v[2], v[3]);
  };
  g.bbox_obj = e.contains("bbox_obj") ? box("bbox_obj") : glm::dvec4(-1.0);
  g.bbox_visib = box("bbox_visib");
  g.visib_fract = number(member(e, "visib_fract", file, where), "visib_fract", file, where);
  return g;
}

// A scene JSON keyed by image id, each value a list parsed entry by entry.
template <class T, class Parse>
std::map<int, std::vector<T>> per_frame_lists(const fs::path& file, Parse parse) {
  const json j = read_json(file);
  if (!j.is_object()) throw Error(file.string() + ": expected an object keyed by image id");
  std::map<int, std::vector<T>> out;
  for (const auto& [key, list] : j.items()) {
    const std::string where = "frame \"" + key + "\"";
    if (!list.is_array()) throw Error(file.string() + ": " + where + " is not a list");
    auto& v = out[parse_key(key, file)];
    for (size_t i = 0; i < list.size(); ++i) v.push_back(parse(list[i], where + " entry " + std::to_string(i)));
  }
  return out;
}

}  // namespace

glm::mat4 bop_pose(const std::vector<double>& R, const std::vector<double>& t_mm, const std::string& what_R,
                   const std::string& what_t) {
  if (R.size() != 9 || t_mm.size() != 3) throw Error(what_R + ": a pose needs 9 + 3 numbers");
  // The pose is single precision: a translation a float cannot hold in metres is corrupt, not
  // far, and undefined to convert.
  for (const double t : t_mm)
    if (!(std::abs(t) / 1000.0 <= std::numeric_limits<float>::max()))
      throw Error(what_t + " " + json(t).dump() + " mm is out of range");
  // cam_R_m2c is row-major and t in mm; glm matrices are column-major (T[col][row]).
  glm::dmat3 Rm(1.0);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) Rm[c][r] = R[static_cast<size_t>(r * 3 + c)];
  }
  const glm::dmat3 err = glm::transpose(Rm) * Rm - glm::dmat3(1.0);
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) {
      if (!(std::abs(err[c][r]) <= 1e-2)) throw Error(what_R + " is not a rotation");
    }
  }
  glm::mat4 T(1.0f);
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) T[c][r] = static_cast<float>(Rm[c][r]);
  }
  for (int r = 0; r < 3; ++r) T[3][r] = static_cast<float>(t_mm[static_cast<size_t>(r)] / 1000.0);
  return T;
}

DepthImage read_depth_png(const fs::path& file, double depth_scale) {
  // IMREAD_UNCHANGED: IMREAD_ANYDEPTH alone would turn a 3-channel (or grey + alpha) 16-bit PNG
  // into grey silently, and the check below would pass a picture as depth.
  const cv::Mat raw = read_image(file, cv::IMREAD_UNCHANGED);
  if (raw.type() != CV_16UC1)
    throw Error(file.string() + ": depth must be a 16-bit single-channel PNG");
  return depth_from_u16(raw, depth_scale);
}

DepthImage depth_from_u16(const cv::Mat& raw, double depth_scale) {
  DepthImage d;
  d.width = raw.cols;
  d.height = raw.rows;
  d.depth.resize(static_cast<size_t>(raw.cols) * static_cast<size_t>(raw.rows));
  const double to_metres = depth_scale / 1000.0;
  for (int y = 0; y < raw.rows; ++y) {
    const auto* row = raw.ptr<uint16_t>(y);
    for (int x = 0; x < raw.cols; ++x) {
      d.depth[static_cast<size_t>(y) * static_cast<size_t>(raw.cols) + static_cast<size_t>(x)] =
          static_cast<float>(row[x] * to_metres);
    }
  }
  return d;
}

std::map<int, ModelInfo> read_models_info(const fs::path& file) {
  if (!fs::exists(file)) throw Error(file.string() + ": no such file");
  const json j = read_json(file);
  if (!j.is_object()) throw Error(file.string() + ": expected an object keyed by object id");
  std::map<int, ModelInfo> out;
  for (const auto& [key, value] : j.items()) {
    const int id = parse_key(key, file);
    out[id] = parse_model_info(id, value, file);
  }
  return out;
}

BopDataset::BopDataset(fs::path root) : root_(std::move(root)) {
  if (!fs::is_directory(root_)) throw Error(root_.string() + ": BOP dataset directory not found");
  models_ = read_models_info(root_ / "models" / "models_info.json");
}

const ModelInfo& BopDataset::model_info(int obj_id) const {
  const auto it = models_.find(obj_id);
  if (it == models_.end()) {
    throw Error((root_ / "models" / "models_info.json").string() + ": unknown object id " +
                std::to_string(obj_id));
  }
  return it->second;
}

std::optional<fs::path> find_model_file(const fs::path& folder, int obj_id) {
  for (const char* ext : {".glb", ".gltf", ".ply"})
    if (fs::path p = folder / ("obj_" + bop_id6(obj_id) + ext); fs::exists(p)) return p;
  return std::nullopt;
}

fs::path BopDataset::model_path(int obj_id) const {
  const fs::path dir = root_ / "models";
  if (auto p = find_model_file(dir, obj_id)) return *p;
  throw Error(dir.string() + ": no model for object " + std::to_string(obj_id) + " (obj_" +
              bop_id6(obj_id) + ".glb, .gltf or .ply)");
}

std::optional<fs::path> BopDataset::model_eval_path(int obj_id) const {
  for (const char* ext : {".xyz", ".ply"}) {
    fs::path p = root_ / "models_eval" / ("obj_" + bop_id6(obj_id) + ext);
    if (fs::exists(p)) return p;
  }
  return std::nullopt;
}

fs::path BopDataset::scene_dir(int scene) const { return root_ / "test" / bop_id6(scene); }

std::vector<int> BopDataset::scenes() const {
  std::vector<int> out;
  const fs::path test = root_ / "test";
  if (!fs::is_directory(test)) return out;
  for (const auto& entry : fs::directory_iterator(test)) {
    const std::string name = entry.path().filename().string();
    int id = 0;
    const auto [end, ec] = std::from_chars(name.data(), name.data() + name.size(), id);
    if (entry.is_directory() && ec == std::errc() && end == name.data() + name.size()) {
      out.push_back(id);
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<int> BopDataset::frames(int scene) const {
  const fs::path dir = scene_dir(scene);
  if (!fs::is_directory(dir))
    throw Error(dir.string() + ": scene " + std::to_string(scene) + " not found");
  const fs::path file = dir / "scene_camera.json";
  const json j = read_json(file);
  if (!j.is_object()) throw Error(file.string() + ": expected an object keyed by image id");
  std::vector<int> out;
  for (const auto& [key, value] : j.items()) out.push_back(parse_key(key, file));
  std::sort(out.begin(), out.end());
  return out;
}

Frame BopDataset::load_frame(int scene, int im_id) const {
  const fs::path dir = scene_dir(scene);
  if (!fs::is_directory(dir))
    throw Error(dir.string() + ": scene " + std::to_string(scene) + " not found");
  const std::string key = std::to_string(im_id);
  const std::string where = "frame \"" + key + "\"";

  const fs::path cam_file = dir / "scene_camera.json";
  const json cams = read_json(cam_file);
  if (!cams.is_object() || !cams.contains(key)) {
    throw Error(cam_file.string() + ": no frame " + key + " (key \"" + key + "\")");
  }
  Frame f;
  f.scene = scene;
  f.im_id = im_id;
  f.K = parse_camera(cams[key], cam_file, where);
  // BOP always writes depth_scale; a dataset without it stores depth in plain mm.
  f.depth_scale = optional_number(cams[key], "depth_scale", 1.0, cam_file, where);
  if (!(f.depth_scale > 0.0))
    throw Error(cam_file.string() + ": " + where + " \"depth_scale\" must be positive");

  f.rgb = read_image(find_rgb(dir, im_id), cv::IMREAD_COLOR);
  const fs::path depth_file = dir / "depth" / (bop_id6(im_id) + ".png");
  f.depth = read_depth_png(depth_file, f.depth_scale);
  if (f.depth.width != f.rgb.cols || f.depth.height != f.rgb.rows) {
    throw Error(depth_file.string() + ": depth is " + std::to_string(f.depth.width) + "x" +
                std::to_string(f.depth.height) + " but the RGB image is " +
                std::to_string(f.rgb.cols) + "x" + std::to_string(f.rgb.rows));
  }
  f.K.width = f.rgb.cols;
  f.K.height = f.rgb.rows;

  const fs::path gt_file = dir / "scene_gt.json";
  if (fs::exists(gt_file)) {
    const json gts = read_json(gt_file);
    // A frame missing from an existing scene_gt.json would read as "no objects": refuse it.
    if (!gts.is_object() || !gts.contains(key)) {
      throw Error(gt_file.string() + ": no frame " + key + " (key \"" + key + "\")");
    }
    f.gt = parse_gt(gts[key], gt_file, where);
  }
  f.mask_visib = read_masks(dir, im_id, f.gt.size(), f.K.width, f.K.height);
  return f;
}

std::map<int, std::vector<GtPose>> BopDataset::scene_gt(int scene) const {
  const fs::path file = scene_dir(scene) / "scene_gt.json";
  if (!fs::exists(file)) throw Error(file.string() + ": no such file (the ground truth of scene " + std::to_string(scene) + ")");
  return per_frame_lists<GtPose>(file, [&](const json& e, const std::string& where) { return parse_gt_entry(e, file, where); });
}

std::optional<std::map<int, std::vector<GtInfo>>> BopDataset::scene_gt_info(int scene) const {
  const fs::path file = scene_dir(scene) / "scene_gt_info.json";
  if (!fs::exists(file)) return std::nullopt;
  return per_frame_lists<GtInfo>(file, [&](const json& e, const std::string& where) { return parse_gt_info(e, file, where); });
}

}  // namespace sand
