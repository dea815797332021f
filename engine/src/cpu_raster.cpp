#include "sand/engine/cpu_raster.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

namespace sand {
namespace {

// A convex polygon in camera space: a triangle clipped by two planes has at most 5 corners.
struct Polygon {
  std::array<glm::dvec3, 8> v{};
  int n = 0;
  void push(const glm::dvec3& p) { v[static_cast<size_t>(n++)] = p; }
};

// One Sutherland-Hodgman pass against the plane z = plane, keeping z >= plane (keep_above) or
// z <= plane. The crossing point is always interpolated from the kept corner towards the dropped
// one, so two triangles sharing a clipped edge get bit-identical new corners (no cracks).
Polygon clip_z(const Polygon& in, double plane, bool keep_above) {
  const auto kept = [&](const glm::dvec3& p) { return keep_above ? p.z >= plane : p.z <= plane; };
  Polygon out;
  for (int i = 0; i < in.n; ++i) {
    const glm::dvec3& a = in.v[static_cast<size_t>(i)];
    const glm::dvec3& b = in.v[static_cast<size_t>((i + 1) % in.n)];
    const bool ka = kept(a);
    const bool kb = kept(b);
    if (ka) out.push(a);
    if (ka != kb) {
      const glm::dvec3& from = ka ? a : b;
      const glm::dvec3& to = ka ? b : a;
      const double t = (plane - from.z) / (to.z - from.z);
      glm::dvec3 p = from + t * (to - from);
      p.z = plane;  // exactly on the plane, whatever the rounding of t
      out.push(p);
    }
  }
  return out;
}

// A corner after projection: output-grid coordinates (sample centres at integers) and the
// camera-frame depth needed for perspective-correct interpolation.
struct ScreenVertex {
  glm::dvec2 p;
  double z = 0;
};

// Edge function of the directed edge a -> b at p: positive on the interior side of a triangle
// whose signed area (edge(v0, v1, v2)) is positive. It is evaluated with the endpoints in a fixed
// order, so the two triangles sharing an edge get exactly opposite values; with the top-left
// rule this makes every sample belong to exactly one of them.
double edge(const glm::dvec2& a, const glm::dvec2& b, const glm::dvec2& p) {
  if (std::tie(a.x, a.y) < std::tie(b.x, b.y)) {
    return (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
  }
  return -((a.x - b.x) * (p.y - b.y) - (a.y - b.y) * (p.x - b.x));
}

// Top-left rule for a triangle of positive area in a y-down grid (clockwise on screen): a top
// edge is horizontal with the interior below, i.e. it runs towards +x; a left edge runs upwards.
bool is_top_left(const glm::dvec2& a, const glm::dvec2& b) {
  return (a.y == b.y && b.x > a.x) || b.y < a.y;
}

bool covers(double e, bool top_left) { return e > 0.0 || (e == 0.0 && top_left); }

struct Target {
  int width = 0, height = 0;
  std::span<float> depth;
};

// Inclusive range of sample indices in [lo, hi], clamped to [0, n - 1]; empty if first > last.
std::pair<int, int> sample_range(double lo, double hi, int n) {
  const double first = std::max(std::ceil(lo), 0.0);
  const double last = std::min(std::floor(hi), static_cast<double>(n - 1));
  if (first > last) return {1, 0};
  return {static_cast<int>(first), static_cast<int>(last)};
}

void raster_triangle(ScreenVertex v0, ScreenVertex v1, ScreenVertex v2, Target& target) {
  double area = edge(v0.p, v1.p, v2.p);
  if (!std::isfinite(area) || area == 0.0) return;  // degenerate: covers no sample
  if (area < 0.0) {  // both faces are drawn: bring the back face to the front-face orientation
    std::swap(v1, v2);
    area = -area;
  }
  const bool tl0 = is_top_left(v1.p, v2.p);  // edge opposite v0
  const bool tl1 = is_top_left(v2.p, v0.p);
  const bool tl2 = is_top_left(v0.p, v1.p);
  const auto [x0, x1] = sample_range(std::min({v0.p.x, v1.p.x, v2.p.x}),
                                     std::max({v0.p.x, v1.p.x, v2.p.x}), target.width);
  const auto [y0, y1] = sample_range(std::min({v0.p.y, v1.p.y, v2.p.y}),
                                     std::max({v0.p.y, v1.p.y, v2.p.y}), target.height);
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      const glm::dvec2 s{x, y};
      const double e0 = edge(v1.p, v2.p, s);
      const double e1 = edge(v2.p, v0.p, s);
      const double e2 = edge(v0.p, v1.p, s);
      if (!covers(e0, tl0) || !covers(e1, tl1) || !covers(e2, tl2)) continue;
      // 1/z is affine in screen space, so interpolating it with the screen-space barycentrics
      // (e_i / area) gives the perspective-correct depth.
      const double inv_z = (e0 / v0.z + e1 / v1.z + e2 / v2.z) / area;
      const auto d = static_cast<float>(1.0 / inv_z);
      float& dst = target.depth[static_cast<size_t>(y) * static_cast<size_t>(target.width) +
                                static_cast<size_t>(x)];
      if (dst == 0.0f || d < dst) dst = d;
    }
  }
}

ScreenVertex to_screen(const PinholeCamera& cam, const glm::dvec3& p) {
  return {{cam.fx * p.x / p.z + cam.cx, cam.fy * p.y / p.z + cam.cy}, p.z};
}

void check_arguments(const Mesh& mesh, int width, int height, std::span<float> out,
                     const RasterOptions& opt) {
  if (width < 0 || height < 0) throw std::invalid_argument("cpu_render_depth: negative size");
  if (out.size() != static_cast<size_t>(width) * static_cast<size_t>(height)) {
    throw std::invalid_argument("cpu_render_depth: output holds " + std::to_string(out.size()) +
                                " floats, expected width * height = " +
                                std::to_string(static_cast<size_t>(width) * height));
  }
  if (!(opt.z_near > 0.0f) || !(opt.z_far > opt.z_near)) {
    throw std::invalid_argument("cpu_render_depth: need 0 < z_near < z_far");
  }
  if (mesh.indices.size() % 3 != 0) {
    throw std::invalid_argument("cpu_render_depth: mesh '" + mesh.name +
                                "' index count is not a multiple of 3");
  }
  for (const uint32_t i : mesh.indices) {
    if (i >= mesh.positions.size()) {
      throw std::invalid_argument("cpu_render_depth: mesh '" + mesh.name + "' index " +
                                  std::to_string(i) + " out of range");
    }
  }
}

}  // namespace

