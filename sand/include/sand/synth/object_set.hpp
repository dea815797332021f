#pragma once
// The objects a synthetic scene is made of, and how they are written into the output dataset's
// models/ folder.
//
// The default object set is the project's 14 real models (assets/, see assets/ATTRIBUTION.md).
// The source datasets' ids collide (LM-O and YCB-V both have 5, 8, 9, 10), so LM-O ids get 100
// added, as `sand make-train-data` does, so that a detector trained on the default set speaks
// the same ids as the benchmark; YCB-V ids are kept (the real frames in assets/ use them):
//
//   id   source          name                   id   source          name
//   5    YCB-V obj 5     006_mustard_bottle     101  LM-O obj 1      ape
//   8    YCB-V obj 8     009_gelatin_box        105  LM-O obj 5      can
//   9    YCB-V obj 9     010_potted_meat_can    106  LM-O obj 6      cat
//   10   YCB-V obj 10    011_banana             108  LM-O obj 8      driller
//   14   YCB-V obj 14    025_mug                109  LM-O obj 9      duck
//   21   YCB-V obj 21    061_foam_brick (sym.)  110  LM-O obj 10     eggbox (symmetric)
//                                               111  LM-O obj 11     glue (symmetric)
//                                               112  LM-O obj 12     holepuncher
//
// models_info.json of the output keeps the source's entry (diameter, min_*, size_* in mm,
// symmetries_discrete / symmetric) and adds "name" and "source" (e.g. "lmo obj 1").
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "sand/engine/mesh.hpp"

namespace sand::synth {

struct ObjectSpec {
  int obj_id = 0;                      // id in the output dataset
  std::string name;                    // e.g. "ape", "025_mug"
  std::string source;                  // e.g. "lmo obj 1"
  std::filesystem::path mesh_file;     // .ply (mm) or .glb (metres)
  std::filesystem::path eval_file;     // models_eval file (.ply mm or .xyz metres); may be empty
  nlohmann::json info;                 // the models_info.json entry to write (mm), with name
};

// The 14 real models under `assets` (assets/lmo-models, assets/ycbv-real). Throws sand::Error
// naming the file if one is missing.
std::vector<ObjectSpec> default_object_set(const std::filesystem::path& assets);

// Every obj_XXXXXX.{glb,gltf,ply} of a BOP models folder with its models_info.json entry (ids
// kept). Throws sand::Error for a missing folder or models_info.json, or a model without entry.
std::vector<ObjectSpec> object_set_from_models(const std::filesystem::path& models_dir);

// Keeps the objects whose id is in `ids` (in the set's order). Throws sand::Error naming an id
// that is not in the set.
std::vector<ObjectSpec> select_objects(const std::vector<ObjectSpec>& set, const std::vector<int>& ids);

// Writes out/models/obj_XXXXXX.<ext> (copies), models_info.json, and out/models_eval/ where the
// source has evaluation models. Throws sand::Error if a file cannot be written.
void write_models(const std::vector<ObjectSpec>& set, const std::filesystem::path& out);

}  // namespace sand::synth
