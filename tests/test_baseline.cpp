// The paper's baselines (sand/baseline/baseline.hpp) on frames rendered from a real model at a
// known pose: each method must recover the pose it can reach, and fail the way it should.
#include <doctest/doctest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include <glm/gtc/matrix_transform.hpp>
#include <nlohmann/json.hpp>

#include "sand/baseline/baseline.hpp"
#include "sand/engine/error.hpp"
#include "sand/engine/mesh.hpp"
#include "sand/eval/pose_error.hpp"
#include "test_support.hpp"

using namespace sand;
using sand::test::assets;

namespace {

Intrinsics camera() {
  Intrinsics K;
  K.cam = PinholeCamera{572.4, 573.6, 325.3, 242.0};
  K.width = 640;
  K.height = 480;
  return K;
}

// The LM-O duck (asymmetric), seen from 0.7 m, as a depth-only frame with its footprint as box.
struct Scene {
  Mesh mesh;
  glm::mat4 T;
  Frame frame;
  Box box;
};

Scene render(const glm::mat4& T) {
  Scene s;
  s.mesh = load_mesh(assets() / "lmo-models/models/obj_000009.ply");
  s.T = T;
  s.frame.K = camera();
  s.frame.depth = cpu_render_image(s.mesh, T, s.frame.K);
  int x0 = 1 << 30, y0 = 1 << 30, x1 = -1, y1 = -1;
  for (int y = 0; y < s.frame.depth.height; ++y)
    for (int x = 0; x < s.frame.depth.width; ++x)
      if (s.frame.depth.at(x, y) > 0) {
        x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
      }
  REQUIRE(x1 > x0);
  s.box = Box{static_cast<double>(x0), static_cast<double>(y0), static_cast<double>(x1 + 1), static_cast<double>(y1 + 1), 0.9};
  return s;
}

glm::mat4 pose(double angle_deg, glm::vec3 axis, glm::vec3 t) {
  return glm::rotate(glm::translate(glm::mat4(1.0f), t), static_cast<float>(angle_deg * M_PI / 180.0), glm::normalize(axis));
}

double add_mm(const Scene& s, const glm::mat4& T_est) {
  std::vector<glm::vec3> pts(s.mesh.positions.begin(), s.mesh.positions.end());
  return add_error(pts, T_est, s.T) * 1000.0;
}

}  // namespace

TEST_CASE("baseline: topbox-icp from the paper's fixed orientation recovers a pose near it, and not a far one") {
  BaselineParams p;
  p.method = BaselineMethod::topbox_icp;
  Baseline b(p);
  // 12 degrees from the identity: inside ICP's basin from the box's median depth.
  const Scene near = render(pose(12, {1, 1, 0}, {0.03f, -0.02f, 0.7f}));
  const BaselineFit f = b.fit(near.frame, {near.box}, near.mesh);
  REQUIRE(f.found);
  CHECK(f.starts == 1);
  CHECK(add_mm(near, f.T_cam_obj) < 5.0);
  CHECK(f.fitness > 0.2);
  // A half turn away: the fixed orientation cannot reach it (what the paper's Figure 5 shows).
  const Scene far = render(pose(180, {0, 1, 0}, {0.03f, -0.02f, 0.7f}));
  const BaselineFit g = b.fit(far.frame, {far.box}, far.mesh);
  REQUIRE(g.found);
  CHECK(add_mm(far, g.T_cam_obj) > 20.0);
}

TEST_CASE("baseline: more ICP start orientations reach a pose the fixed one cannot") {
  const Scene far = render(pose(150, {0.3f, 1, 0.2f}, {-0.05f, 0.04f, 0.8f}));
  BaselineParams p;
  p.method = BaselineMethod::topbox_icp;
  p.orientations = 128;  // 64 (about 45 degrees apart) has no start in ICP's basin of this pose
  Baseline b(p);
  const BaselineFit f = b.fit(far.frame, {far.box}, far.mesh);
  REQUIRE(f.found);
  CHECK(f.starts == 128);
  CHECK(add_mm(far, f.T_cam_obj) < 5.0);
}

