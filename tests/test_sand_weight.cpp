// The sand weight (SPEC 3b, sand/stage2/filter_reference.hpp) on cases whose counts are known without
// the code under test: a wall observed at 1 m, a red box model posed on it, in front of it (the
// sensor saw through the box: free-space violations), behind it (occluded), and an untextured
// or green box (colour). CPU reference only; tests/test_filter_gpu.cpp checks the GPU against it.
#include <doctest/doctest.h>

#include <glm/gtc/matrix_transform.hpp>

#include "sand/stage2/filter_reference.hpp"
#include "sand/stage2/observed_colour.hpp"
#include "sand/stage2/support.hpp"
#include "test_support.hpp"

using namespace sand;

namespace {

// 80 x 80 image, f = 400 px: a 10 cm box at 1 m spans 40 px. The observed wall: depth 1 m
// everywhere but a hole of missing depth in the top-left 10 x 80 rows; colour red.
struct Wall {
  Intrinsics K{{400, 400, 39.5, 39.5}, 80, 80};
  DepthImage depth{80, 80, std::vector<float>(80 * 80, 1.0f)};
  std::vector<glm::vec4> colour;
  Mesh red = test::box_mesh(glm::vec3(0.05f, 0.05f, 0.02f));
  Mesh lod;
  std::vector<gpu::BoxData> boxes{gpu::BoxData{glm::vec4(20, 20, 60, 60), glm::vec4(1.0f, 0, 0, 0)}};
  std::vector<gpu::ObjectData> objects;
  FilterParams params;

  Wall() {
    for (int y = 0; y < 10; ++y)
      for (int x = 0; x < 80; ++x) depth.depth[static_cast<size_t>(y) * 80 + x] = 0.0f;
    cv::Mat bgr(80, 80, CV_8UC3, cv::Scalar(40, 40, 200));  // BGR: red
    colour = observed_colour(bgr, depth);
    red.base_color_factor = glm::vec4(0.8f, 0.1f, 0.1f, 1.0f);
    lod = red;
    const BoundingSphere s = bounding_sphere(lod);
    objects.push_back(gpu::ObjectData{glm::vec4(s.centre, s.radius), glm::uvec4(0, 1, 1, 0), glm::vec4(0)});
    params.weight = WeightKind::sand;
    params.tile_size = 64;
  }

  std::vector<uint32_t> claims;  // explaining away: empty, or per pixel

  // The box's front face (z = -0.02 in the model frame) at camera depth z.
  gpu::TileScore score(float z, const Mesh& model) const { return score_at(glm::vec3(0, 0, z + 0.02f), model); }

  // The model translated to t (camera frame, metres), scored on its own tile.
  gpu::TileScore score_at(const glm::vec3& t, const Mesh& model) const {
    const std::vector<Mesh> lods{model};
    const std::vector<std::vector<glm::vec4>> albedo{triangle_albedo(model, model)};
    const reference::FilterFrame f{Observation{&depth, K}, params, boxes, objects, lods, 1, colour, albedo, claims};
    const gpu::Particle p = make_particle(glm::translate(glm::mat4(1.0f), t), 0, 0);
    const std::vector<gpu::Particle> ps{p};
    const auto wins = reference::windows(f, ps);
    std::vector<std::vector<uint32_t>> ids;
    const auto tiles = reference::render_tiles(f, ps, wins, &ids);
    return reference::scores(f, ps, wins, tiles, ids)[0];
  }
};

}  // namespace

