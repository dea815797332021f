#include "sand/detector/class_binding.hpp"

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <limits>

#include "sand/engine/error.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/sha256.hpp"

namespace sand::detector {

namespace fs = std::filesystem;

namespace {

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t"), b = s.find_last_not_of(" \t");
  return a == std::string::npos ? std::string() : s.substr(a, b - a + 1);
}

// "name (model)" or "name" for messages.
std::string label(const BoundClass& c) {
  std::string s = c.name.empty() ? "class " + std::to_string(c.index) : c.name;
  if (!c.model.empty() && c.model != c.name) s += " (" + c.model + ")";
  return s;
}

std::string join(const std::vector<std::string>& parts, const char* sep = ", ") {
  std::string s;
  for (const auto& p : parts) s += (s.empty() ? "" : sep) + p;
  return s;
}

std::string id_list(const std::map<int, fs::path>& files) {
  std::vector<std::string> ids;
  for (const auto& [id, f] : files) ids.push_back(std::to_string(id));
  return ids.empty() ? std::string("none") : join(ids, ",");
}

}  // namespace

std::vector<ClassMapEntry> parse_class_map(const std::string& text) {
  std::vector<ClassMapEntry> out;
  if (trim(text).empty()) return out;
  size_t start = 0;
  while (start <= text.size()) {
    const size_t comma = text.find(',', start);
    const std::string item = trim(text.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    const size_t eq = item.rfind('=');
    const auto bad = [&](const std::string& why) {
      return Error("class map: \"" + item + "\" " + why + " (expected CLASS=OBJ_ID or CLASS=none, CLASS a class's name or model file name)");
    };
    if (eq == std::string::npos) throw bad("has no '='");
    ClassMapEntry e;
    e.klass = trim(item.substr(0, eq));
    const std::string id = trim(item.substr(eq + 1));
    if (e.klass.empty()) throw bad("names no class");
    if (id != "none") {
      if (id.empty() || id.find_first_not_of("0123456789") != std::string::npos) throw bad("has no whole-number object id");
      errno = 0;
      const long v = std::strtol(id.c_str(), nullptr, 10);
      if (errno != 0 || v > std::numeric_limits<int>::max()) throw bad("has an object id out of range");
      e.obj_id = static_cast<int>(v);
    }
    out.push_back(std::move(e));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

const char* bound_by_name(BoundBy b) {
  switch (b) {
    case BoundBy::class_map: return "class map";
    case BoundBy::sha256: return "sha256";
    case BoundBy::obj_id: return "obj_id";
    case BoundBy::none: break;
  }
  return "none";
}

std::map<int, fs::path> model_files(const fs::path& folder, const std::set<int>& ids) {
  std::map<int, fs::path> out;
  for (int id : ids)
    if (auto p = find_model_file(folder, id)) out[id] = *p;
  return out;
}

ClassBinding bind_classes(const DetectorConfig& config, const fs::path& folder, const std::map<int, fs::path>& files,
                          const std::vector<ClassMapEntry>& class_map) {
  ClassBinding b;
  b.folder = folder;
  b.config_file = config.file;
  b.models = files;
  for (const ClassInfo& c : config.classes)
    b.classes.push_back({c.index, c.obj_id, c.name, c.model, !c.sha256.empty(), false, std::nullopt, BoundBy::none});
  const std::string where = config.file.empty() ? std::string("the detector") : config.file.string();

  // 1. The class map: each entry names exactly one class, once, and a model the dataset has.
  std::vector<bool> mapped(b.classes.size(), false);
  for (const ClassMapEntry& e : class_map) {
    std::vector<size_t> hit;
    for (size_t i = 0; i < b.classes.size(); ++i)
      if (b.classes[i].name == e.klass) hit.push_back(i);
    if (hit.empty())
      for (size_t i = 0; i < b.classes.size(); ++i)
        if (!b.classes[i].model.empty() && b.classes[i].model == e.klass) hit.push_back(i);
    if (hit.empty()) {
      std::vector<std::string> known;
      for (const auto& c : b.classes) known.push_back(c.model.empty() || c.model == c.name ? c.name : c.name + " or " + c.model);
      throw Error("class map: no class of " + where + " is named \"" + e.klass + "\" (by name or model file: " + join(known) + ")");
    }
    if (hit.size() > 1) {
      std::vector<std::string> names;
      for (size_t i : hit) names.push_back(b.classes[i].name);
      throw Error("class map: \"" + e.klass + "\" is the model file of " + std::to_string(hit.size()) + " classes (" +
                  join(names) + "); name the class instead");
    }
    BoundClass& c = b.classes[hit[0]];
    if (mapped[hit[0]]) throw Error("class map: class " + label(c) + " is mapped twice");
    if (e.obj_id && !files.count(*e.obj_id))
      throw Error("class map: " + e.klass + "=" + std::to_string(*e.obj_id) + ": " + folder.string() + " has no model " +
                  std::to_string(*e.obj_id) + " (its models: " + id_list(files) + ")");
    mapped[hit[0]] = true;
    c.mapped = true;
    c.obj_id = e.obj_id;
    c.by = e.obj_id ? BoundBy::class_map : BoundBy::none;
  }

  // 2. The rest by content: hash every model file once, only when a class needs it.
  std::map<std::string, std::vector<int>> by_hash;
  bool need_hash = false;
  for (size_t i = 0; i < b.classes.size(); ++i) need_hash = need_hash || (!mapped[i] && !config.classes[i].sha256.empty());
  if (need_hash)
    for (const auto& [id, file] : files) by_hash[sha256_file_hex(file)].push_back(id);
  for (size_t i = 0; i < b.classes.size(); ++i) {
    if (mapped[i]) continue;
    BoundClass& c = b.classes[i];
    const std::string& h = config.classes[i].sha256;
    if (!h.empty()) {
      const auto it = by_hash.find(h);
      if (it == by_hash.end()) continue;
      if (it->second.size() > 1) {
        std::vector<std::string> ids;
        for (int id : it->second) ids.push_back(std::to_string(id));
        throw Error("class " + label(c) + " of " + where + " matches " + std::to_string(ids.size()) + " models of " +
                    folder.string() + " (" + join(ids) + ": identical files); bind it with --class-map " +
                    (c.name.empty() ? c.model : c.name) + "=OBJ_ID");
      }
      c.obj_id = it->second.front();
      c.by = BoundBy::sha256;
    } else if (files.count(c.class_id)) {
      // 3. A configuration older than class binding: the obj_id it names.
      c.obj_id = c.class_id;
      c.by = BoundBy::obj_id;
    }
  }
  // One model, one class.
  std::map<int, const BoundClass*> owner;
  for (const BoundClass& c : b.classes) {
    if (!c.obj_id) continue;
    const auto [it, fresh] = owner.emplace(*c.obj_id, &c);
    if (!fresh)
      throw Error("classes " + label(*it->second) + " (by " + bound_by_name(it->second->by) + ") and " + label(c) + " (by " +
                  bound_by_name(c.by) + ") of " + where + " are both bound to model " + std::to_string(*c.obj_id) + " of " +
                  folder.string() + "; leave one unbound with --class-map CLASS=none or bind it elsewhere");
  }
  for (const auto& [id, file] : files)
    if (!owner.count(id)) b.unbound_models.push_back(id);
  return b;
}

std::vector<const BoundClass*> ClassBinding::legacy() const {
  std::vector<const BoundClass*> out;
  for (const BoundClass& c : classes)
    if (!c.mapped && !c.has_sha256) out.push_back(&c);
  return out;
}

std::vector<int> ClassBinding::obj_ids() const {
  std::vector<int> out;
  for (const BoundClass& c : classes)
    if (c.obj_id) out.push_back(*c.obj_id);
  return out;
}

std::map<int, int> ClassBinding::id_map() const {
  std::map<int, int> out;
  for (const BoundClass& c : classes)
    if (c.obj_id) out[c.class_id] = *c.obj_id;
  return out;
}

std::optional<int> ClassBinding::class_id(int obj_id) const {
  for (const BoundClass& c : classes)
    if (c.obj_id == obj_id) return c.class_id;
  // As before class binding: a class without a hash answers to its obj_id (unless a bound class has it).
  for (const BoundClass* c : legacy())
    if (!c->obj_id && c->class_id == obj_id) return c->class_id;
  return std::nullopt;
}

std::vector<int> ClassBinding::classes_to_decode(const std::vector<int>& ids) const {
  std::vector<int> out;
  if (ids.empty()) {
    for (int id : obj_ids()) out.push_back(*class_id(id));
    if (out.empty())
      throw Error(folder.string() + ": no model is bound to a class of the detector " + config_file.string() +
                  " (--class-map CLASS=ID binds one)");
    return out;
  }
  for (int id : ids) {
    const std::optional<int> c = class_id(id);
    if (!c)
      throw Error("object " + std::to_string(id) + " is not a class of the detector " + config_file.string() +
                  ": no class is bound to model " + std::to_string(id) + " of " + folder.string() + " (--class-map CLASS=" +
                  std::to_string(id) + " binds one)");
    out.push_back(*c);
  }
  return out;
}

BoxMap ClassBinding::to_dataset_ids(const BoxMap& by_class) const {
  BoxMap out;
  for (const auto& [cid, list] : by_class) {
    const auto it = std::find_if(classes.begin(), classes.end(), [&](const BoundClass& c) { return c.class_id == cid; });
    if (it == classes.end()) continue;
    if (it->obj_id) {
      out[*it->obj_id] = list;
      continue;
    }
    const auto leg = legacy();
    if (std::find(leg.begin(), leg.end(), &*it) != leg.end() && !out.count(cid)) out[cid] = list;
  }
  return out;
}

std::vector<std::string> ClassBinding::notes() const {
  std::vector<std::string> lines;
  const std::string where = config_file.empty() ? std::string("the detector") : config_file.string();
  std::vector<std::string> old, skipped, lonely;
  for (const BoundClass* c : legacy())
    old.push_back(label(*c) + (c->obj_id ? " as " + std::to_string(*c->obj_id) : " (" + std::to_string(c->class_id) + ": no model)"));
  if (!old.empty())
    lines.push_back("warning: " + std::to_string(old.size()) + " class(es) of " + where +
                    " have no \"sha256\" (a configuration older than class binding) and are bound by their obj_id: " + join(old));
  for (const BoundClass& c : classes)
    if (!c.obj_id) skipped.push_back(label(c));
  if (!skipped.empty())
    lines.push_back("detector classes bound to no model of " + folder.string() + ", skipped: " + join(skipped) +
                    " (--class-map CLASS=OBJ_ID binds one)");
  for (int id : unbound_models) {
    const auto it = models.find(id);
    lonely.push_back(std::to_string(id) + (it != models.end() ? " (" + it->second.filename().string() + ")" : ""));
  }
  if (!lonely.empty())
    lines.push_back("models of " + folder.string() + " bound to no detector class (stage 1 finds none of them): " + join(lonely));
  return lines;
}

std::vector<std::string> ClassBinding::table() const {
  std::vector<std::string> out;
  for (const BoundClass& c : classes)
    out.push_back(label(c) + " -> " + (c.obj_id ? "obj " + std::to_string(*c.obj_id) + " by " + bound_by_name(c.by) : std::string("no model")));
  return out;
}

}  // namespace sand::detector
