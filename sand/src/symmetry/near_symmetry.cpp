#include "sand/symmetry/near_symmetry.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>

#include <glm/gtc/matrix_transform.hpp>
#include <opencv2/core.hpp>

#include "sand/engine/error.hpp"

namespace sand {

std::vector<glm::dvec3> surface_samples(const Mesh& mesh, unsigned n, uint64_t seed) {
  std::vector<double> cum(mesh.triangle_count());
  double area = 0;
  for (size_t t = 0; t < mesh.triangle_count(); ++t) {
    const glm::dvec3 v0 = mesh.positions[mesh.indices[3 * t]], v1 = mesh.positions[mesh.indices[3 * t + 1]],
                     v2 = mesh.positions[mesh.indices[3 * t + 2]];
    area += 0.5 * glm::length(glm::cross(v1 - v0, v2 - v0));
    cum[t] = area;
  }
  if (!(area > 0)) throw Error("surface samples: mesh " + mesh.name + " has zero area");
  uint64_t s = seed * 6364136223846793005ULL + 1442695040888963407ULL;
  auto uniform = [&s] {
    s = s * 6364136223846793005ULL + 1442695040888963407ULL;
    return double(s >> 11) * (1.0 / 9007199254740992.0);  // [0, 1)
  };
  std::vector<glm::dvec3> out(n);
  for (unsigned i = 0; i < n; ++i) {
    const size_t t = std::min<size_t>(size_t(std::lower_bound(cum.begin(), cum.end(), uniform() * area) - cum.begin()),
                                      cum.size() - 1);
    const glm::dvec3 v0 = mesh.positions[mesh.indices[3 * t]], v1 = mesh.positions[mesh.indices[3 * t + 1]],
                     v2 = mesh.positions[mesh.indices[3 * t + 2]];
    const double r1 = std::sqrt(uniform()), r2 = uniform();
    out[i] = (1 - r1) * v0 + r1 * (1 - r2) * v1 + r1 * r2 * v2;
  }
  return out;
}

namespace {

std::vector<glm::vec3> float_samples(const Mesh& mesh, unsigned n, uint64_t seed) {
  const std::vector<glm::dvec3> d = surface_samples(mesh, n, seed);
  return {d.begin(), d.end()};
}

// Truncated distance to the nearest of a set of points, and which point, on a regular grid.
struct DistanceGrid {
  glm::dvec3 origin{0.0};
  double cell = 0, trunc = 0;
  int nx = 0, ny = 0, nz = 0;
  std::vector<float> dist;
  std::vector<int32_t> nearest;

  DistanceGrid(const std::vector<glm::vec3>& pts, double cell_m, double trunc_m) : cell(cell_m), trunc(trunc_m) {
    glm::dvec3 lo(1e30), hi(-1e30);
    for (const glm::vec3& p : pts) {
      lo = glm::min(lo, glm::dvec3(p));
      hi = glm::max(hi, glm::dvec3(p));
    }
    const double margin = trunc + 2 * cell;
    origin = lo - margin;
    const glm::dvec3 size = (hi - lo) + 2 * margin;
    nx = int(std::ceil(size.x / cell)) + 1;
    ny = int(std::ceil(size.y / cell)) + 1;
    nz = int(std::ceil(size.z / cell)) + 1;
    dist.assign(size_t(nx) * ny * nz, float(trunc));
    nearest.assign(dist.size(), -1);
    const int r = int(std::ceil(trunc / cell));
    for (size_t i = 0; i < pts.size(); ++i) {
      const glm::dvec3 g = (glm::dvec3(pts[i]) - origin) / cell;
      const int cx = int(std::lround(g.x)), cy = int(std::lround(g.y)), cz = int(std::lround(g.z));
      for (int z = std::max(0, cz - r); z <= std::min(nz - 1, cz + r); ++z)
        for (int y = std::max(0, cy - r); y <= std::min(ny - 1, cy + r); ++y)
          for (int x = std::max(0, cx - r); x <= std::min(nx - 1, cx + r); ++x) {
            const float d = float(glm::length(origin + cell * glm::dvec3(x, y, z) - glm::dvec3(pts[i])));
            const size_t k = index(x, y, z);
            if (d < dist[k]) {
              dist[k] = d;
              nearest[k] = int32_t(i);
            }
          }
    }
  }
  size_t index(int x, int y, int z) const { return (size_t(z) * ny + y) * nx + x; }
  // Trilinear; the truncation outside the grid.
  double distance(const glm::dvec3& p) const {
    const glm::dvec3 g = (p - origin) / cell;
    const int x = int(std::floor(g.x)), y = int(std::floor(g.y)), z = int(std::floor(g.z));
    if (x < 0 || y < 0 || z < 0 || x + 1 >= nx || y + 1 >= ny || z + 1 >= nz) return trunc;
    const double fx = g.x - x, fy = g.y - y, fz = g.z - z;
    double out = 0;
    for (int dz = 0; dz < 2; ++dz)
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx)
          out += (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) * (dz ? fz : 1 - fz) * dist[index(x + dx, y + dy, z + dz)];
    return out;
  }
  // The point nearest to p's grid cell, or -1 (none within the truncation, or outside).
  int nearest_point(const glm::dvec3& p) const {
    const glm::dvec3 g = (p - origin) / cell;
    const int x = int(std::lround(g.x)), y = int(std::lround(g.y)), z = int(std::lround(g.z));
    if (x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz) return -1;
    return nearest[index(x, y, z)];
  }
};

glm::dmat3 axis_angle(const glm::dvec3& u, double rad) {
  const double c = std::cos(rad), s = std::sin(rad);
  const glm::dmat3 K(glm::dvec3(0, u.z, -u.y), glm::dvec3(-u.z, 0, u.x), glm::dvec3(u.y, -u.x, 0));  // columns
  return glm::dmat3(1.0) + s * K + (1 - c) * K * K;
}

}  // namespace

