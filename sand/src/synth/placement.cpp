#include "sand/synth/placement.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <mutex>
#include <numeric>
#include <stdexcept>

namespace sand::synth {

namespace {

constexpr double kPi = 3.14159265358979323846;

// Height of the centre of mass above the lowest point when `up` points up.
double height_above_support(std::span<const glm::vec3> v, const glm::dvec3& c, const glm::dvec3& up) {
  const glm::vec3 u(up);
  float lowest = std::numeric_limits<float>::max();
  for (const glm::vec3& p : v) lowest = std::min(lowest, glm::dot(p, u));
  return glm::dot(c, up) - static_cast<double>(lowest);
}

std::vector<glm::dvec3> fibonacci_sphere(int n) {
  std::vector<glm::dvec3> d(static_cast<size_t>(n));
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n, r = std::sqrt(std::max(0.0, 1.0 - z * z));
    d[static_cast<size_t>(i)] = {r * std::cos(golden * i), r * std::sin(golden * i), z};
  }
  return d;
}

// The 8 nearest lattice points of each point (brute force; n is a few thousand).
std::vector<std::array<int, 8>> neighbours(const std::vector<glm::dvec3>& d) {
  std::vector<std::array<int, 8>> out(d.size());
  std::vector<std::pair<double, int>> near;
  for (size_t i = 0; i < d.size(); ++i) {
    near.clear();
    for (size_t j = 0; j < d.size(); ++j)
      if (j != i) near.emplace_back(-glm::dot(d[i], d[j]), static_cast<int>(j));
    std::partial_sort(near.begin(), near.begin() + 8, near.end());
    for (int k = 0; k < 8; ++k) out[i][static_cast<size_t>(k)] = near[static_cast<size_t>(k)].second;
  }
  return out;
}

glm::dvec3 any_perpendicular(const glm::dvec3& u) {
  const glm::dvec3 a = std::abs(u.x) < 0.9 ? glm::dvec3(1, 0, 0) : glm::dvec3(0, 1, 0);
  return glm::normalize(glm::cross(u, a));
}

// Pattern search of h from a lattice minimum down to ~1e-5 rad. h is the maximum of linear
// functions of u, a cone at a face's normal with narrow valleys along the hull's edges, so the
// search tries 64 directions per step (8 stall on such valleys). Only vertices near the support
// plane can become the lowest within the search's reach; the rest are dropped first.
glm::dvec3 refine_minimum(std::span<const glm::vec3> all, const glm::dvec3& c, glm::dvec3 u, double step) {
  float lowest = std::numeric_limits<float>::max(), radius = 0;
  for (const glm::vec3& p : all) {
    lowest = std::min(lowest, glm::dot(p, glm::vec3(u)));
    radius = std::max(radius, glm::length(p - glm::vec3(c)));
  }
  // Turning u by at most `reach` lifts or lowers any vertex by at most 2 radius sin(reach / 2)
  // relative to another (generous: reach = 4 lattice steps).
  const double reach = std::min(1.5, 4 * step);
  const float band = 2.0f * radius * static_cast<float>(std::sin(reach));
  std::vector<glm::vec3> v;
  for (const glm::vec3& p : all)
    if (glm::dot(p, glm::vec3(u)) < lowest + band) v.push_back(p);
  double best = height_above_support(v, c, u);
  const glm::dvec3 u0 = u;
  while (step > 1e-5) {
    const glm::dvec3 e1 = any_perpendicular(u), e2 = glm::cross(u, e1);
    bool moved = false;
    for (int k = 0; k < 64 && !moved; ++k) {
      const double a = k * kPi / 32;
      const glm::dvec3 t = std::cos(a) * e1 + std::sin(a) * e2;
      const glm::dvec3 cand = glm::normalize(u * std::cos(step) + t * std::sin(step));
      if (std::acos(std::min(1.0, glm::dot(cand, u0))) > reach) continue;  // stay within the band's reach
      const double h = height_above_support(v, c, cand);
      if (h < best - 1e-12) {
        best = h;
        u = cand;
        moved = true;
      }
    }
    if (!moved) step *= 0.5;
  }
  return u;
}

// The check the quasi-static model implies: the centre of mass projects inside the convex hull
// of the points touching the table (within 1 mm), seen along `up`.
bool rests_stably(std::span<const glm::vec3> v, const glm::dvec3& c, const glm::dvec3& up) {
  const glm::dvec3 e1 = any_perpendicular(up), e2 = glm::cross(up, e1);
  double lowest = std::numeric_limits<double>::max();
  for (const glm::vec3& p : v) lowest = std::min(lowest, glm::dot(glm::dvec3(p), up));
  std::vector<glm::dvec2> contact;
  for (const glm::vec3& p : v)
    if (glm::dot(glm::dvec3(p), up) < lowest + 1e-3) contact.emplace_back(glm::dot(glm::dvec3(p), e1), glm::dot(glm::dvec3(p), e2));
  const Polygon hull = convex_hull_2d(std::move(contact));
  return hull.size() >= 3 && polygon_separation(hull, Polygon{glm::dvec2(glm::dot(c, e1), glm::dot(c, e2))}) < 0;
}

glm::dmat3 rotation_to_z(const glm::dvec3& up) {
  const glm::dvec3 z(0, 0, 1);
  const glm::dvec3 axis = glm::cross(up, z);
  const double s = glm::length(axis), c = glm::dot(up, z);
  if (s < 1e-12) return c > 0 ? glm::dmat3(1.0) : glm::dmat3(glm::dvec3(1, 0, 0), glm::dvec3(0, -1, 0), glm::dvec3(0, 0, -1));
  const glm::dvec3 k = axis / s;
  const glm::dmat3 K(glm::dvec3(0, k.z, -k.y), glm::dvec3(-k.z, 0, k.x), glm::dvec3(k.y, -k.x, 0));  // columns
  return glm::dmat3(1.0) + s * K + (1.0 - c) * K * K;  // Rodrigues
}

double cross2(const glm::dvec2& o, const glm::dvec2& a, const glm::dvec2& b) {
  return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
}

}  // namespace

