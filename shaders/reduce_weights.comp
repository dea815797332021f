#version 460
// One workgroup per object: sum, mean, max and argmax of W over its particles, and the inclusive
// prefix sum of the fixed-point weights used by resample_perturb.comp. Each invocation scans a
// contiguous chunk, the chunk totals are scanned in shared memory. k_group: a power of two.
#extension GL_GOOGLE_include_directive : require
#include "filter_common.glsl"

layout(constant_id = 0) const uint k_group = 128;
layout(local_size_x_id = 0) in;

shared float s_sum[k_group];
shared float s_max[k_group];
shared uint s_arg[k_group];
shared uint64_t s_scan[k_group];

uint64_t fixed_weight(float w) {
  precise float v = sharpened_weight(w, pc.extra.x);
  return uint64_t(v * SAND_WEIGHT_ONE);
}

void main() {
  uint o = gl_WorkGroupID.x;
  ObjectData obj = objects[o];
  if (obj.range.z == 0u) return;  // frozen
  uint first = obj.range.x, count = obj.range.y, t = gl_LocalInvocationID.x;
  uint chunk = (count + k_group - 1u) / k_group;
  uint lo = min(count, t * chunk), hi = min(count, lo + chunk);

  float sum = 0.0, best = -1.0;
  uint arg = 0xFFFFFFFFu;
  uint64_t total = 0ul;
  for (uint i = lo; i < hi; ++i) {
    float w = scores[first + i].weight.x;
    sum += w;
    if (w > best) { best = w; arg = first + i; }
    total += fixed_weight(w);
  }
  s_sum[t] = sum;
  s_max[t] = best;
  s_arg[t] = arg;
  s_scan[t] = total;
  barrier();
  // Max with the smallest index among equals; sums by a tree.
  for (uint s = k_group / 2u; s > 0u; s >>= 1u) {
    if (t < s) {
      s_sum[t] += s_sum[t + s];
      float m = s_max[t + s];
      uint a = s_arg[t + s];
      if (m > s_max[t] || (m == s_max[t] && a < s_arg[t])) { s_max[t] = m; s_arg[t] = a; }
    }
    barrier();
  }
  // Inclusive scan of the chunk totals (Hillis-Steele).
  for (uint s = 1u; s < k_group; s <<= 1u) {
    uint64_t add = t >= s ? s_scan[t - s] : 0ul;
    barrier();
    s_scan[t] += add;
    barrier();
  }
  uint64_t running = t > 0u ? s_scan[t - 1u] : 0ul;
  for (uint i = lo; i < hi; ++i) {
    running += fixed_weight(scores[first + i].weight.x);
    cumsum[first + i] = running;
  }
  if (t == 0u) {
    uint64_t all = s_scan[k_group - 1u];
    ObjectReduction r;
    r.stats = vec4(s_sum[0], s_max[0], count > 0u ? s_sum[0] / float(count) : 0.0, 0.0);
    r.best = uvec4(s_arg[0], uint(all & 0xFFFFFFFFul), uint(all >> 32), 0u);
    reductions[o] = r;
  }
}
