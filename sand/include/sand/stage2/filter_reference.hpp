#pragma once
// CPU reference of one whole filter iteration, mirroring the shaders step by step (windows and
// instances, tile scores, per-object reduction, systematic resampling, perturbation), and the
// full-resolution definition of the weight. Plain scalar code, no tricks: the ground truth the
// GPU filter is tested against (tests/test_filter_*.cpp).
//
// Exact semantics, shared with shaders/{make_instances,score_tiles,reduce_weights,resample_perturb}.comp
// (all arithmetic in float unless stated):
//
// Window of particle k (make_instances.comp): pose T from the particle (rotation matrix of the
// quaternion as filter_common.glsl quat_to_mat3, not renormalised). Box as a range: lo = (xmin -
// 0.5, ymin - 0.5), hi = (xmax - 0.5, ymax - 0.5). Footprint: the bounding sphere of its object
// (ObjectData.sphere, centre c = R centre + t, radius r) bounded as in engine footprint.hpp
// sphere_window with margin 0 (u_lo = fx lower_ratio(c.x, c.z, r) + cx, u_hi = fx
// upper_ratio(...) + cx, the same in v), taken only if c.z - r >= z_near; otherwise the box
// alone. Window = bounding rectangle of both (lo = min, hi = max per axis), then made square
// about its centre: side = max(w, h), u0 = lo_u + 0.5 (w - side), v0 = lo_v + 0.5 (h - side).
// Crop camera as camera.hpp crop_camera. Tile of particle k = atlas cell (k % columns,
// k / columns). A window that is not > 0 in both sizes (an empty box and no footprint in front
// of the camera) renders nothing: its tile is all 0.
//
// Score of tile k (score_tiles.comp), for each sample (a, b) of the T x T tile:
//   u = u0 + (a + 0.5) w / T,  v = v0 + (b + 0.5) h / T;  pixel p = (floor(u + 0.5), floor(v + 0.5))
//   r = rendered depth of the sample (metres, 0 = empty; the same values tile() returns)
//   D = observed depth at p, 0 outside the image
//   in_box = xmin <= p.x < xmax and ymin <= p.y < ymax (p as float against the box's rect)
//   x = (p.x - cx) / fx, y = (p.y - cy) / fy;  inlier = r > 0 and D > 0 and
//       (r - D)^2 (x^2 + y^2 + 1) < epsilon^2   (the two back-projected points closer than epsilon;
//       evaluated in this order without fused multiply-add: GLSL `precise`)
//   n_r += r > 0;  n_b += in_box and D > 0;  n_in += inlier;  n_in_box += inlier and in_box
//   compared = r > 0 and D > 0;  near = the inlier test above;  foreign = claims[p] is neither 0 nor
//       1 + an object of the particle's group (explaining away: another object's estimate is there;
//       objects are grouped in runs of M = max(params.modes, 1), one query's populations in
//       ParticleFilter::estimate: claim c is foreign when (c - 1) / M != object / M);
//       inlier = near and not foreign;  n_occ += compared and ((not near and r - D > 0: the observed
//       surface is in front) or (near and foreign));  n_viol += compared and not near and r - D < 0
//       (the sensor saw beyond the hypothesis's surface: a free-space violation); D = 0 counts in neither.
//   Colour, only where the frame has colour (FilterFrame::colour / Observation::colour) and on
//   inliers: id = the sample's triangle id (1 + index in its LOD, 0 = none; the GPU's id atlas),
//   m = albedo[mesh][id - 1], o = colour[p]; compared when o.w > 0 and m.w > 0 (n_col += 1);
//   agree (n_agree += 1) when dot(o, m) |dot(o, m)| >= cos_min |cos_min| |o|^2 |m|^2, i.e. the angle
//   between the two RGB vectors is at most the colour angle (float, in this order, no FMA).
//   W = alpha * (n_b ? n_in_box / n_b : 0) + beta * (n_r ? n_in / n_r : 0) + gamma * c   (--weight paper)
//   W = gpu::sand_weight(...) of filter_interface.h                                        (--weight sand)
// Samples outside the image count in n_r when rendered (a hypothesis that leaves the image is
// not confirmed there), never in n_b or the inlier counts.
// Only particles of active objects are scored on the GPU; frozen objects keep their last windows,
// scores and reductions. The reference functions below compute every particle and object they
// are given (a pure function of their inputs); tests compare the active ones.
//
// Reduction per object (reduce_weights.comp): sum and mean of W (mean = sum / N; the reference
// sums in index order, the GPU by a tree, so sums agree to float rounding), max W and argmax (the
// smallest index among equal maxima; an object with no particles has max -1 and argmax
// 0xFFFFFFFF), and the inclusive prefix sum over the object's particles of the fixed-point
// weights q_i = uint64(sharpened_weight(W_i, sharpness) * SAND_WEIGHT_ONE) (filter_interface.h:
// max(W, 0)^s by repeated float multiplication; uint64, exact); best.yz = the total S.
//
// Resampling of object o with N particles from `first` (resample_perturb.comp), iteration k:
//   S = total of q over the object. If S == 0 or the object is frozen, child j's ancestor is j.
//   Otherwise U = philox4x32_10((o, k, 0, 1), (seed lo, seed hi)).x,  r = floor(U S / 2^32)
//   computed exactly as U (S >> 32) + ((U (S & 0xFFFFFFFF)) >> 32) (uint64; the plain
//   (U * S) >> 32 wraps for S >= 2^32, i.e. from a total weight of 256, and would bias the offset),
//   t_j = (j * S + r) / N (uint64), ancestor(j) = the smallest i with cumsum_i > t_j.
//   Child j's count of copies of i is then floor or ceil of N q_i / S.
// Perturbation of child j (global index g = first + j) of an active object: parent P =
// particles[first + ancestor(j)]; R1 = philox((o, k, j, 0), key), R2 = philox((o, k, j, 2), key);
// uniforms u_i = philox_unit of (R1.x, R1.y, R1.z, R1.w, R2.x, R2.y); Box-Muller
//   n_{2m} = sqrt(-2 ln(1 - u_{2m})) cos(2 pi u_{2m+1}), n_{2m+1} = ... sin(...), m = 0, 1, 2
//   t' = t + sigma_t (n0, n1, n2);  omega = sigma_r (n3, n4, n5);  q' = normalize(exp(omega) * q)
// with sigma_t = float(params.noise.sigma_t(k)), sigma_r = float(params.noise.sigma_r(k)) (what the
// host writes into ObjectData.noise before the dispatch); exp(omega) = (sin(a/2) / a * omega,
// cos(a/2)) with a = |omega|, or (omega / 2, 1) for a < 1e-12; Hamilton product (rotation about
// the object origin, in the camera frame). The child is a copy of its parent (box, object,
// translation.w, meta.w) with that pose and meta.z = first + ancestor(j). Frozen objects'
// particles are copied unchanged (meta.z included).
#include <span>
#include <vector>

