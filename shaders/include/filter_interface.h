// Host/device interface of the particle filter (stage 2), included by GLSL and C++.
// Sizes and offsets are checked with static_assert in sand/src/particle_filter.cpp. std430, no vec3.
#ifndef SAND_FILTER_INTERFACE_H
#define SAND_FILTER_INTERFACE_H

#ifdef __cplusplus
#include <cstdint>
#include <glm/glm.hpp>
namespace sand::gpu {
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
  vec4 weight;    // x: W = alpha n_in_box / n_b + beta n_in / n_r + gamma c; yzw unused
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
  uvec4 extra;   // x: resampling sharpness s (integer), yzw unused
};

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
