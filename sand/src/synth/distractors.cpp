#include "sand/synth/distractors.hpp"

#include <algorithm>
#include <cmath>

#include "noise.hpp"

namespace sand::synth {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kSegments = 32;

// A saturated or muted colour (sRGB, [0, 1]) from a random hue.
glm::dvec3 random_colour(Rng& rng) {
  const double h = rng.uniform(0, 6), s = rng.uniform(0.2, 0.9), v = rng.uniform(0.25, 0.95);
  const double c = v * s, x = c * (1 - std::abs(std::fmod(h, 2.0) - 1)), m = v - c;
  glm::dvec3 rgb;
  switch (static_cast<int>(h)) {
    case 0: rgb = {c, x, 0}; break;
    case 1: rgb = {x, c, 0}; break;
    case 2: rgb = {0, c, x}; break;
    case 3: rgb = {0, x, c}; break;
    case 4: rgb = {x, 0, c}; break;
    default: rgb = {c, 0, x}; break;
  }
  return rgb + m;
}

template <class F>
Texture make_texture(int size, F&& srgb) {
  Texture t;
  t.width = t.height = size;
  t.rgba.resize(static_cast<size_t>(size) * static_cast<size_t>(size) * 4);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const glm::dvec3 c = glm::clamp(srgb((x + 0.5) / size, (y + 0.5) / size), 0.0, 1.0);
      uint8_t* px = &t.rgba[(static_cast<size_t>(y) * static_cast<size_t>(size) + static_cast<size_t>(x)) * 4];
      for (int k = 0; k < 3; ++k) px[k] = static_cast<uint8_t>(std::lround(255 * c[k]));
      px[3] = 255;
    }
  return t;
}

Texture prop_texture(Rng& rng, int size) {
  const Noise n{rng.next()};
  const glm::dvec3 a = random_colour(rng), b = random_colour(rng);
  switch (rng.uniform_int(0, 4)) {
    case 0: {  // corrugated cardboard: brown, mottled, faint flutes
      const glm::dvec3 brown = glm::dvec3(0.62, 0.46, 0.30) * rng.uniform(0.8, 1.1);
      return make_texture(size, [&](double s, double t) {
        return brown * (0.85 + 0.25 * n.fbm(s, t, 8, 4)) * (0.97 + 0.03 * std::cos(2 * kPi * 32 * t));
      });
    }
    case 1: {  // stripes of two colours
      const int stripes = rng.uniform_int(2, 8);
      return make_texture(size, [&](double s, double t) {
        return (std::fmod(t * stripes, 1.0) < 0.5 ? a : b) * (0.9 + 0.15 * n.fbm(s, t, 16, 3));
      });
    }
    case 2: {  // checks
      const int checks = rng.uniform_int(2, 6);
      return make_texture(size, [&](double s, double t) {
        const bool odd = ((static_cast<int>(s * checks) + static_cast<int>(t * checks)) & 1) != 0;
        return (odd ? a : b) * (0.9 + 0.15 * n.fbm(s, t, 16, 3));
      });
    }
    case 3: {  // a printed package: a base colour with blocks of another and a band of "text"
      const int cells = 8;
      return make_texture(size, [&](double s, double t) {
        const int cx = static_cast<int>(s * cells), cy = static_cast<int>(t * cells);
        const double pick = n.lattice(cx / 2, cy, cells);
        glm::dvec3 c = pick < 0.3 ? b : a;
        const double fy = t * cells - cy;
        if (pick > 0.8 && fy > 0.35 && fy < 0.65 && n.lattice(static_cast<int>(s * 64), cy, 64) < 0.6) c = glm::dvec3(0.08);
        return c * (0.92 + 0.1 * n.fbm(s, t, 32, 2));
      });
    }
    default:  // plain paint or plastic with mottling
      return make_texture(size, [&](double s, double t) { return a * (0.88 + 0.2 * n.fbm(s, t, 8, 5)); });
  }
}

struct Builder {
  Mesh& m;
  const glm::dmat4& T;
  void vertex(glm::dvec3 p, glm::dvec3 normal, glm::dvec2 uv) {
    m.positions.emplace_back(glm::dvec3(T * glm::dvec4(p, 1.0)));
    m.normals.emplace_back(glm::normalize(glm::dmat3(T) * normal));
    m.uvs.emplace_back(uv);
  }
  // Quad a b c d, counter-clockwise seen from outside; uv = in-plane coordinates / repeat.
  void quad(glm::dvec3 a, glm::dvec3 b, glm::dvec3 c, glm::dvec3 d, double repeat) {
    const glm::dvec3 n = glm::normalize(glm::cross(b - a, d - a));
    const glm::dvec3 e1 = glm::normalize(b - a), e2 = glm::cross(n, e1);
    const auto base = static_cast<uint32_t>(m.positions.size());
    for (const glm::dvec3& p : {a, b, c, d}) vertex(p, n, glm::dvec2(glm::dot(p, e1), glm::dot(p, e2)) / repeat);
    for (uint32_t i : {0u, 1u, 2u, 0u, 2u, 3u}) m.indices.push_back(base + i);
  }
};

}  // namespace

const char* to_string(Primitive::Shape s) { return s == Primitive::Shape::box ? "box" : "cylinder"; }

const char* to_string(Primitive::Role r) {
  switch (r) {
    case Primitive::Role::support: return "support";
    case Primitive::Role::wall: return "wall";
    case Primitive::Role::occluder: return "occluder";
    default: return "distractor";
  }
}

double primitive_top(const Primitive& p) { return p.T_table_prim[3][2] + p.size.z; }

