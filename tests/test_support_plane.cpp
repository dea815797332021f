// The support plane (sand/stage2/support.hpp): RANSAC recovers a planted table plane under objects
// and sensor noise, finds none where no plane holds enough of the frame, and rejects a depth image
// of the wrong size.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "sand/engine/error.hpp"
#include "sand/stage2/support.hpp"

using namespace sand;

namespace {

const Intrinsics K{{520, 520, 319.5, 239.5}, 640, 480};

// A table seen from 0.8 m, tilted 35 degrees (normal towards the camera), with a 12 cm cube
// standing on it (its top 12 cm above the table) over pixels [260, 380) x [180, 300), and
// uniform noise of +-2 mm along the ray. Depth 0 where the ray misses the table (above the horizon).
struct Table {
  glm::dvec3 n;
  double d;
  DepthImage depth{640, 480, std::vector<float>(640 * 480, 0.0f)};
  std::vector<uint8_t> on_table = std::vector<uint8_t>(640 * 480, 0);

  Table() {
    const double a = 35.0 * M_PI / 180.0;
    n = glm::dvec3(0.0, -std::cos(a), -std::sin(a));  // unit; the camera (X = 0) on its positive side
    d = 0.8;  // n . X + d = 0: the camera is 0.8 m from the plane
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> noise(-0.002, 0.002);
    for (int y = 0; y < 480; ++y)
      for (int x = 0; x < 640; ++x) {
        const glm::dvec3 ray((x - K.cam.cx) / K.cam.fx, (y - K.cam.cy) / K.cam.fy, 1.0);
        const double denom = glm::dot(n, ray);
        if (!(denom < -1e-6)) continue;
        double z = -d / denom;
        const bool cube = x >= 260 && x < 380 && y >= 180 && y < 300;
        if (cube) z = -(d - 0.12) / denom;  // the cube's top: a plane 12 cm nearer
        if (z > 5.0) continue;
        depth.depth[static_cast<size_t>(y) * 640 + x] = static_cast<float>(z + noise(rng));
        if (!cube) on_table[static_cast<size_t>(y) * 640 + x] = 1;
      }
  }
};

}  // namespace

TEST_CASE("support plane: RANSAC recovers a planted table under an object and noise") {
  const Table t;
  const SupportPlane p = find_support_plane(t.depth, K);
  REQUIRE(p.found);
  // d >= 0 and n towards the camera, as planted.
  CHECK(p.offset > 0);
  const double angle = std::acos(std::min(1.0, std::abs(glm::dot(p.normal, t.n)))) * 180.0 / M_PI;
  CHECK(angle < 0.2);
  CHECK(glm::dot(p.normal, t.n) > 0);
  CHECK(p.offset == doctest::Approx(0.8).epsilon(0.002));
  const std::vector<uint8_t> mask = support_mask(t.depth, K, p, 0.01);
  size_t valid = 0, table = 0, agree = 0, cube_marked = 0;
  for (size_t i = 0; i < mask.size(); ++i) {
    if (!(t.depth.depth[i] > 0)) {
      CHECK(mask[i] == 0);
      continue;
    }
    ++valid;
    table += t.on_table[i];
    agree += mask[i] == t.on_table[i];
    cube_marked += mask[i] && !t.on_table[i];
  }
  CHECK(cube_marked == 0);    // 12 cm above the table
  CHECK(agree == valid);      // +-2 mm of noise is well inside 1 cm
  CHECK(p.pixels == table);
  CHECK(p.fraction == doctest::Approx(static_cast<double>(table) / static_cast<double>(valid)));
  // The same frame gives the same plane.
  const SupportPlane q = find_support_plane(t.depth, K);
  CHECK(q.normal == p.normal);
  CHECK(q.offset == p.offset);
}

TEST_CASE("support plane: none where no plane holds the minimum fraction, and a clear error for a wrong size") {
  // The table only in the bottom 120 rows (25 % of the frame); elsewhere depth without structure
  // (uniform in 0.3-3 m per pixel). No plane holds 30 % of the valid pixels; the table holds 25 %.
  Table t;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> any(0.3f, 3.0f);
  for (int y = 0; y < 360; ++y)
    for (int x = 0; x < 640; ++x) {
      t.depth.depth[static_cast<size_t>(y) * 640 + x] = any(rng);
      t.on_table[static_cast<size_t>(y) * 640 + x] = 0;
    }
  SupportParams strict;
  strict.min_fraction = 0.3;
  const SupportPlane p = find_support_plane(t.depth, K, strict);
  CHECK_FALSE(p.found);
  CHECK(p.fraction < 0.3);
  for (uint8_t m : support_mask(t.depth, K, p, 0.01)) REQUIRE(m == 0);
  // At the default minimum (20 %) the table is found. The unstructured points that happen to lie
  // within 1 cm of it, spread over the whole image, tilt the least-squares fit of the narrow strip
  // a little (under 1 degree, the offset under 1 cm), but the mask still holds the table.
  const SupportPlane q = find_support_plane(t.depth, K);
  REQUIRE(q.found);
  CHECK(glm::dot(q.normal, t.n) > std::cos(1.0 * M_PI / 180.0));
  CHECK(std::abs(q.offset - 0.8) < 0.01);
  CHECK(q.fraction > 0.24);
  const std::vector<uint8_t> mask = support_mask(t.depth, K, q, 0.01);
  size_t table = 0, marked = 0;
  for (size_t i = 0; i < mask.size(); ++i)
    if (t.on_table[i]) { ++table; marked += mask[i]; }
  CHECK(static_cast<double>(marked) >= 0.99 * static_cast<double>(table));
  // Nothing valid at all.
  const DepthImage empty{640, 480, std::vector<float>(640 * 480, 0.0f)};
  CHECK_FALSE(find_support_plane(empty, K).found);
  const DepthImage small{320, 240, std::vector<float>(320 * 240, 1.0f)};
  CHECK_THROWS_AS(find_support_plane(small, K), sand::Error);
}

TEST_CASE("support plane: a sphere is below it only when all of it lies on the far side") {
  SupportPlane p;
  p.found = true;
  p.normal = glm::dvec3(0.0, 0.0, -1.0);  // a wall 1 m in front of the camera, facing it
  p.offset = 1.0;
  CHECK_FALSE(below_support(p, {0.0, 0.0, 0.5}, 0.1));   // in front
  CHECK_FALSE(below_support(p, {0.0, 0.0, 1.05}, 0.1));  // straddles the plane
  CHECK_FALSE(below_support(p, {0.3, 0.2, 1.09}, 0.1));  // just reaches it from behind: not all beyond
  CHECK(below_support(p, {0.3, 0.2, 1.11}, 0.1));
  CHECK(below_support(p, {0.0, 0.0, 3.0}, 0.1));
  p.found = false;  // no plane, nothing is below it
  CHECK_FALSE(below_support(p, {0.0, 0.0, 3.0}, 0.1));
}
