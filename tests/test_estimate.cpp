// `sand estimate` and its pieces: box lists (ground truth, jitter, distractors, JSON files), the
// results writers (BOP CSV, JSON), the ADD / ADD-S metrics, and bad input on the command line.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <regex>
#include <set>
#include <sstream>
#include <tuple>

#include <glm/gtc/matrix_transform.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "sand/core/json_file.hpp"
#include "sand/engine/error.hpp"
#include "sand/estimate_config.hpp"
#include "sand/eval/pose_error.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/model_points.hpp"
#include "sand/io/results.hpp"
#include "sand/stage2/filter.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using sand::test::dataset_copy;
using sand::test::expect_sand_error;
using sand::test::read_file;
using sand::test::run_sand;
using sand::test::write_file;
using sand::test::ycbv;

using sand::test::error_of;

namespace {


bool same(const sand::BoxMap& a, const sand::BoxMap& b) {
  if (a.size() != b.size()) return false;
  for (const auto& [id, list] : a) {
    if (!b.count(id) || b.at(id).size() != list.size()) return false;
    for (size_t i = 0; i < list.size(); ++i)
      if (!sand::test::same_box(list[i], b.at(id)[i])) return false;
  }
  return true;
}

sand::BoxMap some_boxes() {
  return {{8, {{100, 120, 200, 260, 1.0}}}, {14, {{300, 50, 420, 200, 0.9}, {10, 10, 60, 70, 0.25}}}};
}

// Camera JSON of the bundled frame for the explicit-file mode.
fs::path camera_file(const fs::path& dir, int width = 640, int height = 480) {
  const fs::path p = dir / "camera.json";
  write_file(p, R"({"cam_K": [1066.778, 0.0, 312.9869, 0.0, 1067.487, 241.3109, 0.0, 0.0, 1.0], "depth_scale": 0.1, "width": )" +
                    std::to_string(width) + R"(, "height": )" + std::to_string(height) + "}");
  return p;
}

std::string frame_dir() { return ycbv() + "/test/000000"; }

}  // namespace

TEST_CASE("boxes: ground truth from scene_gt_info bbox_visib, else from mask_visib") {
  const sand::BopDataset ds(ycbv());
  const sand::Frame f = ds.load_frame(0, 1);
  const auto info = sand::read_gt_info_boxes(ds.scene_dir(0) / "scene_gt_info.json", 1);
  REQUIRE(info);
  const sand::BoxMap from_info = sand::gt_boxes(f, info);
  REQUIRE(from_info.size() == f.gt.size());
  const sand::Box& b0 = from_info.at(f.gt[0].obj_id).at(0);
  CHECK(b0.xmin == 186);  // bbox_visib [186, 132, 139, 191]
  CHECK(b0.ymin == 132);
  CHECK(b0.xmax == 186 + 139);
  CHECK(b0.ymax == 132 + 191);
  CHECK(b0.c == 1.0);
  const sand::BoxMap from_masks = sand::gt_boxes(f, std::nullopt);
  for (const auto& [id, list] : from_info) {
    REQUIRE(from_masks.at(id).size() == 1);
    CHECK(std::abs(from_masks.at(id)[0].xmin - list[0].xmin) <= 2);
    CHECK(std::abs(from_masks.at(id)[0].ymax - list[0].ymax) <= 2);
  }
  CHECK_FALSE(sand::read_gt_info_boxes(ds.scene_dir(0) / "no_such_file.json", 1));
  CHECK(error_of([&] { sand::read_gt_info_boxes(ds.scene_dir(0) / "scene_gt_info.json", 77); }).find("77") != std::string::npos);
}

TEST_CASE("boxes: jitter and distractors are deterministic by seed") {
  sand::BoxNoise n;
  n.jitter = 0.1;
  n.distractors = 5;
  n.seed = 7;
  const auto a = sand::perturb_boxes(some_boxes(), n, 640, 480), b = sand::perturb_boxes(some_boxes(), n, 640, 480);
  CHECK(same(a, b));
  n.seed = 8;
  CHECK_FALSE(same(a, sand::perturb_boxes(some_boxes(), n, 640, 480)));
  SUBCASE("counts, ranges, and the object's own box keeps its confidence") {
    CHECK(a.at(8).size() == 1 + 5);
    CHECK(a.at(14).size() == 2 + 5);
    CHECK(a.at(8)[0].c == 1.0);
    for (const auto& [id, list] : a)
      for (const sand::Box& box : list) {
        CHECK(box.xmin >= 0);
        CHECK(box.ymin >= 0);
        CHECK(box.xmax <= 640);
        CHECK(box.ymax <= 480);
        CHECK(box.xmax - box.xmin >= 2);
      }
    for (size_t i = 1; i < a.at(8).size(); ++i) {
      CHECK(a.at(8)[i].c >= 0.1);
      CHECK(a.at(8)[i].c <= 0.5);
    }
  }
  SUBCASE("an object's boxes do not depend on the other objects") {
    sand::BoxMap only14{{14, some_boxes().at(14)}};
    n.seed = 7;
    CHECK(same(sand::perturb_boxes(only14, n, 640, 480), sand::BoxMap{{14, a.at(14)}}));
  }
  SUBCASE("no noise: unchanged") { CHECK(same(sand::perturb_boxes(some_boxes(), sand::BoxNoise{}, 640, 480), some_boxes())); }
  SUBCASE("negative jitter is an error") {
    n.jitter = -1;
    CHECK(error_of([&] { sand::perturb_boxes(some_boxes(), n, 640, 480); }).find("jitter") != std::string::npos);
  }
}

TEST_CASE("boxes: clipping to the image drops boxes entirely outside") {
  const auto out = sand::clip_boxes({{-50, -20, 100, 90, 0.5}, {700, 10, 800, 50, 1.0}, {600, 400, 700, 500, 1.0}}, 640, 480);
  REQUIRE(out.size() == 2);
  CHECK(sand::test::same_box(out[0], sand::Box{0, 0, 100, 90, 0.5}));
  CHECK(sand::test::same_box(out[1], sand::Box{600, 400, 640, 480, 1.0}));
}

