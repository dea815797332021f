#pragma once
// Periodic value noise for the generator's procedural textures (the table, floor and walls of
// tabletop.cpp, the distractor props of distractors.cpp): internal to sand::synth.
#include <cmath>
#include <cstdint>

#include "sand/synth/random.hpp"

namespace sand::synth {

// Periodic value noise: lattice values hashed from (ix mod period, iy mod period, salt), smooth
// interpolation, so the texture tiles seamlessly under repeat wrapping.
struct Noise {
  uint64_t salt;
  double lattice(int ix, int iy, int period) const {
    ix = ((ix % period) + period) % period;
    iy = ((iy % period) + period) % period;
    const uint64_t h = mix64(salt ^ (static_cast<uint64_t>(ix) << 32) ^ static_cast<uint64_t>(iy) ^ (uint64_t(period) << 48));
    return static_cast<double>(h >> 11) * 0x1.0p-53;
  }
  // s, t in [0, 1); `ps` x `pt` lattice cells across the texture (anisotropic for wood grain).
  double value(double s, double t, int ps, int pt) const {
    const double x = s * ps, y = t * pt;
    const int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y));
    const double fx = x - ix, fy = y - iy;
    const double ux = fx * fx * (3 - 2 * fx), uy = fy * fy * (3 - 2 * fy);
    const auto L = [&](int i, int j) { return lattice2(i, j, ps, pt); };
    return (L(ix, iy) * (1 - ux) + L(ix + 1, iy) * ux) * (1 - uy) + (L(ix, iy + 1) * (1 - ux) + L(ix + 1, iy + 1) * ux) * uy;
  }
  double value(double s, double t, int period) const { return value(s, t, period, period); }
  double lattice2(int ix, int iy, int ps, int pt) const {
    ix = ((ix % ps) + ps) % ps;
    iy = ((iy % pt) + pt) % pt;
    const uint64_t h = mix64(salt ^ (static_cast<uint64_t>(ix) << 32) ^ static_cast<uint64_t>(iy) ^ (uint64_t(ps) << 48) ^ (uint64_t(pt) << 56));
    return static_cast<double>(h >> 11) * 0x1.0p-53;
  }
  double fbm(double s, double t, int period, int octaves) const {
    double sum = 0, amp = 0.5, norm = 0;
    for (int o = 0; o < octaves; ++o, period *= 2, amp *= 0.5) {
      sum += amp * value(s, t, period);
      norm += amp;
    }
    return sum / norm;
  }
};

}  // namespace sand::synth
