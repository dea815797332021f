// End to end on synthetic data: depth rendered from a real model at a known pose (plus sensor
// noise and a background plane), a box around it; the filter must recover the pose.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>

#include "sand/engine/error.hpp"
#include "sand/eval/pose_error.hpp"
#include "sand/io/results.hpp"
#include "sand/stage2/filter.hpp"
#include "sand/stage2/filter_reference.hpp"
#include "sand/symmetry/near_symmetry.hpp"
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

// The paper's weight (depth only) with a proposal search that only proposes: n proposals in one
// box at one depth, the start generation scored once, then the estimate.
FilterParams propose_once(uint32_t particles, uint32_t modes, uint32_t proposals) {
  FilterParams p;
  p.particles = particles;
  p.modes = modes;
  p.proposals = proposals;
  p.proposal_boxes = 1;
  p.proposal_depths = 1;
  p.max_iterations = 1;
  return p;
}

// Queries that all stop in the first iteration (tau 0), present from W k_stop_at_once_presence,
// each claiming what it explains however low its weight: estimate() on `mesh` with explaining away
// on or off.
constexpr double k_stop_at_once_presence = 0.3;
std::vector<ObjectEstimate> stop_at_once(const Mesh& mesh, const Observation& obs, std::span<const ObjectQuery> q,
                                         FilterParams p, bool explain) {
  p.min_iterations = 1;
  p.tau = 0.0;
  p.presence_threshold = k_stop_at_once_presence;
  p.claim_threshold = 0.0;
  p.explain_away = explain;
  ParticleFilter pf(test::gpu(), std::span<const Mesh>(&mesh, 1), p);
  return pf.estimate(obs, q);
}

// A 10 x 6 x 4 cm box with a 2 cm cube on the face towards the camera, off centre, 0.6 m away:
// the half turn about the box's y axis maps the surface almost onto itself (the cube goes
// behind), and the depth tells it from the truth by the cube.
struct KnobbedBoxScene {
  Intrinsics K{{1066.778, 1067.487, 312.9869, 241.3109}, 640, 480};
  Mesh m = mesh();
  glm::mat4 T = pose();
  Synthetic s = synthesize(m, T, K, 23);
  glm::mat4 half = glm::rotate(glm::mat4(1.0f), glm::radians(180.0f), glm::vec3(0, 1, 0));
  static Mesh mesh() {
    Mesh m = test::box_mesh(glm::vec3(0.05f, 0.03f, 0.02f));
    const Mesh knob = test::box_mesh(glm::vec3(0.01f));
    const uint32_t base = static_cast<uint32_t>(m.positions.size());
    for (const glm::vec3& v : knob.positions) m.positions.push_back(v + glm::vec3(0.03f, 0.0f, -0.03f));
    if (!m.normals.empty()) m.normals.insert(m.normals.end(), knob.normals.begin(), knob.normals.end());
    for (const uint32_t i : knob.indices) m.indices.push_back(base + i);
    m.name = "knobbed_box";
    return m;
  }
  static glm::mat4 pose() {
    glm::mat4 T = glm::rotate(glm::mat4(1.0f), glm::radians(120.0f), glm::vec3(0, 0, 1)) *
                  glm::mat4_cast(glm::normalize(glm::quat(0.97f, 0.12f, -0.15f, 0.0f)));
    T[3] = glm::vec4(0.01f, -0.01f, 0.6f, 1.0f);
    return T;
  }
  // The sand search, with 2 modes of 64 particles from 4 proposals.
  static FilterParams params() {
    FilterParams p = sand_defaults();
    p.particles = 128;
    p.modes = 2;
    p.proposals = 4;
    p.proposal_boxes = 1;
    p.proposal_depths = 1;
    p.explain_support = false;
    p.max_iterations = 150;
    // The seed is exact, so its mode stalls at once; with a faster decay the noise is at its floor
    // when it stops, as it is on the benchmark's frames, whose modes run 60-150 iterations.
    p.noise.decay = 0.9;
    p.seed = 5;
    return p;
  }
};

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