TEST_CASE("boxes: the area two boxes share") {
  const sand::Box region{100, 100, 200, 200, 1.0};
  CHECK(sand::box_intersection({120, 120, 180, 180, 1.0}, region) == doctest::Approx(3600));
  CHECK(sand::box_intersection({150, 100, 250, 200, 1.0}, region) == doctest::Approx(5000));
  CHECK(sand::box_intersection({200, 100, 300, 200, 1.0}, region) == 0.0);  // touching is not sharing
  CHECK(sand::box_intersection({150, 150, 150, 160, 1.0}, region) == 0.0);  // no area
}

TEST_CASE("boxes: JSON file round trip and validation naming the file and the entry") {
  const fs::path dir = sand::test::temp_dir("boxes");
  const fs::path file = dir / "boxes.json";
  sand::write_boxes_json(file, some_boxes());
  CHECK(same(sand::read_boxes_json(file, {8, 14}), some_boxes()));
  const auto bad = [&](const std::string& text, const std::string& needle) {
    write_file(file, text);
    const std::string msg = error_of([&] { sand::read_boxes_json(file, {8, 14}); });
    INFO(text, " -> ", msg);
    CHECK(msg.find(file.string()) != std::string::npos);
    CHECK(msg.find(needle) != std::string::npos);
  };
  bad("{\"8\": [{\"xmin\": 1, \"ymin\": 2", "malformed JSON");
  bad("[1, 2]", "must be an object");
  bad(R"({"eight": []})", "\"eight\"");
  bad(R"({"99": [{"xmin": 1, "ymin": 2, "xmax": 3, "ymax": 4}]})", "object 99 has no model");
  bad(R"({"8": {"xmin": 1}})", "list of boxes");
  bad(R"({"8": [{"xmin": 1, "ymin": 2, "xmax": 3, "ymax": 4}, {"xmin": "1", "ymin": 2, "xmax": 3, "ymax": 4}]})", "object 8 box 1 \"xmin\"");
  bad(R"({"8": [{"xmin": 5, "ymin": 2, "xmax": 3, "ymax": 4}]})", "xmin < xmax");
  bad(R"({"8": [{"xmin": 1, "ymin": 2, "xmax": 3, "ymax": 4, "c": 1.5}]})", "[0, 1]");
  bad(R"({"8": [{"xmin": 1, "ymin": 2, "xmax": 3}]})", "no \"ymax\"");
  write_file(file, R"({"8": [{"xmin": 1, "ymin": 2, "xmax": 3, "ymax": 4}], "14": []})");
  const auto ok = sand::read_boxes_json(file, {8, 14});
  CHECK(ok.at(8)[0].c == 1.0);  // c defaults to 1
  CHECK(ok.at(14).empty());
}

namespace {
sand::FrameResult sample_result() {
  sand::FrameResult f;
  f.scene_id = 3;
  f.im_id = 42;
  f.time_s = 1.25;
  sand::ObjectResult present;
  present.name = "009_gelatin_box";
  present.estimate.obj_id = 8;
  // R = rotation by 90 degrees about z: row-major (0 -1 0; 1 0 0; 0 0 1).
  present.estimate.T_cam_obj = glm::rotate(glm::mat4(1.0f), glm::radians(90.0f), glm::vec3(0, 0, 1));
  present.estimate.T_cam_obj[3] = glm::vec4(0.1f, -0.2f, 0.5f, 1.0f);
  present.estimate.best_weight = 1.75;
  present.estimate.mean_weight = 1.5;
  present.estimate.iterations = 37;
  present.estimate.converged = true;
  present.estimate.present = true;
  present.estimate.refined_box = {10, 20, 110, 220, 1.75};
  present.estimate.box_index = 3;
  present.estimate.box = {12, 18, 100, 230, 0.8};
  present.error_m = 0.0123;
  present.metric = "ADD";
  sand::ObjectResult absent;
  absent.estimate.obj_id = 14;
  absent.estimate.reason = "best weight 0.2 < presence threshold 0.6";
  f.objects = {present, absent};
  return f;
}
}  // namespace

TEST_CASE("results: BOP CSV has a header, R row-major, t in mm, and omits absent objects") {
  const sand::FrameResult f = sample_result();
  const std::string csv = sand::bop_csv(std::span(&f, 1));
  std::istringstream in(csv);
  std::string header, row, extra;
  std::getline(in, header);
  std::getline(in, row);
  CHECK(header == "scene_id,im_id,obj_id,score,R,t,time");
  CHECK_FALSE(std::getline(in, extra));  // the absent object has no row
  std::vector<std::string> cols;
  std::stringstream rs(row);
  for (std::string c; std::getline(rs, c, ',');) cols.push_back(c);
  REQUIRE(cols.size() == 7);
  CHECK(cols[0] == "3");
  CHECK(cols[1] == "42");
  CHECK(cols[2] == "8");
  CHECK(std::stod(cols[3]) == doctest::Approx(1.75));
  std::istringstream R(cols[4]), t(cols[5]);
  const double R_expected[9] = {0, -1, 0, 1, 0, 0, 0, 0, 1};
  for (double r : R_expected) {
    double v = 99;
    R >> v;
    CHECK(v == doctest::Approx(r).epsilon(1e-6));
  }
  for (double mm : {100.0, -200.0, 500.0}) {
    double v = 0;
    t >> v;
    CHECK(v == doctest::Approx(mm).epsilon(1e-4));
  }
  CHECK(std::stod(cols[6]) == doctest::Approx(1.25));
}

