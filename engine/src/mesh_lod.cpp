// Geometry derived from a loaded mesh: the simplified level of detail rendered for every
// particle (meshoptimizer), the diameter (BOP's metric normaliser) and a bounding sphere.
#include <algorithm>
#include <cfloat>
#include <cmath>

#include <map>

#include <meshoptimizer.h>

#include "sand/engine/mesh.hpp"

namespace sand {
namespace {

// Merges vertices with bit-identical positions. glTF exports split vertices at uv and normal
// seams; left split, the simplifier sees each seam as a border and cannot collapse across it.
Mesh weld_by_position(const Mesh& mesh) {
  Mesh out;
  out.name = mesh.name + "_lod";
  if (mesh.indices.empty()) return out;
  std::vector<uint32_t> remap(mesh.positions.size());
  const size_t unique = meshopt_generateVertexRemap(remap.data(), mesh.indices.data(),
                                                    mesh.indices.size(), mesh.positions.data(),
                                                    mesh.positions.size(), sizeof(glm::vec3));
  out.positions.resize(unique);
  meshopt_remapVertexBuffer(out.positions.data(), mesh.positions.data(), mesh.positions.size(),
                            sizeof(glm::vec3), remap.data());
  out.indices.resize(mesh.indices.size());
  meshopt_remapIndexBuffer(out.indices.data(), mesh.indices.data(), mesh.indices.size(),
                           remap.data());
  return out;
}

// Index buffer of at most `target` triangles where possible. Order of attempts:
// 1. meshopt_simplify within the caller's error bound (a relative error: fraction of the mesh
//    extent). It stops early when the next collapse would exceed the bound.
// 2. meshopt_simplify with the bound lifted: the budget wins over the bound, because the render
//    cost is what the budget protects, and the simplifier still collapses the cheapest edges
//    first, so the result is the best it can do at the budget.
// 3. meshopt_simplifySloppy (vertex clustering) only when topology-preserving collapses get
//    stuck above the budget (non-manifold scans, many disconnected pieces).
std::vector<uint32_t> simplify_indices(const Mesh& welded, size_t target, float max_error) {
  const size_t target_indices = target * 3;
  const float* xyz = &welded.positions[0].x;
  std::vector<uint32_t> out(welded.indices.size());
  for (const float error : {max_error, FLT_MAX}) {
    const size_t n = meshopt_simplify(out.data(), welded.indices.data(), welded.indices.size(),
                                      xyz, welded.positions.size(), sizeof(glm::vec3),
                                      target_indices, error, 0, nullptr);
    if (n <= target_indices) {
      out.resize(n);
      return out;
    }
  }
  const size_t n = meshopt_simplifySloppy(out.data(), welded.indices.data(),
                                          welded.indices.size(), xyz, welded.positions.size(),
                                          sizeof(glm::vec3), target_indices, FLT_MAX, nullptr);
  out.resize(n);
  return out;
}

// Largest pairwise distance among `points`, O(n^2).
double brute_force_diameter(const std::vector<glm::dvec3>& points) {
  double best = 0.0;
  for (size_t i = 0; i < points.size(); ++i)
    for (size_t j = i + 1; j < points.size(); ++j)
      best = std::max(best, glm::distance(points[i], points[j]));
  return best;
}

// Directions (1, a, b) over a g x g grid of a, b in [-1, 1], on all six cube faces, normalised.
// Any unit vector is within chord `delta` = (2 / (g - 1)) / sqrt(2) of one of them (radial
// projection onto the sphere is 1-Lipschitz outside the unit ball), and the set is symmetric.
std::vector<glm::dvec3> cube_directions(int g) {
  std::vector<glm::dvec3> dirs;
  for (int axis = 0; axis < 3; ++axis)
    for (const double sign : {-1.0, 1.0})
      for (int i = 0; i < g; ++i)
        for (int j = 0; j < g; ++j) {
          glm::dvec3 d(0.0);
          d[axis] = sign;
          d[(axis + 1) % 3] = -1.0 + 2.0 * i / (g - 1);
          d[(axis + 2) % 3] = -1.0 + 2.0 * j / (g - 1);
          dirs.push_back(glm::normalize(d));
        }
  return dirs;
}

}  // namespace

Mesh simplify_mesh(const Mesh& mesh, const LodOptions& options) {
  Mesh welded = weld_by_position(mesh);
  std::vector<uint32_t> indices = welded.triangle_count() <= options.target_triangles
                                      ? welded.indices
                                      : simplify_indices(welded, options.target_triangles, options.max_error);
  // Order triangles for the post-transform vertex cache: lavapipe shades vertices on one thread
  // per draw, so fewer vertex invocations per triangle is time saved on every particle.
  meshopt_optimizeVertexCache(indices.data(), indices.data(), indices.size(), welded.positions.size());
  // Compact: keep only the vertices the simplified triangles still use.
  std::vector<glm::vec3> positions(welded.positions.size());
  const size_t used = meshopt_optimizeVertexFetch(positions.data(), indices.data(), indices.size(),
                                                  welded.positions.data(),
                                                  welded.positions.size(), sizeof(glm::vec3));
  positions.resize(used);
  welded.positions = std::move(positions);
  welded.indices = std::move(indices);
  return welded;
}

bool is_closed(const Mesh& mesh) {
  // Every directed edge (a, b) must be used as often as (b, a): the triangles then form a
  // closed, consistently oriented surface (non-manifold edges allowed, as simplification makes
  // them), so a ray from outside always meets a front face first and back faces never show.
  std::map<std::pair<uint32_t, uint32_t>, int> edges;
  for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3)
    for (int e = 0; e < 3; ++e) {
      const uint32_t a = mesh.indices[t + e], b = mesh.indices[t + (e + 1) % 3];
      if (a == b) return false;
      ++edges[{a, b}];
    }
  for (const auto& [edge, n] : edges) {
    const auto twin = edges.find({edge.second, edge.first});
    if (twin == edges.end() || twin->second != n) return false;
  }
  return !edges.empty();
}

