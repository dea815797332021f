// Host/device interface of the particle filter (stage 2), included by GLSL and C++.
// Sizes and offsets are checked with static_assert in sand/src/particle_filter.cpp. std430, no vec3.
#ifndef SAND_FILTER_INTERFACE_H
#define SAND_FILTER_INTERFACE_H

#ifdef __cplusplus
#include <algorithm>
#include <cstdint>
#include <glm/glm.hpp>
namespace sand::gpu {
using std::max;
using vec4 = glm::vec4;
using uvec4 = glm::uvec4;
using uint = uint32_t;
#endif

// Bindings of the filter's descriptor set (one set shared by all filter shaders).
#define SAND_FB_PARTICLES_IN 0    // Particle[], the current generation
#define SAND_FB_PARTICLES_OUT 1   // Particle[], written by resample_perturb.comp
#define SAND_FB_BOXES 2           // BoxData[]
#define SAND_FB_OBJECTS 3         // ObjectData[]
#define SAND_FB_INSTANCES 4       // InstanceData[] (render_interface.h), written by make_instances.comp
#define SAND_FB_WINDOWS 5         // vec4[] per particle: window u0, v0, w, h (pixels)
#define SAND_FB_SCORES 6          // TileScore[] per particle
#define SAND_FB_REDUCTIONS 7      // ObjectReduction[] per object
#define SAND_FB_CUMSUM 8          // uint64 per particle: inclusive prefix sum of fixed-point weights per object
#define SAND_FB_DEPTH 9           // float[] observed depth, metres, 0 = invalid, row-major W x H
#define SAND_FB_ATLAS 10          // sampler2D, the D32 atlas of the tile renderer
#define SAND_FB_ANCESTORS 11      // uint[] per child: index of its parent (global particle index)
#define SAND_FB_TILES 12          // float[] per particle T*T: rendered depth (metres), written by score_tiles.comp
#define SAND_FB_ID_ATLAS 13       // usampler2D, the R32_UINT atlas of triangle ids (1 + triangle index, 0 = empty)
#define SAND_FB_TILE_IDS 14       // uint[] per particle T*T: the tile's triangle ids, written by score_tiles.comp
#define SAND_FB_COLOUR 15         // vec4[] observed colour per pixel (row-major W x H): xyz linear RGB after the
                                  // frame's grey-world balance, w = 1 where usable (see filter_reference.hpp)
#define SAND_FB_ALBEDO 16         // vec4[] per triangle of every LOD: xyz linear albedo, w = 1 where comparable
#define SAND_FB_MESHES 17         // uvec4[] per mesh: x first triangle in SAND_FB_ALBEDO, yzw unused
#define SAND_FB_CLAIMS 18         // uint[] per pixel (row-major W x H): 0, or 1 + the object slot whose estimate
                                  // explains the pixel (explaining away, FilterParams::explain_away)

// Fixed-point scale of (sharpened) weights for resampling: integer prefix sums are exact and independent of
// summation order, so the GPU and the CPU reference pick identical ancestors.
#define SAND_WEIGHT_ONE 16777216.0

// One particle: pose T_cam_obj as a unit quaternion (x, y, z, w) and a translation (metres).
struct Particle {
  vec4 rotation;     // quaternion x, y, z, w (Hamilton), object -> camera
  vec4 translation;  // x, y, z (metres), w unused
  uvec4 meta;        // x: box index (global), y: object slot, z: parent index of the last resample, w: unused
};

struct BoxData {
  vec4 rect;  // xmin, ymin, xmax, ymax in image coordinates (pixel centres at integers); a pixel
              // (i, j) is inside when xmin <= i < xmax and ymin <= j < ymax
  vec4 info;  // x: confidence c, y: object slot (as float), zw unused
};

struct ObjectData {
  vec4 sphere;   // bounding sphere of the model: centre xyz (model frame, metres), radius
  uvec4 range;   // x: first particle, y: particle count, z: active (1) or frozen (0), w: mesh index
  vec4 noise;    // x: sigma_t (metres), y: sigma_r (radians), zw unused
};

struct TileScore {
  uint n_b;       // valid observed samples inside the particle's box
  uint n_r;       // rendered samples (the whole tile, i.e. the footprint)
  uint n_in_box;  // inliers inside the box
  uint n_in;      // inliers anywhere in the tile
  uint n_occ;     // rendered samples whose observed surface lies more than epsilon in front (occluded)
  uint n_viol;    // rendered samples whose observed surface lies more than epsilon behind (free-space violation)
  uint n_col;     // inliers whose colours were compared
  uint n_agree;   // of those, the ones whose colours agree
  vec4 weight;    // x: W (paper eq. 9 or the sand weight, FilterPush.extra.y); yzw unused
};

struct ObjectReduction {
  vec4 stats;   // x: sum of W, y: max W, z: mean W, w: unused
  uvec4 best;   // x: argmax (global particle index), y: fixed-point total low word, z: high word, w: unused
};

struct FilterPush {
  vec4 camera;   // fx, fy, cx, cy of the full image (pixels)
  vec4 weights;  // alpha, beta, gamma, epsilon (metres)
  uvec4 image;   // width, height, tile size T, total particle count
  uvec4 rng;     // seed low, seed high, iteration, atlas columns
  vec4 render;   // atlas width, atlas height (pixels), z_near, z_far (metres)
  uvec4 extra;   // x: resampling sharpness s (integer), y: weight (SAND_WEIGHT_PAPER / SAND_WEIGHT_SAND),
                 // z: colour compared (1) or not (0), w: modes M (>= 1): objects are grouped in runs of M
                 // (one query's populations, ParticleFilter::estimate), whose claims are their own
  vec4 sand;     // the sand weight: x lambda (violation), y rho (occlusion), z kappa (colour), w cos of the colour angle
};

#ifdef __cplusplus
#define SAND_PRECISE
#else
#define SAND_PRECISE precise
#endif

#define SAND_WEIGHT_PAPER 0u
#define SAND_WEIGHT_SAND 1u

// The sand weight (SPEC 3b) from the counts, the same expression on the GPU and the CPU:
//   unseen  = n_r - n_in - n_viol - n_occ   (rendered samples without observed depth, or outside the image)
//   visible = n_in + lambda n_viol + rho (n_occ + unseen)
//   W = alpha n_in_box / max(n_b, n_in + n_viol) + beta n_in / visible
//       + kappa (n_agree + (n_in - n_col) / 2) / visible + gamma c
// (a ratio with a zero denominator is 0). Inliers whose colours could not be compared count half.
// A sample the sensor did not see (hidden behind something, or without depth) is evidence neither
// way, but counts rho in the denominator, so that a pose with hardly anything observed (off the
// image, over a hole) cannot score as fully confirmed by its few inliers.
// The box term is the paper's (how much of the box the pose explains) unless the pose shows more
// samples than the box holds: then it is how much of the pose the box explains, so that a pose
// which covers a small box (a detector's box on part of another object) does not score it whole.
#ifdef __cplusplus
inline float sand_weight(uint n_b, uint n_r, uint n_in_box, uint n_in, uint n_occ, uint n_viol, uint n_col, uint n_agree,
                         vec4 w, vec4 s, float c) {
#else
float sand_weight(uint n_b, uint n_r, uint n_in_box, uint n_in, uint n_occ, uint n_viol, uint n_col, uint n_agree,
                  vec4 w, vec4 s, float c) {
#endif
  uint box_den = max(n_b, n_in + n_viol);
  uint unseen = n_r - n_in - n_viol - n_occ;
  SAND_PRECISE float w_box = box_den > 0u ? float(n_in_box) / float(box_den) : 0.0f;
  SAND_PRECISE float visible = float(n_in) + s.x * float(n_viol) + s.y * float(n_occ + unseen);
  SAND_PRECISE float w_fit = visible > 0.0f ? float(n_in) / visible : 0.0f;
  SAND_PRECISE float w_col = visible > 0.0f ? (float(n_agree) + 0.5f * float(n_in - n_col)) / visible : 0.0f;
  SAND_PRECISE float total = w.x * w_box + w.y * w_fit + s.z * w_col + w.z * c;
  return total;
}

// The resampling weight W^s for an integer s >= 1, by repeated multiplication in float (the
// same rounding on every device and on the CPU), then in fixed point.
#ifdef __cplusplus
inline float sharpened_weight(float w, uint s) {
#else
float sharpened_weight(float w, uint s) {
#endif
  float v = w > 0.0f ? w : 0.0f;
  float r = v;
  for (uint i = 1u; i < s; ++i) r = r * v;
  return r;
}

#ifdef __cplusplus
}  // namespace sand::gpu
#endif
#endif
