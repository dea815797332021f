#include "sand/synth/hard_layout.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <stdexcept>

namespace sand::synth {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTargetHeight = 0.03;  // the cameras' target above the table (scene_writer.cpp)

std::vector<glm::dvec3> transformed(const Mesh& m, const glm::dmat4& T) {
  std::vector<glm::dvec3> out;
  out.reserve(m.positions.size());
  for (const glm::vec3& p : m.positions) out.emplace_back(T * glm::dvec4(glm::dvec3(p), 1.0));
  return out;
}

glm::dmat4 translate(glm::dvec3 t) {
  glm::dmat4 T(1.0);
  T[3] = glm::dvec4(t, 1.0);
  return T;
}

glm::dmat4 rotate_z(double yaw) {
  glm::dmat4 T(1.0);
  T[0] = glm::dvec4(std::cos(yaw), std::sin(yaw), 0, 0);
  T[1] = glm::dvec4(-std::sin(yaw), std::cos(yaw), 0, 0);
  return T;
}

// Rotation about the y axis that moves +z towards +x by `theta`.
glm::dmat4 tilt_y(double theta) {
  glm::dmat4 T(1.0);
  T[0] = glm::dvec4(std::cos(theta), 0, -std::sin(theta), 0);
  T[2] = glm::dvec4(std::sin(theta), 0, std::cos(theta), 0);
  return T;
}

// How far the point lies inside the convex polygon (> 0 inside, metres to the nearest edge).
double depth_inside(const Polygon& hull, glm::dvec2 q) {
  if (hull.size() < 3) return -std::numeric_limits<double>::max();
  return -polygon_separation(hull, Polygon{q});
}

glm::dvec3 unit_perpendicular(const glm::dvec3& u) {
  const glm::dvec3 a = std::abs(u.x) < 0.9 ? glm::dvec3(1, 0, 0) : glm::dvec3(0, 1, 0);
  return glm::normalize(glm::cross(u, a));
}

double cross2(glm::dvec2 a, glm::dvec2 b) { return a.x * b.y - a.y * b.x; }

// A uniform grid of buckets over a rectangle of the plane across the sweep direction.
class Grid2 {
 public:
  Grid2(glm::dvec2 lo, glm::dvec2 hi, int across) : lo_(lo) {
    const glm::dvec2 ext = hi - lo;
    cell_ = std::max({ext.x, ext.y, 1e-9}) / across;
    nu_ = std::max(1, static_cast<int>(std::ceil(ext.x / cell_)));
    nv_ = std::max(1, static_cast<int>(std::ceil(ext.y / cell_)));
    cells_.resize(static_cast<size_t>(nu_) * static_cast<size_t>(nv_));
  }
  // The cells the box [a, b] overlaps; false when it misses the grid.
  bool range(glm::dvec2 a, glm::dvec2 b, int& i0, int& i1, int& j0, int& j1) const {
    const double fu0 = (a.x - lo_.x) / cell_, fu1 = (b.x - lo_.x) / cell_;
    const double fv0 = (a.y - lo_.y) / cell_, fv1 = (b.y - lo_.y) / cell_;
    if (fu1 < 0 || fv1 < 0 || fu0 >= nu_ || fv0 >= nv_) return false;
    i0 = std::max(0, static_cast<int>(std::floor(fu0)));
    i1 = std::min(nu_ - 1, static_cast<int>(std::floor(fu1)));
    j0 = std::max(0, static_cast<int>(std::floor(fv0)));
    j1 = std::min(nv_ - 1, static_cast<int>(std::floor(fv1)));
    return true;
  }
  void insert(uint32_t id, glm::dvec2 a, glm::dvec2 b) {
    int i0, i1, j0, j1;
    if (!range(a, b, i0, i1, j0, j1)) return;
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) cells_[static_cast<size_t>(j) * static_cast<size_t>(nu_) + static_cast<size_t>(i)].push_back(id);
  }
  const std::vector<uint32_t>& at(int i, int j) const {
    return cells_[static_cast<size_t>(j) * static_cast<size_t>(nu_) + static_cast<size_t>(i)];
  }

