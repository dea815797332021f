// Flip disambiguation (sand/flips.hpp) and the pose evidence it shares with the verification
// (sand/evidence.hpp): principal axes of a known box, the algebra of the half turns, and on the
// bundled real frame 1 the mug (textured, with a handle) put back from each of its flips while the
// gelatin box (untextured, box-shaped: its flips are indistinguishable) is left alone; and
// `sand verify` applying it to a results file.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <map>

#include <glm/gtc/matrix_transform.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "sand/bop.hpp"
#include "sand/engine/color_renderer.hpp"
#include "sand/engine/error.hpp"
#include "sand/flips.hpp"
#include "sand/results.hpp"
#include "test_support.hpp"

using namespace sand;
using sand::test::ycbv;

namespace {

// Largest difference between two poses' rotation entries and translations (metres).
double pose_diff(const glm::mat4& a, const glm::mat4& b) {
  double d = 0;
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 3; ++r) d = std::max(d, static_cast<double>(std::abs(a[c][r] - b[c][r])));
  return d;
}

struct RealFrame {
  BopDataset ds{ycbv()};
  Frame frame;
  std::map<int, Mesh> meshes;
  ObservedFrame observed;
  explicit RealFrame(int im) : frame(ds.load_frame(0, im)) {
    for (int id : {8, 14, 21}) meshes.emplace(id, load_mesh(ds.model_path(id)));
    observed = observe(frame.depth, frame.rgb, frame.K, true, "test");
  }
  glm::mat4 gt(int obj_id) const {
    for (const GtPose& g : frame.gt)
      if (g.obj_id == obj_id) return g.T_cam_obj;
    FAIL("no ground truth for object " << obj_id);
    return {};
  }
  FlipDecision decide(int obj_id, const glm::mat4& T, const FlipParams& p = {}) const {
    const Mesh& m = meshes.at(obj_id);
    return disambiguate_flips(observed, m, principal_axes(m), T, p);
  }
};

}  // namespace

TEST_CASE("flips: principal axes of a box off the origin") {
  Mesh box = test::box_mesh({0.05f, 0.03f, 0.01f});
  const glm::vec3 offset(0.01f, -0.02f, 0.03f);
  for (glm::vec3& p : box.positions) p += offset;
  const PrincipalAxes a = principal_axes(box);
  CHECK(glm::length(a.centroid - offset) < 1e-6f);
  // By decreasing variance: x (long side), y, z.
  CHECK(std::abs(a.axes[0].x) == doctest::Approx(1.0).epsilon(1e-5));
  CHECK(std::abs(a.axes[1].y) == doctest::Approx(1.0).epsilon(1e-5));
  CHECK(std::abs(a.axes[2].z) == doctest::Approx(1.0).epsilon(1e-5));
  CHECK(a.variance[0] > a.variance[1]);
  CHECK(a.variance[1] > a.variance[2]);
  // Uniform density on the surface: the variance along x of the box's surface, exact.
  // Faces x = +-a (area 4bc each) at x^2 = a^2; the other four faces spread x uniformly (a^2 / 3).
  const double hx = 0.05, hy = 0.03, hz = 0.01;
  const double ax = 2 * 4 * hy * hz, rest = 2 * 4 * hx * hz + 2 * 4 * hx * hy;
  CHECK(a.variance[0] == doctest::Approx((ax * hx * hx + rest * hx * hx / 3) / (ax + rest)).epsilon(1e-4));
  CHECK_THROWS_AS(principal_axes(Mesh{}), sand::Error);
}

TEST_CASE("flips: the candidates are half turns about the centroid") {
  const RealFrame r(1);
  const Mesh& mug = r.meshes.at(14);
  const PrincipalAxes axes = principal_axes(mug);
  const glm::mat4 T = r.gt(14);
  const auto c = flip_candidates(axes, T);
  CHECK(pose_diff(c[0], T) == 0);
  const glm::vec3 centre = glm::vec3(T * glm::vec4(axes.centroid, 1.0f));
  for (size_t k = 1; k < 4; ++k) {
    CAPTURE(k);
    const glm::mat3 R(c[k]);
    CHECK(glm::determinant(R) == doctest::Approx(1.0).epsilon(1e-5));  // a rotation, not a mirror
    // The centroid stays where it was; the turn is 180 degrees (trace of R_rel = -1).
    CHECK(glm::length(glm::vec3(c[k] * glm::vec4(axes.centroid, 1.0f)) - centre) < 1e-5f);
    const glm::mat3 rel = glm::transpose(glm::mat3(T)) * R;
    CHECK(rel[0][0] + rel[1][1] + rel[2][2] == doctest::Approx(-1.0).epsilon(1e-4));
    // Turning twice about the same axis gives the estimate back.
    CHECK(pose_diff(flip_candidates(axes, c[k])[k], T) < 1e-5);
  }
}

