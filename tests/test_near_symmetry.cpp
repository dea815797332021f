// Near-symmetries of a model (sand/symmetry/near_symmetry.hpp) on meshes whose symmetries are known.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include <glm/gtc/matrix_transform.hpp>

#include "sand/engine/error.hpp"
#include "sand/symmetry/near_symmetry.hpp"
#include "test_support.hpp"

using namespace sand;

namespace {

void append(Mesh& to, const Mesh& part, glm::vec3 offset) {
  const uint32_t base = static_cast<uint32_t>(to.positions.size());
  for (const glm::vec3& p : part.positions) to.positions.push_back(p + offset);
  for (uint32_t i : part.indices) to.indices.push_back(base + i);
}

// A cup: the side of a cylinder about z (radius r, from z = -h to h, `n` segments) with a bottom
// and no top, and a handle (a box) at +x, in the upper half.
Mesh cup(float r = 0.04f, float h = 0.05f, int n = 96) {
  Mesh m;
  m.name = "cup";
  for (int i = 0; i < n; ++i) {
    const float a = 2.0f * std::numbers::pi_v<float> * float(i) / float(n);
    m.positions.emplace_back(r * std::cos(a), r * std::sin(a), -h);
    m.positions.emplace_back(r * std::cos(a), r * std::sin(a), h);
  }
  const uint32_t centre = static_cast<uint32_t>(m.positions.size());
  m.positions.emplace_back(0.0f, 0.0f, -h);
  for (uint32_t i = 0; i < uint32_t(n); ++i) {
    const uint32_t j = (i + 1) % uint32_t(n);
    m.indices.insert(m.indices.end(), {2 * i, 2 * j, 2 * i + 1, 2 * i + 1, 2 * j, 2 * j + 1});  // side
    m.indices.insert(m.indices.end(), {centre, 2 * j, 2 * i});                                  // bottom
  }
  append(m, test::box_mesh({0.01f, 0.005f, 0.015f}), {r + 0.01f, 0.0f, 0.025f});
  return m;
}

double angle_between_axes_deg(glm::vec3 a, glm::vec3 b) {  // axes as lines: u and -u alike
  const double c = std::min(1.0, std::abs(double(glm::dot(glm::normalize(a), glm::normalize(b)))));
  return std::acos(c) * 180.0 / std::numbers::pi;
}

// How far (metres) M moves a point set, at most, from where it was.
double largest_move(const std::vector<glm::vec3>& pts, const glm::mat4& M) {
  double d = 0;
  for (const glm::vec3& p : pts) d = std::max(d, double(glm::length(glm::vec3(M * glm::vec4(p, 1.0f)) - p)));
  return d;
}

}  // namespace

TEST_CASE("near symmetries: a box with three different sides has exactly its three half turns") {
  const Mesh box = test::box_mesh({0.08f, 0.05f, 0.03f});
  const std::vector<NearSymmetry> s = near_symmetries(box);
  REQUIRE(s.size() == 3);
  bool seen[3] = {false, false, false};
  for (const NearSymmetry& n : s) {
    CAPTURE(n.axis.x);
    CAPTURE(n.axis.y);
    CAPTURE(n.axis.z);
    CHECK(std::abs(n.angle_deg) == doctest::Approx(180.0));
    CHECK(n.excess_m < 0.0005);
    CHECK(n.add_m > 0.02);
    const glm::mat3 R(n.M);
    CHECK(glm::determinant(R) == doctest::Approx(1.0).epsilon(1e-5));
    for (int a = 0; a < 3; ++a)
      if (angle_between_axes_deg(n.axis, glm::vec3(a == 0, a == 1, a == 2)) < 0.5) seen[a] = true;
    // The box goes onto itself: every corner onto a corner (within the translation's alignment).
    for (const glm::vec3& p : box.positions) {
      const glm::vec3 q = glm::vec3(n.M * glm::vec4(p, 1.0f));
      double nearest = 1;
      for (const glm::vec3& c : box.positions) nearest = std::min(nearest, double(glm::length(q - c)));
      CHECK(nearest < 0.001);
    }
  }
  CHECK(seen[0]);
  CHECK(seen[1]);
  CHECK(seen[2]);
}

