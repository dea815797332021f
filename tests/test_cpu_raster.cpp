// The CPU reference rasterizer on hand-checkable scenes: exact coverage (sample centres, top-left
// rule, shared edges), perspective-correct depth against analytic ray casts, near/far clipping,
// the z-test, and tiles against the full image.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <glm/gtc/matrix_transform.hpp>
#include <optional>
#include <stdexcept>

#include "sand/engine/cpu_raster.hpp"

using namespace sand;

namespace {

Mesh make_mesh(const std::vector<glm::dvec3>& pts, const std::vector<uint32_t>& idx) {
  Mesh m;
  m.name = "test";
  for (const auto& p : pts) m.positions.emplace_back(p);
  m.indices = idx;
  return m;
}

int covered(const DepthImage& img) {
  return static_cast<int>(
      std::count_if(img.depth.begin(), img.depth.end(), [](float d) { return d > 0.0f; }));
}

// The camera point on the ray through sample (x, y) at depth z.
glm::dvec3 unproject(const PinholeCamera& cam, double x, double y, double z) {
  return {(x - cam.cx) * z / cam.fx, (y - cam.cy) * z / cam.fy, z};
}

// Exact ray cast of one triangle (Moller-Trumbore) through sample (x, y): the camera z of the
// hit and how far inside the triangle it is (smallest barycentric), or nothing.
struct Hit {
  double z, margin;
};
std::optional<Hit> ray_cast(const PinholeCamera& cam, double x, double y, const glm::dvec3& a,
                            const glm::dvec3& b, const glm::dvec3& c) {
  const glm::dvec3 d = unproject(cam, x, y, 1.0);
  const glm::dvec3 e1 = b - a, e2 = c - a;
  const glm::dvec3 p = glm::cross(d, e2);
  const double det = glm::dot(e1, p);
  if (std::abs(det) < 1e-15) return std::nullopt;
  const double u = glm::dot(-a, p) / det;
  const glm::dvec3 q = glm::cross(-a, e1);
  const double v = glm::dot(d, q) / det;
  const double t = glm::dot(e2, q) / det;
  const double margin = std::min({u, v, 1.0 - u - v});
  if (margin < -1e-9 || t <= 0.0) return std::nullopt;
  return Hit{t, margin};  // d.z == 1, so the ray parameter is the camera z
}

struct Comparison {
  int checked = 0, coverage_mismatch = 0;
  double max_depth_error = 0;
};

// Compares a render with the nearest exact ray-cast hit at every sample, skipping samples that
// lie within 1e-7 of a triangle edge or of a clipping plane (where either answer is right).
Comparison compare_with_ray_cast(const Mesh& mesh, const PinholeCamera& cam, const DepthImage& img,
                                 const RasterOptions& opt = {}) {
  Comparison cmp;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      double nearest = 0;
      bool ambiguous = false;
      for (size_t t = 0; t < mesh.indices.size(); t += 3) {
        const auto h =
            ray_cast(cam, x, y, mesh.positions[mesh.indices[t]],
                     mesh.positions[mesh.indices[t + 1]], mesh.positions[mesh.indices[t + 2]]);
        if (!h) continue;
        if (h->margin < 1e-7 || std::abs(h->z - opt.z_near) < 1e-7 ||
            std::abs(h->z - opt.z_far) < 1e-7) {
          ambiguous = true;
        }
        if (h->margin < 0 || h->z < opt.z_near || h->z > opt.z_far) continue;
        if (nearest == 0 || h->z < nearest) nearest = h->z;
      }
      if (ambiguous) continue;
      ++cmp.checked;
      const float got = img.at(x, y);
      if ((got > 0) != (nearest > 0)) {
        ++cmp.coverage_mismatch;
      } else if (got > 0) {
        cmp.max_depth_error = std::max(cmp.max_depth_error, std::abs(got - nearest));
      }
    }
  }
  return cmp;
}

