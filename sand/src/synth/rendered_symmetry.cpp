// Symmetries as rendered (sand/synth/object_set.hpp): near_symmetries' candidates refined by ICP
// against the mesh's triangles and kept when the moved surface lies on the surface.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <mutex>
#include <system_error>
#include <tuple>

#include <opencv2/core.hpp>

#include "sand/engine/error.hpp"
#include "sand/synth/object_set.hpp"

namespace sand::synth {
namespace fs = std::filesystem;
using glm::dvec3;

namespace {

// Closest point to p on triangle abc (Ericson, Real-Time Collision Detection, 5.1.5).
dvec3 closest_on_triangle(const dvec3& p, const dvec3& a, const dvec3& b, const dvec3& c) {
  const dvec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = glm::dot(ab, ap), d2 = glm::dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const dvec3 bp = p - b;
  const double d3 = glm::dot(ab, bp), d4 = glm::dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + (d1 / (d1 - d3)) * ab;
  const dvec3 cp = p - c;
  const double d5 = glm::dot(ab, cp), d6 = glm::dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + (d2 / (d2 - d6)) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  const double den = 1 / (va + vb + vc);
  return a + ab * (vb * den) + ac * (vc * den);
}

// The mesh's triangles binned on a grid whose cells are at least `radius` wide, so that the
// 3x3x3 cells around a point hold every triangle within `radius` of it: exact point-to-surface
// distances up to `radius`.
class TriangleGrid {
 public:
  TriangleGrid(const Mesh& mesh, double radius) : mesh_(mesh), radius_(radius) {
    dvec3 lo(1e30), hi(-1e30);
    for (const glm::vec3& p : mesh.positions) {
      lo = glm::min(lo, dvec3(p));
      hi = glm::max(hi, dvec3(p));
    }
    const dvec3 size = hi - lo;
    cell_ = std::max(radius, std::max({size.x, size.y, size.z}) / 100.0);
    origin_ = lo - cell_;
    for (int a = 0; a < 3; ++a) n_[a] = int(std::floor(size[a] / cell_)) + 3;
    std::vector<uint32_t> count(static_cast<size_t>(n_[0]) * n_[1] * n_[2] + 1, 0);
    const auto for_cells = [&](size_t t, auto&& f) {
      dvec3 a(1e30), b(-1e30);
      for (int k = 0; k < 3; ++k) {
        a = glm::min(a, dvec3(mesh.positions[mesh.indices[3 * t + k]]));
        b = glm::max(b, dvec3(mesh.positions[mesh.indices[3 * t + k]]));
      }
      const glm::ivec3 c0 = cell_of(a), c1 = cell_of(b);
      for (int z = c0.z; z <= c1.z; ++z)
        for (int y = c0.y; y <= c1.y; ++y)
          for (int x = c0.x; x <= c1.x; ++x) f(index(x, y, z));
    };
    for (size_t t = 0; t < mesh.triangle_count(); ++t) for_cells(t, [&](size_t k) { ++count[k + 1]; });
    for (size_t k = 1; k < count.size(); ++k) count[k] += count[k - 1];
    start_ = count;
    tris_.resize(count.back());
    for (size_t t = 0; t < mesh.triangle_count(); ++t) for_cells(t, [&](size_t k) { tris_[count[k]++] = uint32_t(t); });
  }

  // The closest surface point within the radius, or nothing (false).
  bool closest(const dvec3& p, dvec3& out) const {
    const glm::ivec3 c = cell_of(p);
    double best = radius_;
    bool found = false;
    for (int z = std::max(0, c.z - 1); z <= std::min(n_[2] - 1, c.z + 1); ++z)
      for (int y = std::max(0, c.y - 1); y <= std::min(n_[1] - 1, c.y + 1); ++y)
        for (int x = std::max(0, c.x - 1); x <= std::min(n_[0] - 1, c.x + 1); ++x) {
          const size_t k = index(x, y, z);
          for (uint32_t i = start_[k]; i < start_[k + 1]; ++i) {
            const uint32_t t = tris_[i];
            const dvec3 q = closest_on_triangle(p, mesh_.positions[mesh_.indices[3 * t]],
                                                mesh_.positions[mesh_.indices[3 * t + 1]],
                                                mesh_.positions[mesh_.indices[3 * t + 2]]);
            const double d = glm::length(p - q);
            if (d < best) {
              best = d;
              out = q;
              found = true;
            }
          }
        }
    return found;
  }
  // Distance to the surface, capped at the radius.
  double distance(const dvec3& p) const {
    dvec3 q;
    return closest(p, q) ? glm::length(p - q) : radius_;
  }

 private:
  glm::ivec3 cell_of(const dvec3& p) const {
    glm::ivec3 c;
    for (int a = 0; a < 3; ++a) c[a] = std::clamp(int(std::floor((p[a] - origin_[a]) / cell_)), 0, n_[a] - 1);
    return c;
  }
  size_t index(int x, int y, int z) const { return (size_t(z) * n_[1] + y) * n_[0] + x; }

