// End to end on synthetic data: depth rendered from a real model at a known pose (plus sensor
// noise and a background plane), a box around it; the filter must recover the pose.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include <glm/gtc/quaternion.hpp>

#include "sand/engine/error.hpp"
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

// The driller (LM-O 8) at a fixed asymmetric pose 0.75 m away, seen by the YCB-Video camera.
struct DrillerScene {
  Intrinsics K{{1066.778, 1067.487, 312.9869, 241.3109}, 640, 480};
  Mesh driller = load_mesh(test::assets() / "lmo-models/models/obj_000008.ply");
  glm::mat4 T = pose();
  static glm::mat4 pose() {
    glm::mat4 T = glm::mat4_cast(glm::normalize(glm::quat(0.8f, 0.3f, -0.4f, 0.2f)));
    T[3] = glm::vec4(0.03f, -0.02f, 0.75f, 1.0f);
    return T;
  }
};

// The estimate is the one `want` describes, bit for bit: weight, iterations, box and pose.
void check_same_search(const ObjectEstimate& got, const ObjectEstimate& want) {
  CHECK(got.best_weight == want.best_weight);
  CHECK(got.iterations == want.iterations);
  CHECK(got.box_index == want.box_index);
  bool same_pose = true;
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r) same_pose = same_pose && got.T_cam_obj[c][r] == want.T_cam_obj[c][r];
  CHECK(same_pose);
}

}  // namespace