// Per-sample count of the triangles that cover it, each triangle rendered alone.
std::vector<int> coverage_multiplicity(const Mesh& mesh, const Intrinsics& K) {
  std::vector<int> count(static_cast<size_t>(K.width * K.height), 0);
  for (size_t t = 0; t < mesh.indices.size(); t += 3) {
    Mesh one = mesh;
    one.indices = {mesh.indices[t], mesh.indices[t + 1], mesh.indices[t + 2]};
    const DepthImage img = cpu_render_image(one, glm::mat4(1.0f), K);
    for (size_t i = 0; i < count.size(); ++i) count[i] += img.depth[i] > 0 ? 1 : 0;
  }
  return count;
}

// fx = 16 and integer cx, cy: a vertex at z = 1 with x = (u - cx) / 16 projects exactly to u,
// so scenes can put vertices exactly on sample centres.
const Intrinsics kExact{PinholeCamera{16.0, 16.0, 2.0, 3.0}, 48, 40};
glm::dvec3 at_sample(double u, double v) { return unproject(kExact.cam, u, v, 1.0); }

const Intrinsics kCam{PinholeCamera{60.0, 62.0, 31.7, 22.4}, 64, 48};

}  // namespace

TEST_CASE("a front-facing square at z = 1 covers exactly the sample centres inside") {
  // Edges at u = 5.3 and 17.8, v = 3.6 and 12.2: columns 6..17 and rows 4..12.
  const std::vector<glm::dvec3> quad = {at_sample(5.3, 3.6), at_sample(17.8, 3.6),
                                        at_sample(17.8, 12.2), at_sample(5.3, 12.2)};
  for (const bool reversed : {false, true}) {
    CAPTURE(reversed);
    const Mesh m =
        reversed ? make_mesh(quad, {0, 2, 1, 0, 3, 2}) : make_mesh(quad, {0, 1, 2, 0, 2, 3});
    const DepthImage img = cpu_render_image(m, glm::mat4(1.0f), kExact);
    CHECK(covered(img) == 12 * 9);
    int inside_ok = 0;
    for (int y = 4; y <= 12; ++y) {
      for (int x = 6; x <= 17; ++x) inside_ok += std::abs(img.at(x, y) - 1.0f) < 1e-6f ? 1 : 0;
    }
    CHECK(inside_ok == 12 * 9);
  }
}

TEST_CASE("a tilted plane has the depth of the analytic ray-plane intersection") {
  const glm::dvec3 n = glm::normalize(glm::dvec3{0.4, -0.25, 1.0});
  const glm::dvec3 p0{0.05, 0.02, 1.0};
  const auto on_plane = [&](double u, double v) {
    const glm::dvec3 d = unproject(kCam.cam, u, v, 1.0);
    return d * (glm::dot(n, p0) / glm::dot(n, d));
  };
  // Corners beyond the image so that every sample is covered.
  const Mesh m =
      make_mesh({on_plane(-3, -3), on_plane(kCam.width + 2, -3),
                 on_plane(kCam.width + 2, kCam.height + 2), on_plane(-3, kCam.height + 2)},
                {0, 1, 2, 0, 2, 3});
  const DepthImage img = cpu_render_image(m, glm::mat4(1.0f), kCam);
  REQUIRE(covered(img) == kCam.width * kCam.height);
  double max_err = 0;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x)
      max_err = std::max(max_err, std::abs(img.at(x, y) - on_plane(x, y).z));
  }
  MESSAGE("tilted plane: max depth error " << max_err << " m");
  CHECK(max_err < 1e-5);
}