TEST_CASE("results: JSON round trip") {
  const fs::path file = sand::test::temp_dir("results") / "r.json";
  const sand::FrameResult f = sample_result();
  sand::FilterParams params;
  params.sharpness_ramp = 17;  // every parameter the run used is recorded (the tempering ones were missing)
  params.sharpness_start = 2;
  sand::write_results_json(file, std::span(&f, 1), sand::filter_json(params));
  CHECK(read_file(file).find("\"t_mm\"") != std::string::npos);
  const nlohmann::json pj = sand::read_json_file(file)["params"];
  CHECK(pj["sharpness_ramp"] == 17);
  CHECK(pj["sharpness_start"] == 2);
  CHECK(pj["sharpness"] == params.sharpness);
  CHECK(pj["init_depth_quantile_min"] == params.init_depth_quantile_min);
  const auto back = sand::read_results_json(file);
  REQUIRE(back.size() == 1);
  CHECK(back[0].scene_id == 3);
  CHECK(back[0].im_id == 42);
  CHECK(back[0].time_s == 1.25);
  REQUIRE(back[0].objects.size() == 2);
  const auto& a = back[0].objects[0];
  const auto& b = f.objects[0];
  CHECK(a.name == b.name);
  CHECK(a.estimate.present);
  CHECK(a.estimate.converged);
  CHECK(a.estimate.iterations == 37);
  CHECK(a.estimate.best_weight == 1.75);
  CHECK(sand::test::same_box(a.estimate.refined_box, b.estimate.refined_box));
  CHECK(sand::test::same_box(a.estimate.box, b.estimate.box));  // the box the estimate's particle carries
  CHECK(a.estimate.box_index == 3);
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r) CHECK(a.estimate.T_cam_obj[c][r] == doctest::Approx(b.estimate.T_cam_obj[c][r]).epsilon(1e-6));
  REQUIRE(a.error_m);
  CHECK(*a.error_m == doctest::Approx(0.0123));
  CHECK(a.metric == "ADD");
  CHECK_FALSE(back[0].objects[1].estimate.present);
  CHECK(back[0].objects[1].estimate.reason == f.objects[1].estimate.reason);
  CHECK_FALSE(back[0].objects[1].error_m);
  write_file(file, R"({"frames": [{"scene_id": 0, "im_id": 1, "time_s": 0, "objects": [{"obj_id": 5}]}]})");
  CHECK(error_of([&] { sand::read_results_json(file); }).find("frame 0 object 0 has no \"name\"") != std::string::npos);
}

TEST_CASE("results: a results JSON with broken syntax or numbers no field can hold names the file and the entry") {
  const fs::path file = sand::test::temp_dir("resultsbad") / "r.json";
  const sand::FrameResult f = sample_result();
  sand::write_results_json(file, std::span(&f, 1));
  const std::string good = read_file(file);
  const auto bad = [&](const std::string& text, const std::string& needle) {
    write_file(file, text);
    const std::string msg = error_of([&] { (void)sand::read_results_json(file); });
    INFO(text.substr(0, 80), " -> ", msg);
    CHECK(msg.find(file.string()) != std::string::npos);
    CHECK(msg.find(needle) != std::string::npos);
  };
  bad(good.substr(0, good.size() / 2), "malformed JSON");
  bad("", "malformed JSON");
  bad(R"({"frames": {"scene_id": 0}})", "\"frames\" must be a list");
  // Each replaces one value of the good file's first object: the entry is named, nothing is cast blindly.
  const auto with = [&](const std::string& from, const std::string& to) {
    const size_t at = good.find(from);
    REQUIRE(at != std::string::npos);
    return good.substr(0, at) + to + good.substr(at + from.size());
  };
  bad(with("\"obj_id\": 8", "\"obj_id\": 1e20"), "frame 0 object 0 \"obj_id\" must be a whole number");
  bad(with("\"obj_id\": 8", "\"obj_id\": 8.5"), "frame 0 object 0 \"obj_id\" must be a whole number");
  bad(with("\"iterations\": 37", "\"iterations\": -1"), "frame 0 object 0 \"iterations\" must be a whole number");
  bad(with("\"scene_id\": 3", "\"scene_id\": 1e40"), "frame 0 \"scene_id\" must be a whole number");
  bad(with("\"box_index\": 3", "\"box_index\": 5e9"), "frame 0 object 0 \"box_index\" must be a whole number");
  bad(with("\"time_s\": 1.25", "\"time_s\": 1e999"), "malformed JSON ([json.exception.out_of_range.406] number overflow");
  bad(with("\"time_s\": 1.25", "\"time_s\": null"), "frame 0 \"time_s\" must be a finite number, got null");
  bad(with("\"t_m\": [", "\"t_m\": [1e300, 0, 0], \"t_old\": ["), "frame 0 object 0 \"t_m\" must hold 3 finite numbers");
}

TEST_CASE("metrics: ADD and ADD-S on the real models_eval points") {
  const sand::BopDataset ds(ycbv());
  const auto points = sand::model_points(ds, 8);
  CHECK(points.size() == 2621);
  const glm::mat4 T = glm::translate(glm::rotate(glm::mat4(1.0f), 0.7f, glm::vec3(0.3f, 1, 0.2f)), glm::vec3(0.05f, -0.02f, 0.8f));
  SUBCASE("identical poses: 0") {
    CHECK(sand::add_error(points, T, T) == 0.0);
    CHECK(sand::adds_error(points, T, T) == 0.0);
  }
  SUBCASE("a pure translation: its length") {
    glm::mat4 moved = T;
    moved[3] += glm::vec4(0.003f, -0.004f, 0.0f, 0.0f);
    CHECK(sand::add_error(points, moved, T) == doctest::Approx(0.005).epsilon(1e-4));
  }
  SUBCASE("ADD-S <= ADD") {
    for (float angle : {0.05f, 0.5f, 2.0f}) {
      const glm::mat4 est = glm::rotate(T, angle, glm::vec3(1, 0, 0));
      const double add = sand::add_error(points, est, T), adds = sand::adds_error(points, est, T);
      CHECK(add > 0);
      CHECK(adds <= add);
    }
  }
  SUBCASE("ADD-S forgives a symmetry of the points, ADD does not") {
    std::vector<glm::vec3> ring;
    for (int i = 0; i < 36; ++i) {
      const float a = glm::radians(10.0f * static_cast<float>(i));
      ring.emplace_back(0.05f * std::cos(a), 0.05f * std::sin(a), 0.0f);
    }
    const glm::mat4 turned = glm::rotate(T, glm::radians(30.0f), glm::vec3(0, 0, 1));  // 3 steps of the ring
    CHECK(sand::adds_error(ring, turned, T) < 1e-5);
    CHECK(sand::add_error(ring, turned, T) > 0.02);
  }
}

