// Per-triangle albedo of a level of detail, from the full model's texture, vertex colours and
// base-colour factor (mesh.hpp triangle_albedo).
#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "sand/engine/color_renderer.hpp"
#include "sand/engine/mesh.hpp"

namespace sand {


namespace {

bool mesh_has_colours(const Mesh& m) {
  const glm::vec4 f = m.base_color_factor;
  return m.base_color_texture.has_value() || !m.colors.empty() || f.r != f.g || f.g != f.b;
}

// Albedo (linear RGB) of the full mesh at barycentric b of triangle t, as color_renderer.hpp defines it.
glm::vec3 albedo_at(const Mesh& m, size_t t, const glm::vec3& b) {
  const uint32_t i0 = m.indices[3 * t], i1 = m.indices[3 * t + 1], i2 = m.indices[3 * t + 2];
  glm::vec3 a = glm::vec3(m.base_color_factor);
  if (m.base_color_texture && m.uvs.size() == m.positions.size())
    a *= sample_texture_linear(*m.base_color_texture, b.x * m.uvs[i0] + b.y * m.uvs[i1] + b.z * m.uvs[i2]);
  if (m.colors.size() == m.positions.size())
    a *= glm::vec3(b.x * m.colors[i0] + b.y * m.colors[i1] + b.z * m.colors[i2]);
  return a;
}

struct CellKey {
  int x, y, z;
  bool operator==(const CellKey&) const = default;
};
struct CellHash {
  size_t operator()(const CellKey& k) const {
    return (static_cast<size_t>(k.x) * 73856093u) ^ (static_cast<size_t>(k.y) * 19349663u) ^ (static_cast<size_t>(k.z) * 83492791u);
  }
};

}  // namespace

std::vector<glm::vec4> triangle_albedo(const Mesh& full, const Mesh& lod) {
  const size_t n = lod.triangle_count();
  std::vector<glm::vec4> out(n, glm::vec4(0.0f));
  if (!mesh_has_colours(full) || n == 0 || full.triangle_count() == 0) return out;
  // LOD triangle centroids in a hash grid whose cell is about twice the mean LOD edge.
  std::vector<glm::vec3> centre(n);
  double edge = 0;
  for (size_t t = 0; t < n; ++t) {
    const glm::vec3 a = lod.positions[lod.indices[3 * t]], b = lod.positions[lod.indices[3 * t + 1]],
                    c = lod.positions[lod.indices[3 * t + 2]];
    centre[t] = (a + b + c) / 3.0f;
    edge += glm::length(b - a) + glm::length(c - b) + glm::length(a - c);
  }
  const float cell = std::max(static_cast<float>(2.0 * edge / (3.0 * static_cast<double>(n))), 1e-4f);
  const auto key = [&](const glm::vec3& p) {
    return CellKey{static_cast<int>(std::floor(p.x / cell)), static_cast<int>(std::floor(p.y / cell)),
                   static_cast<int>(std::floor(p.z / cell))};
  };
  std::unordered_map<CellKey, std::vector<uint32_t>, CellHash> grid;
  for (size_t t = 0; t < n; ++t) grid[key(centre[t])].push_back(static_cast<uint32_t>(t));
  // Each full triangle's mean albedo (its corners and centroid), area-weighted into the LOD
  // triangle whose centroid is nearest (searched in the 27 cells around, then everywhere).
  std::vector<glm::dvec4> sum(n, glm::dvec4(0.0));
  glm::dvec3 total(0.0);
  double total_area = 0;
  for (size_t t = 0; t < full.triangle_count(); ++t) {
    const glm::vec3 a = full.positions[full.indices[3 * t]], b = full.positions[full.indices[3 * t + 1]],
                    c = full.positions[full.indices[3 * t + 2]];
    const double area = 0.5 * glm::length(glm::cross(b - a, c - a));
    if (!(area > 0)) continue;
    const glm::vec3 p = (a + b + c) / 3.0f;
    const glm::vec3 col = (albedo_at(full, t, {1, 0, 0}) + albedo_at(full, t, {0, 1, 0}) + albedo_at(full, t, {0, 0, 1}) +
                           albedo_at(full, t, glm::vec3(1.0f / 3.0f))) / 4.0f;
    const CellKey k = key(p);
    int64_t best = -1;
    float best_d = 0;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find(CellKey{k.x + dx, k.y + dy, k.z + dz});
          if (it == grid.end()) continue;
          for (uint32_t j : it->second) {
            const glm::vec3 d = centre[j] - p;
            const float d2 = glm::dot(d, d);
            if (best < 0 || d2 < best_d) { best = j; best_d = d2; }
          }
        }
    if (best < 0)
      for (size_t j = 0; j < n; ++j) {
        const glm::vec3 d = centre[j] - p;
        const float d2 = glm::dot(d, d);
        if (best < 0 || d2 < best_d) { best = static_cast<int64_t>(j); best_d = d2; }
      }
    sum[static_cast<size_t>(best)] += glm::dvec4(glm::dvec3(col) * area, area);
    total += glm::dvec3(col) * area;
    total_area += area;
  }
  const glm::vec3 mean = total_area > 0 ? glm::vec3(total / total_area) : glm::vec3(0.0f);
  for (size_t t = 0; t < n; ++t) {
    const glm::vec3 a = sum[t].w > 0 ? glm::vec3(glm::dvec3(sum[t]) / sum[t].w) : mean;
    // Too dark to have a hue worth comparing (largest linear channel under 0.01): not compared.
    out[t] = glm::vec4(a, std::max({a.r, a.g, a.b}) >= 0.01f ? 1.0f : 0.0f);
  }
  return out;
}

}  // namespace sand