 private:
  glm::dvec2 lo_;
  double cell_ = 1;
  int nu_ = 1, nv_ = 1;
  std::vector<std::vector<uint32_t>> cells_;
};

// A mesh at its pose: table-frame vertices, their coordinates along the sweep (s) and across it (uv).
struct SweptMesh {
  const Mesh* mesh = nullptr;
  std::vector<glm::dvec3> p;
  std::vector<double> s;
  std::vector<glm::dvec2> uv;
  std::vector<std::pair<uint32_t, uint32_t>> edges;  // unique vertex pairs of the triangles
  glm::dvec2 lo{std::numeric_limits<double>::max()}, hi{-std::numeric_limits<double>::max()};
};

SweptMesh swept(const Mesh& m, const glm::dmat4& T, const glm::dvec3& d, const glm::dvec3& e1, const glm::dvec3& e2) {
  SweptMesh out;
  out.mesh = &m;
  out.p = transformed(m, T);
  for (const glm::dvec3& q : out.p) {
    out.s.push_back(glm::dot(q, d));
    out.uv.emplace_back(glm::dot(q, e1), glm::dot(q, e2));
    out.lo = glm::min(out.lo, out.uv.back());
    out.hi = glm::max(out.hi, out.uv.back());
  }
  for (size_t t = 0; t + 2 < m.indices.size(); t += 3)
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = m.indices[t + static_cast<size_t>(k)], b = m.indices[t + static_cast<size_t>((k + 1) % 3)];
      out.edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(out.edges.begin(), out.edges.end());
  out.edges.erase(std::unique(out.edges.begin(), out.edges.end()), out.edges.end());
  return out;
}

// Props and objects that move together, in a local frame (yaw 0, near the origin).
struct Group {
  struct Object {
    size_t slot;  // position in `models`
    glm::dmat4 T;
    Rest rest;    // support: index into prims (on_primitive, leaning) or a slot (on_object)
  };
  std::vector<Object> objects;
  std::vector<Primitive> prims;
  std::vector<glm::dvec2> points;  // every part's footprint points
};

struct ObjectDraw {
  const Mesh* mesh;
  glm::dvec3 com;
  const StablePose* pose;
  glm::dmat4 T0;  // resting on the table at yaw 0, model origin at xy 0
};

// The upper object's contacts on the lower's top plane at H (see the header); true when its
// centre of mass lies inside their hull by `margin`.
bool supported_on(const std::vector<glm::dvec3>& lower, const std::vector<glm::dvec3>& upper, glm::dvec2 com, double H,
                  double tol, double margin) {
  std::vector<glm::dvec2> low, up;
  for (const glm::dvec3& v : lower)
    if (v.z >= H - tol) low.emplace_back(v.x, v.y);
  for (const glm::dvec3& v : upper)
    if (v.z <= H + tol) up.emplace_back(v.x, v.y);
  const Polygon hl = convex_hull_2d(low), hu = convex_hull_2d(up);
  std::vector<glm::dvec2> contacts;
  for (const glm::dvec2& q : low)
    if (depth_inside(hu, q) >= 0) contacts.push_back(q);
  for (const glm::dvec2& q : up)
    if (depth_inside(hl, q) >= 0) contacts.push_back(q);
  return depth_inside(convex_hull_2d(contacts), com) >= margin;
}

