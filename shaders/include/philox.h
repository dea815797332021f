// Philox4x32-10 (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011), the
// counter-based generator of the particle filter, written once for GLSL and C++ so the CPU
// reference reproduces the GPU's integers bit for bit. Key: (seed lo, seed hi); counter:
// (object, iteration, particle, stream).
#ifndef SAND_PHILOX_H
#define SAND_PHILOX_H

#ifdef __cplusplus
#include <cstdint>
#include <glm/glm.hpp>
namespace sand::gpu {
inline void philox_mulhilo(uint32_t a, uint32_t b, uint32_t& hi, uint32_t& lo) {
  const uint64_t p = static_cast<uint64_t>(a) * b;
  hi = static_cast<uint32_t>(p >> 32);
  lo = static_cast<uint32_t>(p);
}
#define SAND_UVEC4 glm::uvec4
#define SAND_UVEC2 glm::uvec2
#define SAND_INLINE inline
#define SAND_U32 uint32_t
#else
void philox_mulhilo(uint a, uint b, out uint hi, out uint lo) { umulExtended(a, b, hi, lo); }
#define SAND_UVEC4 uvec4
#define SAND_UVEC2 uvec2
#define SAND_INLINE
#define SAND_U32 uint
#endif

SAND_INLINE SAND_UVEC4 philox4x32_10(SAND_UVEC4 ctr, SAND_UVEC2 key) {
  for (int i_round = 0; i_round < 10; ++i_round) {
    SAND_U32 hi0, lo0, hi1, lo1;
    philox_mulhilo(0xD2511F53u, ctr.x, hi0, lo0);
    philox_mulhilo(0xCD9E8D57u, ctr.z, hi1, lo1);
    ctr = SAND_UVEC4(hi1 ^ ctr.y ^ key.x, lo1, hi0 ^ ctr.w ^ key.y, lo0);
    key.x += 0x9E3779B9u;
    key.y += 0xBB67AE85u;
  }
  return ctr;
}

// A uniform float in [0, 1) from the top 24 bits: exact in both languages.
SAND_INLINE float philox_unit(SAND_U32 x) { return float(x >> 8u) * (1.0f / 16777216.0f); }

#ifdef __cplusplus
}  // namespace sand::gpu
#endif
#endif
