// `sand eval` and its pieces: ADD / ADD-S against an independent numpy/scipy implementation on
// planted poses, ADD-S invariance under the models' symmetries, the curve and its AUC on
// hand-computable errors, matching / presence / IoU semantics, the PNG plot, and bad input.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <tuple>

#include <glm/gtc/matrix_transform.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "sand/core/json_file.hpp"
#include "sand/engine/error.hpp"
#include "sand/eval/eval.hpp"
#include "sand/eval/eval_boxes.hpp"
#include "sand/eval/pose_error.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/model_points.hpp"
#include "sand/io/results.hpp"
#include "eval_plot.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using sand::test::expect_sand_error;
using sand::test::read_file;
using sand::test::run_sand;
using sand::test::write_file;
using sand::test::ycbv;

namespace {

using Key = std::tuple<int, int, int>;  // scene, im, obj

// A pose perturbed in the object frame: T_gt * [R(angle about axis) | t].
glm::mat4 perturbed(const glm::mat4& T_gt, float angle_deg, glm::vec3 axis, glm::vec3 t_m) {
  glm::mat4 P = glm::rotate(glm::mat4(1.0f), glm::radians(angle_deg), glm::normalize(axis));
  P[3] = glm::vec4(t_m, 1.0f);
  return T_gt * P;
}

sand::ObjectResult present(int obj_id, const glm::mat4& T, double score) {
  sand::ObjectResult o;
  o.estimate.obj_id = obj_id;
  o.estimate.present = true;
  o.estimate.T_cam_obj = T;
  o.estimate.best_weight = score;
  return o;
}

// The ground truth of the bundled frames (scene 0, frames 1 and 2, objects 8, 14, 21).
std::map<int, std::vector<sand::GtPose>> ycbv_gt() { return sand::BopDataset(ycbv()).scene_gt(0); }

int run_python(const std::string& args, std::string& out) {
  out.clear();
  FILE* pipe = popen(("/usr/bin/python3 " + args + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  char buf[4096];
  for (size_t n; (n = fread(buf, 1, sizeof buf, pipe)) > 0;) out.append(buf, n);
  return pclose(pipe);
}

json eval_json(const std::string& args) {
  const fs::path out = sand::test::temp_dir("evaljson") / "eval.json";
  std::string log;
  const int rc = run_sand("eval " + args + " --out-json " + out.string(), log);
  INFO(log);
  REQUIRE(rc == 0);
  return sand::read_json_file(out);
}

const sand::Summary& summary_of(const sand::EvalResult& r, int obj_id) {
  for (const sand::Summary& s : r.objects)
    if (s.obj_id == obj_id) return s;
  FAIL("no summary for object " << obj_id);
  return r.overall;
}

}  // namespace

TEST_CASE("eval: ADD / ADD-S on planted poses equal a numpy/scipy implementation within 1e-6 m") {
  // Known rotations and translations of the ground truth, from exact to far beyond 10 cm; one
  // instance gets no row (a failure for both implementations).
  const auto gt = ycbv_gt();
  const float angles[] = {0.0f, 1.0f, 4.0f, 12.0f, 35.0f, 90.0f};
  const glm::vec3 axes[] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 0}, {0.2f, -1, 0.5f}, {1, 1, 1}};
  const glm::vec3 shifts[] = {{0, 0, 0}, {0.001f, 0, 0}, {0, -0.004f, 0.002f}, {0.01f, 0.01f, 0}, {0, 0, 0.03f}, {0.06f, -0.05f, 0.02f}};
  std::vector<sand::FrameResult> frames;
  size_t k = 0;
  for (const auto& [im, list] : gt) {
    sand::FrameResult f{0, im, 1.5, {}};
    for (const sand::GtPose& g : list) {
      const size_t i = k++;
      if (im == 2 && g.obj_id == 14) continue;
      f.objects.push_back(present(g.obj_id, perturbed(g.T_cam_obj, angles[i], axes[i], shifts[i]), 0.5 + 0.01 * double(i)));
    }
    frames.push_back(f);
  }
  const fs::path dir = sand::test::temp_dir("evalref");
  const fs::path csv = dir / "planted.csv", ref = dir / "ref.json";
  sand::write_bop_csv(csv, frames);

