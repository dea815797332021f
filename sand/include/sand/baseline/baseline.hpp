#pragma once
// The paper's baselines (section V, Figures 5 and 6), by Open3D's registration: a second stage
// that fits each model to the observed points of its boxes by ICP or by FPFH features, in place
// of the particle filter, on the same boxes and frames, so that `sand eval` scores both alike.
//
//   topbox-icp    the most confident box per object (the paper's "hard-filtered detection": the
//                 top box after NMS), point-to-plane ICP from the box's robust depth with a fixed
//                 orientation (the paper's zero rotation), or the best of several orientations.
//   heatmap-icp   the same ICP started from each of the object's most confident boxes of the
//                 heatmap pyramid (the boxes stage 2 gets), the best fit by fitness.
//   heatmap-fpfh  FPFH features + RANSAC global registration of the model to each such box's
//                 points, then the same ICP refinement, the best fit by fitness.
//
// Units: metres; poses map model to camera coordinates (ObjectEstimate::T_cam_obj). Every fit is
// deterministic given BaselineParams::seed, whatever the number of threads: an object's boxes are
// fitted in parallel (OpenMP, one box per thread), each with its own generator for RANSAC.
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "sand/core/box.hpp"
#include "sand/core/frame.hpp"
#include "sand/io/model_library.hpp"
#include "sand/io/results.hpp"

namespace sand {

enum class BaselineMethod { topbox_icp, heatmap_icp, heatmap_fpfh };
const char* to_string(BaselineMethod m);  // "topbox-icp", "heatmap-icp", "heatmap-fpfh"

struct BaselineParams {
  BaselineMethod method = BaselineMethod::topbox_icp;
  // heatmap-*: the K most confident boxes per object are tried (stage 2's proposal_boxes).
  uint32_t boxes = 8;
  // ICP starts per box: 1 = the paper's fixed orientation (identity: the model's frame aligned
  // with the camera's); N > 1: N rotations spread uniformly over SO(3) (so3_grid), the best by
  // fitness. Not used by heatmap-fpfh, whose RANSAC gives the start.
  uint32_t orientations = 1;
  double voxel_m = 0.005;  // both clouds voxel-downsampled to this; normals over 3 voxels, FPFH over 5
  // A box's observed points: its valid depth pixels within this many model diameters of the box's
  // median depth (the rest is background or an occluder far from the object).
  double depth_window_diameters = 1.0;
  // ICP (point-to-plane), coarse to fine: these maximum correspondence distances (metres), each
  // for up to icp_iterations iterations; the fitness that ranks fits is that of the last.
  std::vector<double> icp_distances_m{0.04, 0.02, 0.01};
  int icp_iterations = 30;
  // heatmap-fpfh: RANSAC's iteration cap (confidence 0.999). RANSAC is Open3D 0.16's over FPFH
  // correspondences with a generator per box (baseline.cpp says what differs), since Open3D's
  // shared generator makes parallel fits irreproducible.
  int ransac_iterations = 100000;
  uint32_t model_points = 4000;    // points sampled uniformly on the model's surface, before downsampling
  uint32_t min_points = 30;        // a box with fewer observed points (after downsampling) is skipped
  uint64_t seed = 1;
};

// Checks the parameters; throws sand::Error naming the field.
void validate(const BaselineParams& p);

// What one object's fit gives beside the pose. ICP aligns the model's sampled points that face
// the camera at the current pose (chosen again at each distance; Tukey's loss at half the
// distance) to the box's observed points, from the box centre back-projected at the median depth
// plus the model's radius; a stage after which no model point is within its distance has
// diverged, is undone and ends the fit. fitness = the facing model points within the last ICP
// distance of an observed point, as a fraction of all its sampled points (0 when none is);
// rmse = their RMS distance (metres); box_index = the box of the object's list it started from.
// found: some box had min_points observed points (the detection stands, whatever the fitness).
struct BaselineFit {
  bool found = false;
  std::string reason;  // why not found
  glm::mat4 T_cam_obj{1.0f};
  double fitness = 0, rmse = 0;
  uint32_t box_index = 0;
  uint32_t starts = 0;  // fits tried (boxes x orientations)
};

class Baseline {
 public:
  explicit Baseline(BaselineParams params);  // validates
  ~Baseline();
  Baseline(const Baseline&) = delete;
  Baseline& operator=(const Baseline&) = delete;

  const BaselineParams& params() const { return params_; }

  // One object: its boxes (any order; Box::c the confidence) on the frame's depth.
  BaselineFit fit(const Frame& frame, const std::vector<Box>& boxes, const Mesh& model);
  // The same fits, one per box tried (those with min_points observed points), in the order
  // tried (most confident first): what fit() chooses its best from. Each fit's starts counts its
  // own box's fits only.
  std::vector<BaselineFit> fit_each(const Frame& frame, const std::vector<Box>& boxes, const Mesh& model);
  // The same ICP (params().icp_distances_m) from the pose T0 on the observed points of one box:
  // a refinement of another method's estimate (sand estimate's polish). found is false only
  // when the box has fewer than min_points observed points.
  BaselineFit refine(const Frame& frame, const Box& box, const Mesh& model, const glm::mat4& T0);

  // Every object of `boxes` (or exactly `objects`, in that order), as sand estimate reports them:
  // an object is present when a fit was found (score = fitness; the baselines keep every
  // detection, as the paper's hard-filtered detection does), with ADD / ADD-S against
  // frame.gt. time_s = this call's seconds. Throws sand::Error for an object without a model.
  FrameResult run(const Frame& frame, const BoxMap& boxes, ModelLibrary& models, const std::vector<int>& objects = {});

 private:
  struct ModelCloud;
  const ModelCloud& model_cloud(const Mesh& model);
  BaselineFit fit_box(const Frame& frame, const Box& box, uint32_t index, const ModelCloud& mc, const glm::mat4* T0) const;
  BaselineFit fit_from(const Frame& frame, const std::vector<Box>& boxes, const Mesh& model, const glm::mat4* T0,
                       std::vector<BaselineFit>* each);
  BaselineParams params_;
  std::vector<glm::vec4> rotations_;  // the ICP start rotations (params_.orientations), made once
  std::map<std::string, std::unique_ptr<ModelCloud>> clouds_;  // by mesh name + size: sampled once per run
};

}  // namespace sand