TEST_CASE("sand weight: occluded, free-space violation, missing depth and colour counts on a wall") {
  const Wall w;
  const gpu::TileScore on = w.score(1.0f, w.red);      // front face on the wall
  const gpu::TileScore front = w.score(0.9f, w.red);   // 10 cm in front: the sensor saw the wall behind it
  const gpu::TileScore behind = w.score(1.1f, w.red);  // 10 cm behind the wall: hidden
  // Every rendered sample is one class: inlier, occluded, violation, or no observed depth.
  for (const auto* s : {&on, &front, &behind}) {
    REQUIRE(s->n_r > 0);
    CHECK(s->n_in + s->n_occ + s->n_viol <= s->n_r);
  }
  // The box's footprint is 40 x 40 px at 1 m; the wall's hole covers none of it (rows 0-9).
  CHECK(on.n_in == on.n_r);
  CHECK(on.n_occ == 0);
  CHECK(on.n_viol == 0);
  CHECK(front.n_viol == front.n_r);
  CHECK(front.n_in == 0);
  CHECK(behind.n_occ == behind.n_r);
  CHECK(behind.n_in == 0);
  // Colour: a red model on a red wall agrees on every inlier.
  CHECK(on.n_col == on.n_in);
  CHECK(on.n_agree == on.n_col);
  // The weight: alpha n_in_box / n_b + beta n_in / visible + kappa colour / visible + gamma c.
  CHECK(on.weight.x > behind.weight.x);
  CHECK(front.weight.x == doctest::Approx(w.params.gamma * 1.0));  // nothing confirms it
  CHECK(behind.weight.x == doctest::Approx(w.params.gamma * 1.0));
  const double box_term = double(on.n_in_box) / double(std::max(on.n_b, on.n_in + on.n_viol));
  CHECK(on.weight.x == doctest::Approx(box_term + 1.0 + 1.0 + w.params.gamma).epsilon(1e-5));

  // A green model on the red wall: the same depth counts, no colour agrees.
  Mesh green = w.red;
  green.base_color_factor = glm::vec4(0.1f, 0.8f, 0.1f, 1.0f);
  const gpu::TileScore g = w.score(1.0f, green);
  CHECK(g.n_in == on.n_in);
  CHECK(g.n_col == g.n_in);
  CHECK(g.n_agree == 0);
  CHECK(g.weight.x == doctest::Approx(on.weight.x - 1.0).epsilon(1e-5));
  // An untextured grey model: nothing to compare, every inlier counts half.
  Mesh grey = w.red;
  grey.base_color_factor = glm::vec4(0.5f, 0.5f, 0.5f, 1.0f);
  const gpu::TileScore u = w.score(1.0f, grey);
  CHECK(u.n_col == 0);
  CHECK(u.weight.x == doctest::Approx(on.weight.x - 0.5).epsilon(1e-5));
}

TEST_CASE("sand weight: half the pose hidden by a step in front of it scores above half seen through") {
  // The wall's right half (x >= 40) moved 10 cm towards the camera (an occluder) or away (a gap
  // the sensor sees through); the box stays at 1 m, on the left half.
  double fit[2];
  gpu::TileScore s[2];
  for (int k = 0; k < 2; ++k) {
    Wall w;
    for (int y = 0; y < 80; ++y)
      for (int x = 40; x < 80; ++x) w.depth.depth[static_cast<size_t>(y) * 80 + x] = k == 0 ? 0.9f : 1.1f;
    s[k] = w.score(1.0f, w.red);
    REQUIRE(s[k].n_in > 0);
    fit[k] = double(s[k].n_in) / (s[k].n_in + w.params.violation_weight * s[k].n_viol + w.params.occlusion_weight * s[k].n_occ);
  }
  CHECK(s[0].n_occ > 0);
  CHECK(s[0].n_viol == 0);
  CHECK(s[1].n_viol > 0);
  CHECK(s[1].n_occ == 0);
  CHECK(s[0].n_in == s[1].n_in);
  CHECK(fit[0] > 0.75);  // a quarter weight per hidden sample: n / (n + n / 4)
  CHECK(fit[1] < 0.35);  // two per violation: n / (n + 2 n)
  CHECK(s[0].weight.x > s[1].weight.x + 0.8);  // (0.8 - 1/3) for the fit and again for the colour
}

TEST_CASE("sand weight: a pose over missing depth is neither confirmed nor refuted there, and not fully confirmed") {
  Wall w;
  // Move the box up so that its top part lies over the hole (rows 0-9).
  const std::vector<Mesh> lods{w.red};
  const std::vector<std::vector<glm::vec4>> albedo{triangle_albedo(w.red, w.red)};
  w.boxes[0].rect = glm::vec4(20, 0, 60, 40);
  const gpu::TileScore s = w.score_at(glm::vec3(0, -0.05f, 1.02f), w.red);
  // The same tile scored with the paper's weight (below).
  const reference::FilterFrame f{Observation{&w.depth, w.K}, w.params, w.boxes, w.objects, lods, 1, w.colour, albedo};
  const gpu::Particle p = make_particle(glm::translate(glm::mat4(1.0f), glm::vec3(0, -0.05f, 1.02f)), 0, 0);
  const std::vector<gpu::Particle> ps{p};
  const auto wins = reference::windows(f, ps);
  const auto tiles = reference::render_tiles(f, ps, wins);
  CHECK(s.n_in > 0);
  CHECK(s.n_in < s.n_r);  // part of the footprint has no observed depth
  CHECK(s.n_occ == 0);
  CHECK(s.n_viol == 0);
  // The samples without depth count a quarter in the fit's denominator, like hidden ones: neither
  // confirmed nor refuted, but no pose is fully confirmed by what the sensor did not see.
  const double box_term = double(s.n_in_box) / double(std::max(s.n_b, s.n_in + s.n_viol));
  const double fit = double(s.n_in) / (s.n_in + 0.25 * (s.n_r - s.n_in));
  CHECK(fit < 0.99);
  CHECK(fit > 0.5);
  CHECK(s.weight.x == doctest::Approx(box_term + fit + fit + w.params.gamma).epsilon(1e-5));
  // The paper's weight counts the hole against the pose.
  w.params.weight = WeightKind::paper;
  const reference::FilterFrame fp{Observation{&w.depth, w.K}, w.params, w.boxes, w.objects, lods, 1};
  const gpu::TileScore sp = reference::scores(fp, ps, wins, tiles)[0];
  const double paper_box = double(s.n_in_box) / double(s.n_b);
  CHECK(sp.weight.x == doctest::Approx(paper_box + double(s.n_in) / double(s.n_r) + w.params.gamma).epsilon(1e-5));
}

