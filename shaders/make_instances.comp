#version 460
// Per particle: its pose as a matrix, its window (the box and the projected bounding sphere,
// squared) and the tile renderer's instance (crop camera, atlas cell). See filter_reference.hpp.
#extension GL_GOOGLE_include_directive : require
#include "filter_common.glsl"

layout(constant_id = 0) const uint k_group = 64;
layout(local_size_x_id = 0) in;

float upper_ratio(float x, float z, float r) { float n = x + r; return n / (n >= 0.0 ? z - r : z + r); }
float lower_ratio(float x, float z, float r) { float n = x - r; return n / (n <= 0.0 ? z - r : z + r); }

void main() {
  uint k = gl_GlobalInvocationID.x;
  if (k >= pc.image.w) return;
  Particle p = particles[k];
  ObjectData obj = objects[p.meta.y];
  if (obj.range.z == 0u) return;  // frozen object: not rendered
  mat3 R = quat_to_mat3(p.rotation);
  mat4 T = mat4(vec4(R[0], 0.0), vec4(R[1], 0.0), vec4(R[2], 0.0), vec4(p.translation.xyz, 1.0));

  vec4 rect = boxes[p.meta.x].rect;
  float lo_u = rect.x - 0.5, lo_v = rect.y - 0.5, hi_u = rect.z - 0.5, hi_v = rect.w - 0.5;
  vec3 c = R * obj.sphere.xyz + p.translation.xyz;
  float r = obj.sphere.w;
  if (c.z - r >= pc.render.z) {
    lo_u = min(lo_u, pc.camera.x * lower_ratio(c.x, c.z, r) + pc.camera.z);
    hi_u = max(hi_u, pc.camera.x * upper_ratio(c.x, c.z, r) + pc.camera.z);
    lo_v = min(lo_v, pc.camera.y * lower_ratio(c.y, c.z, r) + pc.camera.w);
    hi_v = max(hi_v, pc.camera.y * upper_ratio(c.y, c.z, r) + pc.camera.w);
  }
  float w = hi_u - lo_u, h = hi_v - lo_v;
  float side = max(w, h);
  vec4 win = vec4(lo_u + 0.5 * (w - side), lo_v + 0.5 * (h - side), side, side);
  windows[k] = win;

  float T_ = float(pc.image.z);
  InstanceData inst;
  inst.T_cam_obj = T;
  inst.camera = vec4(pc.camera.x * T_ / win.z, pc.camera.y * T_ / win.w,
                     (pc.camera.z - win.x) * T_ / win.z - 0.5, (pc.camera.w - win.y) * T_ / win.w - 0.5);
  inst.tile = uvec4(k % pc.rng.w, k / pc.rng.w, 0u, 0u);
  instances[k] = inst;
}
