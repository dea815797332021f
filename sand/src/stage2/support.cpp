// The support plane (support.hpp): three-point RANSAC on a strided sample of the back-projected
// depth, then a least-squares refit (the covariance's smallest eigenvector, by Jacobi rotations).
#include "sand/stage2/support.hpp"

#include <algorithm>
#include <cmath>

#include <philox.h>

#include "sand/engine/error.hpp"

namespace sand {

namespace {

glm::dvec3 back_project(const Intrinsics& K, int x, int y, double z) {
  return {(x - K.cam.cx) / K.cam.fx * z, (y - K.cam.cy) / K.cam.fy * z, z};
}

// The unit eigenvector of the smallest eigenvalue of the symmetric matrix A (cyclic Jacobi).
glm::dvec3 smallest_eigenvector(glm::dmat3 A) {
  glm::dmat3 V(1.0);
  for (int sweep = 0; sweep < 32; ++sweep) {
    const double off = A[0][1] * A[0][1] + A[0][2] * A[0][2] + A[1][2] * A[1][2];
    if (off < 1e-30) break;
    for (int p = 0; p < 2; ++p)
      for (int q = p + 1; q < 3; ++q) {
        if (std::abs(A[p][q]) < 1e-300) continue;
        const double theta = (A[q][q] - A[p][p]) / (2.0 * A[p][q]);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
        const double c = 1.0 / std::sqrt(t * t + 1.0), s = t * c;
        glm::dmat3 J(1.0);  // rotation in the (p, q) plane; A <- J^T A J
        J[p][p] = c; J[q][q] = c; J[q][p] = s; J[p][q] = -s;
        A = glm::transpose(J) * A * J;
        V = V * J;
      }
  }
  int k = 0;
  for (int i = 1; i < 3; ++i)
    if (A[i][i] < A[k][k]) k = i;
  return glm::normalize(V[k]);
}

struct Plane {
  glm::dvec3 n{0, 0, 1};
  double d = 0;
};

// Per pixel: 1 where the depth is valid and its point lies within `distance` of the plane.
std::vector<uint8_t> plane_mask(const DepthImage& depth, const Intrinsics& K, const Plane& p, double distance) {
  std::vector<uint8_t> mask(depth.depth.size(), 0);
  for (int y = 0; y < depth.height; ++y)
    for (int x = 0; x < depth.width; ++x) {
      const float z = depth.at(x, y);
      if (z > 0 && std::isfinite(z) && std::abs(glm::dot(p.n, back_project(K, x, y, z)) + p.d) < distance)
        mask[static_cast<size_t>(y) * static_cast<size_t>(depth.width) + static_cast<size_t>(x)] = 1;
    }
  return mask;
}

// Least squares through the points within `distance` of `p` (centroid and normal).
Plane refit(const std::vector<glm::dvec3>& pts, const Plane& p, double distance) {
  glm::dvec3 c(0);
  size_t n = 0;
  for (const auto& X : pts)
    if (std::abs(glm::dot(p.n, X) + p.d) < distance) { c += X; ++n; }
  if (n < 3) return p;
  c /= static_cast<double>(n);
  glm::dmat3 C(0.0);
  for (const auto& X : pts)
    if (std::abs(glm::dot(p.n, X) + p.d) < distance) {
      const glm::dvec3 e = X - c;
      C += glm::outerProduct(e, e);
    }
  Plane out;
  out.n = smallest_eigenvector(C);
  if (glm::dot(out.n, p.n) < 0) out.n = -out.n;
  out.d = -glm::dot(out.n, c);
  return out;
}

}  // namespace

SupportPlane find_support_plane(const DepthImage& depth, const Intrinsics& K, const SupportParams& params) {
  if (depth.width != K.width || depth.height != K.height ||
      depth.depth.size() != static_cast<size_t>(depth.width) * static_cast<size_t>(depth.height))
    throw Error("support plane: the depth image is " + std::to_string(depth.width) + "x" + std::to_string(depth.height) +
                " but the camera is " + std::to_string(K.width) + "x" + std::to_string(K.height));
  const int stride = static_cast<int>(std::max<uint32_t>(1, params.stride));
  std::vector<glm::dvec3> pts;
  for (int y = 0; y < depth.height; y += stride)
    for (int x = 0; x < depth.width; x += stride) {
      const float z = depth.at(x, y);
      if (z > 0 && std::isfinite(z)) pts.push_back(back_project(K, x, y, z));
    }
  SupportPlane out;
  if (pts.size() < 3) return out;
  const glm::uvec2 key(static_cast<uint32_t>(params.seed & 0xFFFFFFFFu), static_cast<uint32_t>(params.seed >> 32));
  const auto pick = [&](uint32_t r) { return pts[static_cast<size_t>((static_cast<uint64_t>(r) * pts.size()) >> 32)]; };
  Plane best;
  size_t best_count = 0;
  for (uint32_t i = 0; i < params.iterations; ++i) {
    const glm::uvec4 r = gpu::philox4x32_10(glm::uvec4(i, 0u, 0u, 0x5u), key);
    const glm::dvec3 a = pick(r.x), b = pick(r.y), c = pick(r.z);
    glm::dvec3 n = glm::cross(b - a, c - a);
    const double len = glm::length(n);
    if (!(len > 1e-12)) continue;
    n /= len;
    const double d = -glm::dot(n, a);
    size_t count = 0;
    for (const auto& X : pts) count += std::abs(glm::dot(n, X) + d) < params.distance;
    if (count > best_count) { best_count = count; best = {n, d}; }
  }
  if (best_count < 3) return out;
  best = refit(pts, refit(pts, best, params.distance), params.distance);
  if (best.d < 0) { best.n = -best.n; best.d = -best.d; }  // the normal towards the camera
  out.normal = best.n;
  out.offset = best.d;
  // The fraction at full resolution, as support_mask counts it.
  const std::vector<uint8_t> mask = plane_mask(depth, K, best, params.distance);
  const size_t on = static_cast<size_t>(std::count(mask.begin(), mask.end(), uint8_t{1}));
  const size_t valid = static_cast<size_t>(
      std::count_if(depth.depth.begin(), depth.depth.end(), [](float z) { return z > 0 && std::isfinite(z); }));
  out.pixels = static_cast<uint32_t>(on);
  out.fraction = valid ? static_cast<double>(on) / static_cast<double>(valid) : 0.0;
  out.found = out.fraction >= params.min_fraction;
  return out;
}

bool below_support(const SupportPlane& plane, const glm::dvec3& centre, double radius) {
  return plane.found && glm::dot(plane.normal, centre) + plane.offset + radius < 0.0;
}

std::vector<uint8_t> support_mask(const DepthImage& depth, const Intrinsics& K, const SupportPlane& plane, double distance) {
  if (!plane.found) return std::vector<uint8_t>(depth.depth.size(), 0);
  return plane_mask(depth, K, Plane{plane.normal, plane.offset}, distance);
}

}  // namespace sand