  const Mesh& mesh_;
  double radius_, cell_ = 0;
  dvec3 origin_{0.0};
  int n_[3] = {1, 1, 1};
  std::vector<uint32_t> start_, tris_;
};

glm::dvec3 apply(const glm::dmat4& M, const dvec3& p) { return dvec3(M * glm::dvec4(p, 1.0)); }

// Least-squares rigid motion taking points a onto b (Kabsch).
glm::dmat4 kabsch(const std::vector<dvec3>& a, const std::vector<dvec3>& b) {
  dvec3 ca(0.0), cb(0.0);
  for (size_t i = 0; i < a.size(); ++i) ca += a[i], cb += b[i];
  ca /= double(a.size());
  cb /= double(b.size());
  cv::Matx33d H = cv::Matx33d::zeros();
  for (size_t i = 0; i < a.size(); ++i) {
    const dvec3 u = a[i] - ca, v = b[i] - cb;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) H(r, c) += u[r] * v[c];
  }
  cv::Matx33d U, Vt;
  cv::Matx31d s;
  cv::SVD::compute(H, s, U, Vt);
  cv::Matx33d D = cv::Matx33d::eye();
  if (cv::determinant(Vt.t() * U.t()) < 0) D(2, 2) = -1;
  const cv::Matx33d R = Vt.t() * D * U.t();
  glm::dmat3 Rg;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Rg[c][r] = R(r, c);
  glm::dmat4 M(Rg);
  M[3] = glm::dvec4(cb - Rg * ca, 1.0);
  return M;
}

bool texels_vary(const Texture& t) {
  for (size_t i = 4; i + 3 < t.rgba.size(); i += 4)
    for (int c = 0; c < 3; ++c)
      if (t.rgba[i + c] != t.rgba[c]) return true;
  return false;
}

}  // namespace

bool colours_tell_poses_apart(const Mesh& mesh) {
  if (mesh.base_color_texture && texels_vary(*mesh.base_color_texture)) return true;
  for (const glm::vec4& c : mesh.colors)
    if (glm::any(glm::greaterThan(glm::abs(glm::vec3(c) - glm::vec3(mesh.colors.front())), glm::vec3(1e-6f)))) return true;
  return false;
}

std::vector<RenderedSymmetry> rendered_symmetries(const Mesh& mesh, const RenderedSymmetryParams& params) {
  if (mesh.triangle_count() == 0) throw Error("rendered_symmetries: mesh " + mesh.name + " has no triangles");
  if (colours_tell_poses_apart(mesh)) return {};
  const std::vector<NearSymmetry> candidates = near_symmetries(mesh, params.search);
  if (candidates.empty()) return {};
  const TriangleGrid grid(mesh, params.radius);
  const std::vector<dvec3> fit = surface_samples(mesh, std::max(3u, params.fit_samples), 3),
                            check = surface_samples(mesh, std::max(1u, params.check_samples), 4);
  std::vector<RenderedSymmetry> found;
  for (const NearSymmetry& c : candidates) {
    glm::dmat4 M(c.M);
    for (int round = 0; round < params.icp_rounds; ++round) {
      std::vector<dvec3> from, to;
      for (const dvec3& p : fit) {
        dvec3 q;
        if (grid.closest(apply(M, p), q)) from.push_back(p), to.push_back(q);
      }
      if (from.size() < 3) break;
      const glm::dmat4 next = kabsch(from, to);
      double change = 0;
      for (int k = 0; k < 4; ++k) change = std::max(change, double(glm::length(apply(next, check[size_t(k) * check.size() / 4]) -
                                                                             apply(M, check[size_t(k) * check.size() / 4]))));
      M = next;
      if (change < 1e-6) break;
    }
    std::vector<double> d(check.size());
    double mean = 0, add = 0;
    for (size_t i = 0; i < check.size(); ++i) {
      const dvec3 x = apply(M, check[i]);
      d[i] = grid.distance(x);
      mean += d[i];
      add += glm::length(x - check[i]);
    }
    mean /= double(check.size());
    add /= double(check.size());
    std::sort(d.begin(), d.end());
    const double tail = d[size_t(std::floor(params.tail_quantile * double(d.size() - 1)))];
    if (mean > params.max_mean || tail > params.max_tail || add <= params.search.min_add) continue;
    bool apart = true;
    for (const RenderedSymmetry& k : found) apart = apart && rotation_angle_deg(k.M, glm::mat4(M)) > 0.5 * params.search.step_deg;
    if (!apart) continue;
    found.push_back({glm::mat4(M), mean, tail, add});
  }
  return found;
}

nlohmann::json bop_symmetries_discrete(const std::vector<RenderedSymmetry>& symmetries) {
  nlohmann::json out = nlohmann::json::array();
  for (const RenderedSymmetry& s : symmetries) {
    nlohmann::json row = nlohmann::json::array();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) {
        // Row-major; rotation to 1e-6, translation in mm to 1e-3 mm (BOP's own are 6 digits).
        const double v = r == 3 ? (c == 3 ? 1.0 : 0.0)
                                : c == 3 ? std::round(double(s.M[3][r]) * 1e6) / 1e3 : std::round(double(s.M[c][r]) * 1e6) / 1e6;
        row.push_back(v == 0 ? 0.0 : v);  // no "-0.0"
      }
    out.push_back(row);
  }
  return out;
}

const std::vector<RenderedSymmetry>& rendered_symmetries_of_file(const fs::path& mesh_file, const Mesh* mesh) {
  static std::mutex mutex;
  static std::map<std::tuple<std::string, uintmax_t, int64_t>, std::vector<RenderedSymmetry>> cache;
  std::error_code ec;
  const fs::path canonical = fs::weakly_canonical(mesh_file, ec);
  const uintmax_t size = fs::file_size(mesh_file, ec);
  const int64_t mtime = ec ? 0 : int64_t(fs::last_write_time(mesh_file, ec).time_since_epoch().count());
  const auto key = std::make_tuple((canonical.empty() ? mesh_file : canonical).string(), ec ? 0 : size, mtime);
  {
    const std::lock_guard lock(mutex);
    if (auto it = cache.find(key); it != cache.end()) return it->second;
  }
  // Outside the lock: a second.
  std::vector<RenderedSymmetry> s = rendered_symmetries(mesh ? *mesh : load_mesh(mesh_file));
  const std::lock_guard lock(mutex);
  return cache.emplace(key, std::move(s)).first->second;
}

}  // namespace sand::synth
