#include "sand/synth/object_set.hpp"

#include <cstdio>
#include <fstream>
#include <map>
#include <regex>
#include <system_error>

#include "sand/core/json_file.hpp"
#include "sand/engine/error.hpp"
#include "sand/io/bop.hpp"

namespace sand::synth {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path require(const fs::path& p) {
  if (!fs::exists(p)) throw Error(p.string() + ": no such file (object set)");
  return p;
}

const json& info_entry(const json& info, int id, const fs::path& file) {
  const std::string key = std::to_string(id);
  if (!info.is_object() || !info.contains(key))
    throw Error(file.string() + ": no entry for object " + key);
  return info[key];
}

// The entry says the object is symmetric already (bop.cpp's reading of it).
bool has_symmetries(const json& e) {
  const auto non_empty = [&](const char* key) { return e.contains(key) && e[key].is_array() && !e[key].empty(); };
  return (e.contains("symmetric") && e["symmetric"].is_boolean() && e["symmetric"].get<bool>()) ||
         non_empty("symmetries_discrete") || non_empty("symmetries_continuous");
}

void copy_into(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::copy_file(from, to, fs::copy_options::overwrite_existing, ec);
  if (ec) throw Error("cannot copy " + from.string() + " to " + to.string() + ": " + ec.message());
}

}  // namespace

std::vector<ObjectSpec> default_object_set(const fs::path& assets) {
  struct Source {
    const char* dataset;  // folder under assets/
    const char* tag;      // "lmo" / "ycbv"
    int id;  // in the source; the output id adds 100 for LM-O
    const char* name;
    const char* mesh_ext;
    const char* eval_ext;
  };
  static const Source sources[] = {
      {"ycbv-real", "ycbv", 5, "006_mustard_bottle", ".glb", ".xyz"},
      {"ycbv-real", "ycbv", 8, "009_gelatin_box", ".glb", ".xyz"},
      {"ycbv-real", "ycbv", 9, "010_potted_meat_can", ".glb", ".xyz"},
      {"ycbv-real", "ycbv", 10, "011_banana", ".glb", ".xyz"},
      {"ycbv-real", "ycbv", 14, "025_mug", ".glb", ".xyz"},
      {"ycbv-real", "ycbv", 21, "061_foam_brick", ".glb", ".xyz"},
      {"lmo-models", "lmo", 1, "ape", ".ply", ".ply"},
      {"lmo-models", "lmo", 5, "can", ".ply", ".ply"},
      {"lmo-models", "lmo", 6, "cat", ".ply", ".ply"},
      {"lmo-models", "lmo", 8, "driller", ".ply", ".ply"},
      {"lmo-models", "lmo", 9, "duck", ".ply", ".ply"},
      {"lmo-models", "lmo", 10, "eggbox", ".ply", ".ply"},
      {"lmo-models", "lmo", 11, "glue", ".ply", ".ply"},
      {"lmo-models", "lmo", 12, "holepuncher", ".ply", ".ply"},
  };
  std::map<std::string, json> infos;
  std::vector<ObjectSpec> set;
  for (const Source& s : sources) {
    const fs::path root = assets / s.dataset;
    const fs::path info_file = require(root / "models" / "models_info.json");
    if (!infos.count(s.dataset)) infos[s.dataset] = read_json_file(info_file);
    ObjectSpec o;
    o.obj_id = s.id + (std::string(s.tag) == "lmo" ? 100 : 0);
    o.name = s.name;
    o.source = std::string(s.tag) + " obj " + std::to_string(s.id);
    o.mesh_file = require(root / "models" / ("obj_" + bop_id6(s.id) + s.mesh_ext));
    o.eval_file = require(root / "models_eval" / ("obj_" + bop_id6(s.id) + s.eval_ext));
    o.info = info_entry(infos[s.dataset], s.id, info_file);
    o.info["name"] = o.name;
    o.info["source"] = o.source;
    set.push_back(std::move(o));
  }
  return set;
}