TEST_CASE("sand weight: a pose that covers a small box is not scored as explaining the box whole") {
  Wall w;
  w.boxes[0].rect = glm::vec4(35, 35, 45, 45);  // 10 x 10 px in the middle of the box's 40 x 40 footprint
  const gpu::TileScore s = w.score(1.0f, w.red);
  REQUIRE(s.n_b == 100);
  CHECK(s.n_in_box == 100);
  CHECK(s.n_in > 1000);
  // The paper's term would be 100 / 100; the sand weight's is the share of the pose the box explains.
  const double box_term = double(s.n_in_box) / double(s.n_in + s.n_viol);
  CHECK(box_term < 0.1);
  CHECK(s.weight.x == doctest::Approx(box_term + 1.0 + 1.0 + w.params.gamma).epsilon(1e-5));
}

TEST_CASE("observed colour: grey-world balance removes a colour cast, flags clipped and dark pixels") {
  DepthImage depth{4, 1, {1.0f, 1.0f, 1.0f, 1.0f}};
  cv::Mat bgr(1, 4, CV_8UC3);
  bgr.at<cv::Vec3b>(0, 0) = {140, 150, 165};  // a warm cast over grey things
  bgr.at<cv::Vec3b>(0, 1) = {140, 150, 165};
  bgr.at<cv::Vec3b>(0, 2) = {255, 10, 10};    // clipped blue
  bgr.at<cv::Vec3b>(0, 3) = {2, 2, 2};        // too dark
  const auto c = observed_colour(bgr, depth);
  REQUIRE(c.size() == 4);
  CHECK(c[0].w == 1.0f);
  CHECK(c[2].w == 0.0f);
  CHECK(c[3].w == 0.0f);
  // The only usable pixels are the cast grey ones: balanced, their channels come out equal.
  CHECK(c[0].x == doctest::Approx(c[0].y).epsilon(1e-4));
  CHECK(c[0].y == doctest::Approx(c[0].z).epsilon(1e-4));
  // A strong cast is corrected only up to a gain of 1.4 per channel: red stays red.
  cv::Mat red(1, 4, CV_8UC3, cv::Scalar(40, 40, 200));
  const auto r = observed_colour(red, depth);
  CHECK(r[0].x > 5.0f * r[0].y);
  cv::Mat wrong(2, 2, CV_8UC3);
  CHECK_THROWS(observed_colour(wrong, depth));
}

TEST_CASE("triangle albedo: a LOD triangle takes the mean colour of the surface it stands for") {
  Mesh m = test::box_mesh(glm::vec3(0.05f));
  m.colors.assign(m.positions.size(), glm::vec4(1.0f));
  // Colour the +x face's vertices green (they are shared only with the +x face in box_mesh when
  // split per face; otherwise the blend below still holds for its triangles).
  for (size_t i = 0; i < m.positions.size(); ++i)
    if (m.positions[i].x > 0) m.colors[i] = glm::vec4(0, 1, 0, 1);
  const auto a = triangle_albedo(m, m);
  REQUIRE(a.size() == m.triangle_count());
  for (size_t t = 0; t < m.triangle_count(); ++t) {
    bool all_plus_x = true;
    for (int k = 0; k < 3; ++k) all_plus_x = all_plus_x && m.positions[m.indices[3 * t + k]].x > 0;
    if (all_plus_x) {
      CHECK(a[t].g > 0.9f);
      CHECK(a[t].r < 0.1f);
    }
    CHECK(a[t].w == 1.0f);
  }
  Mesh grey = test::box_mesh(glm::vec3(0.05f));
  for (const auto& v : triangle_albedo(grey, grey)) CHECK(v.w == 0.0f);
}