// An object on another: the upper's centre of mass over a random point of the lower's top; up to
// 30 draws. The lower rests at `lower.T0`.
std::optional<glm::dmat4> stack_on_object(const ObjectDraw& lower, const ObjectDraw& upper, Rng& rng,
                                          const HardOptions& o, double& H) {
  const std::vector<glm::dvec3> lv = transformed(*lower.mesh, lower.T0);
  H = -std::numeric_limits<double>::max();
  for (const glm::dvec3& v : lv) H = std::max(H, v.z);
  std::vector<glm::dvec2> top;
  for (const glm::dvec3& v : lv)
    if (v.z >= H - o.contact_tolerance) top.emplace_back(v.x, v.y);
  const Polygon hull = convex_hull_2d(top);
  if (hull.size() < 3 || polygon_area(hull) < 4e-4) return std::nullopt;  // under 2 x 2 cm
  glm::dvec2 lo(std::numeric_limits<double>::max()), hi(-std::numeric_limits<double>::max());
  for (const glm::dvec2& q : hull) lo = glm::min(lo, q), hi = glm::max(hi, q);
  for (int attempt = 0; attempt < 30; ++attempt) {
    const glm::dvec2 target(rng.uniform(lo.x, hi.x), rng.uniform(lo.y, hi.y));
    const double yaw = rng.uniform(0, 2 * kPi);
    if (depth_inside(hull, target) < o.support_margin) continue;
    const glm::dmat4 Tr = resting_pose(*upper.mesh, *upper.pose, yaw, {0, 0});
    const glm::dvec4 c = Tr * glm::dvec4(upper.com, 1.0);
    const glm::dmat4 T = translate({target.x - c.x, target.y - c.y, H}) * Tr;
    if (supported_on(lv, transformed(*upper.mesh, T), target, H, o.contact_tolerance, o.support_margin)) return T;
  }
  return std::nullopt;
}

// An object leaning against a box on its +x side (see the header). Returns the object's pose and
// the box; up to 40 draws of edge and tilt.
std::optional<std::pair<glm::dmat4, Primitive>> lean_on_box(const ObjectDraw& d, Rng& rng, const HardOptions& o) {
  const double tol = o.contact_tolerance;
  std::vector<glm::dvec2> base;
  for (const glm::dvec3& v : transformed(*d.mesh, d.T0))
    if (v.z < tol) base.emplace_back(v.x, v.y);
  const Polygon contact = convex_hull_2d(base);
  if (contact.size() < 3) return std::nullopt;
  for (int attempt = 0; attempt < 40; ++attempt) {
    const size_t k = static_cast<size_t>(rng.uniform_int(0, static_cast<int>(contact.size()) - 1));
    const glm::dvec2 e = contact[(k + 1) % contact.size()] - contact[k];
    const double theta = rng.uniform(5, 75) * kPi / 180;
    if (glm::length(e) < 0.01) continue;
    const glm::dvec2 n(e.y, -e.x);  // outward (counter-clockwise polygon)
    const glm::dmat4 R = tilt_y(theta) * rotate_z(-std::atan2(n.y, n.x)) * d.T0;
    std::vector<glm::dvec3> v = transformed(*d.mesh, R);
    double zmin = std::numeric_limits<double>::max(), xmax = -zmin;
    for (const glm::dvec3& p : v) zmin = std::min(zmin, p.z), xmax = std::max(xmax, p.x);
    const glm::dmat4 T = translate({-xmax, 0, -zmin}) * R;
    for (glm::dvec3& p : v) p -= glm::dvec3(xmax, 0, zmin);
    double fx0 = 1e9, fx1 = -1e9, fy0 = 1e9, fy1 = -1e9, wy = 0, wz = 0, ylo = 1e9, yhi = -1e9;
    int wall_n = 0;
    for (const glm::dvec3& p : v) {
      ylo = std::min(ylo, p.y), yhi = std::max(yhi, p.y);
      if (p.z < tol) fx0 = std::min(fx0, p.x), fx1 = std::max(fx1, p.x), fy0 = std::min(fy0, p.y), fy1 = std::max(fy1, p.y);
      if (p.x > -tol) wy += p.y, wz = std::max(wz, p.z), ++wall_n;
    }
    wy /= std::max(wall_n, 1);  // where along the face the wall pushes
    const glm::dvec4 c = T * glm::dvec4(d.com, 1.0);
    // The foot band (vertices within tol of the table; a scanned edge is rounded over a few mm):
    // gravity must turn the object into the wall about every foot point, and the friction bound
    // holds for the farthest one.
    const double dist = c.x - fx1, lever = c.x - fx0;
    double wall_low = std::numeric_limits<double>::max();  // the lowest wall contact: the lever arm
    for (const glm::dvec3& p : v)
      if (p.x > -tol) wall_low = std::min(wall_low, p.z);
    const bool line_foot = fx1 - fx0 < 0.01 && fy1 - fy0 >= 0.01;
    const bool spans = c.y > fy0 + o.support_margin && c.y < fy1 - o.support_margin && wy > fy0 && wy < fy1;
    if (!line_foot || !spans || wall_low < 0.01 || dist < 0.003 || lever > o.friction * wall_low) continue;
    Primitive box;
    box.role = Primitive::Role::wall;
    box.size = {rng.uniform(0.03, 0.12), (yhi - ylo) + rng.uniform(0.02, 0.08), wz + rng.uniform(0.01, 0.06)};
    box.T_table_prim = translate({0.5 * box.size.x, 0.5 * (ylo + yhi), 0.0});
    return std::make_pair(T, box);
  }
  return std::nullopt;
}