std::vector<ObjectSpec> object_set_from_models(const fs::path& models_dir) {
  if (!fs::is_directory(models_dir)) throw Error(models_dir.string() + ": models folder not found");
  const fs::path info_file = require(models_dir / "models_info.json");
  const json info = read_json_file(info_file);
  const std::regex pattern(R"(obj_(\d{6})\.(glb|gltf|ply))");
  std::map<int, fs::path> files;
  for (const auto& e : fs::directory_iterator(models_dir)) {
    std::smatch m;
    const std::string file = e.path().filename().string();
    if (std::regex_match(file, m, pattern) && !files.count(std::stoi(m[1]))) files[std::stoi(m[1])] = e.path();
  }
  if (files.empty()) throw Error(models_dir.string() + ": no obj_XXXXXX.{glb,gltf,ply} models");
  std::vector<ObjectSpec> set;
  for (const auto& [id, file] : files) {
    ObjectSpec o;
    o.obj_id = id;
    o.mesh_file = file;
    o.info = info_entry(info, id, info_file);
    o.name = o.info.contains("name") && o.info["name"].is_string() ? o.info["name"].get<std::string>()
                                                                    : file.stem().string();
    o.source = file.string();
    for (const char* ext : {".xyz", ".ply"}) {
      const fs::path e = models_dir.parent_path() / "models_eval" / ("obj_" + bop_id6(id) + ext);
      if (fs::exists(e)) {
        o.eval_file = e;
        break;
      }
    }
    set.push_back(std::move(o));
  }
  return set;
}

std::vector<ObjectSpec> select_objects(const std::vector<ObjectSpec>& set, const std::vector<int>& ids) {
  std::vector<ObjectSpec> out;
  for (int id : ids) {
    bool found = false;
    for (const ObjectSpec& o : set) found = found || o.obj_id == id;
    if (!found) {
      std::string known;
      for (const ObjectSpec& o : set) known += (known.empty() ? "" : ",") + std::to_string(o.obj_id);
      throw Error("unknown object id " + std::to_string(id) + " (the object set has " + known + ")");
    }
  }
  for (const ObjectSpec& o : set)
    for (int id : ids)
      if (o.obj_id == id) {
        out.push_back(o);
        break;
      }
  return out;
}

void write_models(const std::vector<ObjectSpec>& set, const fs::path& out, std::span<const Mesh> meshes) {
  if (!meshes.empty() && meshes.size() != set.size())
    throw Error("write_models: " + std::to_string(meshes.size()) + " meshes for " + std::to_string(set.size()) + " objects");
  std::error_code ec;
  fs::create_directories(out / "models", ec);
  if (ec) throw Error("cannot create " + (out / "models").string() + ": " + ec.message());
  json info = json::object();
  bool any_eval = false;
  for (size_t i = 0; i < set.size(); ++i) {
    const ObjectSpec& o = set[i];
    copy_into(o.mesh_file, out / "models" / ("obj_" + bop_id6(o.obj_id) + o.mesh_file.extension().string()));
    json entry = o.info;
    if (!has_symmetries(entry)) {
      const std::vector<RenderedSymmetry>& s = rendered_symmetries_of_file(o.mesh_file, meshes.empty() ? nullptr : &meshes[i]);
      if (!s.empty()) entry["symmetries_discrete"] = bop_symmetries_discrete(s);
    }
    info[std::to_string(o.obj_id)] = std::move(entry);
    any_eval = any_eval || !o.eval_file.empty();
  }
  const fs::path info_file = out / "models" / "models_info.json";
  std::ofstream f(info_file);
  f << info.dump(1) << "\n";
  if (!f) throw Error("cannot write " + info_file.string());
  if (!any_eval) return;
  fs::create_directories(out / "models_eval", ec);
  if (ec) throw Error("cannot create " + (out / "models_eval").string() + ": " + ec.message());
  for (const ObjectSpec& o : set)
    if (!o.eval_file.empty())
      copy_into(o.eval_file, out / "models_eval" / ("obj_" + bop_id6(o.obj_id) + o.eval_file.extension().string()));
}

}  // namespace sand::synth