glm::dvec2 polygon_centroid(const Polygon& p) {
  glm::dvec2 s(0.0);
  for (const glm::dvec2& q : p) s += q;
  return p.empty() ? s : s / static_cast<double>(p.size());
}

const StablePose& draw_stable_pose(std::span<const StablePose> poses, Rng& rng) {
  double u = rng.uniform(), acc = 0;
  for (const StablePose& p : poses)
    if ((acc += p.probability) > u) return p;
  return poses.back();
}

glm::dvec3 centre_of_mass(const Mesh& mesh) {
  // Signed tetrahedra against the origin: exact for a closed mesh.
  double volume = 0, area = 0;
  glm::dvec3 cv(0.0), ca(0.0);
  for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
    const glm::dvec3 a(mesh.positions[mesh.indices[t]]), b(mesh.positions[mesh.indices[t + 1]]),
        c(mesh.positions[mesh.indices[t + 2]]);
    const double v = glm::dot(a, glm::cross(b, c)) / 6.0;
    volume += v;
    cv += v * (a + b + c) / 4.0;
    const double s = 0.5 * glm::length(glm::cross(b - a, c - a));
    area += s;
    ca += s * (a + b + c) / 3.0;
  }
  // An open mesh's signed volume depends on the origin; trust it only if it is clearly positive
  // against the bounding box (a closed, outward-oriented mesh fills a good part of its box).
  glm::dvec3 lo(std::numeric_limits<double>::max()), hi(-std::numeric_limits<double>::max());
  for (const glm::vec3& p : mesh.positions) {
    lo = glm::min(lo, glm::dvec3(p));
    hi = glm::max(hi, glm::dvec3(p));
  }
  const glm::dvec3 ext = hi - lo;
  if (volume > 0.05 * ext.x * ext.y * ext.z) {
    const glm::dvec3 c = cv / volume;
    if (glm::all(glm::greaterThanEqual(c, lo)) && glm::all(glm::lessThanEqual(c, hi))) return c;
  }
  return area > 0 ? ca / area : (lo + hi) * 0.5;
}