Primitive free_prop(Rng& rng) {
  Primitive p;
  p.role = Primitive::Role::distractor;
  const double u = rng.uniform();
  if (u < 0.45) {
    p.shape = Primitive::Shape::box;
    p.size = {rng.uniform(0.04, 0.14), rng.uniform(0.04, 0.14), rng.uniform(0.03, 0.14)};
  } else if (u < 0.8) {
    p.shape = Primitive::Shape::cylinder;
    const double dia = rng.uniform(0.04, 0.10);
    p.size = {dia, dia, rng.uniform(0.05, 0.15)};
  } else {  // small clutter
    p.shape = rng.uniform() < 0.5 ? Primitive::Shape::box : Primitive::Shape::cylinder;
    const double a = rng.uniform(0.02, 0.05), b = p.shape == Primitive::Shape::box ? rng.uniform(0.02, 0.05) : a;
    p.size = {a, b, rng.uniform(0.02, 0.05)};
  }
  return p;
}

void add_points(std::vector<glm::dvec2>& pts, const Polygon& p) { pts.insert(pts.end(), p.begin(), p.end()); }

}  // namespace

const char* to_string(Rest::Kind k) {
  switch (k) {
    case Rest::Kind::on_primitive: return "on_box";
    case Rest::Kind::on_object: return "on_object";
    case Rest::Kind::leaning: return "leaning";
    default: return "table";
  }
}

