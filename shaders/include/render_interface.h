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

// The compute back end (raster_tiles.comp), its own descriptor set 0.
#define SAND_RASTER_INSTANCES 0    // InstanceData[]: tile.y is the tile's index, tile.w = 1 skips the instance
#define SAND_RASTER_CORNERS 1      // uniform buffer (dynamic offset: the mesh's first corner): vec4 per corner,
                                   // 3 per triangle, xyz model frame (metres), w unused
#define SAND_RASTER_TILES 2        // float[] per tile T*T: camera-frame depth (metres), 0 = empty
#define SAND_RASTER_IDS 3          // uint[] per tile T*T: 1 + triangle index in its mesh, 0 = empty
#define SAND_RASTER_MAX_CORNERS 4096  // 64 KiB of vec4, Vulkan's guaranteed uniform buffer range: 1365 triangles
#define SAND_RASTER_SUBPIXEL_BITS 8  // corners snap to 1/256 of a sample, as Vulkan's subPixelPrecisionBits

// One hypothesis as the vertex shader sees it.
struct InstanceData {
  mat4 T_cam_obj;  // object -> camera (OpenCV camera: x right, y down, z forward), metres
  vec4 camera;     // fx, fy, cx, cy in the tile's pixel grid (crop intrinsics)
  uvec4 tile;      // tile column, tile row (graphics atlas cell; the compute back end has one column),
                   // unused, w = 1: the compute back end skips the instance (its tile keeps its contents)
};

struct RenderPush {
  vec4 fb;        // framebuffer width, height (pixels), z_near, z_far (metres)
  uvec4 grid;     // tile size T, tile columns, tile rows, tile count
                  // (compute back end, per draw: triangle count | cull back faces << 31, write ids (1/0),
                  //  first instance, instance count)
};

#ifdef __cplusplus
}  // namespace sand::gpu
#endif
#endif