TEST_CASE("metrics: model points from .xyz and PLY, with errors naming the file and line") {
  CHECK(sand::load_model_points(sand::test::assets() / "lmo-models/models_eval/obj_000001.ply").size() > 1000);
  const fs::path xyz = sand::test::temp_dir("xyz") / "obj.xyz";
  write_file(xyz, "0.1 0.2 0.3\n\n0.4 0.5 0.6 1 0 0\n");
  const auto pts = sand::load_model_points(xyz);
  REQUIRE(pts.size() == 2);
  CHECK(pts[1].z == doctest::Approx(0.6));
  write_file(xyz, "0.1 0.2 0.3\n0.4 nope 0.6\n");
  const std::string msg = error_of([&] { sand::load_model_points(xyz); });
  CHECK(msg.find(xyz.string()) != std::string::npos);
  CHECK(msg.find("line 2") != std::string::npos);
  CHECK_THROWS_AS(sand::adds_error({}, glm::mat4(1.0f), glm::mat4(1.0f)), sand::Error);
}

TEST_CASE("estimate cli: bad input gives one clear error and exit code 2") {
  const std::string base = "estimate --quiet --dataset " + ycbv() + " --scene 0 --frame 1 ";
  const fs::path dir = sand::test::temp_dir("estbad");
  SUBCASE("zero particles") { expect_sand_error(base + "--particles 0", "filter.particles must be at least 1, got 0"); }
  SUBCASE("an object id without a model") { expect_sand_error(base + "--objects 8,99", "object 99 has no model"); }
  SUBCASE("a malformed --objects list") { expect_sand_error(base + "--objects 8,x", "\"x\" is not an object id"); }
  SUBCASE("malformed boxes JSON") {
    write_file(dir / "b.json", "{\"8\": [");
    expect_sand_error(base + "--boxes " + (dir / "b.json").string(), (dir / "b.json").string() + ": malformed JSON");
  }
  SUBCASE("a boxes entry that is not a box") {
    write_file(dir / "b.json", R"({"8": [{"xmin": 10, "ymin": 10, "xmax": 5, "ymax": 50}]})");
    expect_sand_error(base + "--boxes " + (dir / "b.json").string(), "object 8 box 0 needs xmin < xmax");
  }
  SUBCASE("boxes of an object without a model") {
    write_file(dir / "b.json", R"({"77": [{"xmin": 10, "ymin": 10, "xmax": 50, "ymax": 50}]})");
    expect_sand_error(base + "--boxes " + (dir / "b.json").string(), "object 77 has no model");
  }
  SUBCASE("--boxes gt without ground truth") {
    expect_sand_error("estimate --depth " + frame_dir() + "/depth/000001.png --camera " + camera_file(dir).string() +
                     " --models " + ycbv() + "/models --boxes gt",
                 "--boxes gt needs --dataset");
  }
  SUBCASE("--boxes detector (the default) without a colour image") {
    expect_sand_error("estimate --depth " + frame_dir() + "/depth/000001.png --camera " + camera_file(dir).string() +
                     " --models " + ycbv() + "/models",
                 "--boxes detector needs the colour image");
  }
  SUBCASE("--boxes detector with a missing model file") {
    expect_sand_error(base + "--detector " + (dir / "none.onnx").string(), "none.onnx: no such detector model");
  }
  SUBCASE("a depth image of the wrong size for the camera") {
    write_file(dir / "b.json", R"({"8": [{"xmin": 10, "ymin": 10, "xmax": 50, "ymax": 50}]})");
    expect_sand_error("estimate --depth " + frame_dir() + "/depth/000001.png --camera " + camera_file(dir, 320, 240).string() +
                     " --models " + ycbv() + "/models --boxes " + (dir / "b.json").string(),
                 "depth is 640x480, the camera");
  }
  SUBCASE("a depth PNG of the wrong size in a dataset") {
    const fs::path ds = dataset_copy("estsmall");
    const fs::path png = ds / "test/000000/depth/000001.png";
    cv::Mat d = cv::imread(png.string(), cv::IMREAD_ANYDEPTH), small;
    cv::resize(d, small, {320, 240}, 0, 0, cv::INTER_NEAREST);
    cv::imwrite(png.string(), small);
    expect_sand_error("estimate --quiet --dataset " + ds.string() + " --scene 0 --frame 1 --boxes gt", "depth is 320x240");
  }
  SUBCASE("NaN depth (a float TIFF)") {
    cv::Mat d(480, 640, CV_32F, cv::Scalar(0.8f));
    d.at<float>(100, 200) = std::nanf("");
    const fs::path tif = dir / "depth.tiff";
    REQUIRE(cv::imwrite(tif.string(), d));
    write_file(dir / "b.json", R"({"8": [{"xmin": 10, "ymin": 10, "xmax": 50, "ymax": 50}]})");
    expect_sand_error("estimate --depth " + tif.string() + " --camera " + camera_file(dir).string() + " --models " + ycbv() +
                     "/models --boxes " + (dir / "b.json").string(),
                 "depth at pixel (200, 100) is");
  }
}

