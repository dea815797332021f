#pragma once
// Scoring a results file (BOP results CSV, or sand's results JSON) against a BOP dataset: the
// metrics of `sand eval`.
//
// What is evaluated (the "targets"): every ground-truth instance in scene_gt.json of the
// evaluated frames. The evaluated frames are, by default, every frame of every scene's
// scene_gt.json (Frames::all); Frames::results restricts them to the frames the results cover
// (CSV: frames with at least one row; JSON: every frame listed, even one whose objects are all
// absent). With min_visib_fract > 0, instances whose scene_gt_info visib_fract is below it are
// ignored (neither a target nor a false positive); that needs scene_gt_info.json.
//
// Matching, per frame and object with n target instances: the rows (present claims) are taken in
// order of decreasing score (file order among equal scores); the first n are the estimates (BOP:
// the highest-scored estimate per instance), the rest are counted as duplicates. Greedily, each
// estimate in that order takes the still unmatched instance with the smallest error. An instance
// left without an estimate is "missing": a failure at every threshold. Rows of an object that
// has no instance in the frame are presence false positives.
//
// Error per instance (metres): ADD for asymmetric objects, ADD-S for symmetric ones
// (ModelInfo::symmetric: models_info "symmetric", "symmetries_discrete" or
// "symmetries_continuous"), over the model points of model_points() (models_eval/ if present,
// else the model's vertices).
//
// Summaries per object and over all target instances pooled:
// - curve: accuracy(th) = #{instances with error < th} / #instances at th = 0, step, ..., max
//   (default 0 to 10 cm in 1 mm steps; missing instances never count).
// - auc: the exact area under that step curve over [0, max], divided by max: the mean over the
//   instances of max(0, 1 - error / max) (0 for missing). Not a sum of the samples.
// - accuracy at 2 cm: error < 0.02 m; recall at 0.1 d: error < 0.1 x the object's diameter.
// - presence, per (frame, object): claimed = at least one row; present = at least one target
//   instance. TP, FP, FN; precision = TP / (TP + FP), recall = TP / (TP + FN) (n/a when a
//   denominator is 0).
// - refined-box IoU of each matched estimate's refined_box (sand's JSON only) against the
//   instance's bbox_visib (scene_gt_info.json), where both exist; n/a otherwise.
// - by visible fraction (EvalResult::visibility), where scene_gt_info gives every target one:
//   the pooled summary over the instances of each visib_fract bin.
//
// Bad input throws sand::Error naming the file and the row: malformed CSV rows (line number),
// unknown object ids (not in models_info.json), scenes or frames not in the dataset, missing
// dataset files.
#include <cstddef>
#include <filesystem>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <glm/glm.hpp>

#include "sand/core/box.hpp"
#include "sand/io/bop.hpp"