double rotation_angle_deg(const glm::mat4& a, const glm::mat4& b) {
  const glm::dmat3 r = glm::transpose(glm::dmat3(glm::mat3(a))) * glm::dmat3(glm::mat3(b));
  const double c = std::clamp((r[0][0] + r[1][1] + r[2][2] - 1) / 2, -1.0, 1.0);
  return std::acos(c) * 180.0 / std::numbers::pi;
}

std::vector<NearSymmetry> near_symmetries(const Mesh& mesh, const NearSymmetryParams& params) {
  if (mesh.triangle_count() == 0) throw Error("near_symmetries: mesh " + mesh.name + " has no triangles");
  const std::vector<glm::vec3> samples = float_samples(mesh, std::max(1u, params.samples), 1);
  const std::vector<glm::vec3> queries = float_samples(mesh, std::max(1u, params.queries), 2);
  const DistanceGrid grid(samples, params.cell, params.truncation);
  glm::dvec3 c(0.0);
  for (const glm::vec3& p : samples) c += glm::dvec3(p);
  c /= double(samples.size());

  auto mean_distance = [&](const glm::dmat3& R, const glm::dvec3& t) {
    double sum = 0;
    for (const glm::vec3& q : queries) sum += grid.distance(R * (glm::dvec3(q) - c) + c + t);
    return sum / double(queries.size());
  };
  const double identity = mean_distance(glm::dmat3(1.0), glm::dvec3(0.0));

  std::vector<NearSymmetry> found;
  const int n = std::max(1, int(std::lround(180.0 / params.step_deg)));
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  // The model frame's axes and the surface's principal axes (where models put their symmetry axes),
  // then a Fibonacci lattice over the half sphere z >= 0.
  std::vector<glm::dvec3> axes{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  {
    glm::dmat3 cov(0.0);
    for (const glm::vec3& p : samples) cov += glm::outerProduct(glm::dvec3(p) - c, glm::dvec3(p) - c);
    cv::Matx33d m;
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) m(r, k) = cov[k][r];
    cv::Matx31d values;
    cv::Matx33d vectors;
    cv::eigen(m, values, vectors);
    for (int a = 0; a < 3; ++a) axes.push_back(glm::normalize(glm::dvec3(vectors(a, 0), vectors(a, 1), vectors(a, 2))));
  }
  for (int d = 0; d < params.directions; ++d) {
    const double z = 1.0 - (d + 0.5) / params.directions, rho = std::sqrt(std::max(0.0, 1 - z * z));
    axes.emplace_back(rho * std::cos(golden * d), rho * std::sin(golden * d), z);
  }
  for (const glm::dvec3& u : axes) {
    for (int k = -n + 1; k <= n; ++k) {
      if (k == 0) continue;
      const double deg = k * 180.0 / n;
      const glm::dmat3 R = axis_angle(u, deg * std::numbers::pi / 180.0);
      glm::dvec3 t(0.0);
      for (int round = 0; round < params.icp_rounds; ++round) {
        glm::dvec3 shift(0.0);
        size_t m = 0;
        for (const glm::vec3& q : queries) {
          const glm::dvec3 x = R * (glm::dvec3(q) - c) + c + t;
          const int i = grid.nearest_point(x);
          if (i < 0) continue;
          shift += glm::dvec3(samples[size_t(i)]) - x;
          ++m;
        }
        if (m == 0) break;
        t += shift / double(m);
      }
      const double excess = mean_distance(R, t) - identity;
      if (excess >= params.max_excess) continue;
      double add = 0;
      for (const glm::vec3& q : queries) add += glm::length(R * (glm::dvec3(q) - c) + c + t - glm::dvec3(q));
      add /= double(queries.size());
      if (add <= params.min_add) continue;
      NearSymmetry s;
      // M = translate(c + t) * R * translate(-c)
      glm::dmat4 M(R);
      M[3] = glm::dvec4(c + t - R * c, 1.0);
      s.M = glm::mat4(M);
      s.axis = glm::vec3(u);
      s.angle_deg = deg;
      s.excess_m = excess;
      s.add_m = add;
      found.push_back(s);
    }
  }
  std::stable_sort(found.begin(), found.end(), [](const NearSymmetry& a, const NearSymmetry& b) { return a.excess_m < b.excess_m; });
  std::vector<NearSymmetry> kept;
  for (const NearSymmetry& s : found) {
    if (kept.size() >= params.max_count) break;
    bool apart = true;
    for (const NearSymmetry& k : kept) apart = apart && rotation_angle_deg(k.M, s.M) > 0.99 * params.step_deg;
    if (apart) kept.push_back(s);
  }
  return kept;
}

}  // namespace sand