TEST_CASE("near symmetries: a cup's handle leaves its turns about the axis, by every angle that moves it 2 cm") {
  const Mesh m = cup();
  const NearSymmetryParams p;
  const std::vector<NearSymmetry> s = near_symmetries(m, p);
  // Turns by 30, 40, ..., 180 degrees and by -30, ..., -170 (a turn by theta moves the side's
  // points by 2 r sin(theta / 2) on average, over 2 cm from about 29 degrees at r = 4 cm).
  CHECK(s.size() >= 25);
  CHECK(s.size() <= 31);
  bool quarter = false, half = false;
  std::string angles;
  for (const NearSymmetry& n : s) angles += " " + std::to_string(n.angle_deg) + "@" + std::to_string(n.excess_m);
  CAPTURE(angles);
  for (const NearSymmetry& n : s) {
    CAPTURE(n.angle_deg);
    CHECK(angle_between_axes_deg(n.axis, {0, 0, 1}) < 1.0);  // nothing but turns about the body axis
    CHECK(n.add_m > p.min_add);
    CHECK(n.excess_m < p.max_excess);
    CHECK(std::abs(n.angle_deg) >= 30.0);
    quarter |= std::abs(std::abs(n.angle_deg) - 90.0) < 1e-9;
    half |= std::abs(std::abs(n.angle_deg) - 180.0) < 1e-9;
    // About the axis through the bottom's centre: that point stays within a few millimetres.
    CHECK(largest_move({{0.0f, 0.0f, -0.05f}}, n.M) < 0.006);
  }
  CHECK(quarter);
  CHECK(half);
  // Tighter: the handle's share of the surface is over the bound, so nothing is left.
  NearSymmetryParams tight = p;
  tight.max_excess = 0.0002;
  CHECK(near_symmetries(m, tight).empty());
}

TEST_CASE("near symmetries: none for a shape that nothing maps onto itself, the search is deterministic, bad input") {
  // Three arms of different lengths along x, y and z from one corner.
  Mesh tripod = test::box_mesh({0.05f, 0.01f, 0.01f});
  append(tripod, test::box_mesh({0.01f, 0.035f, 0.01f}), {-0.04f, 0.045f, 0.0f});
  append(tripod, test::box_mesh({0.01f, 0.01f, 0.02f}), {-0.04f, 0.0f, 0.03f});
  CHECK(near_symmetries(tripod).empty());

  const Mesh m = cup();
  const std::vector<NearSymmetry> a = near_symmetries(m), b = near_symmetries(m);
  REQUIRE(a.size() == b.size());
  for (size_t k = 0; k < a.size(); ++k) {
    CHECK(a[k].M == b[k].M);
    CHECK(a[k].excess_m == b[k].excess_m);
  }
  CHECK_THROWS_AS(near_symmetries(Mesh{}), sand::Error);
  Mesh flat;
  flat.positions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  flat.indices = {0, 1, 2};
  CHECK_THROWS_AS(near_symmetries(flat), sand::Error);

  CHECK(rotation_angle_deg(glm::mat4(1.0f), glm::rotate(glm::mat4(1.0f), glm::radians(37.0f), glm::vec3(0.3f, -0.2f, 0.9f))) ==
        doctest::Approx(37.0).epsilon(1e-4));
}

TEST_CASE("surface samples: on the surface, area-weighted, the same for the same seed") {
  // Two unit squares in z = 0 and z = 1, the second four times the area of the first.
  Mesh m;
  m.name = "two squares";
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1}, {2, 0, 1}, {2, 2, 1}, {0, 2, 1}};
  m.indices = {0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7};
  const auto a = surface_samples(m, 4000, 7);
  REQUIRE(a.size() == 4000);
  size_t upper = 0;
  for (const glm::dvec3& p : a) {
    const bool top = std::abs(p.z - 1.0) < 1e-12;  // barycentric sums round in the last bits
    CHECK((p.z == 0.0 || top));
    const double side = top ? 2.0 : 1.0;
    CHECK((p.x >= -1e-12 && p.x <= side + 1e-12 && p.y >= -1e-12 && p.y <= side + 1e-12));
    upper += top;
  }
  CHECK(double(upper) / 4000.0 == doctest::Approx(0.8).epsilon(0.05));
  CHECK(surface_samples(m, 4000, 7) == a);
  CHECK(surface_samples(m, 4000, 8) != a);
  Mesh flat = m;
  for (auto& p : flat.positions) p = {0, 0, 0};
  CHECK_THROWS_WITH_AS(surface_samples(flat, 10, 1), doctest::Contains("zero area"), Error);
}
