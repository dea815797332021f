// The GPU particle filter (sand/stage2/filter.hpp) against its CPU reference (sand/stage2/filter_reference.hpp)
// on the real YCB-Video frame, stage by stage: windows, tile counts and weights (on the GPU's own
// tiles, and the GPU's tiles against CPU-rendered ones), per-object reductions, and resampled
// ancestors and children. Tolerances:
// - windows 1e-3 px (float arithmetic in a different order, FMA on the GPU);
// - counts exact (same samples, same depth, `precise` inlier test; with the sand weight also the
//   occluded, violation and colour counts, from the GPU's own triangle ids), weights 1e-6;
// - triangle ids of the GPU's tiles against the CPU rasterizer's where both cover a sample: at
//   most 2% differ (a sample on the edge between two triangles; a tie in depth);
// - max / argmax / fixed-point total S exact; the sum of W to the rounding bound of summing N
//   floats in two orders, (N + log2 N) 2^-24 sum |W|;
// - ancestors exact (integer arithmetic); children poses 1e-5, which assumes the device's sin,
//   cos, log and sqrt good to about 1e-6 (lavapipe and desktop GPUs are; Vulkan's minimum for
//   sin/cos, 2^-11 absolute, would not be).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include <glm/gtc/matrix_transform.hpp>

#include "sand/io/bop.hpp"
#include "sand/stage2/filter.hpp"
#include "sand/stage2/filter_reference.hpp"
#include "sand/stage2/observed_colour.hpp"
#include "test_support.hpp"

using namespace sand;

namespace {


struct RealScene {
  Frame frame;
  std::vector<Mesh> meshes;
  RealScene() : frame(BopDataset(test::assets() / "ycbv-real").load_frame(0, 1)) {
    const BopDataset ds(test::assets() / "ycbv-real");
    REQUIRE(frame.gt.size() == 3);
    for (const auto& gt : frame.gt) meshes.push_back(load_mesh(ds.model_path(gt.obj_id)));
  }
};

const RealScene& scene() {
  static const RealScene s;
  return s;
}

struct Case {
  uint32_t particles = 37, objects = 3;
  int frozen = -1;          // object to freeze, -1 for none
  bool zero_weights = false;
  uint32_t tile = 64;
  bool sand = false;        // the sand weight with the frame's colour
  bool claim = false;       // object 0's ground-truth pose claims its pixels (explaining away)
  bool support = false;     // the support plane claims its pixels (FilterParams::explain_support)
  uint32_t modes = 1;       // FilterParams::modes: objects in runs of this many share their claims
};

// Particles around the ground truth: 1/4 at it within 2 mm / 1 degree, 1/2 within 2 cm / 15
// degrees, 1/4 far off (10 cm, any rotation), keeping the filter's boxes and objects.
void place_near_truth(std::vector<gpu::Particle>& ps, const std::vector<GtPose>& gt) {
  std::mt19937 rng(5);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  auto vec = [&] { return glm::vec3(normal(rng), normal(rng), normal(rng)); };
  for (size_t i = 0; i < ps.size(); ++i) {
    const uint32_t o = ps[i].meta.y;
    const float t_sd = i % 4 == 0 ? 0.002f : i % 4 == 3 ? 0.1f : 0.02f;
    const float r_sd = glm::radians(i % 4 == 0 ? 1.0f : i % 4 == 3 ? 180.0f : 15.0f);
    const glm::vec3 omega = r_sd * vec();
    glm::mat4 T = gt[o].T_cam_obj;
    if (glm::length(omega) > 0) T = glm::rotate(glm::mat4(1.0f), glm::length(omega), glm::normalize(omega)) * T;
    T[3] = glm::vec4(glm::vec3(gt[o].T_cam_obj[3]) + t_sd * vec(), 1.0f);
    const gpu::Particle p = make_particle(T, ps[i].meta.x, o);
    ps[i].rotation = p.rotation;
    ps[i].translation = p.translation;
  }
}

struct Harness {
  Case c;
  FilterParams params;
  std::vector<ObjectQuery> queries;
  std::unique_ptr<ParticleFilter> filter;
  std::vector<Mesh> lods;
  std::vector<std::vector<glm::vec4>> albedo;
  std::vector<glm::vec4> colour;

