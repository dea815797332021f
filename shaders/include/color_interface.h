// Host/device interface of the colour renderer (engine/src/color_renderer.cpp,
// shaders/render_color.vert, shaders/render_color.frag), included by GLSL and by C++.
// Written once here; C++ checks sizes and offsets with static_assert. No vec3 members.
#ifndef SAND_COLOR_INTERFACE_H
#define SAND_COLOR_INTERFACE_H

#ifdef __cplusplus
#include <cstdint>
#include <glm/glm.hpp>
namespace sand::gpu {
using mat4 = glm::mat4;
using vec4 = glm::vec4;
using uvec4 = glm::uvec4;
#endif

#define SAND_COLOR_SET 0
#define SAND_COLOR_BINDING_LIGHTS 0   // ColorLights, uniform buffer (std140)
#define SAND_COLOR_BINDING_TEXTURE 1  // the mesh's base-colour texture (R8G8B8A8_SRGB), or white
#define SAND_COLOR_MAX_LIGHTS 4

// Vertex attribute locations (one interleaved buffer per mesh).
#define SAND_COLOR_ATTR_POSITION 0  // vec3, metres, model frame
#define SAND_COLOR_ATTR_NORMAL 1    // vec3, model frame (a face normal where the mesh has none)
#define SAND_COLOR_ATTR_COLOR 2     // vec4, linear (white where the mesh has none)
#define SAND_COLOR_ATTR_UV 3        // vec2, glTF convention

// Colour attachments of the render pass.
#define SAND_COLOR_OUT_RADIANCE 0  // R32G32B32A32_SFLOAT: linear radiance, quantised on the host
#define SAND_COLOR_OUT_DEPTH 1     // R32_SFLOAT: camera-frame z, metres (0 = empty)
#define SAND_COLOR_OUT_LABEL 2     // R16_UINT: 1 + object index (0 = empty)

// Lights in the camera frame. std140: arrays of vec4 have a 16-byte stride.
struct ColorLights {
  vec4 ambient;                         // linear RGB, w unused
  vec4 vector[SAND_COLOR_MAX_LIGHTS];   // xyz: direction of travel (w = 0) or position (w = 1)
  vec4 color[SAND_COLOR_MAX_LIGHTS];    // linear RGB, w unused
  uvec4 count;                          // x: number of lights
};

// One draw (one scene object). 128 bytes, the guaranteed minimum push-constant size.
struct ColorPush {
  mat4 T_cam_obj;   // object -> camera (OpenCV camera: x right, y down, z forward), metres
  vec4 camera;      // fx, fy, cx, cy (pixels; pixel centres at integers)
  vec4 fb;          // framebuffer width, height (pixels), z_near, z_far (metres)
  vec4 base_color;  // base-colour factor, rgb (a unused)
  uvec4 object;     // x: label (1 + object index), yzw unused
};

#ifdef __cplusplus
}  // namespace sand::gpu
#endif
#endif