std::vector<StablePose> stable_poses(const Mesh& mesh, const StablePoseOptions& options) {
  if (mesh.positions.empty() || mesh.indices.empty()) throw std::invalid_argument("stable_poses: empty mesh");
  const glm::dvec3 c = centre_of_mass(mesh);
  const std::vector<glm::dvec3> dirs = fibonacci_sphere(options.directions);
  std::vector<double> h(dirs.size());
  for (size_t i = 0; i < dirs.size(); ++i) h[i] = height_above_support(mesh.positions, c, dirs[i]);
  // The lattice and its neighbours depend only on its size: build them once per process.
  static std::mutex cache_mutex;
  static std::map<int, std::vector<std::array<int, 8>>> cache;
  const std::vector<std::array<int, 8>>* nb_ptr = nullptr;
  {
    const std::lock_guard<std::mutex> lock(cache_mutex);
    auto it = cache.find(options.directions);
    if (it == cache.end()) it = cache.emplace(options.directions, neighbours(dirs)).first;
    nb_ptr = &it->second;
  }
  const auto& nb = *nb_ptr;
  // Steepest descent on the lattice; each direction ends in a local minimum (its basin's root).
  std::vector<int> next(dirs.size());
  for (size_t i = 0; i < dirs.size(); ++i) {
    int best = static_cast<int>(i);
    for (int j : nb[i])
      if (h[static_cast<size_t>(j)] < h[static_cast<size_t>(best)]) best = j;
    next[i] = best;
  }
  std::vector<int> count(dirs.size(), 0);
  for (size_t i = 0; i < dirs.size(); ++i) {
    int r = static_cast<int>(i);
    while (next[static_cast<size_t>(r)] != r) r = next[static_cast<size_t>(r)];
    ++count[static_cast<size_t>(r)];
  }
  const double spacing = std::sqrt(4 * kPi / options.directions);
  std::vector<StablePose> poses;
  for (size_t i = 0; i < dirs.size(); ++i) {
    if (count[i] == 0) continue;
    StablePose p;
    // The search is confined near its start; when it ends at that border, go on from there.
    p.up = dirs[i];
    for (int round = 0; round < 20; ++round) {
      const glm::dvec3 next_up = refine_minimum(mesh.positions, c, p.up, spacing);
      const bool border = std::acos(std::min(1.0, glm::dot(next_up, p.up))) > 0.9 * std::min(1.5, 4 * spacing);
      p.up = next_up;
      if (!border) break;
    }
    if (!rests_stably(mesh.positions, c, p.up)) continue;
    p.probability = static_cast<double>(count[i]) / static_cast<double>(dirs.size());
    // Several lattice minima near one face refine to the same pose: merge them.
    bool merged = false;
    for (StablePose& q : poses)
      if (glm::dot(q.up, p.up) > std::cos(1.0 * kPi / 180)) {
        q.probability += p.probability;
        merged = true;
        break;
      }
    if (!merged) poses.push_back(p);
  }
  std::erase_if(poses, [&](const StablePose& p) { return p.probability < options.min_probability; });
  if (poses.empty()) {  // a sphere-like model with no dominant basin: rest on the lowest direction
    poses.push_back(StablePose{dirs[static_cast<size_t>(std::min_element(h.begin(), h.end()) - h.begin())], 1.0, 0});
  }
  double total = 0;
  for (const StablePose& p : poses) total += p.probability;
  for (StablePose& p : poses) {
    p.probability /= total;
    p.height = height_above_support(mesh.positions, c, p.up);
  }
  std::sort(poses.begin(), poses.end(), [](const StablePose& a, const StablePose& b) { return a.probability > b.probability; });
  return poses;
}

Polygon convex_hull_2d(std::vector<glm::dvec2> pts) {
  std::sort(pts.begin(), pts.end(), [](const glm::dvec2& a, const glm::dvec2& b) { return a.x < b.x || (a.x == b.x && a.y < b.y); });
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  if (pts.size() < 3) return pts;
  Polygon hull(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {  // Andrew's monotone chain, lower then upper hull
    while (k >= 2 && cross2(hull[k - 2], hull[k - 1], pts[i]) <= 0) --k;
    hull[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross2(hull[k - 2], hull[k - 1], pts[i - 1]) <= 0) --k;
    hull[k++] = pts[i - 1];
  }
  hull.resize(k - 1);
  return hull;
}

double polygon_area(const Polygon& p) {
  double a = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const glm::dvec2 &u = p[i], &w = p[(i + 1) % p.size()];
    a += u.x * w.y - u.y * w.x;
  }
  return 0.5 * std::abs(a);
}

