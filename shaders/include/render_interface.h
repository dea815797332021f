// Host/device interface of the tiled depth renderer, included by GLSL and by C++.
// Written once here; C++ checks sizes and offsets with static_assert (engine/src/tile_renderer.cpp).
// std430 layout: no vec3 members.
#ifndef SAND_RENDER_INTERFACE_H
#define SAND_RENDER_INTERFACE_H

#ifdef __cplusplus
#include <cstdint>
#include <glm/glm.hpp>
namespace sand::gpu {
using mat4 = glm::mat4;
using vec4 = glm::vec4;
using uvec4 = glm::uvec4;
using uint = uint32_t;
#endif

#define SAND_RENDER_SET 0
#define SAND_BINDING_INSTANCES 0   // InstanceData[], read by render_depth.vert
#define SAND_BINDING_DEPTH_IN 1    // D32 atlas, sampled by linearize_depth.comp
#define SAND_BINDING_TILES_OUT 2   // float[], linear depth per tile, written by linearize_depth.comp

// One hypothesis as the vertex shader sees it.
struct InstanceData {
  mat4 T_cam_obj;  // object -> camera (OpenCV camera: x right, y down, z forward), metres
  vec4 camera;     // fx, fy, cx, cy in the tile's pixel grid (crop intrinsics)
  uvec4 tile;      // tile column, tile row, unused, unused
};

struct RenderPush {
  vec4 fb;        // framebuffer width, height (pixels), z_near, z_far (metres)
  uvec4 grid;     // tile size T, tile columns, tile rows, tile count
};

#ifdef __cplusplus
}  // namespace sand::gpu
#endif
#endif
