#pragma once
// Presence verification after stage 2: does the estimated pose of each object explain the frame
// with the object's own colours, and with pixels no better estimate already explains?
//
// Why: the filter's weight W = alpha N_in_box/N_b + beta N_in/N_r + gamma c measures depth fit
// only. A model fits other objects' surfaces about as well as its own (on the synthetic benchmark
// with detector boxes, the best weight of absent objects (median 1.73) and of present ones (1.77)
// overlap), so `best weight >= presence_threshold` cannot reject a class that is not in the frame.
// Two checks on the final estimate, one CPU render per object (cheap next to the filter):
//
// - Colour: the model is rendered at the estimate with its albedo (texture or vertex colours, no
//   shading; cpu_render_color with ambient 1). On its depth inliers (rendered and observed depth
//   both valid and within epsilon) where the observed pixel is brighter than `dark` (its
//   largest linear channel) with no channel clipped at 255 and the albedo brighter than dark / 10 (the albedo
//   is exact, the observation noisy), the angle between the observed and the model's linear RGB vectors
//   is measured; it ignores the shading's intensity (white light scales all channels alike) and
//   keeps hue and saturation. colour_agreement = the fraction of those pixels with an angle under
//   colour_angle_deg. Fewer than min_colour_pixels such pixels (a dark object, a model without
//   colours (no texture, no vertex colours and a grey base-colour factor), a tiny footprint): not measured, the check passes.
// - Exclusive explanation: the estimates that passed the colour check claim their depth-inlier
//   pixels in order of explanation_score() (support = inliers / (inliers + violations), where a
//   violation is a pixel whose observed depth lies more than epsilon behind the model: the scene
//   is seen through it; pixels hidden behind something nearer count for nothing; times the colour
//   agreement, 0.5 where not measured). An estimate more than max_shared of whose inliers an
//   earlier one claimed is explained away (two objects cannot show the same surface) and claims
//   nothing. A wrong pose fitted to part of another object's surface shows in the rest of its
//   footprint (low support) or in its colours.
//
// An estimate with no depth inliers at all fails (nothing in the frame supports it). Estimates
// already absent are passed through and claim nothing.
#include <span>
#include <string>
#include <vector>

#include <glm/glm.hpp>
#include <opencv2/core.hpp>

#include "sand/engine/camera.hpp"
#include "sand/engine/cpu_raster.hpp"
#include "sand/engine/mesh.hpp"
#include "sand/evidence.hpp"  // the pixel counts (measure_pose) and colour_angle_deg

namespace sand {

struct VerifyParams {
  bool colour = true;                  // run the colour check
  bool exclusive = true;               // run the exclusive-explanation check
  double epsilon = 0.01;               // metres: depth inlier distance (the filter's epsilon)
  double colour_angle_deg = 20.0;      // degrees between observed and model linear RGB
  double min_colour_agreement = 0.2;   // below this fraction of compared pixels: absent
  unsigned min_colour_pixels = 100;    // fewer compared pixels: colour not measured (passes)
  double dark = 0.02;                  // observed largest linear channel under which colour is not compared
  double max_shared = 0.5;             // more of its inliers claimed by an earlier estimate: absent
};

// One estimate to verify.
struct VerifyItem {
  int obj_id = 0;
  const Mesh* mesh = nullptr;  // full model with its colours (not the LOD)
  glm::mat4 T_cam_obj{1.0f};
  double weight = 0;           // the filter's best weight (orders the exclusive claims)
  bool present = true;         // false: not verified, passed through
};

struct Verification {
  bool checked = false;           // the checks ran (the item was present)
  unsigned footprint = 0;         // rendered pixels
  unsigned inliers = 0;           // of those, observed depth valid and within epsilon
  unsigned occluded = 0;          // observed depth more than epsilon in front (hidden: no evidence)
  unsigned violations = 0;        // observed depth more than epsilon behind (free space: contradicts)
  unsigned colour_pixels = 0;     // inliers whose colours were compared
  double colour_agreement = -1;   // fraction of colour_pixels within the angle; -1 = not measured
  double shared = 0;              // fraction of the inliers claimed by an earlier estimate
  int shared_with = 0;            // obj_id of the estimate that claimed most of them (0 = none)
  bool present = false;           // item.present and every check passed
  std::string reason;             // why it failed, empty otherwise
};

// `bgr`: the frame's colour image, CV_8UC3 BGR (OpenCV order), K.width x K.height, or empty (no
// colour check). `depth`: observed metres, 0 = invalid, K's size. Results are in item order.
// Throws sand::Error for an image or depth of the wrong size or type, or an item without a mesh.
std::vector<Verification> verify_estimates(const DepthImage& depth, const cv::Mat& bgr, const Intrinsics& K,
                                           std::span<const VerifyItem> items, const VerifyParams& params = {});

// The order of the exclusive claims: inliers / (inliers + violations) x colour agreement (0.5 when
// not measured); 0 when no pixel of the footprint is seen.
double explanation_score(const Verification& v);

}  // namespace sand