TEST_CASE("estimate cli: malformed --camera JSON and fx <= 0 are one clear error naming the file") {
  const fs::path dir = sand::test::temp_dir("estcam");
  write_file(dir / "b.json", R"({"8": [{"xmin": 10, "ymin": 10, "xmax": 50, "ymax": 50}]})");
  const std::string tail = " --models " + ycbv() + "/models --boxes " + (dir / "b.json").string();
  const std::string depth = "estimate --quiet --depth " + frame_dir() + "/depth/000001.png --camera ";
  write_file(dir / "syntax.json", R"({"cam_K": [1066.778, 0.0, 312.9869, 0.0,)");
  expect_sand_error(depth + (dir / "syntax.json").string() + tail, (dir / "syntax.json").string() + ": malformed JSON");
  write_file(dir / "fx.json", R"({"cam_K": [-1066.778, 0, 312.9, 0, 1067.4, 241.3, 0, 0, 1], "width": 640, "height": 480})");
  expect_sand_error(depth + (dir / "fx.json").string() + tail, (dir / "fx.json").string() + ": \"cam_K\" is not [fx, 0, cx, 0, fy, cy, 0, 0, 1] with fx, fy > 0");
}

TEST_CASE("estimate cli: a missing mask_visib (no scene_gt_info) makes that object absent: no box") {
  const fs::path ds = dataset_copy("estnomask");
  fs::remove(ds / "test/000000/scene_gt_info.json");
  fs::remove(ds / "test/000000/mask_visib/000001_000001.png");  // gt entry 1 of frame 1: object 14
  const fs::path json = sand::test::temp_dir("estnomask-out") / "r.json";
  std::string out;
  const int rc = run_sand("estimate --quiet --dataset " + ds.string() + " --scene 0 --frame 1 --boxes gt --objects 14 --out-json " +
                              json.string(), out);
  INFO(out);
  REQUIRE(rc == 0);
  const auto back = sand::read_results_json(json);
  REQUIRE(back.size() == 1);
  REQUIRE(back[0].objects.size() == 1);
  CHECK(back[0].objects[0].estimate.obj_id == 14);
  CHECK_FALSE(back[0].objects[0].estimate.present);
  CHECK(back[0].objects[0].estimate.reason == "no box for this object");
}

TEST_CASE("estimate cli: a box entirely outside the image makes the object absent with the reason") {
  const fs::path dir = sand::test::temp_dir("estout");
  write_file(dir / "b.json", R"({"8": [{"xmin": 700, "ymin": 10, "xmax": 800, "ymax": 80, "c": 0.9}]})");
  std::string out;
  const int rc = run_sand("estimate --quiet --dataset " + ycbv() + " --boxes " + (dir / "b.json").string() +
                              " --out-csv " + (dir / "r.csv").string() + " --out-json " + (dir / "r.json").string(), out);
  INFO(out);
  CHECK(rc == 0);
  CHECK(out.find("every box lies outside the image") != std::string::npos);
  CHECK(read_file(dir / "r.csv") == "scene_id,im_id,obj_id,score,R,t,time\n");
  const auto back = sand::read_results_json(dir / "r.json");
  REQUIRE(back.size() == 1);
  REQUIRE(back[0].objects.size() == 1);
  CHECK_FALSE(back[0].objects[0].estimate.present);
}

TEST_CASE("estimate cli: the sand weight finds the foam brick whose most confident box lies on the desk") {
  // The foam brick (red) of real frame 1 with two boxes: one on the grey desk left of the gelatin
  // box with c = 1 and its ground-truth box with c = 0. The paper's weight puts the brick on the
  // desk (the case the retries after a colour verification were built to repair, before they were
  // retired); the sand weight's colour and free-space terms must prefer the true box by themselves.
  const fs::path dir = sand::test::temp_dir("desk_box");
  write_file(dir / "b.json", R"({"21": [{"xmin": 30, "ymin": 160, "xmax": 170, "ymax": 300, "c": 1.0},)"
                             R"( {"xmin": 379, "ymin": 216, "xmax": 540, "ymax": 404, "c": 0.0}]})");
  const std::string run = "estimate --quiet --dataset " + ycbv() + " --frame 1 --boxes " + (dir / "b.json").string() +
                          " --presence 0 --out-json ";
  std::string out;
  REQUIRE(run_sand(run + (dir / "paper.json").string() + " --weight paper --search paper --particles 200" +
                       sand::test::filter_config("\"max_iterations\": 60, \"tile_size\": 32"), out) == 0);
  INFO(out);
  const nlohmann::json paper = sand::read_json_file(dir / "paper.json")["frames"][0]["objects"][0];
  CHECK(paper["error_mm"].get<double>() > 100);  // on the desk
  CHECK(paper["box_index"] == 0);
  REQUIRE(run_sand(run + (dir / "sand.json").string(), out) == 0);  // the defaults
  INFO(out);
  const nlohmann::json sand_est = sand::read_json_file(dir / "sand.json")["frames"][0]["objects"][0];
  CHECK(sand_est["error_mm"].get<double>() < 10);  // ADD-S (the brick is symmetric)
  CHECK(sand_est["box_index"] == 1);
}

TEST_CASE("estimate cli: --help lists at most 30 options, with the defaults and units") {
  std::string out;
  REQUIRE(run_sand("estimate --help", out) == 0);
  CHECK(out.find("625") != std::string::npos);  // the paper's particles
  CHECK(out.find("256") != std::string::npos);  // ours
  CHECK(out.find("metres") != std::string::npos);
  CHECK(out.find("--config") != std::string::npos);
  CHECK(out.find("--print-config") != std::string::npos);
  // Issue 21: every other parameter lives in --config. An option line starts with "  -".
  std::istringstream lines(out);
  int options = 0;
  for (std::string line; std::getline(lines, line);) options += line.rfind("  -", 0) == 0;
  CHECK(options <= 30);
  CHECK(options >= 20);  // the count itself works
}

