// The BOP reader on the real YCB-Video frames in assets/ycbv-real, its error messages on broken
// copies, and the convention check that ties everything together: the meshes rendered by the CPU
// reference at the ground-truth poses must match the real depth.
#include <doctest/doctest.h>
#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <functional>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "sand/engine/error.hpp"
#include "sand/engine/mesh.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "test_support.hpp"

using namespace sand;
namespace fs = std::filesystem;

namespace {

fs::path ycbv() { return test::assets() / "ycbv-real"; }

// The message of the sand::Error that `f` throws ("" if it throws none).
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// A writable copy of assets/ycbv-real (models_info.json and scene 0), removed afterwards.
struct TempDataset {
  fs::path root;
  TempDataset() {
    static int counter = 0;
    root = fs::temp_directory_path() /
           ("sand_bop_test_" + std::to_string(getpid()) + "_" + std::to_string(counter++));
    fs::create_directories(root / "models");
    fs::copy_file(ycbv() / "models" / "models_info.json", root / "models" / "models_info.json");
    fs::create_directories(root / "test");
    fs::copy(ycbv() / "test" / "000000", scene(), fs::copy_options::recursive);
  }
  ~TempDataset() {
    std::error_code ec;
    fs::remove_all(root, ec);
  }
  TempDataset(const TempDataset&) = delete;
  TempDataset& operator=(const TempDataset&) = delete;
  fs::path scene() const { return root / "test" / "000000"; }
  void write(const fs::path& file, const std::string& text) const { std::ofstream(file) << text; }
};

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace

TEST_CASE("bop: the real YCB-Video frame 1") {
  const BopDataset ds(ycbv());
  CHECK(ds.scenes() == std::vector<int>{0});
  CHECK(ds.frames(0) == std::vector<int>{1, 2});
  const Frame f = ds.load_frame(0, 1);
  CHECK(f.scene == 0);
  CHECK(f.im_id == 1);
  CHECK(f.K.width == 640);
  CHECK(f.K.height == 480);
  CHECK(f.K.cam.fx == doctest::Approx(1066.778));
  CHECK(f.K.cam.fy == doctest::Approx(1067.487));
  CHECK(f.K.cam.cx == doctest::Approx(312.9869));
  CHECK(f.K.cam.cy == doctest::Approx(241.3109));
  CHECK(f.depth_scale == doctest::Approx(0.1));
  CHECK(f.rgb.type() == CV_8UC3);
  CHECK(f.rgb.cols == 640);
  CHECK(f.rgb.rows == 480);
  REQUIRE(f.depth.depth.size() == 640u * 480u);

  std::vector<double> valid;
  for (const float d : f.depth.depth) {
    if (d > 0) valid.push_back(d);
  }
  CHECK(valid.size() > f.depth.depth.size() / 2);
  const double med = median(valid);
  MESSAGE("frame 1: median valid depth " << med << " m");
  CHECK(med > 0.5);
  CHECK(med < 1.2);

  REQUIRE(f.gt.size() == 3);
  CHECK(f.gt[0].obj_id == 8);
  CHECK(f.gt[1].obj_id == 14);
  CHECK(f.gt[2].obj_id == 21);
  // cam_t_m2c of obj 8 is [-30.632, -8.032, 592.641] mm; R's first row is [0.0234, -0.6309,
  // 0.7755].
  const glm::mat4& T8 = f.gt[0].T_cam_obj;
  CHECK(T8[3][0] == doctest::Approx(-0.030632231).epsilon(1e-6));
  CHECK(T8[3][1] == doctest::Approx(-0.008031700).epsilon(1e-6));
  CHECK(T8[3][2] == doctest::Approx(0.592640996).epsilon(1e-6));
  CHECK(T8[3][3] == 1.0f);
  CHECK(T8[0][0] == doctest::Approx(0.023388461));
  CHECK(T8[1][0] == doctest::Approx(-0.630925910));  // row 0, column 1: row-major R read right
  CHECK(T8[2][0] == doctest::Approx(0.775491795));
  CHECK(T8[0][1] == doctest::Approx(0.933127726));
  for (const GtPose& g : f.gt) {
    const glm::mat3 R(g.T_cam_obj);
    const glm::mat3 RtR = glm::transpose(R) * R;
    for (int c = 0; c < 3; ++c) {
      for (int r = 0; r < 3; ++r)
        CHECK(RtR[c][r] == doctest::Approx(c == r ? 1.0 : 0.0).epsilon(1e-5));
    }
    CHECK(glm::determinant(R) == doctest::Approx(1.0).epsilon(1e-5));
  }

  REQUIRE(f.mask_visib.size() == 3);
  for (const cv::Mat& m : f.mask_visib) {
    REQUIRE_FALSE(m.empty());
    CHECK(m.type() == CV_8UC1);
    CHECK(cv::countNonZero(m) > 1000);
  }
}

TEST_CASE("bop: models_info, model files and symmetry") {
  const BopDataset ds(ycbv());
  CHECK(ds.models().size() == 6);
  const ModelInfo& m8 = ds.model_info(8);
  CHECK(m8.name == "009_gelatin_box");
  CHECK(m8.diameter == doctest::Approx(0.113425));
  CHECK(m8.min.x == doctest::Approx(-0.045919));
  CHECK(m8.size.z == doctest::Approx(0.029985));
  CHECK_FALSE(m8.symmetric);
  CHECK(ds.model_info(21).symmetric);
  CHECK(ds.model_path(8).filename() == "obj_000008.glb");
  REQUIRE(ds.model_eval_path(8).has_value());
  CHECK(ds.model_eval_path(8)->filename() == "obj_000008.xyz");
  CHECK_FALSE(ds.model_eval_path(99).has_value());
  CHECK(error_of([&] { ds.model_info(99); }).find("99") != std::string::npos);
  const std::string no_model = error_of([&] { ds.model_path(99); });
  CHECK(no_model.find("99") != std::string::npos);
  CHECK(no_model.find("models") != std::string::npos);

  SUBCASE("symmetries_discrete counts as symmetric (LM-O)") {
    const auto lmo =
        read_models_info(test::assets() / "lmo-models" / "models" / "models_info.json");
    CHECK(lmo.at(10).symmetric);  // eggbox
    CHECK(lmo.at(11).symmetric);  // glue
    CHECK_FALSE(lmo.at(1).symmetric);
    CHECK(lmo.at(1).name.empty());
    CHECK(lmo.at(1).diameter == doctest::Approx(0.102099));
  }
}

TEST_CASE("bop: missing and malformed input names the file and the key") {
  SUBCASE("missing dataset directory") {
    const std::string e = error_of([] { BopDataset ds(ycbv() / "no_such_dir"); });
    CHECK(e.find("no_such_dir") != std::string::npos);
  }
  TempDataset tmp;
  SUBCASE("missing models_info.json") {
    fs::remove(tmp.root / "models" / "models_info.json");
    CHECK(error_of([&] { BopDataset ds(tmp.root); }).find("models_info.json") != std::string::npos);
  }
  SUBCASE("corrupt models_info.json") {
    tmp.write(tmp.root / "models" / "models_info.json", "{\"8\": {\"diameter\": 1");
    CHECK(error_of([&] { BopDataset ds(tmp.root); }).find("models_info.json") != std::string::npos);
  }
  SUBCASE("missing scene") {
    const BopDataset ds(tmp.root);
    CHECK(error_of([&] { ds.load_frame(7, 1); }).find("000007") != std::string::npos);
    CHECK(error_of([&] { ds.frames(7); }).find("000007") != std::string::npos);
  }
  SUBCASE("missing frame in scene_camera.json") {
    const BopDataset ds(tmp.root);
    const std::string e = error_of([&] { ds.load_frame(0, 3); });
    CHECK(e.find("scene_camera.json") != std::string::npos);
    CHECK(e.find("\"3\"") != std::string::npos);
  }
  SUBCASE("corrupt scene_camera.json") {
    tmp.write(tmp.scene() / "scene_camera.json", "{\"1\": {\"cam_K\": [1066.778, 0.0,");
    const BopDataset ds(tmp.root);
    CHECK(error_of([&] { ds.load_frame(0, 1); }).find("scene_camera.json") != std::string::npos);
    CHECK(error_of([&] { ds.frames(0); }).find("malformed JSON") != std::string::npos);
  }
  SUBCASE("cam_K not 9 numbers") {
    tmp.write(
        tmp.scene() / "scene_camera.json",
        R"({"1": {"cam_K": [1066.778, 0, 312.9, 0, 1067.4, 241.3, 0, 0], "depth_scale": 0.1}})");
    const std::string e = error_of([&] { BopDataset(tmp.root).load_frame(0, 1); });
    CHECK(e.find("cam_K") != std::string::npos);
    CHECK(e.find("9 numbers") != std::string::npos);
  }
  SUBCASE("corrupt scene_gt.json") {
    tmp.write(tmp.scene() / "scene_gt.json", R"({"1": [{"obj_id": 8, "cam_R_m2c": [1, 0, 0]}]})");
    const std::string e = error_of([&] { BopDataset(tmp.root).load_frame(0, 1); });
    CHECK(e.find("scene_gt.json") != std::string::npos);
    CHECK(e.find("cam_R_m2c") != std::string::npos);
  }
  SUBCASE("missing depth and RGB files") {
    fs::remove(tmp.scene() / "depth" / "000002.png");
    fs::remove(tmp.scene() / "rgb" / "000001.png");
    const BopDataset ds(tmp.root);
    CHECK(error_of([&] { ds.load_frame(0, 2); }).find("depth/000002.png") != std::string::npos);
    CHECK(error_of([&] { ds.load_frame(0, 1); }).find("rgb/000001") != std::string::npos);
  }
  SUBCASE("RGB as JPEG is found") {
    const fs::path png = tmp.scene() / "rgb" / "000001.png";
    cv::imwrite((tmp.scene() / "rgb" / "000001.jpg").string(), cv::imread(png.string()));
    fs::remove(png);
    const Frame f = BopDataset(tmp.root).load_frame(0, 1);
    CHECK(f.rgb.cols == 640);
  }
  SUBCASE("depth of another size than the RGB") {
    const fs::path depth = tmp.scene() / "depth" / "000001.png";
    cv::Mat d = cv::imread(depth.string(), cv::IMREAD_ANYDEPTH);
    cv::resize(d, d, cv::Size(320, 240), 0, 0, cv::INTER_NEAREST);
    cv::imwrite(depth.string(), d);
    const std::string e = error_of([&] { BopDataset(tmp.root).load_frame(0, 1); });
    CHECK(e.find("320x240") != std::string::npos);
    CHECK(e.find("640x480") != std::string::npos);
  }
}

// Issue 26's untried bad input: each is one sand::Error naming the file and the value, or, for a
// missing mask_visib, an object without a box (which sand estimate reports absent: "no box").
TEST_CASE("bop: undecodable or wrong-format images, bad poses, scene_gt_info and cameras name the file") {
  TempDataset tmp;
  const auto frame_error = [&] { return error_of([&] { BopDataset(tmp.root).load_frame(0, 1); }); };
  const auto expect = [](const std::string& e, const std::string& a, const std::string& b) {
    CAPTURE(e);
    CHECK(e.find(a) != std::string::npos);
    CHECK(e.find(b) != std::string::npos);
    CHECK(e.find('\n') == std::string::npos);
  };
  SUBCASE("a depth PNG that does not decode") {
    tmp.write(tmp.scene() / "depth" / "000001.png", "\x89PNG\r\n\x1a\n but then nothing an image has");
    expect(frame_error(), "depth/000001.png", "PNG header has no IHDR chunk");
  }
  SUBCASE("an RGB PNG that does not decode") {
    const fs::path rgb = tmp.scene() / "rgb" / "000001.png";
    std::string bytes = test::read_file(rgb);
    bytes.resize(bytes.size() / 3);  // truncated: the header is fine, the pixels are not there
    test::write_file(rgb, bytes);
    expect(frame_error(), "rgb/000001.png", "cannot decode image");
  }
  SUBCASE("a mask_visib that does not decode") {
    tmp.write(tmp.scene() / "mask_visib" / "000001_000001.png", "GIF89a");
    expect(frame_error(), "mask_visib/000001_000001.png", "not a PNG, JPEG, TIFF or OpenEXR image");
  }
  SUBCASE("an 8-bit depth PNG") {
    cv::imwrite((tmp.scene() / "depth" / "000001.png").string(), cv::Mat(480, 640, CV_8UC1, cv::Scalar(80)));
    expect(frame_error(), "depth/000001.png", "16-bit single-channel");
  }
  SUBCASE("a 3-channel 16-bit depth PNG (not silently made grey)") {
    cv::imwrite((tmp.scene() / "depth" / "000001.png").string(), cv::Mat(480, 640, CV_16UC3, cv::Scalar(8000, 8000, 8000)));
    expect(frame_error(), "depth/000001.png", "16-bit single-channel");
  }
  SUBCASE("a 16-bit depth PNG with an alpha channel") {
    cv::imwrite((tmp.scene() / "depth" / "000001.png").string(), cv::Mat(480, 640, CV_16UC4, cv::Scalar::all(8000)));
    expect(frame_error(), "depth/000001.png", "16-bit single-channel");
  }
  SUBCASE("a missing mask_visib without scene_gt_info: that object has no box, the others keep theirs") {
    fs::remove(tmp.scene() / "mask_visib" / "000001_000001.png");
    fs::remove(tmp.scene() / "scene_gt_info.json");
    const BopDataset ds(tmp.root);
    const Frame f = ds.load_frame(0, 1);
    REQUIRE(f.gt.size() == 3);
    CHECK(f.mask_visib[1].empty());
    const BoxMap boxes = gt_boxes(ds, f);
    CHECK(boxes.at(f.gt[0].obj_id).size() == 1);
    CHECK(boxes.at(f.gt[1].obj_id).empty());  // looked for, no box: sand estimate says "no box for this object"
    CHECK(boxes.at(f.gt[2].obj_id).size() == 1);
  }
  const std::string R = "[1, 0, 0, 0, 1, 0, 0, 0, 1]";
  const auto gt_with = [&](const std::string& entry) {
    tmp.write(tmp.scene() / "scene_gt.json", "{\"1\": [" + entry + "], \"2\": []}");
  };
  const auto gt_errors = [&](const std::string& a, const std::string& b) {
    expect(frame_error(), "scene_gt.json", a);
    expect(error_of([&] { BopDataset(tmp.root).scene_gt(0); }), "scene_gt.json", b);
  };
  SUBCASE("NaN in a scene_gt pose: JSON has no NaN, so the file is malformed") {
    gt_with(R"({"obj_id": 8, "cam_R_m2c": [1, 0, 0, 0, NaN, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500]})");
    gt_errors("malformed JSON", "malformed JSON");
  }
  SUBCASE("a number beyond double range in a scene_gt pose (1e999): the file is malformed") {
    gt_with(R"({"obj_id": 8, "cam_R_m2c": [1, 0, 0, 0, 1e999, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500]})");
    gt_errors("number overflow parsing '1e999'", "malformed JSON");
  }
  SUBCASE("null or a string in a scene_gt pose") {
    gt_with(R"({"obj_id": 8, "cam_R_m2c": [1, 0, 0, 0, null, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500]})");
    gt_errors("\"cam_R_m2c\" must be a finite number, got null", "frame \"1\" entry 0 \"cam_R_m2c\" must be a finite number");
    gt_with(R"({"obj_id": 8, "cam_R_m2c": )" + R + R"(, "cam_t_m2c": [0, "0", 500]})");
    gt_errors("\"cam_t_m2c\" must be a finite number, got \"0\"", "\"cam_t_m2c\" must be a finite number");
  }
  SUBCASE("a scene_gt R that is not a rotation") {
    gt_with(R"({"obj_id": 8, "cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0.5, 1], "cam_t_m2c": [0, 0, 500]})");
    gt_errors("\"cam_R_m2c\" is not a rotation", "frame \"1\" entry 0 \"cam_R_m2c\" is not a rotation");
  }
  SUBCASE("a scene_gt translation beyond single precision") {
    gt_with(R"({"obj_id": 8, "cam_R_m2c": )" + R + R"(, "cam_t_m2c": [0, 0, 1e300]})");
    gt_errors("\"cam_t_m2c\"", "out of range");
  }
  SUBCASE("a scene_gt obj_id that is not an integer id") {
    gt_with(R"({"obj_id": 8.5, "cam_R_m2c": )" + R + R"(, "cam_t_m2c": [0, 0, 500]})");
    gt_errors("\"obj_id\" must be a whole number", "8.5");
    gt_with(R"({"obj_id": 1e12, "cam_R_m2c": )" + R + R"(, "cam_t_m2c": [0, 0, 500]})");
    gt_errors("\"obj_id\" must be a whole number", "1000000000000");
  }
  const fs::path info = tmp.scene() / "scene_gt_info.json";
  const auto info_errors = [&](const std::string& needle) {
    const BopDataset ds(tmp.root);
    expect(error_of([&] { ds.scene_gt_info(0); }), info.string(), needle);
    expect(error_of([&] { gt_boxes(ds, ds.load_frame(0, 1)); }), info.string(), needle);
  };
  SUBCASE("malformed scene_gt_info: JSON syntax") {
    tmp.write(info, R"({"1": [{"bbox_visib": [186, 132, 139, 191], "visib_fract": 0.98}, )");
    info_errors("malformed JSON");
  }
  SUBCASE("malformed scene_gt_info: a box that is not 4 numbers") {
    tmp.write(info, R"({"1": [{"bbox_visib": [186, 132, 139], "visib_fract": 0.98}]})");
    info_errors("\"bbox_visib\" must be 4 numbers");
    tmp.write(info, R"({"1": [{"bbox_visib": [186, 132, "139", 191], "visib_fract": 0.98}]})");
    info_errors("\"bbox_visib\" must be");
    tmp.write(info, R"({"1": {"bbox_visib": [186, 132, 139, 191], "visib_fract": 0.98}})");
    info_errors("frame \"1\"");
  }
  SUBCASE("malformed scene_gt_info: fewer entries than scene_gt") {
    tmp.write(info, R"({"1": [{"bbox_visib": [186, 132, 139, 191], "visib_fract": 0.98}], "2": []})");
    const BopDataset ds(tmp.root);
    expect(error_of([&] { gt_boxes(ds, ds.load_frame(0, 1)); }), info.string(), "has 1 entries, scene_gt.json 3");
  }
  SUBCASE("fx <= 0 in scene_camera.json") {
    for (const char* fx : {"0", "-1066.778"}) {
      tmp.write(tmp.scene() / "scene_camera.json",
                std::string(R"({"1": {"cam_K": [)") + fx + R"(, 0, 312.9, 0, 1067.4, 241.3, 0, 0, 1], "depth_scale": 0.1}})");
      expect(frame_error(), "scene_camera.json", "with fx, fy > 0");
    }
  }
}