  std::string log;
  const std::string script = (fs::path(SAND_ASSETS_DIR).parent_path() / "tests" / "eval_reference.py").string();
  REQUIRE_MESSAGE(run_python(script + " " + ycbv() + " " + csv.string() + " " + ref.string(), log) == 0, log);
  const json r = sand::read_json_file(ref);
  REQUIRE(r["rows"].size() == 5);

  const json ours = eval_json("--dataset " + ycbv() + " --results " + csv.string());
  std::map<Key, json> by_key;
  for (const json& i : ours["evaluations"][0]["instances"]) by_key[{i["scene_id"], i["im_id"], i["obj_id"]}] = i;
  REQUIRE(by_key.size() == 6);
  CHECK(by_key[{0, 2, 14}]["error_mm"].is_null());

  const sand::BopDataset ds(ycbv());
  const sand::ResultsFile back = sand::read_results_file(csv);
  for (const json& row : r["rows"]) {
    const Key key{row["scene_id"], row["im_id"], row["obj_id"]};
    const int obj = std::get<2>(key);
    INFO("frame ", std::get<1>(key), " object ", obj, ": numpy ADD ", row["add_m"].get<double>(), " ADD-S ",
         row["adds_m"].get<double>());
    // The command line: the metric by symmetry (21 is the symmetric foam brick) and its value.
    CHECK(row["metric"] == (obj == 21 ? "ADD-S" : "ADD"));
    CHECK(std::abs(by_key[key]["error_mm"].get<double>() / 1000 - row["error_m"].get<double>()) < 1e-6);
    // The library: both metrics for every object, on the poses as read back from the CSV.
    const auto it = std::find_if(back.rows.begin(), back.rows.end(), [&](const sand::ResultRow& x) {
      return x.im_id == std::get<1>(key) && x.obj_id == obj;
    });
    REQUIRE(it != back.rows.end());
    const auto points = sand::model_points(ds, obj);
    const glm::mat4& T_gt = [&]() -> const glm::mat4& {
      for (const auto& g : gt.at(std::get<1>(key)))
        if (g.obj_id == obj) return g.T_cam_obj;
      throw sand::Error("no gt");
    }();
    CHECK(std::abs(sand::add_error(points, it->T_cam_obj, T_gt) - row["add_m"].get<double>()) < 1e-6);
    CHECK(std::abs(sand::adds_error(points, it->T_cam_obj, T_gt) - row["adds_m"].get<double>()) < 1e-6);
  }
  // The pooled figures over 6 instances (one missing) agree too.
  const json& overall = ours["evaluations"][0]["overall"];
  CHECK(overall["instances"] == 6);
  CHECK(overall["missing"] == 1);
  CHECK(overall["auc"].get<double>() == doctest::Approx(r["summary"]["auc"].get<double>()).epsilon(1e-6));
  CHECK(overall["accuracy_at_threshold"].get<double>() == doctest::Approx(r["summary"]["accuracy_2cm"].get<double>()));
  CHECK(overall["recall_at_diameter_fraction"].get<double>() == doctest::Approx(r["summary"]["recall_01d"].get<double>()));
}