TEST_CASE("triangles crossing the near plane are clipped, not mirrored") {
  RasterOptions opt;
  SUBCASE("one vertex behind the camera") {
    const Mesh m = make_mesh({{-0.2, -0.1, 0.8}, {0.25, -0.05, 1.2}, {0.0, 0.05, -0.5}}, {0, 1, 2});
    const DepthImage img = cpu_render_image(m, glm::mat4(1.0f), kCam, opt);
    CHECK(covered(img) > 0);
    const Comparison c = compare_with_ray_cast(m, kCam.cam, img, opt);
    CHECK(c.coverage_mismatch == 0);
    CHECK(c.max_depth_error < 1e-5);
  }
  SUBCASE("the near cut is visible in the image") {
    opt.z_near = 0.9f;
    const Mesh m = make_mesh({{-0.3, -0.15, 0.6}, {0.3, -0.1, 1.4}, {-0.05, 0.2, 1.3}}, {0, 1, 2});
    const DepthImage img = cpu_render_image(m, glm::mat4(1.0f), kCam, opt);
    CHECK(covered(img) > 0);
    CHECK(*std::min_element(img.depth.begin(), img.depth.end(), [](float a, float b) {
      return (a > 0 ? a : 1e9f) < (b > 0 ? b : 1e9f);
    }) >= opt.z_near - 1e-6f);
    const Comparison c = compare_with_ray_cast(m, kCam.cam, img, opt);
    CHECK(c.coverage_mismatch == 0);
    CHECK(c.max_depth_error < 1e-5);
  }
  SUBCASE("both near and far planes cut the same triangle") {
    opt.z_near = 0.7f;
    opt.z_far = 1.1f;
    const Mesh m = make_mesh({{-0.3, -0.15, 0.4}, {0.3, -0.1, 1.6}, {-0.05, 0.2, 1.3}}, {0, 1, 2});
    const DepthImage img = cpu_render_image(m, glm::mat4(1.0f), kCam, opt);
    CHECK(covered(img) > 0);
    const Comparison c = compare_with_ray_cast(m, kCam.cam, img, opt);
    CHECK(c.coverage_mismatch == 0);
    CHECK(c.max_depth_error < 1e-5);
  }
}

TEST_CASE("geometry outside the depth range renders nothing") {
  const std::vector<uint32_t> tri = {0, 1, 2};
  SUBCASE("behind the camera") {
    const Mesh m = make_mesh({{-1, -1, -0.5}, {1, -1, -0.5}, {0, 1, -2}}, tri);
    CHECK(covered(cpu_render_image(m, glm::mat4(1.0f), kCam)) == 0);
  }
  SUBCASE("behind the camera through the pose") {
    const Mesh m = make_mesh({{-1, -1, 1}, {1, -1, 1}, {0, 1, 2}}, tri);
    glm::mat4 T(1.0f);
    T[3][2] = -3.0f;
    CHECK(covered(cpu_render_image(m, T, kCam)) == 0);
  }
  SUBCASE("between the camera and the near plane") {
    const Mesh m = make_mesh({{-1, -1, 0.01}, {1, -1, 0.01}, {0, 1, 0.04}}, tri);
    CHECK(covered(cpu_render_image(m, glm::mat4(1.0f), kCam)) == 0);
  }
  SUBCASE("beyond the far plane") {
    const Mesh m = make_mesh({{-30, -30, 25}, {30, -30, 25}, {0, 30, 21}}, tri);
    CHECK(covered(cpu_render_image(m, glm::mat4(1.0f), kCam)) == 0);
  }
}