TEST_CASE("filter: so3_grid gives n unit rotations that cover SO(3)") {
  // A set of n rotations covers SO(3) to angle r at best when n (r - sin r) / pi >= 1 (the
  // fraction of SO(3) within angle r of a rotation): r >= 9.5 degrees for 4096. A spread grid
  // stays within twice that of any rotation, and the distance shrinks as n^(-1/3) (64 -> 4096: 4x).
  const auto farthest = [](uint32_t n) {
    const std::vector<glm::vec4> g = so3_grid(n);
    REQUIRE(g.size() == n);
    for (const glm::vec4& q : g) CHECK(glm::length(q) == doctest::Approx(1.0f).epsilon(1e-5));
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    double worst = 0;
    for (int k = 0; k < 300; ++k) {
      // A uniformly random rotation (Shoemake), as (x, y, z, w).
      const float u1 = u(rng), u2 = u(rng), u3 = u(rng);
      const float a = std::sqrt(1 - u1), b = std::sqrt(u1), t2 = 2 * float(M_PI) * u2, t3 = 2 * float(M_PI) * u3;
      const glm::vec4 r(a * std::sin(t2), a * std::cos(t2), b * std::sin(t3), b * std::cos(t3));
      double best = 180;
      for (const glm::vec4& q : g)
        best = std::min(best, 2.0 * std::acos(std::min(1.0, std::abs(double(glm::dot(q, r))))) * 180.0 / M_PI);
      worst = std::max(worst, best);
    }
    return worst;
  };
  const double w4096 = farthest(4096), w64 = farthest(64);
  MESSAGE("farthest random rotation from the grid: ", w4096, " degrees (4096), ", w64, " (64)");
  CHECK(w4096 < 19.0);
  CHECK(w64 > 2.5 * w4096);
}

TEST_CASE("filter: proposal candidates sit at the box's depth quantiles, rotations in each") {
  // A box whose left half sees a surface at 0.5 m (an occluder) and right half one at 1.0 m: the
  // quantiles 0.25 and 0.75 are those two depths. With two proposal depths over [0.25, 0.75]
  // every rotation is placed at both; with one, at the midpoint quantile 0.5 (the far surface).
  const Intrinsics K{{500, 500, 80, 60}, 160, 120};
  DepthImage depth{160, 120, std::vector<float>(160 * 120, 0.0f)};
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) depth.depth[static_cast<size_t>(y) * 160 + x] = x < 80 ? 0.5f : 1.0f;
  const Mesh cube = test::box_mesh(glm::vec3(0.02f));
  const BoundingSphere sphere = bounding_sphere(cube);
  const ObjectQuery q{3, 0, {Box{40, 30, 120, 90, 1.0}}};
  FilterParams p;
  p.init_depth_quantile_min = 0.25;
  p.init_depth_quantile_max = 0.75;
  p.proposal_depths = 2;
  const std::vector<glm::vec4> rotations = so3_grid(5);
  const auto centre_z = [&](const gpu::Particle& c) {
    const glm::mat4 T = particle_pose(c);
    return (T * glm::vec4(sphere.centre, 1.0f)).z;
  };
  const std::vector<gpu::Particle> two = proposal_candidates({&depth, K}, q, cube, 0, 7, rotations, p);
  REQUIRE(two.size() == 10);
  const float offset = static_cast<float>(p.init_depth_offset) * sphere.radius;
  for (size_t i = 0; i < two.size(); ++i) {
    CAPTURE(i);
    CHECK(centre_z(two[i]) == doctest::Approx((i < 5 ? 0.5f : 1.0f) + offset).epsilon(1e-5));
    CHECK(two[i].rotation == rotations[i % 5]);
    CHECK(two[i].meta.x == 7);  // the object's first box, globally
  }
  p.proposal_depths = 1;
  const std::vector<gpu::Particle> one = proposal_candidates({&depth, K}, q, cube, 0, 7, rotations, p);
  REQUIRE(one.size() == 5);
  for (const gpu::Particle& c : one) CHECK(centre_z(c) == doctest::Approx(1.0f + offset).epsilon(1e-5));
}