TEST_CASE("estimate library: NaN or zero depth makes the objects absent with a reason, never a crash") {
  const sand::BopDataset ds(ycbv());
  sand::Frame f = ds.load_frame(0, 1);
  const sand::BoxMap boxes = sand::gt_boxes(f, sand::read_gt_info_boxes(ds.scene_dir(0) / "scene_gt_info.json", 1));
  std::vector<sand::Mesh> meshes;
  std::vector<sand::ObjectQuery> queries;
  for (const auto& [id, list] : boxes) {
    queries.push_back({id, static_cast<uint32_t>(meshes.size()), list});
    meshes.push_back(sand::load_mesh(ds.model_path(id)));
  }
  sand::FilterParams params;
  params.particles = 8;
  params.max_iterations = 2;
  params.tile_size = 16;
  sand::ParticleFilter filter(sand::test::gpu(), meshes, params);
  for (const float bad : {std::nanf(""), 0.0f, -1.0f}) {
    CAPTURE(bad);
    std::fill(f.depth.depth.begin(), f.depth.depth.end(), bad);
    const auto est = filter.estimate(sand::Observation{&f.depth, f.K}, queries);
    REQUIRE(est.size() == queries.size());
    for (const auto& e : est) {
      CHECK_FALSE(e.present);
      CHECK(e.iterations == 0);
      CHECK(e.reason.find("no valid depth") != std::string::npos);
    }
  }
}

TEST_CASE("estimate cli: all-zero depth is not an error: every object is absent with the reason") {
  const fs::path ds = dataset_copy("estzero");
  const fs::path png = ds / "test/000000/depth/000001.png";
  cv::Mat d = cv::imread(png.string(), cv::IMREAD_ANYDEPTH);
  d.setTo(0);
  cv::imwrite(png.string(), d);
  std::string out;
  const int rc = run_sand("estimate --quiet --dataset " + ds.string() + " --boxes gt --particles 8" +
                              sand::test::filter_config("\"max_iterations\": 2, \"tile_size\": 16"), out);
  INFO(out);
  CHECK(rc == 0);
  size_t rows = 0;
  for (size_t at = out.find("no valid depth"); at != std::string::npos; at = out.find("no valid depth", at + 1)) ++rows;
  CHECK(rows == 3);
}

namespace {
// The CSV rows without the frame ids and the time: obj_id, score, R, t.
std::vector<std::string> pose_columns(const std::string& csv) {
  std::vector<std::string> rows;
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::vector<std::string> cols;
    std::stringstream rs(line);
    for (std::string c; std::getline(rs, c, ',');) cols.push_back(c);
    REQUIRE(cols.size() == 7);
    rows.push_back(cols[2] + "," + cols[3] + "," + cols[4] + "," + cols[5]);
  }
  return rows;
}
}  // namespace

TEST_CASE("estimate cli: a small run writes CSV, JSON and overlay, and the explicit-file mode agrees") {
  const fs::path dir = sand::test::temp_dir("estrun");
  const std::string small = " --particles 16 --seed 5 --presence 0" + sand::test::filter_config("\"max_iterations\": 3, \"tile_size\": 32");
  std::string out;
  const int rc = run_sand("estimate --dataset " + ycbv() + " --scene 0 --frame 1 --boxes gt" + small + " --out-csv " +
                              (dir / "a.csv").string() + " --out-json " + (dir / "a.json").string() + " --overlay " +
                              (dir / "o.png").string(), out);
  INFO(out);
  REQUIRE(rc == 0);
  CHECK(out.find("iteration    3/3") != std::string::npos);  // the progress line
  for (const char* name : {"009_gelatin_box", "025_mug", "061_foam_brick", "ADD-S", "stage 2:"})
    CHECK(out.find(name) != std::string::npos);
  const cv::Mat overlay = cv::imread((dir / "o.png").string());
  CHECK(overlay.cols == 640);
  CHECK(overlay.rows == 480);
  const auto rows = pose_columns(read_file(dir / "a.csv"));
  const auto json = sand::read_results_json(dir / "a.json");
  REQUIRE(json.size() == 1);
  CHECK(json[0].im_id == 1);
  CHECK(json[0].objects.size() == 3);
  // --presence 0: every object is present, and the CSV has a row for each.
  for (const auto& o : json[0].objects) {
    CHECK(o.error_m);
    CHECK(o.estimate.present);
  }
  CHECK(rows.size() == 3);

  // The same frame and boxes (the ground truth's, written as a boxes file) through explicit files
  // give the same poses (same seed, same device).
  const sand::BopDataset ds(ycbv());
  sand::write_boxes_json(dir / "boxes.json", sand::gt_boxes(ds.load_frame(0, 1), sand::read_gt_info_boxes(ds.scene_dir(0) / "scene_gt_info.json", 1)));
  std::string out2;
  const int rc2 = run_sand("estimate --quiet --rgb " + frame_dir() + "/rgb/000001.png --depth " + frame_dir() +
                               "/depth/000001.png --camera " + camera_file(dir).string() + " --models " + ycbv() +
                               "/models --boxes " + (dir / "boxes.json").string() + small + " --out-csv " +
                               (dir / "b.csv").string(), out2);
  INFO(out2);
  REQUIRE(rc2 == 0);
  CHECK(pose_columns(read_file(dir / "b.csv")) == rows);
}