TEST_CASE("flips: the mug is put back from each of its half turns, and kept at its true pose") {
  const RealFrame r(1);
  const glm::mat4 gt = r.gt(14);
  const FlipDecision at_gt = r.decide(14, gt);
  CHECK(at_gt.chosen == 0);
  CHECK(at_gt.colour_used);
  const auto flipped = flip_candidates(principal_axes(r.meshes.at(14)), gt);
  for (size_t k = 1; k < 4; ++k) {
    CAPTURE(k);
    const FlipDecision d = r.decide(14, flipped[k]);
    REQUIRE(d.chosen == static_cast<int>(k));  // the half turn about the same axis
    CHECK(pose_diff(d.candidates[k], gt) < 1e-4);
    CHECK(d.score[k] > 1.1 * d.score[0]);
    ObjectEstimate e;
    e.T_cam_obj = flipped[k];
    e.refined_box = Box{0, 0, 1, 1, 1.7};
    CHECK(apply_flip(d, e));
    CHECK(pose_diff(e.T_cam_obj, gt) < 1e-4);
    // The refined box becomes the restored pose's footprint: about the mug's visible box.
    const GtInfo info = r.ds.scene_gt_info(0)->at(1).at(1);  // frame 1's second instance: the mug
    CHECK(e.refined_box.c == 1.7);
    CHECK(std::abs(e.refined_box.xmin - info.bbox_obj[0]) <= 2);
    CHECK(std::abs(e.refined_box.ymin - info.bbox_obj[1]) <= 2);
    CHECK(std::abs(e.refined_box.xmax - (info.bbox_obj[0] + info.bbox_obj[2])) <= 2);
    CHECK(std::abs(e.refined_box.ymax - (info.bbox_obj[1] + info.bbox_obj[3])) <= 2);
  }
  SUBCASE("disabled: scored, never chosen") {
    FlipParams off;
    off.enabled = false;
    const FlipDecision d = r.decide(14, flipped[1], off);
    CHECK(d.chosen == 0);
    CHECK(d.score[1] > d.score[0]);
    ObjectEstimate e;
    e.T_cam_obj = flipped[1];
    CHECK_FALSE(apply_flip(d, e));
    CHECK(pose_diff(e.T_cam_obj, flipped[1]) == 0);
  }
}

TEST_CASE("flips: the gelatin box's half turns score alike, and a tie keeps the filter's answer") {
  // Its bundled model has no texture and a box shape: depth and colour cannot tell its flips
  // apart (this is why the real frames' gelatin estimates can be off by a half turn).
  const RealFrame r(1);
  const auto flipped = flip_candidates(principal_axes(r.meshes.at(8)), r.gt(8));
  for (size_t k = 0; k < 4; ++k) {
    CAPTURE(k);
    const FlipDecision d = r.decide(8, flipped[k]);
    CHECK(d.chosen == 0);
    for (size_t j = 1; j < 4; ++j) CHECK(d.score[j] == doctest::Approx(d.score[0]).epsilon(0.05));
  }
}

TEST_CASE("evidence: measure_pose counts and bad input") {
  const RealFrame r(1);
  const PoseEvidence e = measure_pose(r.observed, r.meshes.at(14), r.gt(14), EvidenceParams{});
  CHECK(e.footprint >= e.inliers + e.occluded + e.violations);  // the rest: no valid observed depth
  CHECK(e.inliers > 0.5 * e.footprint);  // 77% of the mug is visible, and some of its depth is invalid
  CHECK(e.support() > 0.9);
  CHECK(e.colour_agreement(100) > 0.8);
  CHECK(e.colour_agreement(e.colour_pixels + 1) == -1);  // too few compared pixels: not measured
  CHECK(e.inlier_pixels.empty());
  const PoseEvidence kept = measure_pose(r.observed, r.meshes.at(14), r.gt(14), EvidenceParams{}, true);
  CHECK(kept.inlier_pixels.size() == kept.inliers);
  ObservedFrame none;
  CHECK_THROWS_AS(measure_pose(none, r.meshes.at(14), r.gt(14), EvidenceParams{}), sand::Error);
  DepthImage small = r.frame.depth;
  small.width = 320;
  CHECK_THROWS_AS(observe(small, r.frame.rgb, r.frame.K, true, "test"), sand::Error);
  const ObservedFrame grey = observe(r.frame.depth, cv::Mat(), r.frame.K, true, "test");
  CHECK_FALSE(grey.has_colour());
  CHECK(measure_pose(grey, r.meshes.at(14), r.gt(14), EvidenceParams{}).colour_pixels == 0);
}

