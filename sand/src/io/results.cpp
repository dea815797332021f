#include "sand/io/results.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

#include "sand/core/json_file.hpp"
#include "sand/engine/error.hpp"

namespace sand {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// glm is column-major: T[col][row].
std::vector<double> rotation_row_major(const glm::mat4& T) {
  std::vector<double> R(9);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R[static_cast<size_t>(r * 3 + c)] = T[c][r];
  return R;
}

std::vector<double> translation(const glm::mat4& T, double scale) {
  return {T[3][0] * scale, T[3][1] * scale, T[3][2] * scale};
}

void write_text(const fs::path& file, const std::string& text) {
  std::ofstream out(file);
  if (!out) throw Error(file.string() + ": cannot write file");
  out << text;
  if (!out) throw Error(file.string() + ": write failed");
}

std::string csv_row(const FrameResult& f, const ObjectEstimate& e) {
  std::string row;
  char buf[64];
  std::snprintf(buf, sizeof buf, "%d,%d,%d,%.6f,", f.scene_id, f.im_id, e.obj_id, e.best_weight);
  row += buf;
  const auto R = rotation_row_major(e.T_cam_obj);
  for (size_t i = 0; i < 9; ++i) {
    std::snprintf(buf, sizeof buf, i ? " %.8f" : "%.8f", R[i]);
    row += buf;
  }
  const auto t = translation(e.T_cam_obj, 1000.0);
  std::snprintf(buf, sizeof buf, ",%.4f %.4f %.4f,%.4f\n", t[0], t[1], t[2], f.time_s);
  return row + buf;
}

json box_json(const Box& b) { return {{"xmin", b.xmin}, {"ymin", b.ymin}, {"xmax", b.xmax}, {"ymax", b.ymax}, {"c", b.c}}; }

json pose_obj(const ObjectEstimate& e) {
  return {{"R", rotation_row_major(e.T_cam_obj)}, {"t_m", translation(e.T_cam_obj, 1.0)},
          {"t_mm", translation(e.T_cam_obj, 1000.0)}, {"refined_box", box_json(e.refined_box)}};
}

json error_obj(const ObjectResult& o) {
  if (!o.error_m) return json::object();
  return {{"error_mm", *o.error_m * 1000.0}, {"metric", o.metric}};
}

json object_json(const ObjectResult& o) {
  const ObjectEstimate& e = o.estimate;
  json j = {{"obj_id", e.obj_id}, {"name", o.name}, {"present", e.present}, {"reason", e.reason},
            {"best_weight", e.best_weight}, {"mean_weight", e.mean_weight}, {"iterations", e.iterations},
            {"converged", e.converged}};
  j.update(pose_obj(e));
  if (e.iterations > 0) {
    j["box_index"] = e.box_index;
    j["box"] = box_json(e.box);
  }
  j.update(error_obj(o));
  return j;
}


// Reading back: every access names the file and the entry on failure.
struct Reader {
  const fs::path& file;
  const json& at(const json& obj, const char* key, const std::string& where) const {
    if (!obj.is_object() || !obj.contains(key)) throw Error(file.string() + ": " + where + " has no \"" + key + "\"");
    return obj[key];
  }
  double num(const json& obj, const char* key, const std::string& where) const {
    const json& v = at(obj, key, where);
    if (!v.is_number() || !std::isfinite(v.get<double>()))
      throw Error(file.string() + ": " + where + " \"" + key + "\" must be a finite number, got " + v.dump());
    return v.get<double>();
  }
  // An id, index or count: a whole number in [lo, hi] (casting 8.5, -1 or 1e20 would be wrong or undefined).
  double whole(const json& obj, const char* key, double lo, double hi, const std::string& where) const {
    const double x = num(obj, key, where);
    if (x != std::floor(x) || x < lo || x > hi)
      throw Error(file.string() + ": " + where + " \"" + key + "\" must be a whole number in [" + std::to_string(static_cast<long long>(lo)) +
                  ", " + std::to_string(static_cast<long long>(hi)) + "], got " + at(obj, key, where).dump());
    return x;
  }
  int id(const json& obj, const char* key, const std::string& where) const {
    return static_cast<int>(whole(obj, key, 0, std::numeric_limits<int>::max(), where));
  }
  uint32_t count(const json& obj, const char* key, const std::string& where) const {
    return static_cast<uint32_t>(whole(obj, key, 0, std::numeric_limits<uint32_t>::max(), where));
  }
  bool flag(const json& obj, const char* key, const std::string& where) const {
    const json& v = at(obj, key, where);
    if (!v.is_boolean()) throw Error(file.string() + ": " + where + " \"" + key + "\" must be true or false");
    return v.get<bool>();
  }
  std::vector<double> nums(const json& obj, const char* key, size_t n, const std::string& where) const {
    const json& v = at(obj, key, where);
    if (!v.is_array() || v.size() != n)
      throw Error(file.string() + ": " + where + " \"" + key + "\" must be " + std::to_string(n) + " numbers");
    std::vector<double> out;
    for (const json& x : v) {  // poses are single precision: a value a float cannot hold is corrupt
      if (!x.is_number() || !(std::abs(x.get<double>()) <= std::numeric_limits<float>::max()))
        throw Error(file.string() + ": " + where + " \"" + key + "\" must hold " + std::to_string(n) +
                    " finite numbers (single precision), got " + v.dump());
      out.push_back(x.get<double>());
    }
    return out;
  }
  Box box(const json& obj, const char* key, const std::string& where) const {
    const json& b = at(obj, key, where);
    const std::string w = where + " " + key;
    return Box{num(b, "xmin", w), num(b, "ymin", w), num(b, "xmax", w), num(b, "ymax", w), num(b, "c", w)};
  }
  ObjectResult object(const json& j, const std::string& where) const;
  FrameResult frame(const json& j, const std::string& where) const;
};

ObjectResult Reader::object(const json& j, const std::string& where) const {
  ObjectResult o;
  ObjectEstimate& e = o.estimate;
  e.obj_id = id(j, "obj_id", where);
  const json& name = at(j, "name", where);
  o.name = name.is_string() ? name.get<std::string>() : "";
  e.present = flag(j, "present", where);
  const json& reason = at(j, "reason", where);
  e.reason = reason.is_string() ? reason.get<std::string>() : "";
  e.best_weight = num(j, "best_weight", where);
  e.mean_weight = num(j, "mean_weight", where);
  e.iterations = count(j, "iterations", where);
  e.converged = flag(j, "converged", where);
  const auto R = nums(j, "R", 9, where), t = nums(j, "t_m", 3, where);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) e.T_cam_obj[c][r] = static_cast<float>(R[static_cast<size_t>(r * 3 + c)]);
    e.T_cam_obj[3][r] = static_cast<float>(t[static_cast<size_t>(r)]);
  }
  e.refined_box = box(j, "refined_box", where);
  if (j.contains("box")) {  // optional: files written before it was recorded lack it
    e.box = box(j, "box", where);
    e.box_index = count(j, "box_index", where);
  }
  if (j.contains("error_mm")) {
    o.error_m = num(j, "error_mm", where) / 1000.0;
    const json& m = at(j, "metric", where);
    o.metric = m.is_string() ? m.get<std::string>() : "";
  }
  return o;
}