TEST_CASE("estimate cli: --score-gt scores the ground-truth pose with the filter's own weight") {
  // With 8 particles, 2 iterations and 64 proposals the estimate is poor; the ground-truth pose of
  // every object must still explain most of its box and its rendering. The paper's weight:
  // W = N_in_box/N_b + N_in/N_r + gamma c <= 2.1 with c = 1 (ground-truth boxes) and gamma 0.1; the
  // sand weight (the default) adds the colour term: <= 3.1. One box per object, so the best box for
  // the ground truth is the estimate's box (index 0) and both columns agree.
  for (const auto& [weight, low, high] : {std::tuple{" --weight paper --search paper", 1.3, 2.1}, std::tuple{"", 1.8, 3.1}}) {
  CAPTURE(weight);
  std::string out;
  REQUIRE(run_sand("estimate --quiet --dataset " + ycbv() + " --frame 1 --boxes gt --particles 8 --score-gt" +
                       sand::test::filter_config("\"max_iterations\": 2, \"proposals\": 64") +
                       std::string(weight), out) == 0);
  std::istringstream lines(out);
  std::string line;
  int rows = 0;
  while (std::getline(lines, line)) {
    std::istringstream row(line);
    int id = 0, box = -1, boxes = 0;
    double w_est = 0, w_gt = 0, w_gt_best = 0, c = 0;
    if (!(row >> id >> w_est >> w_gt >> w_gt_best >> box >> c >> boxes)) continue;
    INFO(line);
    ++rows;
    CHECK(w_gt_best > low);
    CHECK(w_gt_best <= high + 1e-6);
    CHECK(w_gt == doctest::Approx(w_gt_best));
    CHECK(box == 0);
    CHECK(c == 1.0);
    CHECK(boxes == 1);
    CHECK(w_est >= 0.0);
  }
  CHECK(rows == 3);
  }
}

TEST_CASE("estimate cli: --all-frames runs every frame of a dataset into one CSV and one JSON") {
  const fs::path dir = sand::test::temp_dir("all_frames");
  std::string out;
  REQUIRE(run_sand("make-scenes --quiet --seed 5 --scenes 2 --views 2 --width 160 --height 120 --min-objects 3 --max-objects 3 --out " +
                       (dir / "ds").string(), out) == 0);
  fs::create_directories(dir / "ov");
  REQUIRE(run_sand("estimate --quiet --all-frames --dataset " + (dir / "ds").string() +
                       " --boxes gt --particles 8" + sand::test::filter_config("\"max_iterations\": 2, \"tile_size\": 16") + " --out-csv " + (dir / "r.csv").string() + " --out-json " +
                       (dir / "r.json").string() + " --overlay " + (dir / "ov").string(), out) == 0);
  INFO(out);
  CHECK(out.find("all frames: 4 frames, 12 objects") != std::string::npos);
  const auto frames = sand::read_results_json(dir / "r.json");
  REQUIRE(frames.size() == 4);
  std::set<std::pair<int, int>> ids;
  for (const auto& f : frames) {
    ids.insert({f.scene_id, f.im_id});
    CHECK(f.objects.size() == 3);
  }
  CHECK(ids == std::set<std::pair<int, int>>{{0, 0}, {0, 1}, {1, 0}, {1, 1}});
  CHECK(fs::exists(dir / "ov" / "000001_000001.png"));
  std::ifstream csv(dir / "r.csv");
  std::string line;
  size_t rows = 0;
  while (std::getline(csv, line)) ++rows;
  CHECK(rows >= 2);  // header + present objects of all frames
  // Misuse is a clear error.
  CHECK(run_sand("estimate --quiet --all-frames --depth x.png --camera c.json --models m", out) == 2);
  CHECK(out.find("--all-frames needs --dataset") != std::string::npos);
  CHECK(run_sand("estimate --quiet --all-frames --dataset " + (dir / "ds").string() + " --overlay " + (dir / "nope").string(), out) == 2);
  CHECK(out.find("existing folder") != std::string::npos);
}

TEST_CASE("estimate cli: --boxes detector (the default) runs stage 1 on the frame, then stage 2 on what it found") {
  const fs::path dir = sand::test::temp_dir("estdet");
  const std::string small = " --particles 16 --seed 5 --presence 0" + sand::test::filter_config("\"max_iterations\": 3, \"tile_size\": 32");
  std::string out;
  // Stage 1's boxes for the three objects, written by sand detect with the same model and options.
  REQUIRE(run_sand("detect --quiet --dataset " + ycbv() + " --scene 0 --frame 1 --objects 8,14,21 --top-k 100 --out " +
                       (dir / "det.json").string(), out) == 0);
  // The default --boxes is the detector; with --objects the listed classes are looked for.
  int rc = run_sand("estimate --dataset " + ycbv() + " --scene 0 --frame 1 --objects 8,14,21" + small + " --out-csv " +
                        (dir / "a.csv").string() + " --out-json " + (dir / "r.json").string(), out);
  INFO(out);
  REQUIRE(rc == 0);
  CHECK(out.find("stage 1: ") != std::string::npos);
  // The boxes stage 2 used are stage 1's (same model, same top-K), not ground truth: the same
  // filter on sand detect's boxes file gives the same poses.
  REQUIRE(run_sand("estimate --quiet --dataset " + ycbv() + " --scene 0 --frame 1 --objects 8,14,21 --boxes " +
                       (dir / "det.json").string() + small + " --out-csv " + (dir / "b.csv").string(), out) == 0);
  CHECK(pose_columns(read_file(dir / "a.csv")).size() >= 1);
  CHECK(pose_columns(read_file(dir / "a.csv")) == pose_columns(read_file(dir / "b.csv")));
  const auto frames = sand::read_results_json(dir / "r.json");
  REQUIRE(frames.size() == 1u);
  CHECK(frames[0].objects.size() == 3u);
  // Without --objects: the classes with a model whose best box reaches --min-peak. At 1.0 (above
  // every softmax output here) none does: nothing to look for is a result, not an error.
  rc = run_sand("estimate --dataset " + ycbv() + " --scene 0 --frame 1 --min-peak 1" + small, out);
  CHECK(rc == 0);
  CHECK(out.find("0 of 6 classes reach --min-peak 1.00") != std::string::npos);
  // A class the detector does not know is a clear error, as is a model file that is not there.
  // (A byte-for-byte copy of obj_000008.glb would be the gelatin box's class under id 77, bound
  // by its SHA-256; one byte changed, it is a model of no class.)
  const fs::path models = dir / "models";
  fs::create_directories(models);
  std::string glb = read_file(fs::path(ycbv()) / "models" / "obj_000008.glb");
  glb.back() = static_cast<char>(glb.back() ^ 1);
  write_file(models / "obj_000077.glb", glb);
  expect_sand_error("estimate --rgb " + frame_dir() + "/rgb/000001.png --depth " + frame_dir() + "/depth/000001.png --camera " +
                        camera_file(dir).string() + " --models " + models.string() + " --objects 77",
                    "object 77 is not a class of the detector");
}