TEST_CASE("overlapping triangles: the nearest surface wins in any order") {
  const std::vector<glm::dvec3> pts = {{-0.4, -0.3, 2.0}, {0.4, -0.3, 2.0}, {0.0, 0.4, 2.0},
                                       {-0.1, -0.1, 1.0}, {0.1, -0.1, 1.0}, {0.0, 0.1, 1.0}};
  for (const bool near_first : {false, true}) {
    CAPTURE(near_first);
    const Mesh m = make_mesh(pts, near_first ? std::vector<uint32_t>{3, 4, 5, 0, 1, 2}
                                             : std::vector<uint32_t>{0, 1, 2, 3, 4, 5});
    const DepthImage img = cpu_render_image(m, glm::mat4(1.0f), kCam);
    const Comparison c = compare_with_ray_cast(m, kCam.cam, img);
    CHECK(c.coverage_mismatch == 0);
    CHECK(c.max_depth_error < 1e-5);
    const glm::dvec2 centre = project(kCam.cam, {0.0, -0.03, 1.0});
    CHECK(img.at(static_cast<int>(std::lround(centre.x)),
                 static_cast<int>(std::lround(centre.y))) == doctest::Approx(1.0).epsilon(1e-6));
  }
  SUBCASE("an existing nearer value in the output is kept") {
    DepthImage img = cpu_render_image(make_mesh(pts, {3, 4, 5}), glm::mat4(1.0f), kCam);
    cpu_render_depth(make_mesh(pts, {0, 1, 2}), glm::mat4(1.0f), kCam.cam, kCam.width, kCam.height,
                     img.depth);
    CHECK(compare_with_ray_cast(make_mesh(pts, {0, 1, 2, 3, 4, 5}), kCam.cam, img)
              .coverage_mismatch == 0);
  }
}

TEST_CASE("shared edges: every sample is covered exactly once (top-left rule)") {
  SUBCASE("a pixel-aligned grid split along alternating diagonals") {
    // 6 x 5 cells of 6 x 6 samples, vertices exactly on sample centres (u from 3, v from 2).
    const int cells_x = 6, cells_y = 5, cell = 6, u0 = 3, v0 = 2;
    std::vector<glm::dvec3> pts;
    for (int j = 0; j <= cells_y; ++j) {
      for (int i = 0; i <= cells_x; ++i) pts.push_back(at_sample(u0 + i * cell, v0 + j * cell));
    }
    std::vector<uint32_t> idx;
    const auto vid = [&](int i, int j) { return static_cast<uint32_t>(j * (cells_x + 1) + i); };
    for (int j = 0; j < cells_y; ++j) {
      for (int i = 0; i < cells_x; ++i) {
        const uint32_t a = vid(i, j), b = vid(i + 1, j), c = vid(i + 1, j + 1), d = vid(i, j + 1);
        if ((i + j) % 2 == 0) {
          idx.insert(idx.end(), {a, b, c, a, c, d});
        } else {
          idx.insert(idx.end(), {a, b, d, b, c, d});
        }
      }
    }
    const Mesh m = make_mesh(pts, idx);
    const std::vector<int> mult = coverage_multiplicity(m, kExact);
    CHECK(*std::max_element(mult.begin(), mult.end()) == 1);
    // Top and left borders are in, bottom and right out: the count is the area exactly.
    const int area = cells_x * cell * cells_y * cell;
    CHECK(std::count(mult.begin(), mult.end(), 1) == area);
    const DepthImage img = cpu_render_image(m, glm::mat4(1.0f), kExact);
    CHECK(covered(img) == area);
    CHECK(img.at(u0, v0) > 0.0f);                    // top-left corner: in
    CHECK(img.at(u0 + cells_x * cell, v0) == 0.0f);  // right border: out
    CHECK(img.at(u0, v0 + cells_y * cell) == 0.0f);  // bottom border: out
    CHECK(img.at(u0 + cells_x * cell - 1, v0 + cells_y * cell - 1) > 0.0f);
  }
  SUBCASE("a jittered, tilted grid: no gaps and no double hits") {
    // Outer border at non-integer sample positions: columns 3..57, rows 2..43 inside.
    const int n = 7;
    std::vector<glm::dvec3> pts;
    for (int j = 0; j <= n; ++j) {
      for (int i = 0; i <= n; ++i) {
        double u = 2.5 + 55.0 * i / n, v = 1.7 + 42.0 * j / n;
        if (i > 0 && i < n) u += 2.3 * std::sin(1.7 * i + 3.1 * j);
        if (j > 0 && j < n) v += 2.1 * std::cos(2.3 * i - 1.3 * j);
        pts.push_back(unproject(kCam.cam, u, v, 0.8 + 0.01 * u + 0.004 * v));
      }
    }
    std::vector<uint32_t> idx;
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n; ++i) {
        const auto a = static_cast<uint32_t>(j * (n + 1) + i);
        idx.insert(idx.end(), {a, a + 1, a + n + 2, a, a + n + 2, a + n + 1});
      }
    }
    const std::vector<int> mult = coverage_multiplicity(make_mesh(pts, idx), kCam);
    CHECK(*std::max_element(mult.begin(), mult.end()) == 1);
    CHECK(std::count(mult.begin(), mult.end(), 1) == (57 - 3 + 1) * (43 - 2 + 1));
  }
}