TEST_CASE("sand verify: the flips put a half-turned mug back and record the decision") {
  const RealFrame r(1);
  const glm::mat4 turned = flip_candidates(principal_axes(r.meshes.at(14)), r.gt(14))[2];
  FrameResult f{0, 1, 1.0, {sand::test::present_result(14, turned, 1.6)}};
  // The error sand estimate wrote for the turned pose (the mug is not symmetric in models_info).
  const std::vector<glm::vec3> pts = model_points(r.ds, 14);
  f.objects[0].error_m = add_error(pts, turned, r.gt(14));
  f.objects[0].metric = "ADD";
  REQUIRE(*f.objects[0].error_m > 0.02);
  const auto dir = sand::test::temp_dir("flips_cli");
  sand::write_results_json(dir / "in.json", std::span(&f, 1));
  for (const bool on : {true, false}) {
    CAPTURE(on);
    std::string out;
    REQUIRE(sand::test::run_sand("verify --dataset " + ycbv() + " --results " + (dir / "in.json").string() +
                                     " --out-json " + (dir / "out.json").string() + (on ? "" : " --flips false"),
                                 out) == 0);
    INFO(out);
    if (on) CHECK(out.find("flips: 1 estimate(s) replaced by a flip") != std::string::npos);
    else CHECK(out.find("flips") == std::string::npos);
    const auto back = read_results_json(dir / "out.json");
    REQUIRE(back.size() == 1);
    REQUIRE(back[0].objects.size() == 1);
    const auto j = nlohmann::json::parse(sand::test::read_file(dir / "out.json"));
    if (on) {
      CHECK(pose_diff(back[0].objects[0].estimate.T_cam_obj, r.gt(14)) < 1e-4);
      CHECK(j["frames"][0]["objects"][0]["flip"]["chosen"] == 2);
      // The error is the new pose's, not the turned one's (bug fixed: it was dropped), and the
      // tally counts the mug under 2 cm.
      const auto& o = j["frames"][0]["objects"][0];
      REQUIRE(o.contains("error_mm"));
      CHECK(o["error_mm"].get<double>() == doctest::Approx(1000.0 * add_error(pts, back[0].objects[0].estimate.T_cam_obj, r.gt(14))));
      CHECK(o["error_mm"].get<double>() < 0.1);
      CHECK(o["metric"] == "ADD");
      CHECK(out.find("(of those under 2 cm: kept 1, rejected 0)") != std::string::npos);
      // The half turns and the mug's turns about its body axis (sand/near_symmetry.hpp).
      const auto& flip = j["frames"][0]["objects"][0]["flip"];
      CHECK(flip["turns"].get<size_t>() >= 20);
      CHECK(flip["candidates"].size() == 4 + flip["turns"].get<size_t>());
      CHECK(j["flip_params"]["min_gain"] == 0.1);
    } else {
      CHECK(pose_diff(back[0].objects[0].estimate.T_cam_obj, turned) < 1e-6);
      CHECK(j["frames"][0]["objects"][0]["error_mm"].get<double>() == doctest::Approx(1000.0 * *f.objects[0].error_m));
      CHECK_FALSE(j["frames"][0]["objects"][0].contains("flip"));
    }
  }
}