SweepResult sweep_contact(const Mesh& moving, const glm::dmat4& T_moving, const Mesh& fixed, const glm::dmat4& T_fixed,
                          glm::dvec3 dir, double tolerance) {
  dir = glm::normalize(dir);
  const glm::dvec3 e1 = unit_perpendicular(dir), e2 = glm::cross(dir, e1);
  const SweptMesh m = swept(moving, T_moving, dir, e1, e2), f = swept(fixed, T_fixed, dir, e1, e2);
  SweepResult out;
  // Only what lies across from the other can touch it: the overlap of the two across-boxes.
  const glm::dvec2 lo = glm::max(m.lo, f.lo) - 1e-7, hi = glm::min(m.hi, f.hi) + 1e-7;
  if (lo.x > hi.x || lo.y > hi.y) return out;
  const auto inside = [&](glm::dvec2 a, glm::dvec2 b) { return b.x >= lo.x && b.y >= lo.y && a.x <= hi.x && a.y <= hi.y; };
  struct Hit {
    double t;
    glm::dvec3 point, normal;
  };
  std::vector<Hit> hits;
  double best = std::numeric_limits<double>::max();
  const auto record = [&](double t, const glm::dvec3& point, glm::dvec3 normal) {
    if (t < -1e-9 || t > best + tolerance) return;
    const double len = glm::length(normal);
    if (len < 1e-300) return;
    normal /= len;
    if (glm::dot(normal, dir) > 0) normal = -normal;
    best = std::min(best, t);
    hits.push_back({t, point, normal});
  };
  constexpr int kAcross = 192;
  // Vertices of one cast onto the triangles of the other: `sign` +1 casts m's vertices along dir
  // onto f, -1 casts f's vertices along -dir onto m.
  const auto vertex_face = [&](const SweptMesh& tri, const SweptMesh& pts, double sign) {
    Grid2 grid(lo, hi, kAcross);
    const std::vector<uint32_t>& idx = tri.mesh->indices;
    for (size_t t = 0; t + 2 < idx.size(); t += 3) {
      const glm::dvec2 &a = tri.uv[idx[t]], &b = tri.uv[idx[t + 1]], &c = tri.uv[idx[t + 2]];
      const glm::dvec2 bl = glm::min(a, glm::min(b, c)), bh = glm::max(a, glm::max(b, c));
      if (inside(bl, bh)) grid.insert(static_cast<uint32_t>(t / 3), bl, bh);
    }
    for (size_t v = 0; v < pts.p.size(); ++v) {
      const glm::dvec2 q = pts.uv[v];
      int i0, i1, j0, j1;
      if (!inside(q, q) || !grid.range(q, q, i0, i1, j0, j1)) continue;
      for (uint32_t t : grid.at(i0, j0)) {
        const uint32_t ia = idx[3 * t], ib = idx[3 * t + 1], ic = idx[3 * t + 2];
        const glm::dvec2 &a = tri.uv[ia], &b = tri.uv[ib], &c = tri.uv[ic];
        const double area = cross2(b - a, c - a);
        if (std::abs(area) < 1e-16) continue;  // edge-on: its contacts are edge-edge ones
        const double wa = cross2(b - q, c - q) / area, wb = cross2(c - q, a - q) / area, wc = 1 - wa - wb;
        if (wa < -1e-9 || wb < -1e-9 || wc < -1e-9) continue;
        const double st = wa * tri.s[ia] + wb * tri.s[ib] + wc * tri.s[ic];
        const double t_hit = sign * (st - pts.s[v]);
        const glm::dvec3 normal = glm::cross(tri.p[ib] - tri.p[ia], tri.p[ic] - tri.p[ia]);
        // The contact point on the fixed mesh, with the moving one moved by t_hit.
        const glm::dvec3 point = sign > 0 ? pts.p[v] + t_hit * dir : pts.p[v];
        record(t_hit, point, normal);
      }
    }
  };
  vertex_face(f, m, +1);
  vertex_face(m, f, -1);
  // Edges of m swept along dir against the edges of f: where their projections cross.
  {
    Grid2 grid(lo, hi, kAcross);
    for (size_t k = 0; k < f.edges.size(); ++k) {
      const glm::dvec2 &a = f.uv[f.edges[k].first], &b = f.uv[f.edges[k].second];
      const glm::dvec2 bl = glm::min(a, b), bh = glm::max(a, b);
      if (inside(bl, bh)) grid.insert(static_cast<uint32_t>(k), bl, bh);
    }
    std::vector<uint32_t> seen;
    for (const auto& [pa, pb] : m.edges) {
      const glm::dvec2 p0 = m.uv[pa], r = m.uv[pb] - p0;
      const glm::dvec2 bl = glm::min(p0, m.uv[pb]), bh = glm::max(p0, m.uv[pb]);
      int i0, i1, j0, j1;
      if (!inside(bl, bh) || !grid.range(bl, bh, i0, i1, j0, j1)) continue;
      seen.clear();
      for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i)
          for (uint32_t k : grid.at(i, j)) seen.push_back(k);
      std::sort(seen.begin(), seen.end());
      seen.erase(std::unique(seen.begin(), seen.end()), seen.end());
      for (uint32_t k : seen) {
        const uint32_t qa = f.edges[k].first, qb = f.edges[k].second;
        const glm::dvec2 q0 = f.uv[qa], w = f.uv[qb] - q0;
        const double den = cross2(r, w);
        if (std::abs(den) <= 1e-12 * glm::length(r) * glm::length(w)) continue;  // parallel: vertex-face covers it
        // Interior crossings only: at an endpoint a vertex meets an edge, which vertex_face finds
        // (with the face's normal, where the edges' common normal would be arbitrary).
        const double alpha = cross2(q0 - p0, w) / den, beta = cross2(q0 - p0, r) / den;
        constexpr double kEnd = 1e-9;
        if (alpha <= kEnd || alpha >= 1 - kEnd || beta <= kEnd || beta >= 1 - kEnd) continue;
        const double sp = m.s[pa] + alpha * (m.s[pb] - m.s[pa]), sq = f.s[qa] + beta * (f.s[qb] - f.s[qa]);
        const glm::dvec3 point = f.p[qa] + beta * (f.p[qb] - f.p[qa]);
        record(sq - sp, point, glm::cross(m.p[pb] - m.p[pa], f.p[qb] - f.p[qa]));
      }
    }
  }
  if (hits.empty()) return out;
  out.hit = true;
  out.distance = std::max(0.0, best);
  for (const Hit& h : hits)
    if (h.t <= best + tolerance) out.contacts.push_back({h.point, h.normal, h.t});
  return out;
}

