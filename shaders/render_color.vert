#version 460
// Colour pass, vertex stage: one scene object at its pose through the full image's pinhole
// camera, with the same clip-space mapping as render_depth.vert (pixel centres at integers,
// standard perspective depth in [0, 1] so near/far clipping is the rasterizer's z clipping).
// Hands the fragment stage camera-frame position and normal, linear colour and uv.
#extension GL_GOOGLE_include_directive : require
#include "color_interface.h"

layout(location = SAND_COLOR_ATTR_POSITION) in vec3 in_position;
layout(location = SAND_COLOR_ATTR_NORMAL) in vec3 in_normal;
layout(location = SAND_COLOR_ATTR_COLOR) in vec4 in_color;
layout(location = SAND_COLOR_ATTR_UV) in vec2 in_uv;

layout(location = 0) out vec3 v_position;  // camera frame, metres
layout(location = 1) out vec3 v_normal;    // camera frame, not normalised
layout(location = 2) out vec4 v_color;
layout(location = 3) out vec2 v_uv;

layout(push_constant) uniform Push { ColorPush pc; };

void main() {
  vec3 p = (pc.T_cam_obj * vec4(in_position, 1.0)).xyz;
  v_position = p;
  v_normal = mat3(pc.T_cam_obj) * in_normal;  // rigid poses: the linear part is the rotation
  v_color = in_color;
  v_uv = in_uv;
  // Framebuffer coordinates times z: image point (u, v) lands at framebuffer (u + 0.5, v + 0.5).
  float xz = pc.camera.x * p.x + (pc.camera.z + 0.5) * p.z;
  float yz = pc.camera.y * p.y + (pc.camera.w + 0.5) * p.z;
  float W = pc.fb.x, H = pc.fb.y, n = pc.fb.z, f = pc.fb.w;
  gl_Position = vec4(2.0 * xz / W - p.z, 2.0 * yz / H - p.z, f / (f - n) * (p.z - n), p.z);
}