namespace {

// A frame of one model alone, rendered with shading at a known pose (the real frames' camera):
// the observed colour and depth are exact, so what the texture says can be measured apart from
// sensor noise. The pose shows the can's large printed face obliquely, lit from the upper left.
struct RenderedFrame {
  BopDataset ds{ycbv()};
  Intrinsics K = ds.load_frame(0, 1).K;
  Mesh mesh;
  glm::mat4 gt{1.0f};
  DepthImage depth;
  cv::Mat bgr;
  ObservedFrame observed;
  explicit RenderedFrame(int obj_id) : mesh(load_mesh(ds.model_path(obj_id))) {
    gt = glm::translate(glm::mat4(1.0f), glm::vec3(0.02f, 0.01f, 0.6f)) *
         glm::rotate(glm::mat4(1.0f), 0.5f, glm::normalize(glm::vec3(1.0f, 0.4f, 0.2f)));
    Lighting light;
    light.ambient = glm::vec3(0.35f);
    light.lights.push_back({Light::Type::directional, glm::normalize(glm::vec3(0.5f, 0.6f, 1.0f)), glm::vec3(0.8f)});
    const SceneObject so{0, gt};
    const ColorImage img = cpu_render_color(std::span<const Mesh>(&mesh, 1), K, std::span(&so, 1), light);
    depth.width = img.width;
    depth.height = img.height;
    depth.depth = img.depth;
    cv::cvtColor(cv::Mat(img.height, img.width, CV_8UC3, const_cast<uint8_t*>(img.rgb.data())), bgr, cv::COLOR_RGB2BGR);
    observed = observe(depth, bgr, K, true, "test");
  }
  // The pose moved sideways by `px` pixels at its depth: a filter estimate a few millimetres off.
  glm::mat4 shifted(const glm::mat4& T, double px) const {
    glm::mat4 out = T;
    out[3].x += static_cast<float>(px * T[3].z / K.cam.fx);
    return out;
  }
};

}  // namespace

TEST_CASE("evidence: the texture correlation finds the printed can's pattern a few pixels off, not its half turns'") {
  const RenderedFrame f(9);  // 010_potted_meat_can, textured
  EvidenceParams p;
  p.texture_window = 9;
  p.texture_shift = 3;
  const PoseEvidence at = measure_pose(f.observed, f.mesh, f.gt, p);
  REQUIRE(at.colour_pixels > 1000);
  const double r_gt = at.texture_correlation(100, 0.05);
  MESSAGE("texture correlation at the true pose " << r_gt);
  CHECK(r_gt > 0.6);
  // Two pixels off: found again by the shift search, much weaker without it.
  const glm::mat4 off = f.shifted(f.gt, 2.0);
  const double r_off = measure_pose(f.observed, f.mesh, off, p).texture_correlation(100, 0.05);
  EvidenceParams no_shift = p;
  no_shift.texture_shift = 0;
  const double r_off0 = measure_pose(f.observed, f.mesh, off, no_shift).texture_correlation(100, 0.05);
  MESSAGE("two pixels off: " << r_off << " with the shift search, " << r_off0 << " without");
  CHECK(r_off > 0.7);
  CHECK(r_off0 < r_off - 0.2);
  // The half turns show the pattern elsewhere.
  const auto flipped = flip_candidates(principal_axes(f.mesh), f.gt);
  for (size_t k = 1; k < 4; ++k) {
    CAPTURE(k);
    const PoseEvidence e = measure_pose(f.observed, f.mesh, flipped[k], p);
    const double r = e.texture_correlation(100, 0.05);
    MESSAGE("half turn " << k << ": " << r << " (colour agreement " << e.colour_agreement(100) << ")");
    CHECK(r < r_gt - 0.3);
  }
  // Not measured: texture_window 0, too few pixels, no pattern in the albedo.
  CHECK(measure_pose(f.observed, f.mesh, f.gt, EvidenceParams{}).texture_correlation(100, 0.05) == -2);
  CHECK(at.texture_correlation(at.colour_pixels + 1, 0.05) == -2);
  CHECK(at.texture_correlation(100, 10.0) == -2);
  const RealFrame real(1);
  const PoseEvidence gelatin = measure_pose(real.observed, real.meshes.at(8), real.gt(8), p);  // untextured
  CHECK(gelatin.texture_correlation(100, 0.05) == -2);
}