TEST_CASE("eval: ADD-S of the LM-O symmetric objects is invariant under their symmetries_discrete, ADD is not") {
  const fs::path root = sand::test::assets() / "lmo-models";
  const sand::BopDataset ds(root);
  const json info = sand::read_json_file(root / "models" / "models_info.json");
  const glm::mat4 T_gt = glm::translate(glm::mat4(1.0f), glm::vec3(0.04f, -0.03f, 0.75f)) *
                         glm::rotate(glm::mat4(1.0f), 1.1f, glm::normalize(glm::vec3(0.4f, -1.0f, 0.3f)));
  for (const int obj : {10, 11}) {
    CAPTURE(obj);
    REQUIRE(ds.model_info(obj).symmetric);
    const json& sym = info[std::to_string(obj)]["symmetries_discrete"];
    REQUIRE(sym.size() >= 1);
    const auto points = sand::model_points(ds, obj);
    const double d = ds.model_info(obj).diameter;
    for (const json& m : sym) {
      glm::mat4 S(1.0f);  // row-major 4x4, translation in mm
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) S[c][r] = m[static_cast<size_t>(r * 4 + c)].get<float>();
        S[3][r] = m[static_cast<size_t>(r * 4 + 3)].get<float>() / 1000.0f;
      }
      for (const float angle : {0.0f, 3.0f, 10.0f}) {
        CAPTURE(angle);
        const glm::mat4 T_est = perturbed(T_gt, angle, {1, 2, -1}, {0.002f, 0.0f, -0.003f});
        const double adds = sand::adds_error(points, T_est, T_gt);
        const double adds_sym = sand::adds_error(points, T_est * S, T_gt);
        // The scanned models are symmetric to about half a millimetre (measured: |change| <= 0.5
        // mm here): invariance within 1 mm, where ADD jumps by 44-98 mm.
        CHECK(std::abs(adds_sym - adds) < 0.001);
        CHECK(sand::add_error(points, T_est * S, T_gt) - sand::add_error(points, T_est, T_gt) > 0.2 * d);
      }
    }
  }
}

TEST_CASE("eval: curve, AUC and accuracy at a threshold on hand-computable errors") {
  const std::vector<std::optional<double>> e = {0.005, 0.015, 0.03, std::nullopt, 0.2};
  const std::vector<double> th = {0.0, 0.005, 0.01, 0.02, 0.1};
  // error < threshold: 0.005 does not count at 0.005.
  const auto curve = sand::accuracy_curve(e, th);
  CHECK(curve == std::vector<double>{0.0, 0.0, 0.2, 0.4, 0.6});
  // mean of max(0, 1 - e / 10 cm): (0.95 + 0.85 + 0.7 + 0 + 0) / 5.
  CHECK(sand::curve_auc(e, 0.1) == doctest::Approx(0.5));
  // ... which is the area under the step curve: a fine Riemann sum agrees.
  const auto fine = sand::curve_thresholds(0.1, 1e-5);
  REQUIRE(fine.size() == 10001);
  double area = 0;
  for (double a : sand::accuracy_curve(e, fine)) area += a;
  CHECK(area / double(fine.size()) == doctest::Approx(0.5).epsilon(1e-3));
  CHECK(sand::curve_thresholds(0.1, 0.001).size() == 101);
  CHECK(sand::curve_thresholds(0.1, 0.001).back() == 0.1);
  CHECK(sand::curve_auc({}, 0.1) == 0.0);
  CHECK(sand::box_iou({0, 0, 10, 10, 1}, {5, 0, 15, 10, 1}) == doctest::Approx(1.0 / 3.0));
  CHECK(sand::box_iou({0, 0, 10, 10, 1}, {20, 20, 30, 30, 1}) == 0.0);
}