TEST_CASE("a tile over a pixel-aligned window equals the full image at the same samples") {
  // A closed, rotated box as the object.
  const std::vector<glm::dvec3> pts = {
      {-0.05, -0.04, -0.03}, {0.05, -0.04, -0.03}, {0.05, 0.04, -0.03}, {-0.05, 0.04, -0.03},
      {-0.05, -0.04, 0.03},  {0.05, -0.04, 0.03},  {0.05, 0.04, 0.03},  {-0.05, 0.04, 0.03}};
  const Mesh box = make_mesh(pts, {0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4,
                                   2, 3, 7, 2, 7, 6, 1, 2, 6, 1, 6, 5, 3, 0, 4, 3, 4, 7});
  glm::mat4 pose = glm::rotate(glm::mat4(1.0f), 0.7f, glm::normalize(glm::vec3(1, 2, 0.5)));
  pose[3] = glm::vec4(0.01f, -0.02f, 0.6f, 1.0f);
  const Intrinsics K{PinholeCamera{300.0, 305.0, 40.3, 33.8}, 80, 64};
  const DepthImage full = cpu_render_image(box, pose, K);
  REQUIRE(covered(full) > 500);
  const int T_px = 40, i0 = 17, j0 = 11;
  const Window win{i0 - 0.5, j0 - 0.5, T_px, T_px};
  const std::vector<float> tile = cpu_render_tile(box, pose, K, win, T_px);
  int mismatch = 0;
  float max_err = 0;
  for (int b = 0; b < T_px; ++b) {
    for (int a = 0; a < T_px; ++a) {
      const float t = tile[static_cast<size_t>(b * T_px + a)];
      const float f = full.at(i0 + a, j0 + b);
      if ((t > 0) != (f > 0)) ++mismatch;
      if (t > 0 && f > 0) max_err = std::max(max_err, std::abs(t - f));
    }
  }
  const auto tile_covered = std::count_if(tile.begin(), tile.end(), [](float d) { return d > 0; });
  CHECK(tile_covered > 200);          // the object is in the tile ...
  CHECK(tile_covered < T_px * T_px);  // ... with its silhouette crossing it
  CHECK(mismatch == 0);
  CHECK(max_err < 1e-6f);
}

TEST_CASE("cpu_render_depth rejects bad arguments") {
  const Mesh m = make_mesh({{0, 0, 1}, {0.1, 0, 1}, {0, 0.1, 1}}, {0, 1, 2});
  std::vector<float> buf(10);
  CHECK_THROWS_AS(cpu_render_depth(m, glm::mat4(1.0f), kCam.cam, 4, 4, buf), std::invalid_argument);
  Mesh bad = m;
  bad.indices = {0, 1, 3};
  CHECK_THROWS_AS(cpu_render_image(bad, glm::mat4(1.0f), kCam), std::invalid_argument);
  RasterOptions opt;
  opt.z_near = 0;
  CHECK_THROWS_AS(cpu_render_image(m, glm::mat4(1.0f), kCam, opt), std::invalid_argument);
  CHECK_THROWS_AS(cpu_render_tile(m, glm::mat4(1.0f), kCam, Window{0, 0, 10, 10}, 0),
                  std::invalid_argument);
}