TEST_CASE("flips: the texture puts the printed can back from each half turn, a few pixels off, by a wider margin") {
  // On this clean render depth and hue already restore the can (its faces differ in hue), so the
  // test measures what the texture adds: the margin of the right candidate over the next best.
  const RenderedFrame f(9);
  const auto flipped = flip_candidates(principal_axes(f.mesh), f.gt);
  FlipParams off;
  off.texture = false;
  const auto margin = [](const FlipDecision& d, size_t k) {
    double next = 0;
    for (size_t j = 0; j < 4; ++j)
      if (j != k) next = std::max(next, d.score[j]);
    return d.score[k] / next;
  };
  for (size_t k = 1; k < 4; ++k) {
    CAPTURE(k);
    const glm::mat4 start = f.shifted(flipped[k], 1.5);
    const FlipDecision d = disambiguate_flips(f.observed, f.mesh, principal_axes(f.mesh), start, FlipParams{});
    const FlipDecision without = disambiguate_flips(f.observed, f.mesh, principal_axes(f.mesh), start, off);
    MESSAGE("from half turn " << k << ": chosen " << d.chosen << " (without texture " << without.chosen << "), margin "
                              << margin(d, k) << " (without " << margin(without, k) << "), texture "
                              << d.texture_correlation[0] << " " << d.texture_correlation[1] << " "
                              << d.texture_correlation[2] << " " << d.texture_correlation[3]);
    CHECK(d.texture_used);
    CHECK_FALSE(without.texture_used);
    REQUIRE(d.chosen == static_cast<int>(k));
    CHECK(pose_diff(d.candidates[k], f.shifted(f.gt, 1.5)) < 1e-4);
    CHECK(margin(d, k) > 2 * margin(without, k));
  }
  // At the (shifted) true pose the estimate is kept.
  CHECK(disambiguate_flips(f.observed, f.mesh, principal_axes(f.mesh), f.shifted(f.gt, 1.5), FlipParams{}).chosen == 0);
}

TEST_CASE("flips: model_flips holds the principal axes and, only with turns, the near-symmetries") {
  const Mesh mug = load_mesh(BopDataset(ycbv()).model_path(14));
  FlipParams p;
  const ModelFlips with = model_flips(mug, p);
  const PrincipalAxes axes = principal_axes(mug);
  CHECK(with.axes.centroid == axes.centroid);
  CHECK(with.axes.axes == axes.axes);
  CHECK(with.axes.variance == axes.variance);
  const std::vector<NearSymmetry> turns = near_symmetries(mug, p.symmetry);
  CHECK(turns.size() >= 20);  // the body axis (see below)
  REQUIRE(with.turns.size() == turns.size());
  for (size_t k = 0; k < turns.size(); ++k) CHECK(with.turns[k].M == turns[k].M);
  p.turns = false;
  const ModelFlips without = model_flips(mug, p);
  CHECK(without.turns.empty());
  CHECK(without.axes.axes == axes.axes);
}

TEST_CASE("flips: the turns put the mug back from a turn about its body axis that no half turn reaches") {
  // The mug rendered alone (its handle in view); the estimate is the true pose turned back by
  // one of the mug's near-symmetries, so that its handle is elsewhere: the benchmark's failure
  // (ADD-S 3 mm, ADD 5-8 cm), which the half turns about the principal axes cannot undo.
  const RenderedFrame f(14);
  const std::vector<glm::vec3> pts = model_points(f.ds, 14);
  const std::vector<NearSymmetry> turns = near_symmetries(f.mesh);
  REQUIRE(turns.size() >= 20);
  for (const double angle : {90.0, -120.0}) {
    CAPTURE(angle);
    const auto it = std::find_if(turns.begin(), turns.end(), [&](const NearSymmetry& n) { return std::abs(n.angle_deg - angle) < 1e-9; });
    REQUIRE(it != turns.end());
    const glm::mat4 start = f.shifted(f.gt * glm::inverse(it->M), 1.5);
    REQUIRE(add_error(pts, start, f.gt) > 0.04);
    const FlipDecision d = disambiguate_flips(f.observed, f.mesh, principal_axes(f.mesh), start, FlipParams{}, turns);
    CHECK(d.turns == turns.size());
    CHECK(d.candidates.size() == 4 + turns.size());
    REQUIRE(d.chosen >= 4);
    CHECK(add_error(pts, d.candidates[size_t(d.chosen)], f.gt) < 0.01);
    CHECK(d.score[size_t(d.chosen)] > 1.1 * d.score[0]);
    // Without the turns (none given, or switched off) the half turns cannot reach it.
    FlipParams off;
    off.turns = false;
    for (const FlipDecision& w : {disambiguate_flips(f.observed, f.mesh, principal_axes(f.mesh), start, FlipParams{}),
                                  disambiguate_flips(f.observed, f.mesh, principal_axes(f.mesh), start, off, turns)}) {
      CHECK(w.turns == 0);
      CHECK(w.candidates.size() == 4);
      CHECK(add_error(pts, w.candidates[size_t(w.chosen)], f.gt) > 0.02);
    }
  }
  // At the true pose (a few pixels off) the estimate is kept.
  CHECK(disambiguate_flips(f.observed, f.mesh, principal_axes(f.mesh), f.shifted(f.gt, 1.5), FlipParams{}, turns).chosen == 0);
}