TEST_CASE("eval: matching, duplicates, missing estimates, presence and the frame choice") {
  // Frame 1 gets a second instance of object 8, 20 cm to the side of the first.
  const fs::path root = sand::test::dataset_copy("evalmatch");
  const fs::path scene = root / "test" / "000000";
  json gt = sand::read_json_file(scene / "scene_gt.json");
  json extra = gt["1"][0];
  extra["cam_t_m2c"][0] = extra["cam_t_m2c"][0].get<double>() + 200.0;
  gt["1"].push_back(extra);
  write_file(scene / "scene_gt.json", gt.dump());
  json gi = sand::read_json_file(scene / "scene_gt_info.json");
  gi["1"].push_back(gi["1"][0]);
  write_file(scene / "scene_gt_info.json", gi.dump());

  const sand::BopDataset ds(root);
  const auto truth = ds.scene_gt(0);
  const glm::mat4 g8a = truth.at(1)[0].T_cam_obj, g8b = truth.at(1)[3].T_cam_obj, g21 = truth.at(1)[2].T_cam_obj;
  std::vector<sand::FrameResult> frames{{0, 1, 0.25, {}}};
  auto& o = frames[0].objects;
  o.push_back(present(8, g8b, 0.5));                                          // the second instance, exact
  o.push_back(present(8, perturbed(g8a, 0, {1, 0, 0}, {0.001f, 0, 0}), 0.9));  // 1 mm off the first, higher score
  o.push_back(present(8, g8a, 0.1));                                          // a third claim: a duplicate
  o.push_back(present(21, g21, 0.7));
  o.push_back(present(5, g21, 0.3));  // the mustard is not in the frame: a presence false positive
  const fs::path csv = sand::test::temp_dir("evalmatch-r") / "r.csv";
  sand::write_bop_csv(csv, frames);
  const sand::ResultsFile rf = sand::read_results_file(csv);

  SUBCASE("every frame of scene_gt: the other frame's instances are failures") {
    const sand::EvalResult r = sand::evaluate(ds, rf);
    CHECK(r.counts.frames == 2);
    CHECK(r.counts.frames_covered == 1);
    CHECK(r.overall.instances == 7);
    CHECK(r.overall.estimated == 3);
    CHECK(r.counts.rows == 5);
    CHECK(r.counts.rows_matched == 3);
    CHECK(r.counts.rows_duplicate == 1);
    CHECK(r.counts.rows_no_instance == 1);
    // Greedy by score: the 0.9 row takes the instance it is 1 mm from, the 0.5 row the other.
    REQUIRE(r.instances.size() == 7);
    CHECK(r.instances[0].gt_index == 0);
    CHECK(*r.instances[0].error_m == doctest::Approx(0.001).epsilon(1e-3));
    CHECK(r.instances[0].score == doctest::Approx(0.9));
    CHECK(r.instances[3].gt_index == 3);
    CHECK(*r.instances[3].error_m < 1e-6);
    CHECK_FALSE(r.instances[1].error_m);  // the mug: no row
    // Presence per (frame, object): 8 and 21 found, the mug missed in frame 1, three misses in
    // frame 2, the mustard claimed in vain.
    CHECK(r.overall.tp == 2);
    CHECK(r.overall.fp == 1);
    CHECK(r.overall.fn == 4);
    CHECK(*r.overall.precision == doctest::Approx(2.0 / 3.0));
    CHECK(*r.overall.recall == doctest::Approx(2.0 / 6.0));
    CHECK(summary_of(r, 5).instances == 0);
    CHECK(summary_of(r, 5).fp == 1);
    CHECK(summary_of(r, 8).instances == 3);
    CHECK(summary_of(r, 8).estimated == 2);
    CHECK(summary_of(r, 21).metric == "ADD-S");
    CHECK(r.overall.accuracy_at == doctest::Approx(3.0 / 7.0));
    CHECK(r.overall.auc == doctest::Approx((0.99 + 1 + 1) / 7.0).epsilon(1e-4));
    CHECK_FALSE(r.overall.mean_iou);  // a CSV has no refined boxes
    CHECK(*r.counts.mean_time_s == doctest::Approx(0.25));
  }
  SUBCASE("only the frames the results cover") {
    sand::EvalOptions opt;
    opt.frames = sand::EvalOptions::Frames::results;
    const sand::EvalResult r = sand::evaluate(ds, rf, opt);
    CHECK(r.counts.frames == 1);
    CHECK(r.overall.instances == 4);
    CHECK(r.overall.fn == 1);
  }
  SUBCASE("a minimum visible fraction ignores the mug (visib_fract 0.77)") {
    sand::EvalOptions opt;
    opt.min_visib_fract = 0.8;
    const sand::EvalResult r = sand::evaluate(ds, rf, opt);
    CHECK(r.counts.instances_ignored == 2);
    CHECK(r.overall.instances == 5);
  }
  SUBCASE("accuracy by visible fraction: the mugs (0.77) in 0.75-0.9, the rest (0.98-0.99) in 0.9-1") {
    const sand::EvalResult r = sand::evaluate(ds, rf);
    REQUIRE(r.visibility.size() == 5);
    CHECK(r.visibility[0].lo == 0.0);
    CHECK(r.visibility[4].hi == 1.0);
    size_t total = 0;
    for (const auto& b : r.visibility) total += b.summary.instances;
    CHECK(total == 7);
    CHECK(r.visibility[3].summary.instances == 2);
    CHECK(r.visibility[3].summary.estimated == 0);
    CHECK(r.visibility[3].summary.accuracy_at == 0.0);
    CHECK(r.visibility[4].summary.instances == 5);
    CHECK(r.visibility[4].summary.estimated == 3);
    CHECK(r.visibility[4].summary.accuracy_at == doctest::Approx(3.0 / 5.0));
    CHECK(r.visibility[4].summary.name == "visib 0.90-1.00");
    REQUIRE(r.instances[1].visib_fract);
    CHECK(*r.instances[1].visib_fract == doctest::Approx(0.7744));
  }
}

