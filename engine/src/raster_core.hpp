#pragma once
// The scalar rasterizer shared by the CPU references (cpu_raster.cpp: depth; cpu_color_raster.cpp:
// colour, depth and label): near/far clipping in camera space, projection to the output grid
// (sample centres at integers), edge functions in double with the top-left fill rule. Internal to
// the engine. The semantics are documented in cpu_raster.hpp.
#include <algorithm>
#include <array>
#include <cmath>
#include <tuple>
#include <utility>

#include <glm/glm.hpp>

#include "sand/engine/camera.hpp"

namespace sand::raster {

// A corner of a (clipped) triangle in camera space, with its barycentric coordinates in the
// original triangle (what vertex attributes are interpolated with).
struct ClipVertex {
  glm::dvec3 p{0.0};
  glm::dvec3 bary{0.0};
};

// A convex polygon in camera space: a triangle clipped by two planes has at most 5 corners.
struct Polygon {
  std::array<ClipVertex, 8> v{};
  int n = 0;
  void push(const ClipVertex& c) { v[static_cast<size_t>(n++)] = c; }
};

// One Sutherland-Hodgman pass against the plane z = plane, keeping z >= plane (keep_above) or
// z <= plane. The crossing point is always interpolated from the kept corner towards the dropped
// one, so two triangles sharing a clipped edge get bit-identical new corners (no cracks). The
// barycentrics are interpolated with the same t (clipping is linear in camera space).
inline Polygon clip_z(const Polygon& in, double plane, bool keep_above) {
  const auto kept = [&](const glm::dvec3& p) { return keep_above ? p.z >= plane : p.z <= plane; };
  Polygon out;
  for (int i = 0; i < in.n; ++i) {
    const ClipVertex& a = in.v[static_cast<size_t>(i)];
    const ClipVertex& b = in.v[static_cast<size_t>((i + 1) % in.n)];
    const bool ka = kept(a.p);
    const bool kb = kept(b.p);
    if (ka) out.push(a);
    if (ka != kb) {
      const ClipVertex& from = ka ? a : b;
      const ClipVertex& to = ka ? b : a;
      const double t = (plane - from.p.z) / (to.p.z - from.p.z);
      ClipVertex c{from.p + t * (to.p - from.p), from.bary + t * (to.bary - from.bary)};
      c.p.z = plane;  // exactly on the plane, whatever the rounding of t
      out.push(c);
    }
  }
  return out;
}

// A corner after projection: output-grid coordinates (sample centres at integers), the
// camera-frame depth needed for perspective-correct interpolation, and the corner's
// barycentrics in the original triangle.
struct ScreenVertex {
  glm::dvec2 p{0.0};
  double z = 0;
  glm::dvec3 bary{0.0};
};

inline ScreenVertex to_screen(const PinholeCamera& cam, const ClipVertex& c) {
  return {{cam.fx * c.p.x / c.p.z + cam.cx, cam.fy * c.p.y / c.p.z + cam.cy}, c.p.z, c.bary};
}

// Edge function of the directed edge a -> b at p: positive on the interior side of a triangle
// whose signed area (edge(v0, v1, v2)) is positive. It is evaluated with the endpoints in a fixed
// order, so the two triangles sharing an edge get exactly opposite values; with the top-left
// rule this makes every sample belong to exactly one of them.
inline double edge(const glm::dvec2& a, const glm::dvec2& b, const glm::dvec2& p) {
  if (std::tie(a.x, a.y) < std::tie(b.x, b.y)) {
    return (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
  }
  return -((a.x - b.x) * (p.y - b.y) - (a.y - b.y) * (p.x - b.x));
}

// Top-left rule for a triangle of positive area in a y-down grid (clockwise on screen): a top
// edge is horizontal with the interior below, i.e. it runs towards +x; a left edge runs upwards.
inline bool is_top_left(const glm::dvec2& a, const glm::dvec2& b) {
  return (a.y == b.y && b.x > a.x) || b.y < a.y;
}

inline bool covers(double e, bool top_left) { return e > 0.0 || (e == 0.0 && top_left); }

// Inclusive range of sample indices in [lo, hi], clamped to [0, n - 1]; empty if first > last.
inline std::pair<int, int> sample_range(double lo, double hi, int n) {
  const double first = std::max(std::ceil(lo), 0.0);
  const double last = std::min(std::floor(hi), static_cast<double>(n - 1));
  if (first > last) return {1, 0};
  return {static_cast<int>(first), static_cast<int>(last)};
}

// A covered sample: its grid position, the triangle's corners (in front-face order) and the edge
// functions opposite each corner; e_i / area are the screen-space barycentrics.
struct Sample {
  int x = 0, y = 0;
  const std::array<ScreenVertex, 3>& v;
  double e0 = 0, e1 = 0, e2 = 0, area = 0;

  // 1/z is affine in screen space, so interpolating it with the screen-space barycentrics gives
  // the perspective-correct depth.
  double inv_z() const { return (e0 / v[0].z + e1 / v[1].z + e2 / v[2].z) / area; }
  // Perspective-correct barycentrics in the original (unclipped) triangle.
  glm::dvec3 bary() const {
    const double w0 = e0 / v[0].z, w1 = e1 / v[1].z, w2 = e2 / v[2].z;
    return (w0 * v[0].bary + w1 * v[1].bary + w2 * v[2].bary) / (w0 + w1 + w2);
  }
};

// Calls on_sample(const Sample&) for every sample of the width x height grid the triangle covers.
template <typename F>
void raster_triangle(ScreenVertex v0, ScreenVertex v1, ScreenVertex v2, int width, int height,
                     F&& on_sample) {
  double area = edge(v0.p, v1.p, v2.p);
  if (!std::isfinite(area) || area == 0.0) return;  // degenerate: covers no sample
  if (area < 0.0) {  // both faces are drawn: bring the back face to the front-face orientation
    std::swap(v1, v2);
    area = -area;
  }
  const std::array<ScreenVertex, 3> v{v0, v1, v2};
  const bool tl0 = is_top_left(v1.p, v2.p);  // edge opposite v0
  const bool tl1 = is_top_left(v2.p, v0.p);
  const bool tl2 = is_top_left(v0.p, v1.p);
  const auto [x0, x1] = sample_range(std::min({v0.p.x, v1.p.x, v2.p.x}),
                                     std::max({v0.p.x, v1.p.x, v2.p.x}), width);
  const auto [y0, y1] = sample_range(std::min({v0.p.y, v1.p.y, v2.p.y}),
                                     std::max({v0.p.y, v1.p.y, v2.p.y}), height);
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      const glm::dvec2 s{x, y};
      const double e0 = edge(v1.p, v2.p, s);
      const double e1 = edge(v2.p, v0.p, s);
      const double e2 = edge(v0.p, v1.p, s);
      if (!covers(e0, tl0) || !covers(e1, tl1) || !covers(e2, tl2)) continue;
      on_sample(Sample{x, y, v, e0, e1, e2, area});
    }
  }
}

// Clips the camera-frame triangle (a, b, c) to z_near <= z <= z_far and rasterizes the result
// (a fan over the convex clipped polygon covers it exactly once). Corner barycentrics start as
// (1,0,0), (0,1,0), (0,0,1).
template <typename F>
void raster_clipped(const glm::dvec3& a, const glm::dvec3& b, const glm::dvec3& c,
                    const PinholeCamera& cam, int width, int height, double z_near, double z_far,
                    F&& on_sample) {
  Polygon poly;
  poly.push({a, {1.0, 0.0, 0.0}});
  poly.push({b, {0.0, 1.0, 0.0}});
  poly.push({c, {0.0, 0.0, 1.0}});
  poly = clip_z(poly, z_near, true);
  poly = clip_z(poly, z_far, false);
  if (poly.n < 3) return;
  const ScreenVertex s0 = to_screen(cam, poly.v[0]);
  ScreenVertex prev = to_screen(cam, poly.v[1]);
  for (size_t k = 2; k < static_cast<size_t>(poly.n); ++k) {
    const ScreenVertex cur = to_screen(cam, poly.v[k]);
    raster_triangle(s0, prev, cur, width, height, on_sample);
    prev = cur;
  }
}

}  // namespace sand::raster