  explicit Harness(const Case& cs) : c(cs) {
    const RealScene& s = scene();
    params.particles = c.particles;
    params.tile_size = c.tile;
    params.seed = 0xC0FFEE'0000'0042ull;
    params.explain_support = c.support;
    params.modes = c.modes;
    if (c.modes > 1) params.proposals = 64;  // modes need proposals (check_params); load() and score() do not use them
    if (c.zero_weights) params.alpha = params.beta = params.gamma = params.colour_weight = 0.0;
    if (c.sand) {
      params.weight = WeightKind::sand;
      colour = observed_colour(s.frame.rgb, s.frame.depth);
    }
    for (uint32_t o = 0; o < c.objects; ++o)
      queries.push_back(ObjectQuery{s.frame.gt[o].obj_id, o, {test::mask_box(s.frame.mask_visib.at(o), 0.8)}});
    filter = std::make_unique<ParticleFilter>(test::gpu(), std::span(s.meshes).first(c.objects), params);
    filter->keep_tiles(true);  // the tests compare the rendered tiles with the CPU reference's
    filter->load(observation(), queries);
    for (uint32_t o = 0; o < c.objects; ++o) {
      lods.push_back(filter->lod(o));
      albedo.push_back(filter->albedo(o));
    }
    std::vector<gpu::Particle> ps = filter->particles();
    REQUIRE(ps.size() == size_t{c.particles} * c.objects);
    place_near_truth(ps, s.frame.gt);
    filter->set_particles(ps);
    if (c.frozen >= 0) filter->set_active(static_cast<uint32_t>(c.frozen), false);
    if (c.support) {
      // The real frame's table: a large share of the frame, every one of its pixels claimed.
      REQUIRE(filter->support().found);
      CHECK(filter->support().fraction > 0.3);
      const auto& cl = filter->claims();
      CHECK(static_cast<uint32_t>(std::count(cl.begin(), cl.end(), k_support_claim)) == filter->support().pixels);
    }
    if (c.claim) REQUIRE(filter->claim(0, s.frame.gt[0].T_cam_obj) > 1000);
  }
  Observation observation() const { return Observation{&scene().frame.depth, scene().frame.K, &colour}; }
  reference::FilterFrame frame() const {
    return reference::FilterFrame{observation(), params, filter->boxes(), filter->objects(), lods, filter->atlas_columns(),
                                  colour, albedo, filter->claims()};
  }
  bool active(const gpu::Particle& p) const { return filter->objects()[p.meta.y].range.z != 0; }
};

// The scored generation: windows, counts on the GPU's tiles, weights, reductions.
// `iteration`: that of the submission that scored (its reduction uses sharpness_at(iteration)).
void check_scored(const Harness& h, uint32_t iteration = 0) {
  const auto f = h.frame();
  const auto ps = h.filter->particles();
  // A frozen object's windows are never written (make_instances skips it): its buffer entries
  // hold whatever the memory held, so the references get empty windows for it instead.
  auto wins = h.filter->windows();
  for (uint32_t k = 0; k < ps.size(); ++k)
    if (!h.active(ps[k])) wins[k] = glm::vec4(0.0f);
  const auto scores = h.filter->scores();
  const auto red = h.filter->reductions();
  const auto ref_wins = reference::windows(f, ps);
  const uint32_t T = h.params.tile_size;
  std::vector<std::vector<float>> tiles(ps.size());
  std::vector<std::vector<uint32_t>> ids(ps.size(), std::vector<uint32_t>(size_t{T} * T, 0u));
  for (uint32_t k = 0; k < ps.size(); ++k) {
    if (!h.active(ps[k])) continue;
    const auto t = h.filter->tile(k);
    tiles[k].assign(t.begin(), t.end());
    const auto id = h.filter->tile_ids(k);
    ids[k].assign(id.begin(), id.end());
  }
  std::vector<std::vector<float>> ref_tiles(ps.size(), std::vector<float>(size_t{T} * T, 0.0f));
  for (uint32_t k = 0; k < ps.size(); ++k)
    if (h.active(ps[k])) ref_tiles[k] = tiles[k];
  const auto ref = reference::scores(f, ps, wins, ref_tiles, ids);
  std::vector<std::vector<uint32_t>> cpu_ids;
  const auto cpu_tiles = reference::render_tiles(f, ps, wins, &cpu_ids);
  const auto cpu_scores = reference::scores(f, ps, wins, cpu_tiles, cpu_ids);
  size_t id_mismatch = 0, both_covered = 0, compared = 0;

  double max_win = 0, max_w = 0, max_cpu_w = 0;
  size_t coverage_mismatch = 0, samples = 0;
  for (uint32_t k = 0; k < ps.size(); ++k) {
    if (!h.active(ps[k])) continue;
    INFO("particle ", k);
    for (int i = 0; i < 4; ++i) max_win = std::max(max_win, double(std::abs(wins[k][i] - ref_wins[k][i])));
    CHECK(scores[k].n_b == ref[k].n_b);
    CHECK(scores[k].n_r == ref[k].n_r);
    CHECK(scores[k].n_in_box == ref[k].n_in_box);
    CHECK(scores[k].n_in == ref[k].n_in);
    CHECK(scores[k].n_occ == ref[k].n_occ);
    CHECK(scores[k].n_viol == ref[k].n_viol);
    CHECK(scores[k].n_col == ref[k].n_col);
    CHECK(scores[k].n_agree == ref[k].n_agree);
    compared += scores[k].n_col;
    for (size_t i = 0; i < tiles[k].size() && h.c.sand; ++i) {  // ids are rendered for the colour comparison only
      if (tiles[k][i] > 0) CHECK(ids[k][i] >= 1);  // every covered sample names its triangle
      if (tiles[k][i] > 0 && cpu_tiles[k][i] > 0) {
        ++both_covered;
        id_mismatch += ids[k][i] != cpu_ids[k][i];
      }
    }
    max_w = std::max(max_w, double(std::abs(scores[k].weight.x - ref[k].weight.x)));
    // The GPU's tile against the CPU rasterizer over the same window: the instance (pose, crop
    // camera, atlas cell) is right when coverage agrees but for samples on silhouette edges
    // (at most 1% of a tile, 0.1% overall; tests/test_tile_renderer.cpp checks the rasterizers
    // themselves). The weight on CPU-rendered tiles is reported, not asserted: each sample that
    // the two rasterizers classify differently moves W by about 1 / n_r.
    size_t mismatch = 0;
    for (size_t i = 0; i < tiles[k].size(); ++i) mismatch += (tiles[k][i] > 0) != (cpu_tiles[k][i] > 0);
    CHECK(mismatch <= tiles[k].size() / 100);
    coverage_mismatch += mismatch;
    samples += tiles[k].size();
    max_cpu_w = std::max(max_cpu_w, double(std::abs(scores[k].weight.x - cpu_scores[k].weight.x)));
  }
  MESSAGE("max |window - reference| ", max_win, " px, max |W - reference on GPU tiles| ", max_w,
          ", max |W - W on CPU-rendered tiles| ", max_cpu_w, ", coverage mismatch GPU vs CPU tiles ",
          coverage_mismatch, " of ", samples, " samples");
  MESSAGE("triangle ids GPU vs CPU: ", id_mismatch, " of ", both_covered, " samples covered by both differ; ",
          compared, " colour comparisons");
  CHECK(double(id_mismatch) <= 0.02 * double(both_covered));
  if (h.c.sand && !h.c.zero_weights) CHECK(compared > 0);  // the frame's colour was compared
  CHECK(max_win <= 1e-3);
  CHECK(max_w <= 1e-6);
  CHECK(double(coverage_mismatch) <= 1e-3 * double(samples));

  const auto ref_red = reference::reduce(f, scores, iteration);
  for (uint32_t o = 0; o < h.c.objects; ++o) {
    if (!h.filter->objects()[o].range.z) continue;
    INFO("object ", o);
    const auto& g = red[o];
    const auto& r = ref_red.objects[o];
    const double n = h.c.particles;
    double abs_sum = 0;
    for (uint32_t i = 0; i < h.c.particles; ++i) abs_sum += std::abs(scores[o * h.c.particles + i].weight.x);
    const double tol = (n + std::log2(n) + 1) * std::ldexp(1.0, -24) * abs_sum;
    CHECK(std::abs(g.stats.x - r.stats.x) <= tol);
    CHECK(std::abs(g.stats.z - r.stats.z) <= tol / n + 1e-7 * std::abs(r.stats.z));
    CHECK(g.stats.y == r.stats.y);
    CHECK(g.best.x == r.best.x);
    CHECK(g.best.y == r.best.y);
    CHECK(g.best.z == r.best.z);
  }
}

// The resample from generation `parents` (scored as `parent_scores`) at `iteration`.
// `parent_iteration`: that of the submission that scored the parents.
void check_resampled(const Harness& h, const std::vector<gpu::Particle>& parents,
                     const std::vector<gpu::TileScore>& parent_scores, uint32_t iteration,
                     uint32_t parent_iteration = 0) {
  const auto f = h.frame();
  const auto ref = reference::resample(f, parents, reference::reduce(f, parent_scores, parent_iteration), iteration);
  const auto children = h.filter->particles();
  const auto ancestors = h.filter->ancestors();
  REQUIRE(children.size() == parents.size());
  size_t wrong_ancestor = 0, wrong_meta = 0, first_wrong = children.size();
  double max_t = 0, max_q = 0;
  for (size_t g = 0; g < children.size(); ++g) {
    const auto& a = children[g];
    const auto& b = ref.children[g];
    if (ancestors[g] != ref.ancestors[g]) {
      first_wrong = std::min(first_wrong, g);
      ++wrong_ancestor;
      continue;  // a different parent: the poses are not comparable
    }
    if (!h.active(parents[g])) {
      wrong_meta += std::memcmp(&a, &b, sizeof a) != 0;  // frozen: copied bit for bit
      continue;
    }
    wrong_meta += a.meta.x != b.meta.x || a.meta.y != b.meta.y || a.meta.z != b.meta.z;
    for (int i = 0; i < 3; ++i) max_t = std::max(max_t, double(std::abs(a.translation[i] - b.translation[i])));
    for (int i = 0; i < 4; ++i) max_q = std::max(max_q, double(std::abs(a.rotation[i] - b.rotation[i])));
  }
  MESSAGE("iteration ", iteration, ": max |child - reference| translation ", max_t, " m, quaternion ", max_q);
  {
    INFO("first wrong ancestor: child ", first_wrong, first_wrong < children.size()
             ? " has " + std::to_string(ancestors[first_wrong]) + ", the reference " + std::to_string(ref.ancestors[first_wrong])
             : std::string());
    CHECK(wrong_ancestor == 0);
  }
  CHECK(wrong_meta == 0);
  CHECK(max_t <= 1e-5);
  CHECK(max_q <= 1e-5);
}

void run(const Case& c) {
  Harness h(c);
  h.filter->score();
  check_scored(h);
  auto parents = h.filter->particles();
  auto parent_scores = h.filter->scores();
  h.filter->resample(3);
  check_resampled(h, parents, parent_scores, 3);
  h.filter->score();
  check_scored(h);
  parents = h.filter->particles();
  parent_scores = h.filter->scores();
  h.filter->step(4);  // resample and score in one submission
  check_resampled(h, parents, parent_scores, 4);
  check_scored(h, 4);
  // Tempering: iteration 30 is inside the sharpness ramp (1 -> 8 over 40 by default), 45 past it.
  REQUIRE(h.params.sharpness_at(30) > h.params.sharpness_start);
  REQUIRE(h.params.sharpness_at(30) < h.params.sharpness);
  for (const auto& [k, parent_k] : {std::pair{30u, 4u}, std::pair{45u, 30u}}) {
    parents = h.filter->particles();
    parent_scores = h.filter->scores();
    h.filter->step(k);
    check_resampled(h, parents, parent_scores, k, parent_k);
    check_scored(h, k);
  }
  CHECK(test::gpu().validation_errors() == 0);
}

}  // namespace