double polygon_separation(const Polygon& a, const Polygon& b) {
  // Separating axis theorem over both polygons' edge normals: the largest gap along any of them.
  double best = -std::numeric_limits<double>::max();
  for (const Polygon* p : {&a, &b}) {
    for (size_t i = 0; i < p->size(); ++i) {
      const glm::dvec2 e = (*p)[(i + 1) % p->size()] - (*p)[i];
      const double len = glm::length(e);
      if (len < 1e-12) continue;
      const glm::dvec2 n(e.y / len, -e.x / len);
      double amin = std::numeric_limits<double>::max(), amax = -amin, bmin = amin, bmax = -amin;
      for (const glm::dvec2& q : a) amin = std::min(amin, glm::dot(q, n)), amax = std::max(amax, glm::dot(q, n));
      for (const glm::dvec2& q : b) bmin = std::min(bmin, glm::dot(q, n)), bmax = std::max(bmax, glm::dot(q, n));
      best = std::max(best, std::max(bmin - amax, amin - bmax));
    }
  }
  return best;
}

glm::dmat4 resting_pose(const Mesh& mesh, const StablePose& pose, double yaw, glm::dvec2 xy) {
  const glm::dmat3 align = rotation_to_z(glm::normalize(pose.up));
  const glm::dmat3 Rz(glm::dvec3(std::cos(yaw), std::sin(yaw), 0), glm::dvec3(-std::sin(yaw), std::cos(yaw), 0),
                      glm::dvec3(0, 0, 1));
  const glm::dmat3 R = Rz * align;
  double lowest = std::numeric_limits<double>::max();
  for (const glm::vec3& p : mesh.positions) lowest = std::min(lowest, (R * glm::dvec3(p)).z);
  glm::dmat4 T(R);
  T[3] = glm::dvec4(xy.x, xy.y, -lowest, 1.0);
  return T;
}

Polygon footprint(const Mesh& mesh, const glm::dmat4& T_table_obj) {
  std::vector<glm::dvec2> pts;
  pts.reserve(mesh.positions.size());
  for (const glm::vec3& p : mesh.positions) {
    const glm::dvec4 q = T_table_obj * glm::dvec4(glm::dvec3(p), 1.0);
    pts.emplace_back(q.x, q.y);
  }
  return convex_hull_2d(std::move(pts));
}

std::vector<Placement> place_objects(std::span<const Mesh> meshes, std::span<const std::vector<StablePose>> poses,
                                     std::span<const size_t> models, Rng& rng, const PlacementOptions& options) {
  // Draw every object's resting pose first: their footprint areas set the scatter disc.
  std::vector<const StablePose*> chosen;
  std::vector<Polygon> base;  // footprint at yaw 0 and the origin; yaw about z only turns it
  double area = 0;
  for (size_t m : models) {
    if (m >= meshes.size() || m >= poses.size() || poses[m].empty())
      throw std::invalid_argument("place_objects: model index out of range or without stable poses");
    const StablePose* pick = &draw_stable_pose(poses[m], rng);
    chosen.push_back(pick);
    base.push_back(footprint(meshes[m], resting_pose(meshes[m], *pick, 0.0, {0, 0})));
    area += polygon_area(base.back());
  }
  double radius = std::sqrt(options.spread * area / kPi);
  std::vector<Placement> out;
  for (size_t i = 0; i < models.size(); ++i) {
    for (int attempt = 0;; ++attempt) {
      if (attempt > 0 && attempt % options.attempts == 0) radius *= 1.1;
      const double yaw = rng.uniform(0, 2 * kPi);
      const double r = radius * std::sqrt(rng.uniform()), phi = rng.uniform(0, 2 * kPi);
      const double cy = std::cos(yaw), sy = std::sin(yaw);
      Polygon poly;
      for (const glm::dvec2& q : base[i]) poly.emplace_back(cy * q.x - sy * q.y, sy * q.x + cy * q.y);
      // Put the footprint's centre (not the model origin) at the drawn point.
      const glm::dvec2 xy = glm::dvec2(r * std::cos(phi), r * std::sin(phi)) - polygon_centroid(poly);
      for (glm::dvec2& q : poly) q += xy;
      bool free = true;
      for (const Placement& q : out) free = free && polygon_separation(poly, q.footprint) >= options.min_gap;
      if (free) {
        out.push_back(Placement{models[i], resting_pose(meshes[models[i]], *chosen[i], yaw, xy), std::move(poly)});
        break;
      }
    }
  }
  return out;
}

}  // namespace sand::synth