// Exact. The diameter's endpoints p, q satisfy, for the grid direction u nearest to (p - q) / D:
// (p - q) . u >= D cos(theta) >= d0 cos(theta) for any lower bound d0, so p's extent above the
// minimum along u exceeds d0 cos(theta), and so does q's along -u. Only such vertices are
// compared pairwise; for real objects that is a few hundred near the far ends.
double mesh_diameter(const Mesh& mesh) {
  std::vector<glm::dvec3> points(mesh.positions.begin(), mesh.positions.end());
  if (points.size() <= 4096) return brute_force_diameter(points);
  constexpr int g = 17;
  const double delta = (2.0 / (g - 1)) / std::sqrt(2.0);
  const std::vector<glm::dvec3> dirs = cube_directions(g);
  std::vector<double> lo(dirs.size(), DBL_MAX);
  std::vector<size_t> lo_at(dirs.size()), hi_at(dirs.size());
  std::vector<double> hi(dirs.size(), -DBL_MAX);
  for (size_t i = 0; i < points.size(); ++i)
    for (size_t k = 0; k < dirs.size(); ++k) {
      const double t = glm::dot(points[i], dirs[k]);
      if (t < lo[k]) { lo[k] = t; lo_at[k] = i; }
      if (t > hi[k]) { hi[k] = t; hi_at[k] = i; }
    }
  double d0 = 0.0;  // a true pairwise distance, so a lower bound of the diameter
  for (size_t k = 0; k < dirs.size(); ++k)
    d0 = std::max(d0, glm::distance(points[lo_at[k]], points[hi_at[k]]));
  const double threshold = d0 * (1.0 - 0.5 * delta * delta) * (1.0 - 1e-9);
  std::vector<glm::dvec3> candidates;
  for (const glm::dvec3& p : points)
    for (size_t k = 0; k < dirs.size(); ++k)
      if (glm::dot(p, dirs[k]) - lo[k] > threshold) {
        candidates.push_back(p);
        break;
      }
  return std::max(d0, brute_force_diameter(candidates));
}

// Ritter's sphere and the box centre's sphere, whichever is smaller; the radius is the exact
// farthest distance from the chosen centre plus a float rounding margin, so it always contains.
BoundingSphere bounding_sphere(const Mesh& mesh) {
  const auto& p = mesh.positions;
  if (p.empty()) return {};
  const auto farthest = [&](glm::vec3 from) {
    return *std::max_element(p.begin(), p.end(), [&](glm::vec3 a, glm::vec3 b) {
      return glm::distance(a, from) < glm::distance(b, from);
    });
  };
  const glm::vec3 a = farthest(p[0]), b = farthest(a);
  glm::dvec3 centre = (glm::dvec3(a) + glm::dvec3(b)) * 0.5;
  double r = glm::distance(glm::dvec3(a), glm::dvec3(b)) * 0.5;
  for (const glm::vec3& q : p) {  // grow to enclose each outlier, moving the centre halfway
    const double d = glm::distance(glm::dvec3(q), centre);
    if (d <= r) continue;
    const double grown = 0.5 * (r + d);
    centre += (glm::dvec3(q) - centre) * ((grown - r) / d);
    r = grown;
  }
  glm::vec3 lo = p[0], hi = p[0];
  for (const glm::vec3& q : p) {
    lo = glm::min(lo, q);
    hi = glm::max(hi, q);
  }
  const auto radius_about = [&](glm::vec3 c) {
    double m = 0.0;
    for (const glm::vec3& q : p) m = std::max(m, glm::distance(glm::dvec3(q), glm::dvec3(c)));
    return m;
  };
  const glm::vec3 ritter(centre), box = 0.5f * (lo + hi);
  const double r_ritter = radius_about(ritter), r_box = radius_about(box);
  const bool use_box = r_box < r_ritter;
  const double radius = use_box ? r_box : r_ritter;
  return {use_box ? box : ritter, static_cast<float>(radius) * (1.0f + 1e-6f) + 1e-9f};
}

}  // namespace sand