TEST_CASE("filter end to end: a synthetic frame of a real asymmetric model, ADD under 5 mm") {
  const DrillerScene d;
  const auto& [K, driller, T] = d;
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

TEST_CASE("filter end to end: the estimate reports the box its particle carries") {
  // Object 1 has two boxes, one on the model and one over the background plane; object 0 comes
  // first so that object 1's boxes do not start at 0 in the flattened list. Whichever box wins,
  // the reported index must be the one whose (pose, box) weight is the estimate's best weight:
  // the estimate's pose is rescored with each of object 1's boxes by the same GPU pass.
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  const Synthetic s = synthesize(driller, T, K, 11);
  const Box background{5, 5, 60, 60, 0.5};
  REQUIRE(s.box.xmin > background.xmax);
  FilterParams p;
  p.seed = 5;
  p.particles = 64;
  p.max_iterations = 20;
  ParticleFilter pf(test::gpu(), std::span<const Mesh>(&driller, 1), p);
  const std::vector<ObjectQuery> q{{7, 0, {s.box}}, {8, 0, {background, s.box}}};
  const auto est = pf.estimate({&s.depth, K}, q);
  REQUIRE(est.size() == 2);
  CHECK(est[0].box_index == 0);
  REQUIRE(est[1].box_index < 2);
  CHECK(test::same_box(est[1].box, q[1].boxes[est[1].box_index]));
  std::vector<gpu::Particle> parts = pf.particles();
  for (uint32_t j = 0; j < 2; ++j) parts[p.particles + j] = make_particle(est[1].T_cam_obj, 1 + j, 1);  // global boxes 1, 2
  pf.set_particles(parts);
  pf.set_active(0, false);
  pf.set_active(1, true);
  pf.score();
  const auto sc = pf.scores();
  const double own = sc[p.particles + est[1].box_index].weight.x, other = sc[p.particles + 1 - est[1].box_index].weight.x;
  MESSAGE("object 1: box ", est[1].box_index, ", best weight ", est[1].best_weight, ", rescored ", own, ", with the other box ", other);
  CHECK(own == doctest::Approx(est[1].best_weight).epsilon(1e-5));
  CHECK(std::abs(other - est[1].best_weight) > 0.05);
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

TEST_CASE("filter: impossible weight coefficients and confidences are clear errors") {
  const Mesh ape = load_mesh(test::assets() / "lmo-models/models/obj_000001.ply");
  const std::span<const Mesh> one(&ape, 1);
  FilterParams p;
  p.gamma = -0.5;
  CHECK_THROWS_WITH_AS(ParticleFilter(test::gpu(), one, p), doctest::Contains("finite and >= 0"), Error);
  p.gamma = std::nan("");
  CHECK_THROWS_WITH_AS(ParticleFilter(test::gpu(), one, p), doctest::Contains("finite and >= 0"), Error);
  // W^s summed in 40.24 fixed point over the particles would wrap 64 bits: (1 + 1 + 30)^16 = 1.2e24.
  p.gamma = 30.0;
  p.sharpness = 16;
  CHECK_THROWS_WITH_AS(ParticleFilter(test::gpu(), one, p), doctest::Contains("64-bit fixed-point"), Error);
  p.sharpness = 8;  // 32^8 x 2^24 x 625 = 1.2e22: still too large
  CHECK_THROWS_WITH_AS(ParticleFilter(test::gpu(), one, p), doctest::Contains("64-bit fixed-point"), Error);
  p.gamma = 1.0;  // the range for detector boxes (k_graded_gamma): 3^8 x 2^24 x 625 = 6.9e13 fits
  CHECK_NOTHROW(ParticleFilter(test::gpu(), one, p));
  // A confidence above 1 would break the bound above (and is not a probability).
  const Intrinsics K{{500, 500, 160, 120}, 320, 240};
  DepthImage depth{320, 240, std::vector<float>(320 * 240, 0.8f)};
  p.particles = 8;
  ParticleFilter pf(test::gpu(), one, p);
  const std::vector<ObjectQuery> q{{1, 0, {Box{100, 80, 180, 160, 1.5}}}};
  CHECK_THROWS_WITH_AS(pf.estimate({&depth, K}, q), doctest::Contains("c in [0, 1]"), Error);
}

TEST_CASE("filter end to end: islands are independent populations and the best island is the estimate") {
  // Two islands of 32 particles must be exactly the object queried twice with 32 particles
  // each (the same seed and object indices), and the estimate the one with the higher best
  // weight. Object 0 comes first so that the islands of object 1 are not queries 0 and 1.
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  const Synthetic s = synthesize(driller, T, K, 13);
  const Box background{5, 5, 60, 60, 0.5};
  const Observation obs{&s.depth, K};
  FilterParams p;
  p.seed = 10;
  p.particles = 64;
  p.max_iterations = 12;
  p.islands = 2;
  ParticleFilter with_islands(test::gpu(), std::span<const Mesh>(&driller, 1), p);
  const std::vector<ObjectQuery> q{{7, 0, {background}}, {8, 0, {background, s.box}}};
  const auto est = with_islands.estimate(obs, q);
  REQUIRE(est.size() == 2);
  FilterParams one = p;
  one.islands = 1;
  one.particles = 32;
  ParticleFilter separate(test::gpu(), std::span<const Mesh>(&driller, 1), one);
  const std::vector<ObjectQuery> expanded{q[0], q[0], q[1], q[1]};
  const auto each = separate.estimate(obs, expanded);
  REQUIRE(each.size() == 4);
  for (size_t o = 0; o < 2; ++o) {
    const ObjectEstimate& a = each[2 * o];
    const ObjectEstimate& b = each[2 * o + 1];
    MESSAGE("object ", o, ": island best weights ", a.best_weight, " and ", b.best_weight, ", chosen island ", est[o].island);
    CHECK(a.best_weight != b.best_weight);  // independent: different initial particles
    const size_t i = b.best_weight > a.best_weight ? 1 : 0;
    const ObjectEstimate& want = each[2 * o + i];
    CHECK(est[o].island == i);
    check_same_search(est[o], want);
  }
  // Seed 10 makes object 0 keep island 0 and object 1 take island 1, so both choices are tested.
  CHECK(est[0].island != est[1].island);
  // The filter still takes its full particle count for a later call (load, step-wise access).
  with_islands.load(obs, q);
  CHECK(with_islands.particles().size() == 2 * p.particles);
  p.islands = 0;
  CHECK_THROWS_WITH_AS(ParticleFilter(test::gpu(), std::span<const Mesh>(&driller, 1), p), doctest::Contains("islands"), Error);
  p.islands = 65;
  CHECK_THROWS_WITH_AS(ParticleFilter(test::gpu(), std::span<const Mesh>(&driller, 1), p), doctest::Contains("islands"), Error);
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter end to end: restarts search the present objects again and keep the higher weight") {
  // With one restart the estimate must be exactly the better of the first search and a search
  // of the present objects alone with restart_seed(seed, 1); an object that is absent (here: no
  // valid depth in its box) is not searched again. Objects 0 and 1 are the same driller on the
  // same box at different particle indices, so they draw different particles.
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  Synthetic s = synthesize(driller, T, K, 13);
  for (int y = 0; y < 40; ++y)
    for (int x = 0; x < 40; ++x) s.depth.depth[static_cast<size_t>(y) * K.width + x] = 0.0f;  // a hole
  const Box hole{2, 2, 38, 38, 0.9};
  const Observation obs{&s.depth, K};
  FilterParams p;
  p.seed = 10;
  p.particles = 32;
  p.max_iterations = 12;
  p.presence_threshold = 0.3;  // 12 iterations of 32 particles fit roughly: this test is about the restart, not presence
  const std::vector<ObjectQuery> q{{8, 0, {s.box}}, {18, 0, {s.box}}, {9, 0, {hole}}};
  ParticleFilter plain(test::gpu(), std::span<const Mesh>(&driller, 1), p);
  const auto first = plain.estimate(obs, q);
  REQUIRE(first.size() == 3);
  for (const ObjectEstimate& e : first) MESSAGE("first search: best weight ", e.best_weight, " present ", e.present, " ", e.reason);
  REQUIRE(first[0].present);
  REQUIRE(first[1].present);
  REQUIRE_FALSE(first[2].present);
  FilterParams again = p;
  again.seed = restart_seed(p.seed, 1);
  CHECK(again.seed != p.seed);
  ParticleFilter reseeded(test::gpu(), std::span<const Mesh>(&driller, 1), again);
  const auto second = reseeded.estimate(obs, std::span(q).first(2));
  REQUIRE(second.size() == 2);
  p.restarts = 1;
  ParticleFilter restarting(test::gpu(), std::span<const Mesh>(&driller, 1), p);
  const auto est = restarting.estimate(obs, q);
  REQUIRE(est.size() == 3);
  for (size_t o = 0; o < 2; ++o) {
    MESSAGE("object ", o, ": best weight ", first[o].best_weight, " first, ", second[o].best_weight, " restarted");
    CHECK(first[o].best_weight != second[o].best_weight);  // independent searches
    const bool restarted = second[o].best_weight > first[o].best_weight;
    const ObjectEstimate& want = restarted ? second[o] : first[o];
    CHECK(est[o].restart == (restarted ? 1u : 0u));
    check_same_search(est[o], want);
  }
  // The seed makes one object keep its first search and the other take the restart.
  CHECK(est[0].restart != est[1].restart);
  CHECK_FALSE(est[2].present);
  CHECK(est[2].restart == 0);
  CHECK(est[2].reason == first[2].reason);
  CHECK(restarting.params().seed == p.seed);  // put back after the restart
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter end to end: restart_top_k gives the restarts after the first only the most confident boxes, and box_index still names the query's box") {
  // Each object has the true box between two background boxes of lower confidence. With two
  // restarts and restart_top_k = 1, restart 1 must be exactly a search of the present objects
  // with all three boxes (seed restart_seed(seed, 1)) and restart 2 one with the true box alone
  // (seed restart_seed(seed, 2)); the estimate is the first of the highest best weight. Where
  // restart 2 wins, box_index must name the true box's place in the object's own list (1), not
  // in the restart's (0).
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  const Synthetic s = synthesize(driller, T, K, 13);
  const Observation obs{&s.depth, K};
  Box truth = s.box;
  truth.c = 0.9;
  const Box left{10, 300, 90, 380, 0.3}, right{540, 20, 630, 110, 0.3};  // the background plane
  FilterParams p;
  p.seed = 10;
  p.particles = 32;
  p.max_iterations = 12;
  p.presence_threshold = 0.3;  // as in the restarts test: this one is about the restarts' boxes
  p.gamma = 1.0;  // the confidences count (as for a detector's boxes): the background boxes fit a flat plane well
  const std::vector<ObjectQuery> q{{8, 0, {left, truth, right}}, {18, 0, {left, truth, right}}};
  ParticleFilter plain(test::gpu(), std::span<const Mesh>(&driller, 1), p);
  const auto first = plain.estimate(obs, q);
  REQUIRE(first.size() == 2);
  REQUIRE(first[0].present);
  REQUIRE(first[1].present);
  FilterParams again = p;
  again.seed = restart_seed(p.seed, 1);
  ParticleFilter reseeded(test::gpu(), std::span<const Mesh>(&driller, 1), again);
  const auto second = reseeded.estimate(obs, q);
  again.seed = restart_seed(p.seed, 2);
  const std::vector<ObjectQuery> top{{8, 0, {truth}}, {18, 0, {truth}}};
  ParticleFilter focused(test::gpu(), std::span<const Mesh>(&driller, 1), again);
  const auto third = focused.estimate(obs, top);
  p.restarts = 2;
  p.restart_top_k = 1;
  ParticleFilter restarting(test::gpu(), std::span<const Mesh>(&driller, 1), p);
  const auto est = restarting.estimate(obs, q);
  REQUIRE(est.size() == 2);
  int focused_won = 0;
  for (size_t o = 0; o < 2; ++o) {
    MESSAGE("object ", o, ": best weight ", first[o].best_weight, " first (box ", first[o].box_index, "), ",
            second[o].best_weight, " restart 1 (box ", second[o].box_index, "), ", third[o].best_weight,
            " restart 2 on the top box");
    uint32_t want = 0;
    double w = first[o].best_weight;
    if (second[o].best_weight > w) { want = 1; w = second[o].best_weight; }
    if (third[o].best_weight > w) want = 2;
    CHECK(est[o].restart == want);
    if (want == 0) check_same_search(est[o], first[o]);
    if (want == 1) check_same_search(est[o], second[o]);
    if (want != 2) continue;
    ++focused_won;
    CHECK(est[o].best_weight == third[o].best_weight);
    CHECK(est[o].iterations == third[o].iterations);
    CHECK(third[o].box_index == 0);
    CHECK(est[o].box_index == 1);
    CHECK(est[o].box.xmin == truth.xmin);
    CHECK(est[o].box.c == truth.c);
    bool same_pose = true;
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) same_pose = same_pose && est[o].T_cam_obj[c][r] == third[o].T_cam_obj[c][r];
    CHECK(same_pose);
  }
  CHECK(focused_won >= 1);  // else this seed does not test the index mapping
  CHECK(restarting.params().restart_top_k == 1);
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter: top_boxes keeps the k most confident boxes in list order, ties to the earlier box") {
  auto box = [](double c) { return Box{0, 0, 10, 10, c}; };
  const std::vector<Box> b{box(0.5), box(0.9), box(0.5), box(0.7), box(0.9)};
  CHECK(top_boxes(b, 2) == std::vector<uint32_t>{1, 4});
  CHECK(top_boxes(b, 3) == std::vector<uint32_t>{1, 3, 4});
  CHECK(top_boxes(b, 4) == std::vector<uint32_t>{0, 1, 3, 4});
  CHECK(top_boxes(b, 0) == std::vector<uint32_t>{0, 1, 2, 3, 4});
  CHECK(top_boxes(b, 5) == std::vector<uint32_t>{0, 1, 2, 3, 4});
  CHECK(top_boxes(b, 9) == std::vector<uint32_t>{0, 1, 2, 3, 4});
  CHECK(top_boxes({}, 3).empty());
}