TEST_CASE("eval: sand's JSON results: absent entries are failures, refined boxes against bbox_visib") {
  const sand::BopDataset ds(ycbv());
  const auto truth = ds.scene_gt(0);
  const auto info = *ds.scene_gt_info(0);
  sand::FrameResult f{0, 1, 2.0, {}};
  for (size_t i = 0; i < 3; ++i) {
    const sand::GtPose& g = truth.at(1)[i];
    sand::ObjectResult o = present(g.obj_id, g.T_cam_obj, 0.8);
    const glm::dvec4 b = info.at(1)[i].bbox_visib;
    o.estimate.refined_box = sand::Box{b[0], b[1], b[0] + b[2], b[1] + b[3], 1.0};
    if (g.obj_id == 21) o.estimate.refined_box.xmin += b[2] / 2, o.estimate.refined_box.xmax += b[2] / 2;  // IoU 1/3
    if (g.obj_id == 14) o.estimate.present = false;
    f.objects.push_back(o);
  }
  const fs::path file = sand::test::temp_dir("evaljs") / "r.json";
  sand::write_results_json(file, std::span(&f, 1));
  const sand::ResultsFile rf = sand::read_results_file(file);
  CHECK(rf.format == "sand JSON");
  CHECK(rf.absent_entries == 1);
  CHECK(rf.rows.size() == 2);
  sand::EvalOptions opt;
  opt.frames = sand::EvalOptions::Frames::results;
  const sand::EvalResult r = sand::evaluate(ds, rf, opt);
  CHECK(r.overall.instances == 3);
  CHECK(r.overall.estimated == 2);
  CHECK(r.overall.iou_count == 2);
  CHECK(*r.overall.mean_iou == doctest::Approx((1.0 + 1.0 / 3.0) / 2.0));
  CHECK(*summary_of(r, 8).mean_iou == doctest::Approx(1.0));
  CHECK(summary_of(r, 14).fn == 1);
  CHECK(r.overall.auc == doctest::Approx(2.0 / 3.0));

  // One file per frame (as sand estimate writes them) read as one set of results.
  sand::FrameResult f2{0, 2, 3.0, {present(8, truth.at(2)[0].T_cam_obj, 0.9)}};
  const fs::path file2 = file.parent_path() / "r2.json";
  sand::write_results_json(file2, std::span(&f2, 1));
  const std::vector<fs::path> both{file, file2};
  const sand::ResultsFile merged = sand::read_results_files(both);
  CHECK(merged.rows.size() == 3);
  CHECK(merged.frames.size() == 2);
  const sand::EvalResult m = sand::evaluate(ds, merged, opt);
  CHECK(m.overall.instances == 6);
  CHECK(m.overall.estimated == 3);
  CHECK(*m.counts.mean_time_s == doctest::Approx(2.5));
}

