#pragma once
// What the observed frame says about one pose of one model, at full resolution on the CPU: the
// pixel counts behind the presence verification (sand/verify.hpp) and the flip disambiguation
// (sand/flips.hpp).
//
// The model is rendered at the pose with its albedo (texture or vertex colours, no shading;
// cpu_render_color with ambient 1). Each rendered pixel is, against the observed depth D and the
// rendered depth r (metres): invalid (D = 0: no evidence), occluded (D <= r - epsilon: something
// in front, no evidence), a violation (D >= r + epsilon: the scene is seen through the model) or
// an inlier. On inliers whose observed colour is brighter than `dark` (largest linear channel),
// with no channel clipped at 255, and whose albedo is brighter than dark / 10, the angle between
// the observed and the model's linear RGB is compared with colour_angle_deg (it ignores the
// shading's intensity: white light scales all channels alike). A model without colours (no
// texture, no vertex colours and a grey base-colour factor) compares none.
#include <cstdint>
#include <vector>

#include <glm/glm.hpp>
#include <opencv2/core.hpp>

#include "sand/engine/camera.hpp"
#include "sand/engine/cpu_raster.hpp"
#include "sand/engine/mesh.hpp"

namespace sand {

// The observed frame prepared once: depth, and the colour image in linear RGB (empty when there
// is no colour image or colour is not wanted).
struct ObservedFrame {
  const DepthImage* depth = nullptr;
  Intrinsics K;
  std::vector<glm::vec3> linear;  // per pixel, row-major
  std::vector<uint8_t> clipped;   // per pixel: a channel at 255
  bool has_colour() const { return !linear.empty(); }
};

// `bgr`: CV_8UC3 BGR of K's size, or empty. Throws sand::Error naming `who` for a depth or colour
// image of the wrong size or type.
ObservedFrame observe(const DepthImage& depth, const cv::Mat& bgr, const Intrinsics& K, bool colour, const char* who);

struct EvidenceParams {
  double epsilon = 0.01;           // metres: depth inlier distance (the filter's epsilon)
  double colour_angle_deg = 20.0;  // degrees between observed and model linear RGB
  double dark = 0.02;              // observed largest linear channel under which colour is not compared
  int texture_window = 0;          // pixels: neighbourhood whose mean the texture correlation removes (0: not measured)
  int texture_shift = 3;           // pixels: largest shift of the observation the texture correlation tries
};

struct PoseEvidence {
  unsigned footprint = 0;          // rendered pixels
  unsigned inliers = 0;            // observed depth valid and within epsilon
  unsigned occluded = 0;           // observed depth more than epsilon in front
  unsigned violations = 0;         // observed depth more than epsilon behind
  unsigned colour_pixels = 0;      // inliers whose colours were compared
  unsigned colour_agree = 0;       // of those, within the angle
  // The texture correlation (measure_pose; -2 = not measured): the Pearson correlation of the
  // observed and albedo ln-luminance (linear Rec. 709 luminance + 1e-3) over the compared pixels,
  // each minus its local mean (texture_window), the largest over shifts of up to texture_shift
  // px: whether the texture's pattern sits where the image shows it (shading scales the
  // observation, which the logarithm makes an offset and the local mean removes).
  double texture_r = -2;
  double texture_albedo_std = 0;   // of the albedo's local-mean-removed ln-luminance: has it a pattern?
  glm::ivec4 bbox{0, 0, 0, 0};     // footprint's pixel rectangle: xmin, ymin, xmax, ymax (exclusive); 0s if empty
  std::vector<uint32_t> inlier_pixels;  // indices into the image (only when asked for)
  // inliers / (inliers + violations): how much of what is seen of the footprint the scene confirms.
  double support() const;
  // colour_agree / colour_pixels when at least min_pixels were compared, else -1 (not measured).
  double colour_agreement(unsigned min_pixels) const;
  // texture_r when at least min_pixels were compared and the albedo's pattern varies over them
  // (texture_albedo_std >= min_texture_std), else -2 (not measured).
  double texture_correlation(unsigned min_pixels, double min_texture_std) const;
};

// True when the model has a hue to compare (texture, vertex colours or a non-grey factor).
bool has_colours(const Mesh& mesh);

// Throws sand::Error if frame.depth is null.
PoseEvidence measure_pose(const ObservedFrame& frame, const Mesh& mesh, const glm::mat4& T_cam_obj,
                          const EvidenceParams& params, bool keep_inlier_pixels = false);

// The colour check's per-pixel test: the angle (degrees) between two linear RGB vectors; 0 when
// both are zero, 90 when exactly one is.
double colour_angle_deg(const glm::vec3& a, const glm::vec3& b);

}  // namespace sand