HardLayout place_hard(std::span<const Mesh> meshes, std::span<const std::vector<StablePose>> poses,
                      std::span<const size_t> models, Rng& rng, const PlacementOptions& placement,
                      const CameraOptions& camera, const HardOptions& o) {
  std::vector<ObjectDraw> draws;
  for (size_t m : models) {
    if (m >= meshes.size() || m >= poses.size() || poses[m].empty())
      throw std::invalid_argument("place_hard: model index out of range or without stable poses");
    const StablePose& pose = draw_stable_pose(poses[m], rng);
    draws.push_back({&meshes[m], centre_of_mass(meshes[m]), &pose, resting_pose(meshes[m], pose, 0.0, {0, 0})});
  }
  // Each object's role; stacked ones look for a lower object among the table-standing ones.
  enum class Role { table, stack, lean };
  std::vector<Role> roles;
  for (size_t i = 0; i < models.size(); ++i) {
    const double u = rng.uniform();
    roles.push_back(u < o.stack_probability ? Role::stack : u < o.stack_probability + o.lean_probability ? Role::lean : Role::table);
  }
  std::vector<Group> groups;
  std::vector<std::optional<size_t>> group_of(models.size());  // a table-standing object's group
  std::vector<bool> carries(models.size(), false);
  const auto object_group = [&](size_t i, glm::dmat4 T) {
    Group g;
    g.objects.push_back({i, T, Rest{}});
    add_points(g.points, footprint(*draws[i].mesh, T));
    group_of[i] = groups.size();
    groups.push_back(std::move(g));
  };
  std::vector<size_t> stacked;
  for (size_t i = 0; i < models.size(); ++i) {
    if (roles[i] == Role::lean) {
      if (auto lean = lean_on_box(draws[i], rng, o)) {
        Group g;
        g.prims.push_back(lean->second);
        g.objects.push_back({i, lean->first, Rest{Rest::Kind::leaning, 0, 0.0}});
        add_points(g.points, footprint(*draws[i].mesh, lean->first));
        add_points(g.points, primitive_footprint(lean->second));
        groups.push_back(std::move(g));
        continue;
      }
      roles[i] = Role::table;
    }
    if (roles[i] == Role::stack) {
      stacked.push_back(i);
      continue;
    }
    object_group(i, draws[i].T0);
  }
  for (size_t i : stacked) {
    // First on a table-standing object that carries nothing yet (in random order), else on a box.
    std::vector<size_t> lowers;
    for (size_t j = 0; j < models.size(); ++j)
      if (group_of[j] && !carries[j] && groups[*group_of[j]].objects.size() == 1) lowers.push_back(j);
    for (size_t k = 0; k + 1 < lowers.size(); ++k)
      std::swap(lowers[k], lowers[k + static_cast<size_t>(rng.uniform_int(0, static_cast<int>(lowers.size() - k) - 1))]);
    bool done = false;
    for (size_t j : lowers) {
      double H = 0;
      if (auto T = stack_on_object(draws[j], draws[i], rng, o, H)) {
        Group& g = groups[*group_of[j]];
        g.objects.push_back({i, *T, Rest{Rest::Kind::on_object, j, H}});
        add_points(g.points, footprint(*draws[i].mesh, *T));
        carries[j] = true;
        done = true;
        break;
      }
    }
    if (done) continue;
    const Polygon f = footprint(*draws[i].mesh, draws[i].T0);
    glm::dvec2 lo(std::numeric_limits<double>::max()), hi(-std::numeric_limits<double>::max());
    for (const glm::dvec2& q : f) lo = glm::min(lo, q), hi = glm::max(hi, q);
    Primitive box;
    box.role = Primitive::Role::support;
    box.size = {hi.x - lo.x + 2 * rng.uniform(0.005, 0.04), hi.y - lo.y + 2 * rng.uniform(0.005, 0.04), rng.uniform(0.02, 0.08)};
    box.T_table_prim = translate({0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), 0.0});
    Group g;
    g.prims.push_back(box);
    const glm::dmat4 T = translate({0, 0, box.size.z}) * draws[i].T0;
    g.objects.push_back({i, T, Rest{Rest::Kind::on_primitive, 0, box.size.z}});
    add_points(g.points, primitive_footprint(box));
    groups.push_back(std::move(g));
  }
  const int distractors = rng.uniform_int(o.min_distractors, std::max(o.min_distractors, o.max_distractors));
  for (int k = 0; k < distractors; ++k) {
    Group g;
    g.prims.push_back(free_prop(rng));
    add_points(g.points, primitive_footprint(g.prims.back()));
    groups.push_back(std::move(g));
  }

  // Scatter the groups in a disc as place_objects does (footprints min_gap apart).
  std::vector<Polygon> local;
  double area = 0;
  for (const Group& g : groups) {
    local.push_back(convex_hull_2d(g.points));
    area += polygon_area(local.back());
  }
  double radius = std::sqrt(o.spread * area / kPi);
  HardLayout out;
  out.placements.resize(models.size());
  out.rests.resize(models.size());
  std::vector<Polygon> placed;
  for (size_t gi = 0; gi < groups.size(); ++gi) {
    for (int attempt = 0;; ++attempt) {
      if (attempt > 0 && attempt % placement.attempts == 0) radius *= 1.1;
      const double yaw = rng.uniform(0, 2 * kPi);
      const double r = radius * std::sqrt(rng.uniform()), phi = rng.uniform(0, 2 * kPi);
      const glm::dmat4 R = rotate_z(yaw);
      Polygon poly;
      for (const glm::dvec2& q : local[gi]) poly.emplace_back(glm::dvec2(R * glm::dvec4(q, 0, 1)));
      const glm::dvec2 xy = glm::dvec2(r * std::cos(phi), r * std::sin(phi)) - polygon_centroid(poly);
      for (glm::dvec2& q : poly) q += xy;
      bool free = true;
      for (const Polygon& q : placed) free = free && polygon_separation(poly, q) >= placement.min_gap;
      if (!free) continue;
      const glm::dmat4 G = translate({xy, 0}) * R;
      const size_t prim0 = out.primitives.size();
      for (Primitive p : groups[gi].prims) {
        p.T_table_prim = G * p.T_table_prim;
        out.primitives.push_back(p);
      }
      for (const Group::Object& ob : groups[gi].objects) {
        const glm::dmat4 T = G * ob.T;
        out.placements[ob.slot] = Placement{models[ob.slot], T, footprint(*draws[ob.slot].mesh, T)};
        Rest rest = ob.rest;
        if (rest.kind == Rest::Kind::on_primitive || rest.kind == Rest::Kind::leaning) rest.support += prim0;
        out.rests[ob.slot] = rest;
      }
      placed.push_back(std::move(poly));
      break;
    }
  }

  glm::dvec2 sum(0.0);
  size_t count = 0;
  for (const Placement& p : out.placements)
    for (const glm::dvec2& q : p.footprint) sum += q, ++count;
  out.centre = sum / static_cast<double>(std::max<size_t>(count, 1));

  // The scene's view direction, then occluders across its line of sight just outside the clutter.
  out.view_azimuth = rng.uniform(0, 2 * kPi);
  out.view_elevation = rng.uniform(camera.min_elevation_deg, camera.max_elevation_deg) * kPi / 180;
  double extent = 0;  // of the groups about the centre
  for (const Polygon& q : placed)
    for (const glm::dvec2& v : q) extent = std::max(extent, glm::length(v - out.centre));
  const int occluders = rng.uniform_int(o.min_occluders, std::max(o.min_occluders, o.max_occluders));
  for (int k = 0; k < occluders; ++k) {
    Primitive p;
    p.role = Primitive::Role::occluder;
    const double width = rng.uniform(o.occluder_min_width, o.occluder_max_width);
    const double reach = rng.uniform(o.occluder_min_reach, o.occluder_max_reach);
    const double gap = rng.uniform(o.occluder_min_gap, o.occluder_max_gap);
    // Sideways across the view by up to 0.6 x the clutter's extent.
    const double side = rng.uniform(-0.6, 0.6) * extent;
    const double kind = rng.uniform();
    const bool bar = kind < o.bar_probability;
    if (bar) {  // a bar hanging across the view: long sideways, `width` thick
      p.shape = Primitive::Shape::box;
      p.size = {width, rng.uniform(o.bar_min_length, o.bar_max_length), rng.uniform(0.5, 1.0) * width};
    } else if (kind < 0.5 * (1 + o.bar_probability)) {  // a pole
      p.shape = Primitive::Shape::cylinder;
      p.size = {width, width, 0.0};
    } else {  // a board facing the view: thin along it
      p.shape = Primitive::Shape::box;
      p.size = {rng.uniform(0.015, 0.03), width, 0.0};
    }
    const glm::dvec2 dir(std::cos(out.view_azimuth), std::sin(out.view_azimuth)), across(-dir.y, dir.x);
    for (double r = 0.0;; r += 0.005) {
      // The central line of sight (to the clutter's centre, 3 cm up) passes r from the centre at
      // this height; the occluder's top (a bar's middle) is `reach` above it.
      const double sight = kTargetHeight + r * std::tan(out.view_elevation);
      const double top = std::clamp(sight + reach, 0.02, o.occluder_max_height);
      double z0 = 0;
      if (bar) {
        z0 = std::max(0.0, top - 0.5 * p.size.z);
      } else {
        p.size.z = top;
      }
      p.T_table_prim = translate({out.centre + r * dir + side * across, z0}) * rotate_z(out.view_azimuth);
      const Polygon f = primitive_footprint(p);
      bool free = true;
      for (const Polygon& q : placed) free = free && polygon_separation(f, q) >= gap;
      if (free) {
        placed.push_back(f);
        break;
      }
    }
    out.primitives.push_back(p);
  }
  for (const Polygon& q : placed)
    for (const glm::dvec2& v : q) out.radius = std::max(out.radius, glm::length(v - out.centre));
  return out;
}

