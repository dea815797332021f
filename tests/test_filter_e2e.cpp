// End to end on synthetic data: depth rendered from a real model at a known pose (plus sensor
// noise and a background plane), a box around it; the filter must recover the pose.
#include <doctest/doctest.h>

#include <random>

#include <glm/gtc/quaternion.hpp>

#include "sand/filter.hpp"
#include "sand/results.hpp"
#include "test_support.hpp"

using namespace sand;

namespace {

struct Synthetic {
  DepthImage depth;
  Box box;
};

// The model at T over a plane 0.25 m behind it, 1 mm Gaussian depth noise.
Synthetic synthesize(const Mesh& mesh, const glm::mat4& T, const Intrinsics& K, uint32_t seed) {
  Synthetic s{cpu_render_image(mesh, T, K), {}};
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.001f);
  int x0 = K.width, y0 = K.height, x1 = -1, y1 = -1;
  const float background = T[3].z + 0.25f;
  for (int y = 0; y < K.height; ++y)
    for (int x = 0; x < K.width; ++x) {
      float& d = s.depth.depth[static_cast<size_t>(y) * K.width + x];
      if (d > 0) { x0 = std::min(x0, x); y0 = std::min(y0, y); x1 = std::max(x1, x); y1 = std::max(y1, y); }
      d = (d > 0 ? d : background) + noise(rng);
    }
  s.box = Box{static_cast<double>(x0), static_cast<double>(y0), static_cast<double>(x1 + 1), static_cast<double>(y1 + 1), 1.0};
  return s;
}

}  // namespace

TEST_CASE("filter end to end: a synthetic frame of a real asymmetric model, ADD under 5 mm") {
  const Intrinsics K{{1066.778, 1067.487, 312.9869, 241.3109}, 640, 480};
  const Mesh driller = load_mesh(test::assets() / "lmo-models/models/obj_000008.ply");
  glm::mat4 T = glm::mat4_cast(glm::normalize(glm::quat(0.8f, 0.3f, -0.4f, 0.2f)));
  T[3] = glm::vec4(0.03f, -0.02f, 0.75f, 1.0f);
  const Synthetic s = synthesize(driller, T, K, 7);
  FilterParams p;
  p.seed = 3;
  ParticleFilter pf(test::gpu(), std::span<const Mesh>(&driller, 1), p);
  const std::vector<ObjectQuery> q{{8, 0, {s.box}}};
  const auto est = pf.estimate({&s.depth, K}, q);
  REQUIRE(est.size() == 1);
  const double add = add_error(driller.positions, est[0].T_cam_obj, T);
  MESSAGE("ADD ", add * 1000, " mm after ", est[0].iterations, " iterations, best weight ", est[0].best_weight,
          ", mean ", est[0].mean_weight, ", refined box ", est[0].refined_box.xmin, ",", est[0].refined_box.ymin, " - ",
          est[0].refined_box.xmax, ",", est[0].refined_box.ymax, " (true ", s.box.xmin, ",", s.box.ymin, " - ", s.box.xmax,
          ",", s.box.ymax, ")");
  CHECK(est[0].present);
  CHECK(add < 0.005);
  CHECK(std::abs(est[0].refined_box.xmin - s.box.xmin) < 5);
  CHECK(std::abs(est[0].refined_box.ymax - s.box.ymax) < 5);
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter end to end: no valid depth in the box means absent with a reason, not an error") {
  const Intrinsics K{{500, 500, 160, 120}, 320, 240};
  const Mesh ape = load_mesh(test::assets() / "lmo-models/models/obj_000001.ply");
  DepthImage depth{320, 240, std::vector<float>(320 * 240, 0.0f)};
  FilterParams p;
  p.particles = 16;
  p.max_iterations = 3;
  ParticleFilter pf(test::gpu(), std::span<const Mesh>(&ape, 1), p);
  const std::vector<ObjectQuery> q{{1, 0, {Box{100, 80, 180, 160, 0.9}}}};
  const auto est = pf.estimate({&depth, K}, q);
  CHECK_FALSE(est[0].present);
  CHECK(est[0].reason.find("no valid depth") != std::string::npos);
  CHECK(est[0].iterations == 0);
}