void cpu_render_depth(const Mesh& mesh, const glm::mat4& T_cam_obj, const PinholeCamera& cam,
                      int width, int height, std::span<float> out, const RasterOptions& opt) {
  check_arguments(mesh, width, height, out, opt);
  // The vertex transform is done in float, as the GPU's vertex shader does it; everything after
  // (clipping, projection, edge functions) in double so that the reference is the precise one.
  std::vector<glm::dvec3> cam_pts(mesh.positions.size());
  for (size_t i = 0; i < mesh.positions.size(); ++i) {
    cam_pts[i] = glm::dvec3(glm::vec3(T_cam_obj * glm::vec4(mesh.positions[i], 1.0f)));
  }
  Target target{width, height, out};
  for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
    Polygon poly;
    for (size_t k = 0; k < 3; ++k) poly.push(cam_pts[mesh.indices[t + k]]);
    poly = clip_z(poly, opt.z_near, true);
    poly = clip_z(poly, opt.z_far, false);
    if (poly.n < 3) continue;
    // The clipped polygon is convex: a fan from its first corner covers it exactly once.
    const ScreenVertex s0 = to_screen(cam, poly.v[0]);
    ScreenVertex prev = to_screen(cam, poly.v[1]);
    for (size_t k = 2; k < static_cast<size_t>(poly.n); ++k) {
      const ScreenVertex cur = to_screen(cam, poly.v[k]);
      raster_triangle(s0, prev, cur, target);
      prev = cur;
    }
  }
}

DepthImage cpu_render_image(const Mesh& mesh, const glm::mat4& T_cam_obj, const Intrinsics& K,
                            const RasterOptions& opt) {
  DepthImage img;
  img.width = K.width;
  img.height = K.height;
  img.depth.assign(
      static_cast<size_t>(std::max(K.width, 0)) * static_cast<size_t>(std::max(K.height, 0)), 0.0f);
  cpu_render_depth(mesh, T_cam_obj, K.cam, K.width, K.height, img.depth, opt);
  return img;
}

std::vector<float> cpu_render_tile(const Mesh& mesh, const glm::mat4& T_cam_obj,
                                   const Intrinsics& K, const Window& win, int T,
                                   const RasterOptions& opt) {
  const PinholeCamera tile_cam = crop_camera(K.cam, win, T);  // validates win and T
  std::vector<float> tile(static_cast<size_t>(T) * static_cast<size_t>(T), 0.0f);
  cpu_render_depth(mesh, T_cam_obj, tile_cam, T, T, tile, opt);
  return tile;
}

}  // namespace sand
