#pragma once
// Which of a dataset's models each detector class is. The configuration names every class by
// its model: "model" (the file name it was trained from, e.g. "obj_000001.ply") and "sha256"
// (the SHA-256 of that file's bytes, sand/io/sha256.hpp). A class is bound to the dataset model
// whose file (models/obj_XXXXXX.{glb,gltf,ply}) has the same SHA-256, whatever id the dataset
// gives it, and the boxes of the class are then written under the dataset's id. So the shipped
// detector, trained with the synthetic benchmark's ids (LM-O objects as 101..112), finds the
// objects of a real BOP LM-O dataset (obj_000001.ply ...) as they come.
//
// In order, for each class:
//   1. a class-map entry (`sand detect --class-map CLASS=OBJ_ID`, sand estimate's configuration
//      key detector.class_map) binds it to that dataset id, or leaves it
//      unbound (`CLASS=none`), whatever its hash;
//   2. else a class with "sha256" is bound to the model of that hash, or to none;
//   3. else (a configuration older than class binding) the class is bound to the dataset model
//      with its "obj_id", as before class binding; ClassBinding::legacy names these classes.
// Errors (sand::Error, naming the classes, ids and folder): two classes bound to one model, a
// class whose hash matches two models (identical files: say which with the class map), a map
// entry naming no class or several, a class twice, or an id the dataset has no model of.
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "sand/core/box.hpp"
#include "sand/detector/detector.hpp"

namespace sand::detector {

// One `--class-map` entry. `klass` is a class's "name" or its "model" file name (a name wins
// when one class's name is another's model name); obj_id empty = leave the class unbound.
struct ClassMapEntry {
  std::string klass;
  std::optional<int> obj_id;
};

// "CLASS=OBJ_ID[,CLASS=OBJ_ID...]", OBJ_ID a whole number >= 0 or "none"; "" gives no entries.
// Throws sand::Error quoting the entry that is not of that form.
std::vector<ClassMapEntry> parse_class_map(const std::string& text);

enum class BoundBy { none, class_map, sha256, obj_id };
const char* bound_by_name(BoundBy b);  // "none", "class map", "sha256", "obj_id"

struct BoundClass {
  int index = 0;              // the class's output channel (ClassInfo::index)
  int class_id = 0;           // its configuration obj_id: the key decode_boxes() writes its boxes under
  std::string name, model;    // ClassInfo::name, ClassInfo::model
  bool has_sha256 = false;    // the configuration gives its hash
  bool mapped = false;        // a class-map entry named it
  std::optional<int> obj_id;  // the dataset model it is bound to; empty: none
  BoundBy by = BoundBy::none;
};

// A dataset's model files by id: for each id, models/obj_XXXXXX.glb, .gltf or .ply (the first
// that exists, as the model loader picks it); ids without a file are left out.
std::map<int, std::filesystem::path> model_files(const std::filesystem::path& models_folder, const std::set<int>& ids);

struct ClassBinding {
  std::filesystem::path folder;          // the models folder bound to (for messages)
  std::filesystem::path config_file;     // the detector configuration (for messages)
  std::vector<BoundClass> classes;       // every class of the configuration, in its order
  std::vector<int> unbound_models;       // dataset ids no class is bound to, ascending
  std::map<int, std::filesystem::path> models;  // the dataset's model files bound against

  // The classes of rule 3 (no "sha256", not in the class map), bound by obj_id or to nothing.
  std::vector<const BoundClass*> legacy() const;
  // Dataset ids of the bound classes, in the configuration's order.
  std::vector<int> obj_ids() const;
  // Configuration obj_id -> dataset id, for the bound classes (e.g. draw_heatmaps' shown_ids).
  std::map<int, int> id_map() const;
  // The configuration obj_id (decode_boxes' key) of the class bound to dataset id `obj_id`, or
  // for a configuration without hashes, of the class with that obj_id even when the dataset has
  // no such model (as before class binding). Empty: no class is.
  std::optional<int> class_id(int obj_id) const;
  // The configuration obj_ids to decode (DecodeOptions::obj_ids) for the dataset ids `obj_ids`, in
  // their order (class_id of each); for none, those of every bound class (obj_ids()). Throws
  // sand::Error for an id no class answers to, naming it and the --class-map that would bind it,
  // and when `obj_ids` is empty and no class is bound at all.
  std::vector<int> classes_to_decode(const std::vector<int>& obj_ids) const;
  // Configuration ids to dataset ids: decode_boxes() output keyed as the dataset names objects.
  // Boxes of a class bound to nothing are dropped, except rule-3 classes, which keep their id.
  BoxMap to_dataset_ids(const BoxMap& by_class) const;
  // The lines to tell a user (one each, none when all is bound): the rule-3 warning, the classes
  // bound to no model (skipped), the models bound to no class (stage 1 gives them no boxes).
  std::vector<std::string> notes() const;
  // One line per class: "name (model) -> obj N by sha256" or "-> no model".
  std::vector<std::string> table() const;
};

// Binds `config`'s classes to the models `files` (dataset id -> model file) of `folder`; hashes
// the files only when a class needs it. Throws as the header says, and sand::Error for a file it
// cannot read.
ClassBinding bind_classes(const DetectorConfig& config, const std::filesystem::path& folder,
                          const std::map<int, std::filesystem::path>& files,
                          const std::vector<ClassMapEntry>& class_map = {});

}  // namespace sand::detector