// Pins every convention at once (pose layout and units, depth units, intrinsics, pixel centres,
// rasterizer depth): rendered ground truth against the sensor, on each object's visible pixels.
TEST_CASE("bop: meshes rendered at the ground-truth poses match the real depth") {
  const BopDataset ds(ycbv());
  std::map<int, Mesh> meshes;
  for (const int im_id : ds.frames(0)) {
    CAPTURE(im_id);
    const Frame f = ds.load_frame(0, im_id);
    REQUIRE(f.gt.size() == 3);
    for (size_t i = 0; i < f.gt.size(); ++i) {
      const GtPose& g = f.gt[i];
      CAPTURE(g.obj_id);
      if (!meshes.count(g.obj_id)) meshes[g.obj_id] = load_mesh(ds.model_path(g.obj_id));
      const DepthImage r = cpu_render_image(meshes[g.obj_id], g.T_cam_obj, f.K);
      const cv::Mat& mask = f.mask_visib[i];
      REQUIRE_FALSE(mask.empty());
      std::vector<double> diff;
      for (int y = 0; y < f.K.height; ++y) {
        for (int x = 0; x < f.K.width; ++x) {
          const float rd = r.at(x, y), od = f.depth.at(x, y);
          if (rd > 0 && od > 0 && mask.at<uint8_t>(y, x) > 0) diff.push_back(std::abs(rd - od));
        }
      }
      REQUIRE(diff.size() > 1000);
      const auto within =
          std::count_if(diff.begin(), diff.end(), [](double d) { return d < 0.01; });
      const double med = median(diff);
      const double frac = static_cast<double>(within) / static_cast<double>(diff.size());
      MESSAGE("frame " << im_id << " obj " << g.obj_id << ": " << diff.size()
                       << " pixels, median |render - depth| " << med * 1000 << " mm, "
                       << 100.0 * frac << "% within 1 cm");
      CHECK(med < 0.01);
      CHECK(frac > 0.9);
    }
  }
}
