#version 460
// One workgroup per tile: linear depth from the D32 atlas and triangle ids from the id atlas, each
// rendered sample classified against the observed frame (inlier, occluded, free-space violation,
// no observed depth; colour agreement on inliers), the counts and the weight W of SPEC section 3
// (the paper's, FilterPush.extra.y = SAND_WEIGHT_PAPER) or 3b (the sand weight). Shared-memory
// reduction, one write per workgroup (a tile is one workgroup, so no atomics are needed). The
// exact rules are in sand/include/sand/filter_reference.hpp.
#extension GL_GOOGLE_include_directive : require
#include "filter_common.glsl"

layout(constant_id = 0) const uint k_group = 256;
layout(local_size_x_id = 0) in;
// 1: also write each sample's depth (metres) and triangle id to the tile buffers, for
// ParticleFilter::tile() / tile_ids() (keep_tiles); 0: nothing reads them, so nothing is written.
layout(constant_id = 1) const uint k_keep_tiles = 0;

shared uvec4 partial[k_group];
shared uvec4 partial2[k_group];

void main() {
  uint k = gl_WorkGroupID.x;
  if (k >= pc.image.w) return;
  Particle p = particles[k];
  ObjectData obj = objects[p.meta.y];
  if (obj.range.z == 0u) return;  // uniform per workgroup: frozen objects keep scores
  BoxData box = boxes[p.meta.x];
  vec4 win = windows[k];
  uint T = pc.image.z;
  int W = int(pc.image.x), H = int(pc.image.y);
  float n = pc.render.z, f = pc.render.w;
  float eps2 = pc.weights.w * pc.weights.w;
  bool colour = pc.extra.z != 0u;
  uint first_triangle = meshes[obj.range.w].x;
  float cos_min = pc.sand.w;
  ivec2 origin = ivec2(uvec2(k % pc.rng.w, k / pc.rng.w) * T);
  uvec4 counts = uvec4(0);   // n_b, n_r, n_in_box, n_in
  uvec4 classes = uvec4(0);  // n_occ, n_viol, n_col, n_agree
  for (uint i = gl_LocalInvocationID.x; i < T * T; i += k_group) {
    uint a = i % T, b = i / T;
    float d = texelFetch(depth_atlas, origin + ivec2(a, b), 0).r;
    uint id = colour ? texelFetch(id_atlas, origin + ivec2(a, b), 0).r : 0u;  // stale without the colour pass
    float r = d >= 1.0 ? 0.0 : n * f / (f - d * (f - n));
    if (r == 0.0) id = 0u;
    if (k_keep_tiles == 1u) {
      tile_depth[k * T * T + i] = r;
      tile_ids[k * T * T + i] = id;
    }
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
    bool compared = r > 0.0 && D > 0.0;
    uint claim = inside_image ? claims[py * W + px] : 0u;
    // another object's estimate explains this pixel (a population of the same query is not another)
    bool foreign = claim != 0u && (claim - 1u) / max(pc.extra.w, 1u) != p.meta.y / max(pc.extra.w, 1u);
    bool near = compared && dist2 < eps2;
    bool inlier = near && !foreign;
    bool occluded = compared && ((!near && diff > 0.0) || (near && foreign));
    bool violation = compared && !near && diff < 0.0;
    bool col = false, agree = false;
    if (colour && inlier && id > 0u) {
      vec4 o = observed_colour[py * W + px];
      vec4 m = albedo[first_triangle + id - 1u];
      col = o.w > 0.0 && m.w > 0.0;
      if (col) {
        precise float dot_om = o.x * m.x + o.y * m.y + o.z * m.z;
        precise float oo = o.x * o.x + o.y * o.y + o.z * o.z;
        precise float mm = m.x * m.x + m.y * m.y + m.z * m.z;
        precise float lhs = dot_om * abs(dot_om);
        precise float rhs = cos_min * abs(cos_min) * oo * mm;
        agree = lhs >= rhs;
      }
    }
    counts += uvec4(in_box && D > 0.0 ? 1u : 0u, r > 0.0 ? 1u : 0u, inlier && in_box ? 1u : 0u, inlier ? 1u : 0u);
    classes += uvec4(occluded ? 1u : 0u, violation ? 1u : 0u, col ? 1u : 0u, agree ? 1u : 0u);
  }
  partial[gl_LocalInvocationID.x] = counts;
  partial2[gl_LocalInvocationID.x] = classes;
  barrier();
  for (uint s = k_group / 2u; s > 0u; s >>= 1u) {
    if (gl_LocalInvocationID.x < s) {
      partial[gl_LocalInvocationID.x] += partial[gl_LocalInvocationID.x + s];
      partial2[gl_LocalInvocationID.x] += partial2[gl_LocalInvocationID.x + s];
    }
    barrier();
  }
  if (gl_LocalInvocationID.x == 0u) {
    uvec4 c = partial[0];
    uvec4 e = partial2[0];
    precise float weight;
    if (pc.extra.y == SAND_WEIGHT_SAND) {
      weight = sand_weight(c.x, c.y, c.z, c.w, e.x, e.y, e.z, e.w, pc.weights, pc.sand, box.info.x);
    } else {
      precise float w_box = c.x > 0u ? float(c.z) / float(c.x) : 0.0;
      precise float w_hyp = c.y > 0u ? float(c.w) / float(c.y) : 0.0;
      weight = pc.weights.x * w_box + pc.weights.y * w_hyp + pc.weights.z * box.info.x;
    }
    TileScore s;
    s.n_b = c.x;
    s.n_r = c.y;
    s.n_in_box = c.z;
    s.n_in = c.w;
    s.n_occ = e.x;
    s.n_viol = e.y;
    s.n_col = e.z;
    s.n_agree = e.w;
    s.weight = vec4(weight, 0.0, 0.0, 0.0);
    scores[k] = s;
  }
}
