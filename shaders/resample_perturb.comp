#version 460
// One invocation per child: systematic resampling of its object's particles on the fixed-point
// prefix sums (uint64, exact), then a 6-DoF Gaussian perturbation from Philox normals. The child
// keeps its parent's box. See filter_reference.hpp for the exact definition.
#extension GL_GOOGLE_include_directive : require
#include "filter_common.glsl"
#include "philox.h"

layout(constant_id = 0) const uint k_group = 64;
layout(local_size_x_id = 0) in;

const float k_two_pi = 6.28318530717958647692;

vec2 box_muller(float u0, float u1) {
  float radius = sqrt(-2.0 * log(1.0 - u0));
  return radius * vec2(cos(k_two_pi * u1), sin(k_two_pi * u1));
}

void main() {
  uint g = gl_GlobalInvocationID.x;
  if (g >= pc.image.w) return;
  uint o = particles[g].meta.y;
  ObjectData obj = objects[o];
  uint first = obj.range.x, count = obj.range.y, j = g - first;
  if (obj.range.z == 0u) {
    children[g] = particles[g];
    ancestors[g] = g;
    return;
  }
  uvec2 key = pc.rng.xy;
  uint iteration = pc.rng.z;
  uint64_t S = cumsum[first + count - 1u];
  uint parent = j;
  if (S > 0ul) {
    uint U = philox4x32_10(uvec4(o, iteration, 0u, 1u), key).x;
    // floor(U * S / 2^32) without overflowing 64 bits (S may exceed 2^32).
    uint64_t r = uint64_t(U) * (S >> 32) + ((uint64_t(U) * (S & 0xFFFFFFFFul)) >> 32);
    uint64_t t = (uint64_t(j) * S + r) / uint64_t(count);
    uint lo = 0u, hi = count - 1u;  // smallest i with cumsum[i] > t
    while (lo < hi) {
      uint mid = (lo + hi) / 2u;
      if (cumsum[first + mid] > t) hi = mid; else lo = mid + 1u;
    }
    parent = lo;
  }
  Particle p = particles[first + parent];
  uvec4 r1 = philox4x32_10(uvec4(o, iteration, j, 0u), key);
  uvec4 r2 = philox4x32_10(uvec4(o, iteration, j, 2u), key);
  vec2 n01 = box_muller(philox_unit(r1.x), philox_unit(r1.y));
  vec2 n23 = box_muller(philox_unit(r1.z), philox_unit(r1.w));
  vec2 n45 = box_muller(philox_unit(r2.x), philox_unit(r2.y));
  float sigma_t = obj.noise.x, sigma_r = obj.noise.y;
  p.translation.xyz += sigma_t * vec3(n01, n23.x);
  p.rotation = normalize(quat_mul(quat_exp(sigma_r * vec3(n23.y, n45)), p.rotation));
  p.meta.z = first + parent;
  children[g] = p;
  ancestors[g] = first + parent;
}
