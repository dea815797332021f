#pragma once
// Results of stage 2: the BOP results CSV (so that the BOP toolkit and peers' tools can score
// them) and a JSON file with everything the filter says per object (the pose errors ADD and
// ADD-S: sand/eval/pose_error.hpp).
//
// Units: poses T_cam_obj in metres in memory; the CSV writes t in millimetres (BOP), the JSON
// both. R is written row-major. Write failures throw sand::Error naming the file.
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <glm/glm.hpp>

#include "sand/core/estimate.hpp"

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

// JSON: {"params": `params` (a JSON object's text, e.g. the filter's parameters as
// sand/estimate_config.hpp's filter_json writes them; left out when empty), "frames": [{"scene_id", "im_id", "time_s", "objects": [
//   {"obj_id", "name", "present", "reason", "best_weight", "mean_weight", "iterations",
//    "converged", "R" (9, row-major), "t_m" (3), "t_mm" (3), "refined_box" {xmin, ymin, xmax,
//    ymax, c}, "box_index", "box" when the filter ran, "error_mm" + "metric" when ground truth
//    exists}]}]}.
std::string results_json(std::span<const FrameResult> frames, std::string_view params = {});
void write_results_json(const std::filesystem::path& file, std::span<const FrameResult> frames,
                        std::string_view params = {});
// One object's pose entries ("R", "t_m", "t_mm", "refined_box"), as JSON text.
std::string pose_json(const ObjectEstimate& e);
// The error entries of one object ("error_mm", "metric"); {} where it has no error_m.
std::string error_json(const ObjectResult& o);
// Reads what write_results_json wrote (poses from "R" and "t_m"); throws sand::Error naming the
// file and the entry for anything else.
std::vector<FrameResult> read_results_json(const std::filesystem::path& file);

}  // namespace sand