#include "sand/stage2/filter.hpp"

namespace sand::reference {

struct FilterFrame {
  Observation obs;
  FilterParams params;
  std::span<const gpu::BoxData> boxes;
  std::span<const gpu::ObjectData> objects;
  std::span<const Mesh> lods;  // indexed by ObjectData.range.w
  uint32_t atlas_columns = 1;
  std::span<const glm::vec4> colour{};                 // observed colour per pixel (observed_colour()); empty: none
  std::span<const std::vector<glm::vec4>> albedo{};    // per LOD: per-triangle albedo (triangle_albedo()); empty: none
  std::span<const uint32_t> claims{};                  // per pixel: 0 or 1 + the claiming object (ParticleFilter::claims()); empty: none
};

std::vector<glm::vec4> windows(const FilterFrame& f, std::span<const gpu::Particle> particles);

// Counts and weights on given tiles (tile_depth[k] = T*T floats of particle k, tile_ids[k] its
// triangle ids or no id tiles at all: then no colour is compared), e.g. the GPU's.
std::vector<gpu::TileScore> scores(const FilterFrame& f, std::span<const gpu::Particle> particles,
                                   std::span<const glm::vec4> windows,
                                   const std::vector<std::vector<float>>& tile_depth,
                                   const std::vector<std::vector<uint32_t>>& tile_ids = {});

// Each particle's tile rendered with the CPU rasterizer (cpu_render_tile), and its triangle ids
// into *tile_ids when given.
std::vector<std::vector<float>> render_tiles(const FilterFrame& f, std::span<const gpu::Particle> particles,
                                             std::span<const glm::vec4> windows,
                                             std::vector<std::vector<uint32_t>>* tile_ids = nullptr);

struct Reduction {
  std::vector<gpu::ObjectReduction> objects;
  std::vector<uint64_t> cumsum;  // per particle
};
Reduction reduce(const FilterFrame& f, std::span<const gpu::TileScore> scores, uint32_t iteration = 0);

struct Resampled {
  std::vector<gpu::Particle> children;
  std::vector<uint32_t> ancestors;  // global parent index per child
};
Resampled resample(const FilterFrame& f, std::span<const gpu::Particle> particles, const Reduction& red,
                   uint32_t iteration);

// The definitions of SPEC section 3 at full resolution: the particle's mesh rendered over the
// whole image (cpu_render_image), the counting rules above at every pixel centre, N_b over the
// box's pixels. Only image pixels count, so for a footprint that leaves the image N_r is smaller
// than the tiled n_r (which counts rendered samples beyond the border) and the weights differ.
gpu::TileScore full_resolution_score(const FilterFrame& f, const gpu::Particle& particle);

}  // namespace sand::reference
