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
//
// Symmetries as rendered. A model whose colours cannot tell poses apart (no texture and no vertex
// colours that vary; a uniform base-colour factor, as the bundled gelatin box and mustard bottle
// have, renders the same under any motion) and whose surface maps onto itself under a motion
// renders the same image in both poses, so the benchmark scores it with ADD-S: where its entry
// has no symmetries (no "symmetric": true, no symmetries_discrete / symmetries_continuous),
// write_models adds "symmetries_discrete", BOP's format: a list of 4x4 row-major model-frame
// transforms S, translation in mm, such that the pose T * S looks like T (rendered_symmetries).
// Entries that have symmetries and models whose colours vary keep the source's entry.
//
// rendered_symmetries: near_symmetries' candidates (sand/symmetry/near_symmetry.hpp: motions that move the
// model's points over 2 cm on average and keep its surface within 0.75 mm of itself on average,
// candidate_search), each refined by point-to-point ICP against the mesh's triangles (closest
// points within 5 mm; the coarse search's axes and angles are on a 10-degree grid and its
// translation is aligned to surface samples), then kept when the moved surface lies on the surface:
// over 2000 surface samples, the exact distance to the mesh (capped at 5 mm) is at most 0.5 mm on
// average and at most 2 mm at the 99th percentile. Why these bounds: the generator's sensor model
// (sensor_model.hpp) adds per-pixel axial noise of sigma >= 1.2 mm (at its nearest camera, 0.5 m;
// 2.7 mm at 1.3 m) and 0.8 px of lateral noise (0.7-1.8 mm), so a surface within 0.5 mm on average
// and 2 mm nearly everywhere renders depth that differs by less than the noise; and they separate
// the bundled models' motions (measured with their colours ignored): the exact half turns measure
// 0.17-0.43 mm mean and 0.67-1.58 mm at the 99th percentile (the scans' own asymmetry), the closest
// motions that are not symmetries 0.55 / 3.9 mm (the potted-meat can's half turn across its axis)
// and above. The quantile is what rejects a small part that does not map (the mug's turns about its
// axis measure 0.49-0.60 mm mean, some under the bound; their handle puts the 99th percentile at
// the 5 mm cap). On the default set: the gelatin box gets its three half turns and the mustard
// bottle its half turn about its long axis; the textured YCB-V models and the vertex-coloured LM-O
// models get none (of these, BOP's entries already make the egg box, the glue and the foam brick
// symmetric). A body of revolution gets samples of its continuous symmetries as discrete ones
// (turns about its axis by multiples of the search's 10-degree step, half turns across it; 48 at
// most), not symmetries_continuous. write_models finds them once per model file per process
// (rendered_symmetries_of_file; 2 cores: 0.5 s for the mustard bottle, 0.7 s for the gelatin box,
// nothing for a model whose colours vary; `sand make-scenes` of the default set: setup 4.0 ->
// 5.4-5.9 s).
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include <glm/glm.hpp>
#include <nlohmann/json.hpp>

#include "sand/engine/mesh.hpp"
#include "sand/symmetry/near_symmetry.hpp"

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

// Writes out/models/obj_XXXXXX.<ext> (copies), models_info.json (with the symmetries as
// rendered, above), and out/models_eval/ where the source has evaluation models. `meshes`: the
// set's meshes as loaded (one per object, in order), or empty to load those it needs. Throws
// sand::Error if a file cannot be written or a model read, or for a `meshes` of another size.
void write_models(const std::vector<ObjectSpec>& set, const std::filesystem::path& out,
                  std::span<const Mesh> meshes = {});

// True when the model's colours vary over its surface (a base-colour texture whose texels are not
// all one colour, or vertex colours that are not), so that they can tell two poses of the same
// surface apart. A uniform base-colour factor cannot (sand::has_colours counts it: it has a hue).
bool colours_tell_poses_apart(const Mesh& mesh);

// near_symmetries' defaults with max_excess 0.75 mm: above the coarse search's excess for the
// bundled models' exact half turns (0.06-0.26 mm), below their 10-degree neighbours' (>= 0.98).
inline NearSymmetryParams candidate_search() {
  NearSymmetryParams p;
  p.max_excess = 0.00075;
  return p;
}

struct RenderedSymmetryParams {
  NearSymmetryParams search = candidate_search();  // the candidates
  unsigned fit_samples = 500;   // surface samples the ICP aligns
  unsigned check_samples = 2000;  // other surface samples the check measures
  int icp_rounds = 15;          // refinement rounds (fewer once a round moves no sample 1 um)
  double radius = 0.005;        // metres: ICP correspondences within it; distances capped at it
  double max_mean = 0.0005;     // metres: mean distance of the moved samples to the surface
  double tail_quantile = 0.99;  // ... and this quantile of it
  double max_tail = 0.002;      // metres
};

struct RenderedSymmetry {
  glm::mat4 M{1.0f};      // model frame -> model frame (metres): T_cam_obj * M renders as T_cam_obj
  double mean_m = 0;      // mean distance of the moved surface samples to the surface
  double tail_m = 0;      // its tail_quantile
  double add_m = 0;       // mean displacement of the samples (over search.min_add)
};

// The model's symmetries as rendered (above), in near_symmetries' order (increasing coarse
// excess), none when its colours tell poses apart. Deterministic. Throws sand::Error for a mesh without
// triangles or area.
std::vector<RenderedSymmetry> rendered_symmetries(const Mesh& mesh, const RenderedSymmetryParams& params = {});

// rendered_symmetries of a model file's mesh, found once per file (keyed by its path, size and
// modification time) per process. `mesh`: that file's mesh if it is loaded already, else null (it
// is loaded when not found). Thread-safe. Throws sand::Error for an unreadable file.
const std::vector<RenderedSymmetry>& rendered_symmetries_of_file(const std::filesystem::path& mesh_file,
                                                                 const Mesh* mesh = nullptr);

// BOP's "symmetries_discrete": one row-major 4x4 per symmetry, translation in mm.
nlohmann::json bop_symmetries_discrete(const std::vector<RenderedSymmetry>& symmetries);

}  // namespace sand::synth
