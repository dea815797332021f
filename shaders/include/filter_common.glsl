// GLSL helpers shared by the filter's compute shaders: the descriptor set, push constants,
// quaternions and windows. Semantics documented in sand/include/sand/filter_reference.hpp.
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#include "render_interface.h"
#include "filter_interface.h"

layout(push_constant) uniform Push { FilterPush pc; };

layout(std430, set = 0, binding = SAND_FB_PARTICLES_IN) buffer ParticlesIn { Particle particles[]; };
layout(std430, set = 0, binding = SAND_FB_PARTICLES_OUT) buffer ParticlesOut { Particle children[]; };
layout(std430, set = 0, binding = SAND_FB_BOXES) readonly buffer Boxes { BoxData boxes[]; };
layout(std430, set = 0, binding = SAND_FB_OBJECTS) readonly buffer Objects { ObjectData objects[]; };
layout(std430, set = 0, binding = SAND_FB_INSTANCES) buffer Instances { InstanceData instances[]; };
layout(std430, set = 0, binding = SAND_FB_WINDOWS) buffer Windows { vec4 windows[]; };
layout(std430, set = 0, binding = SAND_FB_SCORES) buffer Scores { TileScore scores[]; };
layout(std430, set = 0, binding = SAND_FB_REDUCTIONS) buffer Reductions { ObjectReduction reductions[]; };
layout(std430, set = 0, binding = SAND_FB_CUMSUM) buffer Cumsum { uint64_t cumsum[]; };
layout(std430, set = 0, binding = SAND_FB_DEPTH) readonly buffer Depth { float observed[]; };
layout(set = 0, binding = SAND_FB_ATLAS) uniform sampler2D depth_atlas;
layout(std430, set = 0, binding = SAND_FB_ANCESTORS) buffer Ancestors { uint ancestors[]; };
layout(std430, set = 0, binding = SAND_FB_TILES) buffer Tiles { float tile_depth[]; };
layout(set = 0, binding = SAND_FB_ID_ATLAS) uniform usampler2D id_atlas;
layout(std430, set = 0, binding = SAND_FB_TILE_IDS) buffer TileIds { uint tile_ids[]; };
layout(std430, set = 0, binding = SAND_FB_COLOUR) readonly buffer Colour { vec4 observed_colour[]; };
layout(std430, set = 0, binding = SAND_FB_ALBEDO) readonly buffer Albedo { vec4 albedo[]; };
layout(std430, set = 0, binding = SAND_FB_MESHES) readonly buffer Meshes { uvec4 meshes[]; };
layout(std430, set = 0, binding = SAND_FB_CLAIMS) readonly buffer Claims { uint claims[]; };

// Rotation matrix of a unit quaternion (x, y, z, w).
mat3 quat_to_mat3(vec4 q) {
  float x = q.x, y = q.y, z = q.z, w = q.w;
  return mat3(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + z * w), 2.0 * (x * z - y * w),
              2.0 * (x * y - z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + x * w),
              2.0 * (x * z + y * w), 2.0 * (y * z - x * w), 1.0 - 2.0 * (x * x + y * y));
}

// Hamilton product a * b of quaternions stored (x, y, z, w).
vec4 quat_mul(vec4 a, vec4 b) {
  return vec4(a.w * b.xyz + b.w * a.xyz + cross(a.xyz, b.xyz), a.w * b.w - dot(a.xyz, b.xyz));
}

// exp of a rotation vector (axis * angle, radians) as a unit quaternion.
vec4 quat_exp(vec3 omega) {
  float angle = length(omega);
  if (angle < 1e-12) return vec4(0.5 * omega, 1.0);
  return vec4(sin(0.5 * angle) / angle * omega, cos(0.5 * angle));
}
