#version 460
// One workgroup per tile: linear depth from the D32 atlas, inliers against the observed depth,
// the four counts and the weight W of SPEC section 3. Shared-memory reduction, one write per
// workgroup (a tile is one workgroup, so no atomics are needed). See filter_reference.hpp.
#extension GL_GOOGLE_include_directive : require
#include "filter_common.glsl"

layout(constant_id = 0) const uint k_group = 256;
layout(local_size_x_id = 0) in;

shared uvec4 partial[k_group];

void main() {
  uint k = gl_WorkGroupID.x;
  if (k >= pc.image.w) return;
  Particle p = particles[k];
  if (objects[p.meta.y].range.z == 0u) return;  // uniform per workgroup: frozen objects keep scores
  BoxData box = boxes[p.meta.x];
  vec4 win = windows[k];
  uint T = pc.image.z;
  int W = int(pc.image.x), H = int(pc.image.y);
  float n = pc.render.z, f = pc.render.w;
  float eps2 = pc.weights.w * pc.weights.w;
  ivec2 origin = ivec2(uvec2(k % pc.rng.w, k / pc.rng.w) * T);
  uvec4 counts = uvec4(0);  // n_b, n_r, n_in_box, n_in
  for (uint i = gl_LocalInvocationID.x; i < T * T; i += k_group) {
    uint a = i % T, b = i / T;
    float d = texelFetch(depth_atlas, origin + ivec2(a, b), 0).r;
    float r = d >= 1.0 ? 0.0 : n * f / (f - d * (f - n));
    tile_depth[k * T * T + i] = r;
    float u = win.x + (float(a) + 0.5) * win.z / float(T);
    float v = win.y + (float(b) + 0.5) * win.w / float(T);
    int px = int(floor(u + 0.5)), py = int(floor(v + 0.5));
    bool inside_image = px >= 0 && py >= 0 && px < W && py < H;
    float D = inside_image ? observed[py * W + px] : 0.0;
    bool in_box = float(px) >= box.rect.x && float(px) < box.rect.z && float(py) >= box.rect.y && float(py) < box.rect.w;
    precise float x = (float(px) - pc.camera.z) / pc.camera.x;
    precise float y = (float(py) - pc.camera.w) / pc.camera.y;
    precise float diff = r - D;
    precise float dist2 = diff * diff * (x * x + y * y + 1.0);
    bool inlier = r > 0.0 && D > 0.0 && dist2 < eps2;
    counts += uvec4(in_box && D > 0.0 ? 1u : 0u, r > 0.0 ? 1u : 0u, inlier && in_box ? 1u : 0u, inlier ? 1u : 0u);
  }
  partial[gl_LocalInvocationID.x] = counts;
  barrier();
  for (uint s = k_group / 2u; s > 0u; s >>= 1u) {
    if (gl_LocalInvocationID.x < s) partial[gl_LocalInvocationID.x] += partial[gl_LocalInvocationID.x + s];
    barrier();
  }
  if (gl_LocalInvocationID.x == 0u) {
    uvec4 c = partial[0];
    precise float w_box = c.x > 0u ? float(c.z) / float(c.x) : 0.0;
    precise float w_hyp = c.y > 0u ? float(c.w) / float(c.y) : 0.0;
    precise float weight = pc.weights.x * w_box + pc.weights.y * w_hyp + pc.weights.z * box.info.x;
    TileScore s;
    s.n_b = c.x;
    s.n_r = c.y;
    s.n_in_box = c.z;
    s.n_in = c.w;
    s.weight = vec4(weight, 0.0, 0.0, 0.0);
    scores[k] = s;
  }
}