TEST_CASE("baseline: heatmap-fpfh registers from any orientation and is deterministic by seed") {
  const Scene s = render(pose(150, {0.3f, 1, 0.2f}, {-0.05f, 0.04f, 0.8f}));
  BaselineParams p;
  p.method = BaselineMethod::heatmap_fpfh;
  Baseline b(p);
  const BaselineFit f = b.fit(s.frame, {s.box}, s.mesh);
  REQUIRE(f.found);
  CHECK(add_mm(s, f.T_cam_obj) < 5.0);
  Baseline again(p);
  const BaselineFit g = again.fit(s.frame, {s.box}, s.mesh);
  CHECK(g.T_cam_obj == f.T_cam_obj);
  CHECK(g.fitness == f.fitness);
}

TEST_CASE("baseline: an object's boxes are fitted in parallel, and the fits do not depend on the threads") {
  const Scene s = render(pose(150, {0.3f, 1, 0.2f}, {-0.05f, 0.04f, 0.8f}));  // as heatmap-fpfh's test
  Box left = s.box, shifted = s.box;
  left.xmax = 0.5 * (s.box.xmin + s.box.xmax);
  left.c = 0.6;
  shifted.xmin += 6;
  shifted.xmax += 6;
  shifted.c = 0.5;
  const std::vector<Box> boxes{s.box, left, shifted};
  for (const BaselineMethod m : {BaselineMethod::heatmap_fpfh, BaselineMethod::heatmap_icp}) {
    CAPTURE(to_string(m));
    BaselineParams p;
    p.method = m;
    const int threads = omp_get_max_threads();
    omp_set_num_threads(1);
    const std::vector<BaselineFit> one = Baseline(p).fit_each(s.frame, boxes, s.mesh);
    omp_set_num_threads(std::max(2, threads));
    const std::vector<BaselineFit> many = Baseline(p).fit_each(s.frame, boxes, s.mesh);
    omp_set_num_threads(threads);
    REQUIRE(one.size() == 3);
    REQUIRE(many.size() == 3);
    for (size_t i = 0; i < 3; ++i) {
      CHECK(many[i].box_index == one[i].box_index);
      CHECK(many[i].T_cam_obj == one[i].T_cam_obj);
      CHECK(many[i].fitness == one[i].fitness);
    }
    if (m == BaselineMethod::heatmap_fpfh) CHECK(add_mm(s, one[0].T_cam_obj) < 5.0);  // ICP from 150 degrees: no
  }
}

TEST_CASE("baseline: heatmap-icp keeps the best fit over its boxes, the most confident first") {
  const Scene s = render(pose(10, {0, 0, 1}, {0.0f, 0.0f, 0.75f}));
  // A decoy box on empty image (no depth), more confident, and the right one.
  const Box empty{0, 0, 40, 40, 1.0};
  BaselineParams p;
  p.method = BaselineMethod::heatmap_icp;
  Baseline b(p);
  const BaselineFit f = b.fit(s.frame, {empty, s.box}, s.mesh);
  REQUIRE(f.found);
  CHECK(f.box_index == 1);
  CHECK(add_mm(s, f.T_cam_obj) < 5.0);
  // topbox-icp takes the most confident box only: nothing to fit there.
  p.method = BaselineMethod::topbox_icp;
  Baseline top(p);
  const BaselineFit g = top.fit(s.frame, {empty, s.box}, s.mesh);
  CHECK_FALSE(g.found);
  CHECK(g.reason.find("observed points") != std::string::npos);
}

TEST_CASE("baseline: fit_each gives one fit per box with observed points, fit() the best of them") {
  const Scene s = render(pose(150, {0.3f, 1, 0.2f}, {-0.05f, 0.04f, 0.8f}));  // as heatmap-fpfh's test
  // A box on empty image (skipped: no points), the object's own box, and a box on half of it.
  const Box empty{0, 0, 40, 40, 1.0};
  Box half = s.box;
  half.xmax = 0.5 * (s.box.xmin + s.box.xmax);
  half.c = 0.5;
  BaselineParams p;
  p.method = BaselineMethod::heatmap_fpfh;
  Baseline b(p);
  const std::vector<BaselineFit> each = b.fit_each(s.frame, {empty, s.box, half}, s.mesh);
  REQUIRE(each.size() == 2);
  CHECK(each[0].box_index == 1);  // the most confident box with points first
  CHECK(each[1].box_index == 2);
  for (const BaselineFit& f : each) {
    CHECK(f.found);
    CHECK(f.starts == 1);
  }
  CHECK(add_mm(s, each[0].T_cam_obj) < 5.0);
  const BaselineFit best = Baseline(p).fit(s.frame, {empty, s.box, half}, s.mesh);
  const BaselineFit& top = each[0].fitness >= each[1].fitness ? each[0] : each[1];
  CHECK(best.box_index == top.box_index);
  CHECK(best.T_cam_obj == top.T_cam_obj);
  CHECK(best.starts == 2);
}