TEST_CASE("eval cli: table, JSON, CSV and a readable plot of several results files") {
  const auto gt = ycbv_gt();
  std::vector<sand::FrameResult> good, poor;
  for (const auto& [im, list] : gt) {
    good.push_back({0, im, 1.0, {}});
    poor.push_back({0, im, 1.0, {}});
    for (const sand::GtPose& g : list) {
      good.back().objects.push_back(present(g.obj_id, perturbed(g.T_cam_obj, 2, {0, 1, 0}, {0.004f, 0, 0}), 0.9));
      poor.back().objects.push_back(present(g.obj_id, perturbed(g.T_cam_obj, 10, {1, 0, 0}, {0, 0.03f, 0}), 0.9));
    }
  }
  const fs::path dir = sand::test::temp_dir("evalcli");
  sand::write_bop_csv(dir / "good.csv", good);
  sand::write_bop_csv(dir / "poor.csv", poor);
  std::string out;
  const int rc = run_sand("eval --dataset " + ycbv() + " --results " + (dir / "good.csv").string() + " --results " +
                              (dir / "poor.csv").string() + " --label sand --label 'ICP baseline' --out-json " +
                              (dir / "e.json").string() + " --out-csv " + (dir / "e.csv").string() + " --plot " +
                              (dir / "curves.png").string() + " --instances",
                          out);
  INFO(out);
  REQUIRE(rc == 0);
  CHECK(out.find("== sand: ") != std::string::npos);
  CHECK(out.find("== side by side ==") != std::string::npos);
  CHECK(out.find("061_foam_brick") != std::string::npos);
  CHECK(out.find("ADD-S") != std::string::npos);

  const json j = sand::read_json_file(dir / "e.json");
  REQUIRE(j["evaluations"].size() == 2);
  CHECK(j["thresholds_mm"].size() == 101);
  CHECK(j["evaluations"][1]["label"] == "ICP baseline");
  CHECK(j["evaluations"][0]["overall"]["auc"].get<double>() > j["evaluations"][1]["overall"]["auc"].get<double>());
  CHECK(j["evaluations"][0]["overall"]["curve"].size() == 101);

  const std::string csv = read_file(dir / "e.csv");
  CHECK(csv.rfind("label,results,obj_id,name,metric,", 0) == 0);
  CHECK(std::count(csv.begin(), csv.end(), '\n') == 1 + 2 * 4);  // header, 3 objects + "all" per file
  CHECK(csv.find("ICP baseline,") != std::string::npos);

  const cv::Mat png = cv::imread((dir / "curves.png").string());
  REQUIRE_FALSE(png.empty());
  CHECK(png.cols == 800);
  CHECK(png.rows == 600);
  // Both curves are drawn in their own colours (the first two of the palette, BGR).
  const auto count = [&](cv::Vec3b c) {
    int n = 0;
    for (int y = 0; y < png.rows; ++y)
      for (int x = 0; x < png.cols; ++x) n += cv::norm(png.at<cv::Vec3b>(y, x), c, cv::NORM_L1) < 30;
    return n;
  };
  CHECK(count({180, 119, 31}) > 300);
  CHECK(count({14, 127, 255}) > 300);
}

