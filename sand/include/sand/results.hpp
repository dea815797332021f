#pragma once
// Results of stage 2: the BOP results CSV (so that the BOP toolkit and peers' tools can score
// them), a JSON file with everything the filter says per object, and the pose error metrics
// ADD and ADD-S (Hinterstoisser et al., ACCV 2012).
//
// Units: poses T_cam_obj in metres in memory; the CSV writes t in millimetres (BOP), the JSON
// both. R is written row-major. Write failures throw sand::Error naming the file.
#include <filesystem>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <glm/glm.hpp>

#include "sand/bop.hpp"
#include "sand/filter.hpp"

namespace sand {

struct ObjectResult {
  ObjectEstimate estimate;
  std::string name;               // model name if known (models_info "name"), else ""
  std::optional<double> error_m;  // pose error against ground truth (metres), if it exists
  std::string metric;             // "ADD" or "ADD-S" when error_m is set
  std::optional<double> adds_m;   // ADD-S whatever the symmetry (shows pose ambiguities), metres
};

struct FrameResult {
  int scene_id = 0, im_id = 0;
  double time_s = 0;  // seconds for the whole frame: stage 1 (when run) + stage 2 (BOP: time per image)
  std::vector<ObjectResult> objects;
};

// BOP results CSV: header "scene_id,im_id,obj_id,score,R,t,time", then one row per PRESENT
// object (absent objects are omitted: BOP rows are pose hypotheses, and an absent object has
// none); score = best weight, R = 9 numbers row-major space-separated, t = 3 numbers in mm,
// time = the frame's seconds (the same on every row of a frame, as BOP expects).
std::string bop_csv(std::span<const FrameResult> frames);
void write_bop_csv(const std::filesystem::path& file, std::span<const FrameResult> frames);

// JSON: {"params": {...} (if given), "frames": [{"scene_id", "im_id", "time_s", "objects": [
//   {"obj_id", "name", "present", "reason", "best_weight", "mean_weight", "iterations",
//    "converged", "R" (9, row-major), "t_m" (3), "t_mm" (3), "refined_box" {xmin, ymin, xmax,
//    ymax, c}, "box_index", "box" when the filter ran, "error_mm" + "metric" when ground truth
//    exists}]}]}.
std::string results_json(std::span<const FrameResult> frames, const FilterParams* params = nullptr);
void write_results_json(const std::filesystem::path& file, std::span<const FrameResult> frames,
                        const FilterParams* params = nullptr);
// One object's pose entries ("R", "t_m", "t_mm", "refined_box"), as JSON text.
std::string pose_json(const ObjectEstimate& e);
// The error entries of one object ("error_mm", "metric"); {} where it has no error_m.
std::string error_json(const ObjectResult& o);
// Reads what write_results_json wrote (poses from "R" and "t_m"); throws sand::Error naming the
// file and the entry for anything else.
std::vector<FrameResult> read_results_json(const std::filesystem::path& file);

// Model points for the metrics (metres, model frame): a .xyz text file (x y z per line in
// metres, further columns ignored, as BOP models_eval ships for YCB-V) or any mesh load_mesh
// reads (PLY in mm, glTF in m), its vertices. Throws sand::Error naming the file (and line).
std::vector<glm::vec3> load_model_points(const std::filesystem::path& file);
// The dataset's models_eval points of obj_id if present, else the vertices of its model.
std::vector<glm::vec3> model_points(const BopDataset& dataset, int obj_id);

// ADD: mean over the points of |T_est p - T_gt p| (metres). ADD-S: mean over the points p of
// the distance from T_gt p to the nearest T_est q (brute force; ADD-S <= ADD always). Both throw
// sand::Error for no points.
double add_error(std::span<const glm::vec3> points, const glm::mat4& T_est, const glm::mat4& T_gt);
double adds_error(std::span<const glm::vec3> points, const glm::mat4& T_est, const glm::mat4& T_gt);

// Sets r's error_m, metric and adds_m against the ground truth `gt` of its frame: ADD (ADD-S where
// `symmetric`) and ADD-S of r.estimate's pose against each instance of its object, each the
// smallest over the instances (sand estimate's error_mm). Clears them where gt holds no
// instance; `points` (the model points, e.g. model_points) is called only where it does.
void score_against_gt(ObjectResult& r, std::span<const GtPose> gt, bool symmetric,
                      const std::function<const std::vector<glm::vec3>&()>& points);

}  // namespace sand