glm::dmat4 sample_hard_camera(Rng& rng, std::span<const Primitive> props, double view_azimuth, double view_elevation,
                              glm::dvec3 target, const CameraOptions& c, const HardOptions& o) {
  glm::dmat4 T(1.0);
  const double deg = kPi / 180;
  for (int attempt = 0; attempt < 100; ++attempt) {
    glm::dvec3 t = target;
    t.x += c.target_jitter * rng.gaussian();
    t.y += c.target_jitter * rng.gaussian();
    const double el = std::clamp(view_elevation + rng.uniform(-o.view_elevation_spread_deg, o.view_elevation_spread_deg) * deg,
                                 c.min_elevation_deg * deg, c.max_elevation_deg * deg);
    // The eye stands back beyond every occluder (horizontally, by camera_clearance).
    double behind = 0;
    for (const Primitive& p : props)
      if (p.role == Primitive::Role::occluder)
        for (const glm::dvec2& q : primitive_footprint(p)) behind = std::max(behind, glm::length(q - glm::dvec2(t)));
    const double d_min = std::min(c.max_distance, std::max(c.min_distance, (behind + o.camera_clearance) / std::cos(el)));
    const double d = rng.uniform(d_min, c.max_distance);
    const double az = view_azimuth + rng.uniform(-o.view_spread_deg, o.view_spread_deg) * deg;
    const double roll = rng.uniform(-c.max_roll_deg, c.max_roll_deg) * deg;
    const glm::dvec3 eye = t + d * glm::dvec3(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    T = look_at(eye, t, roll);
    bool clear = true;
    for (const Primitive& p : props) clear = clear && primitive_signed_distance(p, eye) >= o.camera_clearance;
    if (clear) break;
  }
  return T;
}

}  // namespace sand::synth