namespace sand {

// One present claim of a results file.
struct ResultRow {
  int scene_id = 0, im_id = 0, obj_id = 0;
  double score = 0;
  glm::mat4 T_cam_obj{1.0f};       // metres
  std::optional<Box> refined_box;  // sand's JSON only
  std::string where;               // "<file>: line 7" (CSV) or "<file>: frame 0 object 2" (JSON)
};

struct CoveredFrame {
  double time_s = -1;  // seconds for the frame, -1 = unknown (BOP convention)
  std::string where;   // where the file first names it
};

struct ResultsFile {
  std::filesystem::path file;            // for messages (several names joined by commas)
  std::string format;                    // "BOP CSV" or "sand JSON"
  std::vector<ResultRow> rows;           // present claims, in file order
  std::map<std::pair<int, int>, CoveredFrame> frames;  // (scene_id, im_id) the file covers
  size_t absent_entries = 0;             // JSON entries with "present": false (no estimate)
};

// BOP results CSV: the header "scene_id,im_id,obj_id,score,R,t,time", then rows of 7 fields, R 9
// numbers row-major and t 3 numbers in mm, space-separated. Blank lines are allowed; anything
// else that is not a row throws, naming the file and the line.
ResultsFile read_bop_results_csv(const std::filesystem::path& file);
// By extension: .csv -> BOP CSV, .json -> sand's results JSON (read_results_json; its present
// objects become rows with their refined_box). Other extensions throw.
ResultsFile read_results_file(const std::filesystem::path& file);
// Several files as one set of results (e.g. one sand JSON per frame): rows and frames in order,
// `file` the names joined by commas; a frame listed twice keeps its first mention.
ResultsFile read_results_files(std::span<const std::filesystem::path> files);

struct EvalOptions {
  enum class Frames { all, results };
  Frames frames = Frames::all;
  double min_visib_fract = 0.0;       // ignore instances less visible (needs scene_gt_info)
  double max_threshold_m = 0.10;      // curve and AUC range
  double curve_step_m = 0.001;
  double accuracy_threshold_m = 0.02;
  double diameter_fraction = 0.1;
};

// One target instance and what it was matched with.
struct InstanceEval {
  int scene_id = 0, im_id = 0, gt_index = 0, obj_id = 0;
  std::optional<double> error_m;  // ADD or ADD-S; nullopt = missing
  double score = 0;
  std::optional<double> iou;      // refined box vs bbox_visib
  std::string where;              // the matched row
  std::optional<double> visib_fract;  // scene_gt_info's, where the dataset has it
};

struct Summary {
  int obj_id = 0;                 // 0 for the pooled summary
  std::string name, metric;       // metric "ADD", "ADD-S" or "ADD(-S)" (pooled)
  double diameter_m = 0;          // 0 for the pooled summary
  size_t instances = 0, estimated = 0;
  std::vector<double> curve;      // at EvalResult::thresholds_m
  double auc = 0, accuracy_at = 0, recall_diameter = 0;
  std::optional<double> mean_error_m, median_error_m;  // over estimated instances
  size_t tp = 0, fp = 0, fn = 0;
  std::optional<double> precision, recall;
  size_t iou_count = 0;
  std::optional<double> mean_iou;
};

// Everything that was read and not scored is counted here.
struct EvalCounts {
  size_t scenes = 0, frames = 0, frames_covered = 0;  // covered: frames the results list
  size_t rows = 0, rows_matched = 0, rows_duplicate = 0, rows_no_instance = 0, rows_ignored = 0;
  size_t absent_entries = 0;
  size_t instances_ignored = 0;  // below min_visib_fract
  size_t iou_no_box = 0;         // matched estimates without a refined box or bbox_visib
  std::optional<double> mean_time_s;  // per covered frame with a time >= 0
};

// Accuracy by visible fraction: the target instances whose visib_fract lies in [lo, hi) (the
// last bin includes 1), summarised like the pooled row (name "visib lo-hi"; presence counts 0).
struct VisibBin {
  double lo = 0, hi = 1;
  Summary summary;
};
// The bins' edges: 0, 0.25, 0.5, 0.75, 0.9, 1.
std::vector<double> visib_bin_edges();

struct EvalResult {
  std::vector<double> thresholds_m;
  std::vector<InstanceEval> instances;
  std::vector<Summary> objects;  // every object with a target instance or a row, by obj_id
  Summary overall;
  std::vector<VisibBin> visibility;  // empty unless every target instance has a visib_fract
  EvalCounts counts;
};

// Throws sand::Error for a row naming an unknown object, scene or frame (file and row named), and
// for missing or malformed dataset files.
EvalResult evaluate(const BopDataset& dataset, const ResultsFile& results, const EvalOptions& options = {});

// The curve and area of a list of errors (nullopt = missing), as defined above.
std::vector<double> curve_thresholds(double max_m, double step_m);
std::vector<double> accuracy_curve(std::span<const std::optional<double>> errors_m, std::span<const double> thresholds_m);
double curve_auc(std::span<const std::optional<double>> errors_m, double max_m);

// Intersection over union of two boxes (continuous areas; xmax, ymax exclusive).
double box_iou(const Box& a, const Box& b);

}  // namespace sand
