#include "sand/core/json_file.hpp"
#include "sand/io/boxes.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <numbers>
#include <random>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "sand/engine/error.hpp"

namespace sand {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json parse_json_file(const fs::path& file) { return read_json_file(file); }

int parse_id(const std::string& key, const fs::path& file) {
  int value = 0;
  const auto [end, ec] = std::from_chars(key.data(), key.data() + key.size(), value);
  if (key.empty() || ec != std::errc() || end != key.data() + key.size())
    throw Error(file.string() + ": key \"" + key + "\" is not an integer object id");
  return value;
}

double finite_number(const json& obj, const char* key, const fs::path& file, const std::string& where) {
  if (!obj.contains(key)) throw Error(file.string() + ": " + where + " has no \"" + key + "\"");
  const json& v = obj[key];
  if (!v.is_number() || !std::isfinite(v.get<double>()))
    throw Error(file.string() + ": " + where + " \"" + key + "\" must be a finite number, got " + v.dump());
  return v.get<double>();
}

Box parse_box(const json& e, const fs::path& file, const std::string& where) {
  if (!e.is_object()) throw Error(file.string() + ": " + where + " is not an object, got " + e.dump());
  Box b;
  b.xmin = finite_number(e, "xmin", file, where);
  b.ymin = finite_number(e, "ymin", file, where);
  b.xmax = finite_number(e, "xmax", file, where);
  b.ymax = finite_number(e, "ymax", file, where);
  b.c = e.contains("c") ? finite_number(e, "c", file, where) : 1.0;
  if (!(b.xmin < b.xmax) || !(b.ymin < b.ymax))
    throw Error(file.string() + ": " + where + " needs xmin < xmax and ymin < ymax, got " + e.dump());
  if (b.c < 0.0 || b.c > 1.0)
    throw Error(file.string() + ": " + where + " confidence \"c\" must be in [0, 1], got " + e.dump());
  return b;
}

// splitmix64: decorrelates (seed, obj_id) into one generator seed per object, so adding an
// object to a run does not change the boxes of the others.
uint64_t mix_seed(uint64_t seed, int obj_id) {
  uint64_t z = seed + 0x9E3779B97F4A7C15ull * (static_cast<uint64_t>(static_cast<uint32_t>(obj_id)) + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// The standard fixes mt19937_64's output but not the distributions' algorithms; these are ours so
// that a seed gives the same boxes with any standard library.
struct Draw {
  std::mt19937_64 rng;
  double uniform() { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }  // [0, 1)
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  double gaussian() {
    const double u1 = 1.0 - uniform(), u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }
};

constexpr double kMinSide = 2.0;  // pixels: a jittered box never collapses below this

// Orders and clamps one side pair into [0, limit] with at least kMinSide between them.
void fix_interval(double& lo, double& hi, double limit) {
  if (lo > hi) std::swap(lo, hi);
  lo = std::clamp(lo, 0.0, std::max(limit - kMinSide, 0.0));
  hi = std::clamp(hi, lo + kMinSide, std::max(limit, lo + kMinSide));
}

Box jittered(const Box& b, double f, Draw& d, int width, int height) {
  const double w = b.xmax - b.xmin, h = b.ymax - b.ymin;
  Box o = b;
  o.xmin += d.gaussian() * f * w;
  o.xmax += d.gaussian() * f * w;
  o.ymin += d.gaussian() * f * h;
  o.ymax += d.gaussian() * f * h;
  fix_interval(o.xmin, o.xmax, width);
  fix_interval(o.ymin, o.ymax, height);
  return o;
}

Box distractor(const Box& like, const BoxNoise& n, Draw& d, int width, int height) {
  const double w = std::min((like.xmax - like.xmin) * std::exp(d.uniform(-n.distractor_scale, n.distractor_scale)),
                            static_cast<double>(width));
  const double h = std::min((like.ymax - like.ymin) * std::exp(d.uniform(-n.distractor_scale, n.distractor_scale)),
                            static_cast<double>(height));
  Box o;
  o.xmin = d.uniform(0.0, width - w);
  o.ymin = d.uniform(0.0, height - h);
  o.xmax = o.xmin + w;
  o.ymax = o.ymin + h;
  o.c = d.uniform(n.distractor_c_min, n.distractor_c_max);
  return o;
}

std::optional<Box> box_from_mask(const cv::Mat& mask) {
  if (mask.empty()) return std::nullopt;
  const cv::Rect r = cv::boundingRect(mask);
  if (r.width <= 0 || r.height <= 0) return std::nullopt;
  return Box{double(r.x), double(r.y), double(r.x + r.width), double(r.y + r.height), 1.0};
}

}  // namespace

std::optional<std::vector<std::optional<Box>>> read_gt_info_boxes(const fs::path& file, int im_id) {
  if (!fs::exists(file)) return std::nullopt;
  const json doc = parse_json_file(file);
  const std::string key = std::to_string(im_id);
  if (!doc.is_object() || !doc.contains(key) || !doc[key].is_array())
    throw Error(file.string() + ": no list for frame \"" + key + "\"");
  std::vector<std::optional<Box>> out;
  for (size_t i = 0; i < doc[key].size(); ++i) {
    const json& e = doc[key][i];
    const std::string where = "frame " + key + " entry " + std::to_string(i);
    if (!e.is_object() || !e.contains("bbox_visib") || !e["bbox_visib"].is_array() || e["bbox_visib"].size() != 4)
      throw Error(file.string() + ": " + where + " \"bbox_visib\" must be 4 numbers [x, y, w, h]");
    double v[4];
    for (size_t k = 0; k < 4; ++k) {
      const json& x = e["bbox_visib"][k];
      if (!x.is_number() || !std::isfinite(x.get<double>()))
        throw Error(file.string() + ": " + where + " \"bbox_visib\" must be 4 finite numbers, got " + e["bbox_visib"].dump());
      v[k] = x.get<double>();
    }
    if (v[2] > 0 && v[3] > 0) out.push_back(Box{v[0], v[1], v[0] + v[2], v[1] + v[3], 1.0});
    else out.push_back(std::nullopt);
  }
  return out;
}

BoxMap gt_boxes(const Frame& frame, const std::optional<std::vector<std::optional<Box>>>& gt_info) {
  if (gt_info && gt_info->size() != frame.gt.size())
    throw Error("scene_gt_info.json of scene " + std::to_string(frame.scene) + " frame " +
                std::to_string(frame.im_id) + " has " + std::to_string(gt_info->size()) +
                " entries, scene_gt.json " + std::to_string(frame.gt.size()));
  BoxMap out;
  for (size_t i = 0; i < frame.gt.size(); ++i) {
    std::optional<Box> b = gt_info ? (*gt_info)[i] : std::nullopt;
    if (!gt_info && i < frame.mask_visib.size()) b = box_from_mask(frame.mask_visib[i]);
    auto& list = out[frame.gt[i].obj_id];  // present even without a box: the object is looked for
    if (b) list.push_back(*b);
  }
  return out;
}

BoxMap gt_boxes(const BopDataset& dataset, const Frame& frame) {
  const fs::path file = dataset.scene_dir(frame.scene) / "scene_gt_info.json";
  const auto info = read_gt_info_boxes(file, frame.im_id);
  if (info && info->size() != frame.gt.size())  // the message names the file, which the other overload cannot
    throw Error(file.string() + ": frame " + std::to_string(frame.im_id) + " has " + std::to_string(info->size()) +
                " entries, scene_gt.json " + std::to_string(frame.gt.size()));
  return gt_boxes(frame, info);
}

BoxMap perturb_boxes(const BoxMap& boxes, const BoxNoise& noise, int width, int height) {
  if (!(noise.jitter >= 0)) throw Error("box jitter must be >= 0, got " + std::to_string(noise.jitter));
  if (noise.distractors < 0) throw Error("distractor count must be >= 0, got " + std::to_string(noise.distractors));
  BoxMap out;
  for (const auto& [obj_id, list] : boxes) {
    Draw d{std::mt19937_64(mix_seed(noise.seed, obj_id))};
    auto& o = out[obj_id];
    for (const Box& b : list) o.push_back(noise.jitter > 0 ? jittered(b, noise.jitter, d, width, height) : b);
    if (list.empty()) continue;
    for (int k = 0; k < noise.distractors; ++k) o.push_back(distractor(list.front(), noise, d, width, height));
  }
  return out;
}

std::vector<Box> clip_boxes(const std::vector<Box>& boxes, int width, int height) {
  std::vector<Box> out;
  for (Box b : boxes) {
    b.xmin = std::max(b.xmin, 0.0);
    b.ymin = std::max(b.ymin, 0.0);
    b.xmax = std::min(b.xmax, static_cast<double>(width));
    b.ymax = std::min(b.ymax, static_cast<double>(height));
    if (b.xmin < b.xmax && b.ymin < b.ymax) out.push_back(b);
  }
  return out;
}

double box_intersection(const Box& a, const Box& b) {
  const double w = std::min(a.xmax, b.xmax) - std::max(a.xmin, b.xmin);
  const double h = std::min(a.ymax, b.ymax) - std::max(a.ymin, b.ymin);
  return w > 0 && h > 0 ? w * h : 0.0;
}

BoxMap read_boxes_json(const fs::path& file, const std::set<int>& known_ids) {
  const json doc = parse_json_file(file);
  if (!doc.is_object()) throw Error(file.string() + ": must be an object {\"<obj_id>\": [boxes], ...}");
  BoxMap out;
  for (const auto& [key, list] : doc.items()) {
    const int id = parse_id(key, file);
    if (!known_ids.empty() && !known_ids.count(id))
      throw Error(file.string() + ": object " + key + " has no model");
    if (!list.is_array()) throw Error(file.string() + ": object " + key + " must map to a list of boxes");
    auto& boxes = out[id];
    for (size_t i = 0; i < list.size(); ++i)
      boxes.push_back(parse_box(list[i], file, "object " + key + " box " + std::to_string(i)));
  }
  return out;
}

std::string boxes_to_json(const BoxMap& boxes) {
  json doc = json::object();
  for (const auto& [id, list] : boxes) {
    json arr = json::array();
    for (const Box& b : list) arr.push_back({{"xmin", b.xmin}, {"ymin", b.ymin}, {"xmax", b.xmax}, {"ymax", b.ymax}, {"c", b.c}});
    doc[std::to_string(id)] = arr;
  }
  return doc.dump(1) + "\n";
}

void write_boxes_json(const fs::path& file, const BoxMap& boxes) {
  std::ofstream out(file);
  if (!out) throw Error(file.string() + ": cannot write file");
  out << boxes_to_json(boxes);
  if (!out) throw Error(file.string() + ": write failed");
}

}  // namespace sand