namespace {
// A rotation of `deg` degrees about the axis (as x, y, z, w).
glm::vec4 turn(float deg, glm::vec3 axis) {
  const glm::quat q = glm::angleAxis(glm::radians(deg), glm::normalize(axis));
  return glm::vec4(q.x, q.y, q.z, q.w);
}
}  // namespace

TEST_CASE("filter: split_modes seeds modes apart in rotation by weight, members join the nearest seed") {
  // Candidates in order of weight (the order given): turns about z of 0, 10, 180, 5, 170, 90 and
  // 185 degrees. With 30 degrees of separation the seeds are 0 (best), 180 (the first 30 degrees
  // from it) and 90; 10 and 5 join 0, 170 and 185 join 180.
  const float deg[] = {0, 10, 180, 5, 170, 90, 185};
  std::vector<gpu::Particle> c;
  for (const float d : deg) c.push_back(gpu::Particle{turn(d, {0, 0, 1}), glm::vec4(0), glm::uvec4(0)});
  const std::vector<uint32_t> order{0, 1, 2, 3, 4, 5, 6};
  const double sep = 30.0 * M_PI / 180.0;
  using V = std::vector<uint32_t>;
  CHECK(rotation_angle(c[2].rotation, c[6].rotation) == doctest::Approx(5.0 * M_PI / 180.0).epsilon(1e-4));  // 180 vs 185
  CHECK(rotation_angle(c[0].rotation, turn(-90, {0, 0, 1})) == doctest::Approx(M_PI / 2).epsilon(1e-5));
  const auto three = split_modes(c, order, 3, 3, sep);
  REQUIRE(three.size() == 3);
  CHECK(three[0] == V{0, 1, 3});
  CHECK(three[1] == V{2, 4, 6});
  CHECK(three[2] == V{5});
  // Two modes: the 90-degree candidate is no seed and joins the nearer one (0, the earlier on a tie).
  const auto two = split_modes(c, order, 2, 4, sep);
  CHECK(two[0] == V{0, 1, 3, 5});
  CHECK(two[1] == V{2, 4, 6});
  // Full modes take no more members: 2 per mode.
  const auto small = split_modes(c, order, 2, 2, sep);
  CHECK(small[0] == V{0, 1});
  CHECK(small[1] == V{2, 4});
  // One mode: the best per_mode, whatever their rotations; more modes than seeds: the rest empty.
  CHECK(split_modes(c, order, 1, 4, sep)[0] == V{0, 1, 2, 3});
  const auto wide = split_modes(c, std::vector<uint32_t>{1, 0, 3}, 2, 3, sep);
  CHECK(wide[0] == V{1, 0, 3});
  CHECK(wide[1].empty());
}

