#version 460
// Converts the D32 atlas written by render_depth.vert into linear depth per tile (metres,
// 0 = empty), tile-major: out[k * T * T + b * T + a] is sample (a, b) of tile k.
// CPU reference: engine/src/tile_renderer.cpp linearize_reference(), tested in test_tile_renderer.
#extension GL_GOOGLE_include_directive : require
#include "render_interface.h"

layout(constant_id = 0) const uint k_group = 256;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = SAND_BINDING_DEPTH_IN) uniform sampler2D depth_atlas;
layout(std430, set = 0, binding = SAND_BINDING_TILES_OUT) writeonly buffer Tiles { float tiles[]; };

layout(push_constant) uniform Push { RenderPush pc; };

void main() {
  uint T = pc.grid.x;
  uint tile = gl_WorkGroupID.y;
  uint i = gl_GlobalInvocationID.x;
  if (i >= T * T || tile >= pc.grid.w) return;
  uvec2 cell = uvec2(tile % pc.grid.y, tile / pc.grid.y);
  ivec2 px = ivec2(cell * T + uvec2(i % T, i / T));
  float d = texelFetch(depth_atlas, px, 0).r;
  float n = pc.fb.z, f = pc.fb.w;
  tiles[tile * T * T + i] = d >= 1.0 ? 0.0 : n * f / (f - d * (f - n));
}
