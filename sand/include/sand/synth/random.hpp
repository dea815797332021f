#pragma once
// The scene generator's random numbers: portable and reproducible (our own uniform and Gaussian
// draws on std::mt19937_64, whose output sequence the C++ standard fixes), with independent
// streams derived from (seed, scene, view, purpose) so that scene k is the same whatever
// --scenes is, and view j of a scene the same whatever --views is.
#include <cmath>
#include <cstdint>
#include <random>

namespace sand::synth {

// SplitMix64 finaliser (Steele, Lea, Flood 2014): a bijective 64-bit mix.
constexpr uint64_t mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

// A seed for one stream: mix of the parent seed and a sub-key (scene index, view, purpose tag).
constexpr uint64_t derive_seed(uint64_t parent, uint64_t key) { return mix64(parent ^ mix64(key)); }

class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}
  uint64_t next() { return engine_(); }
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }  // [0, 1)
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  // Integer in [lo, hi] (inclusive), by rejection (no modulo bias).
  int uniform_int(int lo, int hi) {
    const uint64_t span = static_cast<uint64_t>(static_cast<int64_t>(hi) - lo) + 1;
    const uint64_t limit = UINT64_MAX - UINT64_MAX % span;
    uint64_t x = 0;
    do x = engine_(); while (x >= limit);
    return static_cast<int>(lo + static_cast<int64_t>(x % span));
  }
  // Standard normal (Box-Muller; one draw per call, the second is discarded for simplicity).
  double gaussian() {
    const double u1 = 1.0 - uniform(), u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }

 private:
  std::mt19937_64 engine_;
};

}  // namespace sand::synth