FrameResult Reader::frame(const json& j, const std::string& where) const {
  FrameResult f;
  f.scene_id = id(j, "scene_id", where);
  f.im_id = id(j, "im_id", where);
  f.time_s = num(j, "time_s", where);
  const json& objs = at(j, "objects", where);
  if (!objs.is_array()) throw Error(file.string() + ": " + where + " \"objects\" must be a list");
  for (size_t i = 0; i < objs.size(); ++i) f.objects.push_back(object(objs[i], where + " object " + std::to_string(i)));
  return f;
}

}  // namespace

std::string bop_csv(std::span<const FrameResult> frames) {
  std::string out = "scene_id,im_id,obj_id,score,R,t,time\n";
  for (const FrameResult& f : frames)
    for (const ObjectResult& o : f.objects)
      if (o.estimate.present) out += csv_row(f, o.estimate);
  return out;
}

void write_bop_csv(const fs::path& file, std::span<const FrameResult> frames) { write_text(file, bop_csv(frames)); }

std::string pose_json(const ObjectEstimate& e) { return pose_obj(e).dump(); }
std::string error_json(const ObjectResult& o) { return error_obj(o).dump(); }

std::string results_json(std::span<const FrameResult> frames, std::string_view params) {
  json doc = json::object();
  if (!params.empty()) doc["params"] = json::parse(params);
  json arr = json::array();
  for (const FrameResult& f : frames) {
    json objs = json::array();
    for (const ObjectResult& o : f.objects) objs.push_back(object_json(o));
    arr.push_back({{"scene_id", f.scene_id}, {"im_id", f.im_id}, {"time_s", f.time_s}, {"objects", objs}});
  }
  doc["frames"] = arr;
  return doc.dump(1) + "\n";
}

void write_results_json(const fs::path& file, std::span<const FrameResult> frames, std::string_view params) {
  write_text(file, results_json(frames, params));
}

std::vector<FrameResult> read_results_json(const fs::path& file) {
  const json doc = read_json_file(file);
  const Reader rd{file};
  const json& frames = rd.at(doc, "frames", "the file");
  if (!frames.is_array()) throw Error(file.string() + ": \"frames\" must be a list");
  std::vector<FrameResult> out;
  for (size_t i = 0; i < frames.size(); ++i) out.push_back(rd.frame(frames[i], "frame " + std::to_string(i)));
  return out;
}

}  // namespace sand