Polygon primitive_footprint(const Primitive& p) {
  std::vector<glm::dvec2> pts;
  if (p.shape == Primitive::Shape::box) {
    for (int i = 0; i < 4; ++i) {
      const glm::dvec3 q((i == 1 || i == 2 ? 0.5 : -0.5) * p.size.x, (i >= 2 ? 0.5 : -0.5) * p.size.y, 0.0);
      const glm::dvec4 w = p.T_table_prim * glm::dvec4(q, 1.0);
      pts.emplace_back(w.x, w.y);
    }
  } else {
    const double r = 0.5 * p.size.x / std::cos(kPi / kSegments);
    for (int i = 0; i < kSegments; ++i) {
      const double a = 2 * kPi * i / kSegments;
      const glm::dvec4 w = p.T_table_prim * glm::dvec4(r * std::cos(a), r * std::sin(a), 0.0, 1.0);
      pts.emplace_back(w.x, w.y);
    }
  }
  return convex_hull_2d(std::move(pts));
}

double primitive_signed_distance(const Primitive& p, const glm::dvec3& q) {
  const glm::dvec3 l = glm::dvec3(glm::inverse(p.T_table_prim) * glm::dvec4(q, 1.0)) - glm::dvec3(0, 0, 0.5 * p.size.z);
  if (p.shape == Primitive::Shape::box) {
    const glm::dvec3 e = glm::abs(l) - 0.5 * p.size;
    const glm::dvec3 outside = glm::max(e, 0.0);
    return glm::length(outside) + std::min(std::max(e.x, std::max(e.y, e.z)), 0.0);
  }
  // Radial and vertical distances to the surface, combined as for a box.
  const glm::dvec2 d(std::hypot(l.x, l.y) - 0.5 * p.size.x, std::abs(l.z) - 0.5 * p.size.z);
  return glm::length(glm::max(d, 0.0)) + std::min(std::max(d.x, d.y), 0.0);
}

Mesh primitive_mesh(const Primitive& p, Rng& rng, int texture_size) {
  Mesh m;
  m.name = std::string(to_string(p.role)) + "_" + to_string(p.shape);
  m.base_color_texture = prop_texture(rng, texture_size);
  const double repeat = rng.uniform(0.08, 0.3);  // metres per texture tile
  Builder b{m, p.T_table_prim};
  const glm::dvec3 s = p.size;
  if (p.shape == Primitive::Shape::box) {
    const glm::dvec3 lo(-0.5 * s.x, -0.5 * s.y, 0.0), hi(0.5 * s.x, 0.5 * s.y, s.z);
    const auto P = [&](int x, int y, int z) { return glm::dvec3(x ? hi.x : lo.x, y ? hi.y : lo.y, z ? hi.z : lo.z); };
    b.quad(P(0, 0, 1), P(1, 0, 1), P(1, 1, 1), P(0, 1, 1), repeat);  // top
    b.quad(P(0, 1, 0), P(1, 1, 0), P(1, 0, 0), P(0, 0, 0), repeat);  // bottom
    b.quad(P(0, 0, 0), P(1, 0, 0), P(1, 0, 1), P(0, 0, 1), repeat);  // -y
    b.quad(P(1, 1, 0), P(0, 1, 0), P(0, 1, 1), P(1, 1, 1), repeat);  // +y
    b.quad(P(0, 1, 0), P(0, 0, 0), P(0, 0, 1), P(0, 1, 1), repeat);  // -x
    b.quad(P(1, 0, 0), P(1, 1, 0), P(1, 1, 1), P(1, 0, 1), repeat);  // +x
    return m;
  }
  const double r = 0.5 * s.x;
  // Side: u around the circumference in whole tiles so that the seam matches.
  const double tiles = std::max(1.0, std::round(2 * kPi * r / repeat));
  const auto side0 = static_cast<uint32_t>(m.positions.size());
  for (int i = 0; i <= kSegments; ++i) {
    const double a = 2 * kPi * i / kSegments;
    const glm::dvec3 n(std::cos(a), std::sin(a), 0.0);
    const double u = tiles * i / kSegments;
    b.vertex(glm::dvec3(r * n.x, r * n.y, 0.0), n, {u, 0.0});
    b.vertex(glm::dvec3(r * n.x, r * n.y, s.z), n, {u, s.z / repeat});
  }
  for (uint32_t i = 0; i < static_cast<uint32_t>(kSegments); ++i) {
    const uint32_t a0 = side0 + 2 * i, a1 = a0 + 1, b0 = a0 + 2, b1 = a0 + 3;
    for (uint32_t k : {a0, b0, b1, a0, b1, a1}) m.indices.push_back(k);
  }
  for (int cap = 0; cap < 2; ++cap) {  // bottom (normal -z), top (+z): fans about the centre
    const double z = cap ? s.z : 0.0;
    const glm::dvec3 n(0, 0, cap ? 1.0 : -1.0);
    const auto c0 = static_cast<uint32_t>(m.positions.size());
    b.vertex({0, 0, z}, n, {0, 0});
    for (int i = 0; i < kSegments; ++i) {
      const double a = 2 * kPi * i / kSegments;
      b.vertex({r * std::cos(a), r * std::sin(a), z}, n, glm::dvec2(r * std::cos(a), r * std::sin(a)) / repeat);
    }
    for (uint32_t i = 0; i < static_cast<uint32_t>(kSegments); ++i) {
      const uint32_t u = c0 + 1 + i, w = c0 + 1 + (i + 1) % static_cast<uint32_t>(kSegments);
      if (cap) {
        for (uint32_t k : {c0, u, w}) m.indices.push_back(k);
      } else {
        for (uint32_t k : {c0, w, u}) m.indices.push_back(k);
      }
    }
  }
  return m;
}

}  // namespace sand::synth
