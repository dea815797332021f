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

// How far short of the first contact a swept support stops (metres): the meshes then touch within
// this, and no rounding can put a vertex of one inside the other.
constexpr double kSweepBackoff = 2e-5;
// The surfaces that touch a swept support: sweep hits within this of the first (metres; a rigid
// contact, not contact_tolerance, within which a scanned surface's whole curved patch would lie).
constexpr double kContactGap = 5e-5;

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
    Rest rest;    // support: index into prims (on_primitive, leaning) or a slot (on_object, leaning_on_object)
  };
  std::vector<Object> objects;
  std::vector<Primitive> prims;
  std::vector<glm::dvec2> points;  // every part's footprint points
  bool leaning = false;            // holds a leaning object (nothing is stacked in such a group)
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
// 30 draws. The lower rests at `T_lower` (its group's frame: on the table, a box or an object).
std::optional<glm::dmat4> stack_on_object(const ObjectDraw& lower, const glm::dmat4& T_lower, const ObjectDraw& upper,
                                          Rng& rng, const HardOptions& o, double& H) {
  const std::vector<glm::dvec3> lv = transformed(*lower.mesh, T_lower);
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

// The table contact polygon of an object resting at d.T0 (its vertices within tol of the table).
Polygon table_contact(const ObjectDraw& d, double tol) {
  std::vector<glm::dvec2> base;
  for (const glm::dvec3& v : transformed(*d.mesh, d.T0))
    if (v.z < tol) base.emplace_back(v.x, v.y);
  return convex_hull_2d(base);
}

// One leaning draw (see the header), shared by both supports: edge k of the contact polygon turned
// to face +x, the object tilted about it towards +x by theta (5-75 degrees), then moved so that its
// lowest vertex is at z = 0 and its most +x vertex at x = 0. Kept when the foot (the vertices
// within contact_tolerance of the table) is a line (< 1 cm across, >= 1 cm along y) spanning the
// centre of mass by support_margin, with the centre of mass > 3 mm beyond every foot point
// towards +x; the support then decides the rest.
struct Tilt {
  glm::dmat4 T{1.0};
  std::vector<glm::dvec3> v;  // vertices at T
  glm::dvec3 com{0.0};        // centre of mass at T
  double fx0 = 1e9, fx1 = -1e9, fy0 = 1e9, fy1 = -1e9;  // the foot band's x and y ranges
  double ylo = 1e9, yhi = -1e9;                         // every vertex's y range
};

std::optional<Tilt> tilt_draw(const ObjectDraw& d, const Polygon& contact, Rng& rng, const HardOptions& o) {
  const double tol = o.contact_tolerance;
  const size_t k = static_cast<size_t>(rng.uniform_int(0, static_cast<int>(contact.size()) - 1));
  const glm::dvec2 e = contact[(k + 1) % contact.size()] - contact[k];
  const double past = rng.uniform(1, 20) * kPi / 180;
  if (glm::length(e) < 0.01) return std::nullopt;
  const glm::dvec2 n(e.y, -e.x);  // outward (counter-clockwise polygon)
  // The tipping angle about the edge: where the centre of mass passes over it; tilted 1-20
  // degrees past it (at most 85 degrees).
  const glm::dvec3 c0(d.T0 * glm::dvec4(d.com, 1.0));
  const double inward = glm::dot(contact[k] - glm::dvec2(c0), n / glm::length(n));
  const double theta = std::min(std::atan2(inward, c0.z) + past, 85 * kPi / 180);
  const glm::dmat4 R = tilt_y(theta) * rotate_z(-std::atan2(n.y, n.x)) * d.T0;
  Tilt t;
  t.v = transformed(*d.mesh, R);
  double zmin = std::numeric_limits<double>::max(), xmax = -zmin;
  for (const glm::dvec3& p : t.v) zmin = std::min(zmin, p.z), xmax = std::max(xmax, p.x);
  t.T = translate({-xmax, 0, -zmin}) * R;
  for (glm::dvec3& p : t.v) p -= glm::dvec3(xmax, 0, zmin);
  for (const glm::dvec3& p : t.v) {
    t.ylo = std::min(t.ylo, p.y), t.yhi = std::max(t.yhi, p.y);
    if (p.z < tol) t.fx0 = std::min(t.fx0, p.x), t.fx1 = std::max(t.fx1, p.x), t.fy0 = std::min(t.fy0, p.y), t.fy1 = std::max(t.fy1, p.y);
  }
  t.com = glm::dvec3(t.T * glm::dvec4(d.com, 1.0));
  // The foot band (vertices within tol of the table; a scanned edge is rounded over a few mm):
  // gravity must turn the object towards +x about every foot point.
  const bool line_foot = t.fx1 - t.fx0 < 0.01 && t.fy1 - t.fy0 >= 0.01;
  const bool spans = t.com.y > t.fy0 + o.support_margin && t.com.y < t.fy1 - o.support_margin;
  if (!line_foot || !spans || t.com.x - t.fx1 < 0.003) return std::nullopt;
  return t;
}

// An object leaning against a box on its +x side (see the header). Returns the object's pose and
// the box; up to 40 draws of edge and tilt.
std::optional<std::pair<glm::dmat4, Primitive>> lean_on_box(const ObjectDraw& d, Rng& rng, const HardOptions& o) {
  const double tol = o.contact_tolerance;
  const Polygon contact = table_contact(d, tol);
  if (contact.size() < 3) return std::nullopt;
  for (int attempt = 0; attempt < 40; ++attempt) {
    const std::optional<Tilt> t = tilt_draw(d, contact, rng, o);
    if (!t) continue;
    double wy = 0, wz = 0;
    int wall_n = 0;
    double wall_low = std::numeric_limits<double>::max();  // the lowest wall contact: the lever arm
    for (const glm::dvec3& p : t->v)
      if (p.x > -tol) wy += p.y, wz = std::max(wz, p.z), ++wall_n, wall_low = std::min(wall_low, p.z);
    wy /= std::max(wall_n, 1);  // where along the face the wall pushes
    // The friction bound holds for the farthest foot point.
    const double lever = t->com.x - t->fx0;
    if (!(wy > t->fy0 && wy < t->fy1) || wall_low < 0.01 || lever > o.friction * wall_low) continue;
    Primitive box;
    box.role = Primitive::Role::wall;
    box.size = {rng.uniform(0.03, 0.12), (t->yhi - t->ylo) + rng.uniform(0.02, 0.08), wz + rng.uniform(0.01, 0.06)};
    box.T_table_prim = translate({0.5 * box.size.x, 0.5 * (t->ylo + t->yhi), 0.0});
    return std::make_pair(t->T, box);
  }
  return std::nullopt;
}

// Static equilibrium of the planar (x, z) problem of a leaning object: unit weight at `com`, a
// frictionless contact force along the unit `n` (on the leaning object) at `P`, and the foot's
// force at (f, 0) for f at both ends of the foot band [fx0, fx1]: the moments about the foot give
// the contact force N; it must be positive, the foot's normal force 1 - N n.z positive, and the
// foot's friction |N (n.x, n.y)| within mu times it. For n = -x this is com.x - f <= mu P.z.
bool lean_equilibrium(const glm::dvec3& com, const glm::dvec3& P, const glm::dvec3& n, double fx0, double fx1, double mu) {
  for (const double f : {fx0, fx1}) {
    const double arm = (P.x - f) * n.z - P.z * n.x;  // moment of the unit contact force about the foot
    if (arm <= 1e-9 || com.x - f <= 0) return false;
    const double N = (com.x - f) / arm;
    const double foot = 1 - N * n.z;
    if (foot <= 0 || N * std::hypot(n.x, n.y) > mu * foot) return false;
  }
  return true;
}

// An object leaning against a table-standing object on its +x side (see the header): the support
// (one of `supports`, slots of `draws`) is swept along -x onto the tilted object. Returns the
// leaning object's pose, the support's pose (both in the support's group frame) and the support.
struct ObjectLean {
  glm::dmat4 T_lean{1.0}, T_support{1.0};
  size_t support = 0;
};

std::optional<ObjectLean> lean_on_object(const ObjectDraw& d, std::span<const ObjectDraw> draws,
                                         const std::vector<size_t>& supports, Rng& rng, const HardOptions& o) {
  const Polygon contact = table_contact(d, o.contact_tolerance);
  if (contact.size() < 3 || supports.empty()) return std::nullopt;
  const double cos_max = std::cos(o.lean_contact_max_angle_deg * kPi / 180);
  for (int attempt = 0; attempt < 40; ++attempt) {
    const std::optional<Tilt> t = tilt_draw(d, contact, rng, o);
    if (!t) continue;
    const size_t j = supports[static_cast<size_t>(rng.uniform_int(0, static_cast<int>(supports.size()) - 1))];
    const ObjectDraw& b = draws[j];
    const glm::dmat4 R = rotate_z(rng.uniform(0, 2 * kPi)) * b.T0;
    double bx = std::numeric_limits<double>::max(), by0 = bx, by1 = -bx;
    for (const glm::dvec3& p : transformed(*b.mesh, R)) bx = std::min(bx, p.x), by0 = std::min(by0, p.y), by1 = std::max(by1, p.y);
    // Centred along the face within the middle half of the foot, 1 cm beyond the object at first.
    const double span = t->fy1 - t->fy0;
    const double yc = rng.uniform(t->fy0 + 0.25 * span, t->fy1 - 0.25 * span);
    const glm::dmat4 Tb = translate({0.01 - bx, yc - 0.5 * (by0 + by1), 0.0}) * R;
    const SweepResult sw = sweep_contact(*b.mesh, Tb, *d.mesh, t->T, {-1, 0, 0}, kContactGap);
    if (!sw.hit || sw.contacts.empty()) continue;
    bool ok = true;
    double wy = 0;
    for (const SweepContact& c : sw.contacts) {
      const glm::dvec3 n = -c.normal;  // the support's force on the leaning object
      wy += c.point.y;
      ok = ok && -n.x >= cos_max && c.point.z >= 0.01 &&
           lean_equilibrium(t->com, c.point, n, t->fx0, t->fx1, o.friction);
    }
    wy /= static_cast<double>(sw.contacts.size());
    if (!ok || !(wy > t->fy0 && wy < t->fy1)) continue;
    return ObjectLean{t->T, translate({-std::max(0.0, sw.distance - kSweepBackoff), 0, 0}) * Tb, j};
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
    case Rest::Kind::leaning: return "leans_on_box";
    case Rest::Kind::leaning_on_object: return "leans_on_object";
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
  // Each object's role: on the table, stacked (on an object or a box) or leaning (on an object or a box).
  enum class Role { table, stack, lean };
  std::vector<Role> roles;
  for (size_t i = 0; i < models.size(); ++i) {
    const double u = rng.uniform();
    roles.push_back(u < o.stack_probability ? Role::stack : u < o.stack_probability + o.lean_probability ? Role::lean : Role::table);
  }
  std::vector<Group> groups;
  // Where each placed object is: its group and its index in the group's objects.
  struct Where {
    bool placed = false;
    size_t group = 0, index = 0;
  };
  std::vector<Where> where(models.size());
  std::vector<bool> carries(models.size(), false);  // something rests on it or leans against it
  const auto add_object = [&](size_t g, size_t i, const glm::dmat4& T, const Rest& rest) {
    groups[g].objects.push_back({i, T, rest});
    add_points(groups[g].points, footprint(*draws[i].mesh, T));
    where[i] = {true, g, groups[g].objects.size() - 1};
  };
  const auto new_group = [&] {
    groups.emplace_back();
    return groups.size() - 1;
  };
  const auto object_of = [&](size_t j) -> Group::Object& { return groups[where[j].group].objects[where[j].index]; };
  // The table-standing objects first: they are the supports that the others lean on or stack on.
  for (size_t i = 0; i < models.size(); ++i)
    if (roles[i] == Role::table) add_object(new_group(), i, draws[i].T0, Rest{});
  // Leaning: against a free table-standing object (share lean_on_object_share, when one is in
  // equilibrium), else against a box, else standing on the table.
  for (size_t i = 0; i < models.size(); ++i) {
    if (roles[i] != Role::lean) continue;
    if (rng.uniform() < o.lean_on_object_share) {
      std::vector<size_t> free;
      for (size_t j = 0; j < models.size(); ++j)
        if (where[j].placed && !carries[j] && object_of(j).rest.kind == Rest::Kind::table &&
            groups[where[j].group].objects.size() == 1 && groups[where[j].group].prims.empty())
          free.push_back(j);
      if (auto lean = lean_on_object(draws[i], draws, free, rng, o)) {
        const size_t j = lean->support, g = where[j].group;
        object_of(j).T = lean->T_support;  // the support moved onto the leaning object
        groups[g].points.clear();
        add_points(groups[g].points, footprint(*draws[j].mesh, lean->T_support));
        add_object(g, i, lean->T_lean, Rest{Rest::Kind::leaning_on_object, j, 0.0, 1});
        groups[g].leaning = true;
        carries[j] = true;
        continue;
      }
    }
    if (auto lean = lean_on_box(draws[i], rng, o)) {
      const size_t g = new_group();
      groups[g].prims.push_back(lean->second);
      groups[g].leaning = true;
      add_points(groups[g].points, primitive_footprint(lean->second));
      add_object(g, i, lean->first, Rest{Rest::Kind::leaning, 0, 0.0, 1});
      continue;
    }
    roles[i] = Role::table;
    add_object(new_group(), i, draws[i].T0, Rest{});
  }
  // Stacking: on an object that carries nothing yet, on the table, a box or another object, whose
  // group has no leaning object, up to max_stack_level (in random order), else on a box.
  for (size_t i = 0; i < models.size(); ++i) {
    if (roles[i] != Role::stack) continue;
    std::vector<size_t> lowers;
    for (size_t j = 0; j < models.size(); ++j) {
      if (!where[j].placed || carries[j] || groups[where[j].group].leaning) continue;
      const Rest& r = object_of(j).rest;
      const bool flat = r.kind == Rest::Kind::table || r.kind == Rest::Kind::on_primitive || r.kind == Rest::Kind::on_object;
      if (flat && r.level + 1 <= o.max_stack_level) lowers.push_back(j);
    }
    for (size_t k = 0; k + 1 < lowers.size(); ++k)
      std::swap(lowers[k], lowers[k + static_cast<size_t>(rng.uniform_int(0, static_cast<int>(lowers.size() - k) - 1))]);
    bool done = false;
    for (size_t j : lowers) {
      double H = 0;
      const glm::dmat4 T_lower = object_of(j).T;
      const int level = object_of(j).rest.level + 1;
      if (auto T = stack_on_object(draws[j], T_lower, draws[i], rng, o, H)) {
        add_object(where[j].group, i, *T, Rest{Rest::Kind::on_object, j, H, level});
        carries[j] = true;
        done = true;
        break;
      }
    }
    if (done) continue;
    if (o.max_stack_level < 2) {  // no room for a box below it
      add_object(new_group(), i, draws[i].T0, Rest{});
      continue;
    }
    const Polygon f = footprint(*draws[i].mesh, draws[i].T0);
    glm::dvec2 lo(std::numeric_limits<double>::max()), hi(-std::numeric_limits<double>::max());
    for (const glm::dvec2& q : f) lo = glm::min(lo, q), hi = glm::max(hi, q);
    Primitive box;
    box.role = Primitive::Role::support;
    box.size = {hi.x - lo.x + 2 * rng.uniform(0.005, 0.04), hi.y - lo.y + 2 * rng.uniform(0.005, 0.04), rng.uniform(0.02, 0.08)};
    box.T_table_prim = translate({0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), 0.0});
    const size_t g = new_group();
    groups[g].prims.push_back(box);
    add_points(groups[g].points, primitive_footprint(box));
    add_object(g, i, translate({0, 0, box.size.z}) * draws[i].T0, Rest{Rest::Kind::on_primitive, 0, box.size.z, 2});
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