TEST_CASE("filter: with two modes the proposals start one population at the best candidate, one at the best 30 degrees away") {
  // 512 proposals on the driller, 8 particles in two modes of 4. By the CPU reference's weight of
  // every candidate: mode 0 holds the best candidate, and mode 1 the best of those at least the
  // separation from mode 0's first particle (within what the two rasterizers' silhouette samples
  // move a weight). The modes' particles carry their own slot and box.
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  const Synthetic s = synthesize(driller, T, K, 13);
  const FilterParams p = propose_once(8, 2, 512);
  ParticleFilter pf(test::gpu(), std::span<const Mesh>(&driller, 1), p);
  const std::vector<ObjectQuery> q{{8, 0, {s.box}}};
  const Observation obs{&s.depth, K};
  const auto est = pf.estimate(obs, q);
  REQUIRE(est.size() == 1);
  REQUIRE(pf.objects().size() == 2);
  REQUIRE(pf.boxes().size() == 2);
  CHECK(pf.params().particles == 8);  // per query again after the run

  const std::vector<gpu::Particle> cand = proposal_candidates(obs, q[0], pf.lod(0), 0, 0, so3_grid(512), p);
  REQUIRE(cand.size() == 512);
  std::vector<gpu::ObjectData> objects = pf.objects();
  for (auto& o : objects) o.range.z = 1;
  const std::vector<Mesh> lods{pf.lod(0)};
  const reference::FilterFrame f{obs, p, pf.boxes(), objects, lods, pf.atlas_columns()};
  const auto wins = reference::windows(f, cand);
  const auto sc = reference::scores(f, cand, wins, reference::render_tiles(f, cand, wins));
  std::vector<double> w;
  for (const auto& t : sc) w.push_back(t.weight.x);

  const std::vector<gpu::Particle> start = pf.particles();
  REQUIRE(start.size() == 8);
  const auto index_of = [&](const gpu::Particle& g) {
    const auto it = std::find_if(cand.begin(), cand.end(),
                                 [&](const gpu::Particle& c) { return c.rotation == g.rotation && c.translation == g.translation; });
    REQUIRE(it != cand.end());
    return static_cast<size_t>(it - cand.begin());
  };
  std::vector<size_t> mode[2];
  for (uint32_t i = 0; i < 8; ++i) {
    CAPTURE(i);
    const uint32_t slot = i / 4;
    CHECK(start[i].meta.y == slot);
    CHECK(start[i].meta.x == slot);  // each slot has its own copy of the query's one box
    mode[slot].push_back(index_of(start[i]));
  }
  for (const size_t a : mode[0]) CHECK(std::find(mode[1].begin(), mode[1].end(), a) == mode[1].end());
  const double sep = p.mode_separation_deg * M_PI / 180.0;
  const glm::vec4 lead = cand[mode[0][0]].rotation;
  double best = -1, best_far = -1, mode0 = -1, mode1 = -1, apart = 0;
  for (size_t c = 0; c < cand.size(); ++c) {
    best = std::max(best, w[c]);
    if (rotation_angle(cand[c].rotation, lead) >= sep) best_far = std::max(best_far, w[c]);
  }
  for (const size_t c : mode[0]) mode0 = std::max(mode0, w[c]);
  for (const size_t c : mode[1]) {
    mode1 = std::max(mode1, w[c]);
    apart = std::max(apart, rotation_angle(cand[c].rotation, lead));
  }
  MESSAGE("best candidate ", best, ", mode 0 ", mode0, "; best 30 degrees from mode 0's lead ", best_far, ", mode 1 ", mode1);
  const double tol = 0.02;  // a few silhouette samples of the two rasterizers (tests/test_filter_gpu.cpp)
  CHECK(w[mode[0][0]] >= best - tol);
  CHECK(mode1 >= best_far - tol);
  CHECK(apart >= sep);  // mode 1's seed is among its particles
  CHECK(best_far < best);  // otherwise mode 1 would not be told from mode 0 here
  // The estimate is the better mode's: its weight is the best of the scored start generation.
  CHECK(std::abs(est[0].best_weight - std::max(mode0, mode1)) <= tol);
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter: a seed pose (ObjectQuery::seeds) competes with the proposal grid and wins where it is the true pose") {
  // 16 grid rotations cannot come near an arbitrary pose; a seed at the true pose, placed at the
  // query's box, is scored beside them and starts the particles. A seed naming no box is an error.
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  const Synthetic s = synthesize(driller, T, K, 17);
  const FilterParams p = propose_once(8, 1, 16);
  ParticleFilter pf(test::gpu(), std::span<const Mesh>(&driller, 1), p);
  const Observation obs{&s.depth, K};
  const auto angle_deg = [](const glm::mat4& a, const glm::mat4& b) {
    return rotation_angle(make_particle(a, 0, 0).rotation, make_particle(b, 0, 0).rotation) * 180.0 / M_PI;
  };
  const std::vector<ObjectQuery> grid_only{{8, 0, {s.box}}};
  const auto without = pf.estimate(obs, grid_only);
  REQUIRE(without.size() == 1);
  MESSAGE("grid alone: ", angle_deg(without[0].T_cam_obj, T), " degrees from the truth");
  CHECK(angle_deg(without[0].T_cam_obj, T) > 10.0);

  std::vector<ObjectQuery> seeded{{8, 0, {s.box}}};
  seeded[0].seeds.push_back(SeedPose{0, T});
  const auto with = pf.estimate(obs, seeded);
  REQUIRE(with.size() == 1);
  CHECK(angle_deg(with[0].T_cam_obj, T) < 0.1);
  CHECK(glm::length(glm::vec3(with[0].T_cam_obj[3] - T[3])) < 1e-4f);
  CHECK(with[0].best_weight > without[0].best_weight);

  seeded[0].seeds[0].box = 1;  // the query has one box
  CHECK(test::error_of([&] { pf.estimate(obs, seeded); }).find("seed pose names box 1") != std::string::npos);
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter: a seed pose registered in one box is scored in every proposal box and keeps the one it explains best") {
  // The seed comes from a box much wider than the object (as a registration in a loose or
  // low-ranked detector box does); the query also has the object's tight box. A particle keeps
  // its box, so a seed scored only where it was registered would start the particles with the
  // wide box's weight. Scored in both, the true pose in the tight box wins.
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  const Synthetic s = synthesize(driller, T, K, 19);
  const Box wide{std::max(0.0, s.box.xmin - 80), std::max(0.0, s.box.ymin - 80), std::min<double>(K.width, s.box.xmax + 80),
                 std::min<double>(K.height, s.box.ymax + 80), 1.0};
  FilterParams p = propose_once(8, 1, 16);
  p.proposal_boxes = 2;
  ParticleFilter pf(test::gpu(), std::span<const Mesh>(&driller, 1), p);
  const Observation obs{&s.depth, K};
  std::vector<ObjectQuery> q{{8, 0, {wide, s.box}}};
  q[0].seeds.push_back(SeedPose{0, T});
  const auto est = pf.estimate(obs, q);
  REQUIRE(est.size() == 1);
  CHECK(est[0].box_index == 1);
  CHECK(glm::length(glm::vec3(est[0].T_cam_obj[3] - T[3])) < 1e-4f);
  // The two (pose, box) pairs scored by the same pass: the tight box's is the estimate's weight.
  std::vector<gpu::Particle> parts = pf.particles();
  parts[0] = make_particle(T, 0, 0);
  parts[1] = make_particle(T, 1, 0);
  pf.set_particles(parts);
  pf.set_active(0, true);
  pf.score();
  const auto sc = pf.scores();
  MESSAGE("the true pose: W ", sc[0].weight.x, " in the wide box, ", sc[1].weight.x, " in the tight box");
  CHECK(sc[1].weight.x > sc[0].weight.x + 0.1);
  CHECK(est[0].best_weight == doctest::Approx(sc[1].weight.x).epsilon(1e-5));
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter: turned modes search the near-symmetric turn of a stopped pose, and the weight decides") {
  // Benchmark scene 1 (seed 1, ground-truth boxes): the banana stopped in a half turn at W 2.225
  // while its true pose scores 2.362; the mug of scene 2 and the potted-meat can of scene 5 the
  // same (a search failure, not the weight). Here the knobbed box (KnobbedBoxScene), whose half
  // turn the depth tells from the truth only by the knob. The only seed is that half turn and the
  // proposals hold no rotation near the truth, so both modes start in the half turn's basin and
  // stop there.
  const KnobbedBoxScene ks;
  const auto& [K, m, T, s, half] = ks;
  // The model's near-symmetries include that half turn.
  const std::vector<glm::mat4> turns = symmetry_turns(simplify_mesh(m), 12);
  bool has_half = false;
  for (const glm::mat4& t : turns) has_half = has_half || rotation_angle_deg(t, half) < 10.0;
  REQUIRE(has_half);
  FilterParams p = KnobbedBoxScene::params();
  std::vector<ObjectQuery> q{{1, 0, {s.box}}};
  q[0].seeds.push_back(SeedPose{0, T * half});
  const auto run = [&](uint32_t n_turns, double* weight) {
    p.symmetry_turns = n_turns;
    ParticleFilter pf(test::gpu(), std::span<const Mesh>(&m, 1), p);
    const auto est = pf.estimate({&s.depth, K}, q);
    REQUIRE(est.size() == 1);
    CHECK(est[0].present);
    const double angle = rotation_angle_deg(est[0].T_cam_obj, T);
    MESSAGE("symmetry_turns ", n_turns, ": estimate ", angle, " degrees from the truth, W ",
            est[0].best_weight, " after ", est[0].iterations, " iterations");
    *weight = est[0].best_weight;
    return angle;
  };
  double w_half = 0, w_turned = 0;
  CHECK(run(0, &w_half) > 90.0);  // without turned modes the search stays in the half turn
  CHECK(run(sand_defaults().symmetry_turns, &w_turned) < 5.0);
  // The turn won because the knob is worth more weight, not by a tie.
  CHECK(w_turned > w_half + 0.02);
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter: a turned mode that wins claims its pixels without restarting the other searches") {
  // The knobbed box seeded only with its half turn, and a second query of the same model in a box
  // of bare background on the left, which is still searching when the box's turned mode wins.
  // The winner claims what the true pose explains beyond the half turn's claim; that pose moved
  // within the box's own footprint, so the other search runs on. Without turned modes there is no
  // second claim: the other query must come out the same either way (a restart would reset its
  // stall window and re-score its proposals). At the end the claims are made again by weight, so
  // they hold one of the box's modes: the winner with turned modes, the half turn without. The
  // presence threshold lies between the other
  // query's best weight (about 1.97: the model fits the bare plane) and the half turn's (about
  // 2.07), so that the other query never starts turned modes of its own.
  const KnobbedBoxScene ks;
  const auto& [K, m, T, s, half] = ks;
  REQUIRE(s.box.xmin > 200);
  FilterParams p = KnobbedBoxScene::params();
  p.presence_threshold = 2.02;
  // The bare box first: its slots, and so its random numbers, are the same in both runs.
  std::vector<ObjectQuery> q{{2, 0, {Box{40, 150, 190, 330, 1.0}}}, {1, 0, {s.box}}};
  q[1].seeds.push_back(SeedPose{0, T * half});
  const auto run = [&](uint32_t n_turns, std::set<uint32_t>* box_slots) {
    p.symmetry_turns = n_turns;
    ParticleFilter pf(test::gpu(), std::span<const Mesh>(&m, 1), p);
    auto est = pf.estimate({&s.depth, K}, q);
    REQUIRE(est.size() == 2);
    for (const uint32_t c : pf.claims())  // the box's slots that hold pixels (claims hold 1 + slot)
      if (c > p.modes && c <= 2 * p.modes) box_slots->insert(c);
    MESSAGE("symmetry_turns ", n_turns, ": the box ", rotation_angle_deg(est[1].T_cam_obj, T), " degrees off after ",
            est[1].iterations, " iterations, final claims by ", box_slots->size(), " of its modes; the other query W ",
            est[0].best_weight, " after ", est[0].iterations);
    return est;
  };
  std::set<uint32_t> won_slots, kept_slots;
  const auto won = run(sand_defaults().symmetry_turns, &won_slots);
  const auto kept = run(0, &kept_slots);
  REQUIRE(rotation_angle_deg(won[1].T_cam_obj, T) < 5.0);
  REQUIRE(rotation_angle_deg(kept[1].T_cam_obj, T) > 90.0);
  REQUIRE(won_slots.size() == 1);
  REQUIRE(kept_slots.size() == 1);
  REQUIRE(won_slots != kept_slots);  // the turned mode that won, not the half turn's
  REQUIRE(!won[0].present);
  REQUIRE(won[1].present);
  REQUIRE(won[0].iterations > won[1].iterations);  // still searching when the winner claimed
  CHECK(won[0].iterations == kept[0].iterations);
  CHECK(won[0].best_weight == doctest::Approx(kept[0].best_weight).epsilon(1e-6));
  CHECK(rotation_angle_deg(won[0].T_cam_obj, kept[0].T_cam_obj) < 1e-3);
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter: a stopped object explains its pixels away only at or above the claim threshold") {
  // The driller seeded at its true pose stops after one iteration (tau 0). It claims its pixels
  // (explain_away) when its best weight reaches FilterParams::claim_threshold, and not below it.
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  const Synthetic s = synthesize(driller, T, K, 19);
  FilterParams p = propose_once(8, 1, 16);
  p.min_iterations = 1;
  p.tau = 0.0;
  p.presence_threshold = 0.0;
  p.explain_away = true;
  const Observation obs{&s.depth, K};
  std::vector<ObjectQuery> q{{8, 0, {s.box}}};
  q[0].seeds.push_back(SeedPose{0, T});
  const auto claimed = [&](double threshold, double* weight) {
    FilterParams pt = p;
    pt.claim_threshold = threshold;
    ParticleFilter pf(test::gpu(), std::span<const Mesh>(&driller, 1), pt);
    const auto est = pf.estimate(obs, q);
    REQUIRE(est.size() == 1);
    REQUIRE(est[0].present);
    if (weight) *weight = est[0].best_weight;
    const auto& c = pf.claims();
    return std::count(c.begin(), c.end(), 1u);  // 1 + object 0
  };
  double w = 0;
  CHECK(claimed(0.0, &w) > 1000);
  REQUIRE(w > 1.0);
  CHECK(claimed(w - 0.01, nullptr) > 1000);
  CHECK(claimed(w + 0.01, nullptr) == 0);
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter: an estimate whose pixels a later claim explains is scored again on them and reported absent") {
  // Two queries of the driller, both seeded at its true pose, stop in the same iteration. The
  // first claims the pixels (the weights tie, and ties claim in query order); the second claimed
  // nothing (they were taken) and fitted the same pixels. Scored again on the final claims, its
  // inliers are another object's, so it is absent and says why; the first keeps its weight. Without explaining away both are present. With two
  // modes every mode's best pose is scored again: the other mode (a rotation at least 30 degrees
  // away, scored before the claim) must not become the estimate instead.
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  const Synthetic s = synthesize(driller, T, K, 23);
  const Observation obs{&s.depth, K};
  std::vector<ObjectQuery> q{{8, 0, {s.box}}, {9, 0, {s.box}}};
  for (ObjectQuery& o : q) o.seeds.push_back(SeedPose{0, T});
  for (const uint32_t modes : {1u, 2u}) {
    CAPTURE(modes);
    const FilterParams p = propose_once(8 * modes, modes, 64);
    const auto run = [&](bool explain) { return stop_at_once(driller, obs, q, p, explain); };
    const auto alone = run(false);
    REQUIRE(alone.size() == 2);
    REQUIRE(alone[0].present);
    REQUIRE(alone[1].present);
    REQUIRE(alone[0].best_weight > 1.2);
    const auto both = run(true);
    REQUIRE(both.size() == 2);
    MESSAGE("modes ", modes, ": weights without explaining away ", alone[0].best_weight, ", ", alone[1].best_weight,
            "; with it ", both[0].best_weight, ", ", both[1].best_weight);
    CHECK(both[0].present);
    CHECK(std::abs(both[0].best_weight - alone[0].best_weight) < 1e-3);
    CHECK(!both[1].present);
    CHECK(both[1].best_weight < k_stop_at_once_presence);
    CHECK(both[1].reason.find("other objects explain") != std::string::npos);
  }
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter: the pixels two estimates both explain go to the one that explains them better, whatever stopped first") {
  // The real frame 2 of the demo: an untextured gelatin box settled on the foam brick and stopped
  // first, claimed the brick's pixels, and the brick, found afterwards on what was left, weighed
  // less than the box. Here the driller twice: the first query seeded 20 degrees off about the
  // viewing axis (a rough fit of the same surface), the second at its true pose; both stop in the
  // first iteration, so the first query claims first. Claimed by weight, the true pose keeps every
  // pixel it explains and its weight, and the rough fit, scored again on what is left, loses its
  // inliers and is reported absent.
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  const Synthetic s = synthesize(driller, T, K, 31);
  const Observation obs{&s.depth, K};
  const glm::vec3 centre(T[3]);
  glm::mat4 off = glm::translate(glm::mat4(1.0f), centre) *
                  glm::rotate(glm::mat4(1.0f), glm::radians(20.0f), glm::vec3(0, 0, 1)) *
                  glm::translate(glm::mat4(1.0f), -centre) * T;
  std::vector<ObjectQuery> q{{9, 0, {s.box}}, {8, 0, {s.box}}};
  q[0].seeds.push_back(SeedPose{0, off});
  q[1].seeds.push_back(SeedPose{0, T});
  const FilterParams p = propose_once(8, 1, 16);
  const auto run = [&](bool explain) { return stop_at_once(driller, obs, q, p, explain); };
  const auto alone = run(false);
  REQUIRE(alone.size() == 2);
  REQUIRE(alone[0].present);
  REQUIRE(alone[1].present);
  REQUIRE(rotation_angle_deg(alone[0].T_cam_obj, T) > 10.0);  // the rough fit is the first query's estimate
  REQUIRE(rotation_angle_deg(alone[1].T_cam_obj, T) < 1.0);
  REQUIRE(alone[1].best_weight > alone[0].best_weight + 0.1);
  const auto both = run(true);
  REQUIRE(both.size() == 2);
  MESSAGE("weights without explaining away: rough ", alone[0].best_weight, ", true ", alone[1].best_weight,
          "; with it ", both[0].best_weight, ", ", both[1].best_weight);
  CHECK(both[1].present);
  CHECK(std::abs(both[1].best_weight - alone[1].best_weight) < 1e-3);
  CHECK(!both[0].present);
  CHECK(both[0].reason.find("other objects explain") != std::string::npos);
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("filter: with the support explained, nothing is proposed under it, and an object seen only there is absent") {
  // The driller 0.75 m away, seeded at its true pose. Behind it the frame's largest plane at 1 m:
  // the driller stands in front of the support and is found. Then a plane at 0.5 m covers the
  // frame except a window round the driller, which is seen through it: every place its box gives
  // lies beyond the support (a floor seen past a table's edge), so it is not proposed and the
  // object is absent with the reason; without explain_support it is found there.
  const DrillerScene d;
  const auto& [K, driller, T] = d;
  const Synthetic s = synthesize(driller, T, K, 29);
  FilterParams p = propose_once(8, 1, 16);
  p.presence_threshold = 0.5;
  p.explain_support = true;
  const Observation obs{&s.depth, K};
  std::vector<ObjectQuery> q{{8, 0, {s.box}}};
  q[0].seeds.push_back(SeedPose{0, T});
  const auto run = [&](const Observation& o, bool support) {
    FilterParams pt = p;
    pt.explain_support = support;
    ParticleFilter pf(test::gpu(), std::span<const Mesh>(&driller, 1), pt);
    auto est = pf.estimate(o, q);
    REQUIRE(est.size() == 1);
    if (support) REQUIRE(pf.support().found);
    return est[0];
  };
  const ObjectEstimate in_front = run(obs, true);
  CHECK(in_front.present);
  CHECK(glm::length(glm::vec3(in_front.T_cam_obj[3] - T[3])) < 1e-3f);

  Synthetic hole = s;
  std::mt19937 rng(31);
  std::normal_distribution<float> noise(0.0f, 0.001f);
  const int m = 20;  // pixels of the far background round the driller's box
  for (int y = 0; y < K.height; ++y)
    for (int x = 0; x < K.width; ++x) {
      const bool window = x >= s.box.xmin - m && x < s.box.xmax + m && y >= s.box.ymin - m && y < s.box.ymax + m;
      if (!window) hole.depth.depth[static_cast<size_t>(y) * K.width + x] = 0.5f + noise(rng);
    }
  const Observation through{&hole.depth, K};
  const ObjectEstimate below = run(through, true);
  CHECK_FALSE(below.present);
  MESSAGE("absent: ", below.reason);
  CHECK(below.reason.find("below the support plane") != std::string::npos);
  const ObjectEstimate unexplained = run(through, false);
  CHECK(unexplained.present);
  CHECK(test::gpu().validation_errors() == 0);
}