TEST_CASE("filter gpu: one iteration equals the CPU reference on the real frame") {
  SUBCASE("1 particle") { run(Case{1, 1}); }
  SUBCASE("37 particles per object (not a multiple of any workgroup size), 3 objects") { run(Case{37, 3}); }
  SUBCASE("625 particles, 3 objects (total weight above 2^32 / 2^24)") { run(Case{625, 3}); }
  SUBCASE("a frozen object") { run(Case{37, 3, 1}); }
  SUBCASE("all weights zero: identity ancestors") { run(Case{37, 2, -1, true}); }
  SUBCASE("tiles of 32 samples") { run(Case{64, 3, -1, false, 32}); }
  SUBCASE("the sand weight with colour, 37 particles, 3 objects") { run(Case{37, 3, -1, false, 64, true}); }
  SUBCASE("the sand weight with colour, 625 particles, a frozen object") { run(Case{625, 3, 2, false, 64, true}); }
  SUBCASE("the sand weight, all coefficients zero") { run(Case{37, 2, -1, true, 64, true}); }
  SUBCASE("the sand weight with object 0's pixels claimed") { run(Case{37, 3, -1, false, 64, true, true}); }
  SUBCASE("the sand weight with the support plane's pixels claimed, and object 0's") {
    run(Case{37, 3, -1, false, 64, true, true, true});
  }
  SUBCASE("the sand weight with object 0's pixels claimed, objects 0 and 1 one query's two modes") {
    run(Case{37, 3, -1, false, 64, true, true, false, 2});
  }
}

TEST_CASE("filter gpu: the scores do not depend on keeping the tiles, which are kept only when asked") {
  Harness h(Case{37, 3, -1, false, 64, true});  // the sand weight with colour (ids rendered)
  h.filter->score();
  const auto kept = h.filter->scores();
  CHECK_NOTHROW(h.filter->tile(0));
  h.filter->keep_tiles(false);
  h.filter->score();
  const auto not_kept = h.filter->scores();
  REQUIRE(kept.size() == not_kept.size());
  for (size_t k = 0; k < kept.size(); ++k) {
    CAPTURE(k);
    CHECK(std::memcmp(&kept[k], &not_kept[k], sizeof(gpu::TileScore)) == 0);
  }
  CHECK_THROWS_AS(h.filter->tile(0), std::logic_error);
  CHECK_THROWS_AS(h.filter->tile_ids(0), std::logic_error);
  CHECK(test::gpu().validation_errors() == 0);
}
