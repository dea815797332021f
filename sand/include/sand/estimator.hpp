#pragma once
// Stage 2 as one call: `Estimator::estimate(frame, boxes, models)` runs the particle filter on
// every looked-for object of one RGB-D frame at once and returns each object's pose, weights and
// presence, with ADD / ADD-S when the frame has ground truth. sand estimate and the Python module
// call it; sand/pipeline.hpp adds stage 1 in front.
//
//   sand::ModelLibrary models(sand::BopDataset("assets/ycbv-real"));
//   sand::Estimator est(sand::preset_config(WeightKind::sand, SearchKind::sand, false));
//   sand::FrameEstimate r = est.estimate(frame, boxes, models);
//
// What a call does, in order: the configuration's box noise (box_noise, seeded by filter.seed)
// on the given boxes; boxes clipped to the image; an object whose boxes all lie outside the
// image, or that has none, is absent with that reason without running; the seed poses where
// config.seeds asks for them (FPFH registration per box); the filter on the others; the ICP
// polish where config.polish asks for it; evaluation against frame.gt. Per-model work is done once per run: `models` keeps each mesh
// and its evaluation points, the Estimator each model's FilterModel (its LOD and albedo, by mesh
// file and filter.lod_triangles), for the frames that follow.
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "sand/estimate_config.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/model_library.hpp"
#include "sand/io/results.hpp"
#include "sand/stage2/filter.hpp"

namespace sand {

class Baseline;  // sand/baseline/baseline.hpp: the ICP of config.polish, the FPFH of config.seeds

struct EstimateOptions {
  std::vector<int> objects;  // the ids to look for, in this order; empty: every id of the boxes, ascending
  ProgressFn progress;       // called once per filter iteration
  bool score_gt = false;     // also score the ground-truth poses (FrameEstimate::gt_scores)
};

// The weight of the ground-truth pose beside the estimate's, by the same GPU pass: W(gt) >
// W(est) means the search missed the true pose; W(gt) <= W(est) for every box means the weight
// itself prefers the estimate. The estimate is scored with the box its particle carries; the
// ground truth with that box (w_gt) and with each of the object's first `boxes` boxes (the best:
// w_gt_best, at box index best_box of confidence best_c).
struct GtScore {
  int obj_id = 0;
  bool scored = false;  // false: no ground truth for the object, or it did not run
  double w_est = 0, w_gt = 0, w_gt_best = 0, best_c = 0;
  uint32_t best_box = 0, boxes = 0;
  uint32_t est_counts[4] = {}, gt_counts[4] = {};  // N_b, N_r, N_in_box, N_in (SPEC 3)
};

struct FrameEstimate {
  // Every looked-for object in order, present or not; ADD (ADD-S for symmetric models) in
  // error_m against the nearest ground-truth instance when frame.gt has one. time_s = stage2_s
  // (the filter's run, without its set-up; Pipeline adds stage 1).
  FrameResult result;
  size_t queries = 0;                 // objects the filter ran on
  double setup_s = 0, stage2_s = 0;   // seconds: the filter's set-up (LODs not cached yet, pipelines); its run
  std::string device;                 // the Vulkan device's name
  std::map<int, Box> input_box;       // per object that ran: its most confident (clipped) box
  std::vector<GtScore> gt_scores;     // per object that ran, with EstimateOptions::score_gt
  size_t polished = 0;                // estimates config.polish replaced (polish.icp)
  double polish_s = 0;                // its seconds (in time_s)
  size_t seeds = 0;                   // seed poses given to the proposals (config.seeds)
  double seeds_s = 0;                 // their seconds (in time_s)
  SupportPlane support;               // the frame's support plane (filter.explain_support; found = false otherwise)
};

class Estimator {
 public:
  // Throws sand::Error naming the field (validate()) for a configuration it cannot run, and for
  // a device that cannot be opened. A default `device` means "auto" (sand/engine/context.hpp);
  // to honour $SAND_DEVICE as the CLI and the Python module do, pass
  // ContextOptions{resolve_device_request("")}.
  explicit Estimator(EstimateConfig config, const ContextOptions& device = {});
  ~Estimator();
  Estimator(const Estimator&) = delete;
  Estimator& operator=(const Estimator&) = delete;

  const EstimateConfig& config() const { return config_; }
  const Context& context() const { return *ctx_; }

  // Boxes per object id in pixels (Box::c a confidence, need not sum to 1). Throws sand::Error
  // for an object without a model in `models`, a depth image of another size than frame.K, or
  // a Vulkan validation error (with validation on).
  FrameEstimate estimate(const Frame& frame, const BoxMap& boxes, ModelLibrary& models,
                         const EstimateOptions& options = {});

 private:
  EstimateConfig config_;
  std::unique_ptr<Context> ctx_;
  std::map<std::pair<std::filesystem::path, size_t>, FilterModel> filter_models_;  // by mesh file, lod_triangles
  std::unique_ptr<Baseline> polish_;  // config.polish.icp: keeps each model's points for the run
  std::unique_ptr<Baseline> seeder_;  // config.seeds.fpfh: keeps each model's points and features
};

}  // namespace sand