TEST_CASE("estimate cli: the sand weight and search by default, the paper's on request, and given values win") {
  const fs::path dir = sand::test::temp_dir("estgamma");
  const std::string small = " --quiet --dataset " + ycbv() + " --scene 0 --frame 1 --objects 21 --particles 8";
  std::string out;
  // keys: more of the configuration's filter block than the small run's own.
  const auto run_json = [&](const std::string& args, const std::string& keys = "") {
    const fs::path file = dir / "r.json";
    const std::string config = sand::test::filter_config("\"max_iterations\": 2, \"tile_size\": 32" + keys);
    REQUIRE(run_sand("estimate" + small + args + config + " --out-json " + file.string(), out) == 0);
    return nlohmann::json::parse(sand::test::read_file(file));
  };
  const sand::FilterParams paper;
  const sand::FilterParams sand_lib = sand::sand_defaults();
  // The defaults: the sand weight and search (sand_defaults), every box source, no post-filter stage.
  for (const char* boxes : {" --boxes gt", " --boxes detector"}) {
    CAPTURE(boxes);
    const auto j = run_json(boxes);
    const auto p = j["params"];
    CHECK(p["weight"] == "sand");
    CHECK(p["gamma"] == sand_lib.gamma);
    CHECK(p["tau"] == sand_lib.tau);
    CHECK(p["presence_threshold"] == sand::k_sand_presence);
    CHECK(p["proposals"] == sand_lib.proposals);
    CHECK(p["stall_iterations"] == sand_lib.stall_iterations);
    CHECK(p["explain_away"] == true);
    CHECK(p["explain_support"] == true);
    CHECK(p["claim_threshold"] == 2.0);
    CHECK(p["sharpness_ramp"] == 0);
  }
  CHECK(sand_lib.proposals > 0);
  CHECK(paper.proposals == 0);
  // The paper's weight and search: the paper's parameters (FilterParams{}), and with detector
  // boxes the values chosen for graded confidences with that weight.
  const auto pg = run_json(" --boxes gt --weight paper --search paper")["params"];
  CHECK(pg["weight"] == "paper");
  CHECK(pg["gamma"] == paper.gamma);
  CHECK(pg["tau"] == paper.tau);
  CHECK(pg["presence_threshold"] == paper.presence_threshold);
  CHECK(pg["proposals"] == 0);
  CHECK(pg["stall_iterations"] == 0);
  CHECK(pg["explain_away"] == false);
  CHECK(pg["explain_support"] == false);
  CHECK(pg["claim_threshold"] == 0.0);
  CHECK(pg["sharpness_ramp"] == paper.sharpness_ramp);
  const auto pd = run_json(" --boxes detector --weight paper --search paper")["params"];
  CHECK(pd["gamma"] == sand::k_graded_gamma);
  CHECK(pd["tau"] == sand::k_graded_tau);
  CHECK(pd["presence_threshold"] == sand::k_graded_presence);
  // Given values win over every preset, and flags over --config.
  const auto given = run_json(" --boxes detector --weight paper --presence 1.1", ", \"gamma\": 0.3, \"tau\": 1.9, \"presence_threshold\": 0.5")["params"];
  CHECK(given["gamma"] == 0.3);
  CHECK(given["tau"] == 1.9);
  CHECK(given["presence_threshold"] == 1.1);
  const auto s2 = run_json(" --boxes gt", ", \"presence_threshold\": 0.9, \"proposals\": 64, \"stall_iterations\": 3, \"tau\": 2.5")["params"];
  CHECK(s2["presence_threshold"] == 0.9);
  CHECK(s2["proposals"] == 64);
  CHECK(s2["stall_iterations"] == 3);
  CHECK(s2["tau"] == 2.5);
  CHECK(s2["weight"] == "sand");  // the rest keep the preset's values
  CHECK(s2["proposal_boxes"] == sand_lib.proposal_boxes);
  CHECK(s2["max_iterations"] == 2);
}

TEST_CASE("estimate cli: both stages twice on the demo frame, same seed and device: the same files, byte for byte") {
  // Everything but the seconds: the JSON's "time_s" and the CSV's time column are blanked first
  // (the only values that may differ between two runs of the same input).
  const fs::path dir = sand::test::temp_dir("determinism");
  const std::string small = sand::test::filter_config("\"max_iterations\": 4, \"particles\": 32, \"proposals\": 256");
  std::string files[2][2];
  for (int run = 0; run < 2; ++run) {
    const std::string json = (dir / ("r" + std::to_string(run) + ".json")).string();
    const std::string csv = (dir / ("r" + std::to_string(run) + ".csv")).string();
    std::string out;
    REQUIRE(run_sand("estimate --validation --quiet --dataset " + ycbv() + " --frame 1 --boxes detector" + small +
                         " --out-json " + json + " --out-csv " + csv,
                     out) == 0);
    std::string j = read_file(json), c = read_file(csv);
    REQUIRE(j.find("\"time_s\"") != std::string::npos);
    j = std::regex_replace(j, std::regex("\"time_s\": *[-0-9.eE+]+"), "\"time_s\": T");
    c = std::regex_replace(c, std::regex(",[-0-9.eE+]+\n"), ",T\n");  // time is the last column
    files[run][0] = j;
    files[run][1] = c;
  }
  CHECK(files[0][0] == files[1][0]);
  CHECK(files[0][1] == files[1][1]);
  CHECK(std::count(files[0][1].begin(), files[0][1].end(), '\n') >= 2);  // at least one present object
}