TEST_CASE("eval cli: bad input names the file and the row") {
  const fs::path dir = sand::test::temp_dir("evalbad");
  const std::string header = "scene_id,im_id,obj_id,score,R,t,time\n";
  const std::string R = "1 0 0 0 1 0 0 0 1", t = "0 0 600";
  const auto run_with = [&](const std::string& text, const std::string& needle, const std::string& extra = "") {
    write_file(dir / "r.csv", text);
    expect_sand_error("eval --dataset " + ycbv() + " --results " + (dir / "r.csv").string() + extra, needle);
  };
  const std::string good = "0,1,8,0.9," + R + "," + t + ",1.0\n";
  SUBCASE("malformed rows: the line number") {
    run_with(header + good + "0,1,14,0.9," + R + "\n", "r.csv: line 3: expected 7 comma-separated fields");
    run_with(header + good + "0,1,14,high," + R + "," + t + ",1\n", "line 3: score: \"high\" is not a finite number");
    run_with(header + "0,1,14,0.9,1 0 0 0 1 0 0 0," + t + ",1\n", "line 2: R must be 9 space-separated numbers, got 8");
    run_with(header + "0,1,14,0.9,1 0 0 0 2 0 0 0 1," + t + ",1\n", "line 2: R is not a rotation");
    run_with(header + "0,x,14,0.9," + R + "," + t + ",1\n", "line 2: im_id \"x\" is not a non-negative integer");
    run_with(header + "0,1,14,0.9," + R + ",0 nan 600,1\n", "line 2: t: \"nan\" is not a finite number");
    run_with("scene,im,obj\n" + good, "line 1: expected the BOP header");
    run_with("", "empty file");
  }
  SUBCASE("unknown object, scene or frame: the row") {
    run_with(header + good + "0,1,99,0.9," + R + "," + t + ",1\n", "line 3: object 99 is not in");
    run_with(header + "3,1,8,0.9," + R + "," + t + ",1\n", "line 2: scene 3 is not in the dataset");
    run_with(header + "0,7,8,0.9," + R + "," + t + ",1\n", "line 2: frame 7 of scene 0 is not in");
  }
  SUBCASE("options and files") {
    run_with(header + good, "one --label per --results", " --label a --label b");
    expect_sand_error("eval --dataset " + ycbv() + " --results " + (dir / "none.csv").string(), "none.csv: cannot open file");
    expect_sand_error("eval --dataset " + ycbv() + " --results " + (dir / "r.txt").string(), "BOP CSV (.csv) or sand's results JSON");
    write_file(dir / "r.json", R"({"frames": [{"scene_id": 0, "im_id": 1, "time_s": 1.0, "objects": [)");
    expect_sand_error("eval --dataset " + ycbv() + " --results " + (dir / "r.json").string(), (dir / "r.json").string() + ": malformed JSON");
  }
  SUBCASE("a dataset missing files: the file") {
    write_file(dir / "r.csv", header + good);
    const std::string args = " --results " + (dir / "r.csv").string();
    const fs::path a = sand::test::dataset_copy("evalbad-gt");
    fs::remove(a / "test/000000/scene_gt.json");
    expect_sand_error("eval --dataset " + a.string() + args, "test/000000/scene_gt.json: no such file");
    const fs::path b = sand::test::dataset_copy("evalbad-model");
    fs::remove(b / "models_eval/obj_000008.xyz");
    fs::remove(b / "models/obj_000008.glb");
    expect_sand_error("eval --dataset " + b.string() + args, "no model for object 8");
    const fs::path c = sand::test::dataset_copy("evalbad-info");
    fs::remove(c / "models/models_info.json");
    expect_sand_error("eval --dataset " + c.string() + args, "models_info.json: no such file");
    const fs::path d = sand::test::dataset_copy("evalbad-gtinfo");
    json gi = sand::read_json_file(d / "test/000000/scene_gt_info.json");
    gi["1"].erase(0);
    write_file(d / "test/000000/scene_gt_info.json", gi.dump());
    expect_sand_error("eval --dataset " + d.string() + args, "scene_gt_info.json: frame 1 has 2 entries, scene_gt.json 3");
    fs::remove(d / "test/000000/scene_gt_info.json");
    expect_sand_error("eval --min-visib 0.5 --dataset " + d.string() + args, "scene_gt_info.json: no such file, and a minimum visible fraction needs it");
  }
}