TEST_CASE("baseline: bad parameters name the field") {
  BaselineParams p;
  p.voxel_m = 0;
  CHECK(sand::test::error_of([&] { Baseline b(p); }).find("voxel_m") != std::string::npos);
  p = BaselineParams{};
  p.icp_distances_m = {0.02, -1};
  CHECK(sand::test::error_of([&] { validate(p); }).find("ICP distance") != std::string::npos);
  p = BaselineParams{};
  p.orientations = 0;
  CHECK(sand::test::error_of([&] { validate(p); }).find("orientations") != std::string::npos);
}

TEST_CASE("cli: sand baseline writes BOP CSV of the real frame that sand eval scores, with its time per frame") {
  const auto dir = sand::test::temp_dir("baseline_cli");
  const std::string csv = (dir / "r.csv").string();
  std::string out;
  REQUIRE(sand::test::run_sand("baseline --validation --method heatmap-icp --dataset " + sand::test::ycbv() +
                                   " --frame 1 --boxes gt --out-csv " + csv,
                               out) == 0);
  CHECK(out.find("heatmap-icp:") != std::string::npos);
  const std::string text = sand::test::read_file(csv);
  REQUIRE(text.rfind("scene_id,im_id,obj_id,score,R,t,time", 0) == 0);
  CHECK(std::count(text.begin(), text.end(), '\n') == 4);  // header + the frame's three objects
  REQUIRE(sand::test::run_sand("eval --dataset " + sand::test::ycbv() + " --results " + csv, out) == 0);
  CHECK(out.find("all") != std::string::npos);
  sand::test::expect_sand_error("baseline --method topbox-icp --dataset " + (dir / "missing").string(), "missing");
}

TEST_CASE("tools/paper_figures.sh: both comparison plots, tables by visible fraction and JSON from one command") {
  const auto dir = sand::test::temp_dir("paper_figures");
  std::string out;
  REQUIRE(sand::test::run_sand("make-scenes --quiet --seed 5 --scenes 1 --width 320 --height 240 --min-objects 3 "
                               "--max-objects 3 --out " + (dir / "ds").string(), out) == 0);
  const std::string cfg = (dir / "quick.json").string();
  sand::test::write_file(cfg, R"({"filter": {"max_iterations": 3, "particles": 32, "proposals": 64}})");
  const std::string cmd = (sand::test::assets().parent_path() / "tools/paper_figures.sh").string() + " --dataset " +
                          (dir / "ds").string() + " --out " + (dir / "fig").string() + " --boxes gt --validation --sand-config " +
                          cfg + " --sand " + SAND_BINARY + " > " + (dir / "log.txt").string() + " 2>&1";
  const int rc = std::system(cmd.c_str());
  const std::string log = sand::test::read_file(dir / "log.txt");
  INFO(log);
  REQUIRE(rc == 0);
  for (const char* f : {"fig5_sand_vs_topbox_icp.png", "fig6_stage2_vs_icp_fpfh.png", "fig5.json", "fig6.json", "sand.json",
                        "topbox-icp.csv", "heatmap-icp.csv", "heatmap-fpfh.csv"})
    CHECK_MESSAGE(std::filesystem::file_size(dir / "fig" / f) > 0, f);
  const auto fig6 = nlohmann::json::parse(sand::test::read_file(dir / "fig" / "fig6.json"));
  REQUIRE(fig6["evaluations"].size() == 3);
  CHECK(fig6["evaluations"][2]["label"] == "heatmap-fpfh");
  CHECK(fig6["evaluations"][0]["overall"]["instances"] == 3);
  CHECK(fig6["evaluations"][1]["visibility"].size() == 5);
  CHECK(log.find("by visible fraction") != std::string::npos);
  // --reuse keeps what is there: nothing runs again.
  const std::string again = (sand::test::assets().parent_path() / "tools/paper_figures.sh").string() + " --dataset " +
                            (dir / "ds").string() + " --out " + (dir / "fig").string() + " --boxes gt --reuse --sand " +
                            SAND_BINARY + " > " + (dir / "log2.txt").string() + " 2>&1";
  REQUIRE(std::system(again.c_str()) == 0);
  CHECK(sand::test::read_file(dir / "log2.txt").find("heatmap-fpfh: reusing") != std::string::npos);
}