TEST_CASE("sand weight: pixels another object's estimate explains count as occluded, the object's own as inliers") {
  Wall w;
  const gpu::TileScore free = w.score(1.0f, w.red);
  // Object 1 (another object) explains the left half of the image; then object 0 (the particle's) the same.
  w.claims.assign(80 * 80, 0u);
  for (int y = 0; y < 80; ++y)
    for (int x = 0; x < 40; ++x) w.claims[static_cast<size_t>(y) * 80 + x] = 2;
  const gpu::TileScore other = w.score(1.0f, w.red);
  CHECK(other.n_in + other.n_occ == free.n_in);
  CHECK(other.n_occ > free.n_in / 3);
  CHECK(other.n_viol == 0);
  CHECK(other.weight.x < free.weight.x);
  for (auto& c : w.claims)
    if (c) c = 1;
  const gpu::TileScore own = w.score(1.0f, w.red);
  CHECK(own.n_in == free.n_in);
  CHECK(own.weight.x == free.weight.x);
  // With two modes, objects 0 and 1 are one query's populations (ParticleFilter::estimate's
  // layout): object 1's claim is object 0's own (its turned modes must not be explained away by
  // the pose they test), while object 2's (the next query's first population) is another's.
  w.params.modes = 2;
  for (auto& c : w.claims)
    if (c) c = 2;
  const gpu::TileScore same_query = w.score(1.0f, w.red);
  CHECK(same_query.n_in == free.n_in);
  CHECK(same_query.weight.x == free.weight.x);
  for (auto& c : w.claims)
    if (c) c = 3;
  const gpu::TileScore next_query = w.score(1.0f, w.red);
  CHECK(next_query.n_in == other.n_in);
  CHECK(next_query.n_occ == other.n_occ);
}

TEST_CASE("sand weight: a pose that leaves the image is not confirmed by its few inliers (bug: it scored as fully confirmed)") {
  // Real frame 1 (seed 2), the mug: a pose at the image's bottom edge with 1 inlier among 298
  // rendered samples, the rest outside the image (no depth), scored W 2.1, above the true pose's
  // 2.49. Here: the box moved down until only its top rows remain in the image.
  const Wall w;
  const gpu::TileScore s = w.score_at(glm::vec3(0.0f, 0.145f, 1.02f), w.red);
  REQUIRE(s.n_in > 0);
  CHECK(s.n_in * 10 < s.n_r);
  const gpu::TileScore on = w.score(1.0f, w.red);
  CHECK(s.weight.x < 0.5 * on.weight.x);
}

TEST_CASE("sand weight: the support plane's pixels confirm no model; an object standing out of it keeps its inliers") {
  // The wall is the frame's largest plane. A box whose front face lies in it (sunk into the
  // support: the false positives of the benchmark's both-stage run) is confirmed everywhere
  // without the support's claims and nowhere with them. A real box 5 cm in front of the wall
  // (observed) keeps every inlier.
  Wall w;
  for (int y = 20; y < 40; ++y)
    for (int x = 20; x < 40; ++x) w.depth.depth[static_cast<size_t>(y) * 80 + x] = 0.95f;  // a box's face, 20 x 20 px
  const gpu::TileScore sunk_free = w.score(1.0f, w.red);
  // A 4 cm box whose front face (at 0.95 m) covers pixels 21.6-38.4: inside the observed face.
  const Mesh small = test::box_mesh(glm::vec3(0.02f));
  const glm::vec3 at(-0.0226f, -0.0226f, 0.97f);
  const gpu::TileScore real_free = w.score_at(at, small);
  const SupportPlane plane = find_support_plane(w.depth, w.K);
  REQUIRE(plane.found);
  CHECK(std::abs(plane.normal.z) > 0.9999);
  CHECK(plane.offset == doctest::Approx(1.0).epsilon(1e-4));
  const std::vector<uint8_t> on = support_mask(w.depth, w.K, plane, w.params.epsilon);
  w.claims.assign(on.size(), 0u);
  for (size_t i = 0; i < on.size(); ++i)
    if (on[i]) w.claims[i] = k_support_claim;
  const gpu::TileScore sunk = w.score(1.0f, w.red);
  const gpu::TileScore real = w.score_at(at, small);
  REQUIRE(sunk_free.n_in > 1000);
  CHECK(sunk.n_in == 0);  // the rest of its footprint is the real box's face, 5 cm in front: occluded
  CHECK(sunk.weight.x < sunk_free.weight.x - 1.5f);
  REQUIRE(real_free.n_in > 100);
  CHECK(real.n_in == real_free.n_in);
  CHECK(real.weight.x == real_free.weight.x);
}