TEST_CASE("eval_boxes: stage-1 presence, best-box IoU and recall at K on hand-made boxes") {
  using sand::Box;
  using sand::BoxMap;
  sand::BoxEvalOptions o;
  o.presence_threshold = 0.3;
  o.recall_k = 2;
  sand::BoxEvaluator ev(o);
  // Frame 1: object 1 present, best box half-overlapping (IoU 1/3), the second box exact: a TP
  // with IoU 1/3 and a recall hit at K = 2. Object 2 present, best box below the threshold but
  // exact: a FN that still counts for recall at K. Object 3 absent, claimed: a FP.
  const BoxMap gt1{{1, {Box{0, 0, 10, 10, 1}}}, {2, {Box{20, 20, 30, 40, 1}}}};
  const BoxMap pr1{{1, {Box{5, 0, 15, 10, 0.9}, Box{0, 0, 10, 10, 0.8}}},
                   {2, {Box{20, 20, 30, 40, 0.2}}},
                   {3, {Box{0, 0, 5, 5, 0.5}}}};
  ev.add(gt1, pr1);
  // Frame 2: object 1 present, the exact box only third best: no recall hit at K = 2; best box
  // disjoint: a TP (the detector alone says "here") with IoU 0.
  const BoxMap gt2{{1, {Box{0, 0, 10, 10, 1}}}};
  const BoxMap pr2{{1, {Box{50, 50, 60, 60, 0.9}, Box{40, 40, 50, 50, 0.8}, Box{0, 0, 10, 10, 0.7}}}};
  ev.add(gt2, pr2);
  REQUIRE(ev.frames() == 2u);
  const auto& o1 = ev.objects().at(1);
  CHECK(o1.tp == 2u);
  CHECK(o1.fp == 0u);
  CHECK(o1.instances == 2u);
  CHECK(o1.recall_hits == 1u);
  CHECK(*o1.mean_iou() == doctest::Approx((1.0 / 3.0 + 0.0) / 2));
  const auto& o2 = ev.objects().at(2);
  CHECK(o2.fn == 1u);
  CHECK(o2.tp == 0u);
  CHECK(o2.recall_hits == 1u);
  CHECK(!o2.mean_iou());
  const auto& o3 = ev.objects().at(3);
  CHECK(o3.fp == 1u);
  CHECK(o3.instances == 0u);
  CHECK(!o3.recall_at_k());
  const auto all = ev.overall();
  CHECK(*all.precision() == doctest::Approx(2.0 / 3.0));
  CHECK(*all.recall() == doctest::Approx(2.0 / 3.0));
  CHECK(*all.recall_at_k() == doctest::Approx(2.0 / 3.0));
}

// Bug fixed: the legend always sat bottom right, over the curves of poor results (low everywhere;
// the 30-scene benchmark's curves ran under it from 3 to 10 cm).
TEST_CASE("eval plot: the legend goes where the curves are not") {
  std::vector<double> t;
  for (int i = 0; i <= 100; ++i) t.push_back(0.001 * i);
  sand::app::PlotCurve low{"stages 1+2 + verification, a long label", "AUC 0.127, <2cm 0.09, n=166", {}};
  sand::app::PlotCurve steep{"gt boxes", "AUC 0.9", {}};
  for (int i = 0; i <= 100; ++i) {
    low.accuracy.push_back(0.04 + 0.0003 * i);  // 0.04 .. 0.07: under a one-line legend
    steep.accuracy.push_back(std::min(1.0, i / 10.0));  // 1 from 1 cm on
  }
  const cv::Size size(800, 600);
  const cv::Rect a = sand::app::plot_legend_box(t, std::span(&low, 1), size);
  CHECK(a.y + a.height < size.height / 2);  // poor results: the top is free
  const cv::Rect b = sand::app::plot_legend_box(t, std::span(&steep, 1), size);
  CHECK(b.y > size.height / 2);  // good results: bottom right, as before
  CHECK(b.x > size.width / 2);
  const std::vector<sand::app::PlotCurve> both{low, steep};
  const cv::Rect c = sand::app::plot_legend_box(t, both, size);
  CHECK(c.x + c.width <= size.width);
  CHECK(c.y >= 0);
  const cv::Mat img = sand::app::plot_accuracy_curves(t, both, "test", "accuracy");
  CHECK(img.size() == size);
  CHECK_THROWS_AS(sand::app::plot_legend_box(std::vector<double>{0.01}, std::span(&low, 1), size), sand::Error);
}
