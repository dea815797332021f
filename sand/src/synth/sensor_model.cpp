#include "sand/synth/sensor_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace sand::synth {

namespace {

constexpr double kHalfPi = 1.5707963267948966;

glm::dvec3 back_project(const PinholeCamera& K, double u, double v, double z) {
  return {(u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z};
}

size_t at(int x, int y, int w) { return static_cast<size_t>(y) * static_cast<size_t>(w) + static_cast<size_t>(x); }

// Of the two neighbours along one axis, the difference vector to the one on the same surface
// (smaller depth change), so a normal at an object's rim is the object's, not the jump's.
glm::dvec3 tangent(const DepthImage& d, const PinholeCamera& K, int x, int y, int dx, int dy) {
  const double z = d.at(x, y);
  const glm::dvec3 p = back_project(K, x, y, z);
  glm::dvec3 best(0.0);
  double best_jump = std::numeric_limits<double>::max();
  for (int s : {-1, 1}) {
    const int xx = x + s * dx, yy = y + s * dy;
    if (xx < 0 || yy < 0 || xx >= d.width || yy >= d.height) continue;
    const double zz = d.at(xx, yy);
    if (zz <= 0) continue;
    const double jump = std::abs(zz - z);
    if (jump < best_jump) {
      best_jump = jump;
      best = (back_project(K, xx, yy, zz) - p) * static_cast<double>(s);
    }
  }
  return best;
}

double clamp_angle(double theta) { return std::min(theta, kHalfPi - 1e-3); }

void check(const DepthImage& d) {
  if (d.width <= 0 || d.height <= 0 || d.depth.size() != at(0, d.height, d.width))
    throw std::invalid_argument("sensor model: depth image size does not match its data");
}

}  // namespace

double axial_sigma(const SensorModelParams& p, double z, double theta) {
  const double t = clamp_angle(theta);
  return p.axial_a + p.axial_b * (z - p.axial_z0) * (z - p.axial_z0) +
         p.axial_c / std::sqrt(z) * t * t / ((kHalfPi - t) * (kHalfPi - t));
}

double lateral_sigma_px(const SensorModelParams& p, double theta) {
  const double t = clamp_angle(theta);
  return p.lateral_a_px + p.lateral_b_px * t / (kHalfPi - t);
}

double quantisation_step(const SensorModelParams& p, double fx, double z) {
  return z * z * p.disparity_step_px / (fx * p.baseline_m);
}

std::vector<float> surface_angles(const DepthImage& d, const PinholeCamera& K) {
  check(d);
  std::vector<float> out(d.depth.size(), -1.0f);
  for (int y = 0; y < d.height; ++y)
    for (int x = 0; x < d.width; ++x) {
      const double z = d.at(x, y);
      if (z <= 0) continue;
      const glm::dvec3 n = glm::cross(tangent(d, K, x, y, 1, 0), tangent(d, K, x, y, 0, 1));
      const double len = glm::length(n);
      const glm::dvec3 ray = glm::normalize(back_project(K, x, y, z));
      // A lone pixel with no neighbour on its surface: call it facing the camera.
      out[at(x, y, d.width)] = len > 0 ? static_cast<float>(std::acos(std::min(1.0, std::abs(glm::dot(n / len, ray))))) : 0.0f;
    }
  return out;
}

std::vector<uint8_t> projector_shadow(const DepthImage& d, const PinholeCamera& K, const SensorModelParams& p) {
  check(d);
  std::vector<uint8_t> shadow(d.depth.size(), 0);
  const double fb = K.fx * p.baseline_m;
  for (int y = 0; y < d.height; ++y) {
    // Right to left, the running maximum of d(u') - u' over u' > u (empty pixels: d = 0).
    double best = -std::numeric_limits<double>::max();
    for (int x = d.width - 1; x >= 0; --x) {
      const double z = d.at(x, y);
      const double key = (z > 0 ? fb / z : 0.0) - x;
      if (z > 0 && best > key + p.shadow_tolerance_px) shadow[at(x, y, d.width)] = 1;
      best = std::max(best, key);
    }
  }
  return shadow;
}

DepthImage apply_sensor_model(const DepthImage& ideal, const PinholeCamera& K, const SensorModelParams& p, Rng& rng) {
  check(ideal);
  const int w = ideal.width, h = ideal.height;
  const std::vector<float> theta = surface_angles(ideal, K);
  const std::vector<uint8_t> shadow = projector_shadow(ideal, K, p);
  const double max_angle = p.max_angle_deg * kHalfPi / 90.0;

  // Step 2: holes on the ideal image. The band dropped along depth jumps has a width that wanders
  // smoothly along the edge (a coarse random field, bilinear), so edges lose blobs, not speckle.
  const int cell = 6, gw = w / cell + 2, gh = h / cell + 2;
  std::vector<double> field(static_cast<size_t>(gw) * static_cast<size_t>(gh));
  for (double& f : field) f = rng.uniform();
  const auto band_width = [&](int x, int y) {
    const double fx = static_cast<double>(x) / cell, fy = static_cast<double>(y) / cell;
    const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
    const double ax = fx - ix, ay = fy - iy;
    const auto F = [&](int i, int j) { return field[at(i, j, gw)]; };
    const double v = (F(ix, iy) * (1 - ax) + F(ix + 1, iy) * ax) * (1 - ay) + (F(ix, iy + 1) * (1 - ax) + F(ix + 1, iy + 1) * ax) * ay;
    return v * p.edge_band_px;
  };
  const int reach = static_cast<int>(std::ceil(p.edge_band_px));
  std::vector<uint8_t> valid(ideal.depth.size(), 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t i = at(x, y, w);
      const double z = ideal.depth[i];
      valid[i] = z >= p.min_range_m && z <= p.max_range_m && theta[i] <= max_angle && !shadow[i];
      if (!valid[i] || reach <= 0) continue;
      // Chebyshev distance to the nearest pixel across a jump (or empty), up to `reach`.
      int dist = reach + 1;
      for (int dy = -reach; dy <= reach; ++dy)
        for (int dx = -reach; dx <= reach; ++dx) {
          const int d = std::max(std::abs(dx), std::abs(dy));
          if (d == 0 || d >= dist) continue;
          const int xx = std::clamp(x + dx, 0, w - 1), yy = std::clamp(y + dy, 0, h - 1);
          const double zz = ideal.at(xx, yy);
          if (zz <= 0 || std::abs(zz - z) > p.edge_jump_rel * z) dist = d;
        }
      if (dist <= reach && dist <= band_width(x, y) + 0.5) valid[i] = 0;
    }

  DepthImage out{w, h, std::vector<float>(ideal.depth.size(), 0.0f)};
  const double fb = K.fx * p.baseline_m;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      // Step 3: sample the ideal image at a jittered position.
      int sx = x, sy = y;
      if (p.noise) {
        const size_t i0 = at(x, y, w);
        const double s = lateral_sigma_px(p, std::max(0.0f, theta[i0]));
        sx = std::clamp(static_cast<int>(std::lround(x + s * rng.gaussian())), 0, w - 1);
        sy = std::clamp(static_cast<int>(std::lround(y + s * rng.gaussian())), 0, h - 1);
      }
      const size_t i = at(sx, sy, w);
      if (!valid[i]) continue;
      double z = ideal.depth[i];
      // Step 4: axial noise whose variance, with the quantisation's q^2 / 12, is sigma_z^2.
      if (p.noise) {
        const double sz = axial_sigma(p, z, theta[i]), q = quantisation_step(p, K.fx, z);
        z += std::sqrt(std::max(0.0, sz * sz - q * q / 12.0)) * rng.gaussian();
      }
      if (z <= 0) continue;
      // Step 5: disparity quantisation.
      const double disparity = std::round(fb / z / p.disparity_step_px) * p.disparity_step_px;
      if (disparity <= 0) continue;
      z = fb / disparity;
      if (z < p.min_range_m || z > p.max_range_m) continue;
      out.depth[at(x, y, w)] = static_cast<float>(z);
    }

  // Step 6: dropouts.
  if (p.noise) {
    for (float& z : out.depth)
      if (z > 0 && rng.uniform() < p.dropout_prob) z = 0;
    const int blobs = static_cast<int>(std::lround(p.dropout_blobs_per_mpx * w * h / 1e6));
    for (int b = 0; b < blobs; ++b) {
      const int cx = rng.uniform_int(0, w - 1), cy = rng.uniform_int(0, h - 1), r = rng.uniform_int(1, 3);
      for (int y = std::max(0, cy - r); y <= std::min(h - 1, cy + r); ++y)
        for (int x = std::max(0, cx - r); x <= std::min(w - 1, cx + r); ++x)
          if ((x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r) out.depth[at(x, y, w)] = 0;
    }
  }
  return out;
}

}  // namespace sand::synth
