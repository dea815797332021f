// Stage 1 (detector/): cv::dnn against torch on the same input, the C++ box decoding against a
// numpy reference on the same network outputs, the pyramid geometry through a probe network whose
// output is the mean red value of each cell's window, bad input, the training-data generator's
// determinism and labels, and a smoke run of the training tool (make-train-data + train.py +
// export + load). The python side runs with Debian's /usr/bin/python3 (tools/deps.sh installs
// python3-torch).
#include <doctest/doctest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "sand/detector/detector.hpp"
#include "sand/detector/train_data.hpp"
#include "sand/engine/error.hpp"
#include "sand/eval/eval.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/sha256.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using namespace sand;
using namespace sand::detector;

namespace {

const fs::path kTrainDir = fs::path(SAND_ASSETS_DIR) / ".." / "detector" / "train";

int run(const std::string& cmd, std::string& out) {
  out.clear();
  FILE* pipe = popen((cmd + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buf{};
  size_t n = 0;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) out.append(buf.data(), n);
  const int status = pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

void python(const std::string& args) {
  std::string out;
  const std::string cmd = "/usr/bin/python3 " + (kTrainDir / args).string();
  const int rc = run(cmd, out);
  INFO(cmd, "\n", out);
  REQUIRE(rc == 0);
}

std::string slurp(const fs::path& f) {
  std::stringstream ss;
  ss << std::ifstream(f, std::ios::binary).rdbuf();
  return ss.str();
}

// The data rows of a make-train-data labels.csv (header skipped), each split at the commas.
std::vector<std::vector<std::string>> label_rows(const std::string& csv) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ls(line);
    for (std::string x; std::getline(ls, x, ',');) f.push_back(x);
    rows.push_back(std::move(f));
  }
  return rows;
}

cv::Mat random_image(int w, int h, uint64_t seed) {
  cv::Mat m(h, w, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(m, m, cv::Size(0, 0), 2.0);  // some structure, not only white noise
  return m;
}

nlohmann::json pyramid_json(const Pyramid& p) {
  nlohmann::json j;
  j["image_width"] = p.image_width;
  j["image_height"] = p.image_height;
  for (const Level& lv : p.levels)
    j["levels"].push_back({{"sx", lv.geometry.sx}, {"sy", lv.geometry.sy}, {"rows", lv.geometry.rows},
                           {"cols", lv.geometry.cols}, {"class_prob", lv.class_prob}, {"aspect_prob", lv.aspect_prob}});
  return j;
}

}  // namespace

TEST_CASE("detector: cv::dnn reproduces torch, and the C++ decoding the numpy reference") {
  const fs::path dir = sand::test::temp_dir("det_ref");
  const cv::Mat bgr = random_image(320, 256, 7);
  cv::imwrite((dir / "in.png").string(), bgr);
  python("reference.py random-model --classes 3 --width 0.0625 --seed 3 --out " + (dir / "m.onnx").string() +
         " --image " + (dir / "in.png").string() + " --torch-out " + (dir / "torch.json").string());
  Detector det(dir / "m.onnx");
  REQUIRE(det.config().classes.size() == 3);

  SUBCASE("outputs within 1e-4 at scale 1 (no resizing, no padding)") {
    const Pyramid p = det.run(bgr, {1.0});
    REQUIRE(p.levels.size() == 1);
    const Level& lv = p.levels[0];
    CHECK(lv.geometry.rows == 256 / 32 - 6);
    CHECK(lv.geometry.cols == 320 / 32 - 6);
    const nlohmann::json t = nlohmann::json::parse(slurp(dir / "torch.json"));
    const auto tc = t["class_prob"].get<std::vector<double>>(), ta = t["aspect_prob"].get<std::vector<double>>();
    REQUIRE(tc.size() == lv.class_prob.size());
    REQUIRE(ta.size() == lv.aspect_prob.size());
    double worst = 0;
    for (size_t i = 0; i < tc.size(); ++i) worst = std::max(worst, std::abs(tc[i] - lv.class_prob[i]));
    for (size_t i = 0; i < ta.size(); ++i) worst = std::max(worst, std::abs(ta[i] - lv.aspect_prob[i]));
    MESSAGE("max |cv::dnn - torch| = ", worst);
    CHECK(worst < 1e-4);
    // Not a vacuous comparison: the outputs vary over the cells.
    const auto [lo, hi] = std::minmax_element(lv.class_prob.begin(), lv.class_prob.end());
    CHECK(*hi - *lo > 1e-3);
  }

  SUBCASE("boxes equal the numpy decoding over a 3-level pyramid, including clipping and top-k") {
    const Pyramid p = det.run(bgr, {1.3, 0.9, 0.5});
    REQUIRE(p.levels.size() == 3);
    CHECK(p.levels[2].resized_width == 160);  // padded to 224 for the network
    CHECK(p.levels[2].geometry.cols == 1);
    std::ofstream(dir / "pyr.json") << pyramid_json(p).dump();
    for (int top_k : {0, 17}) {
      CAPTURE(top_k);
      python("reference.py decode --pyramid " + (dir / "pyr.json").string() + " --config " + (dir / "m.json").string() +
             " --out " + (dir / "ref.json").string() + " --top-k " + std::to_string(top_k));
      const BoxMap ref = read_boxes_json(dir / "ref.json");
      DecodeOptions o;
      o.top_k = static_cast<size_t>(top_k);
      const BoxMap got = decode_boxes(p, det.config(), o);
      REQUIRE(got.size() == ref.size());
      for (const auto& [id, list] : ref) {
        CAPTURE(id);
        REQUIRE(got.count(id));
        REQUIRE(got.at(id).size() == list.size());
        if (top_k) CHECK(list.size() == 17u);
        for (size_t i = 0; i < list.size(); ++i) {
          const Box& a = got.at(id)[i];
          const Box& b = list[i];
          CHECK(std::abs(a.xmin - b.xmin) < 1e-9);
          CHECK(std::abs(a.ymin - b.ymin) < 1e-9);
          CHECK(std::abs(a.xmax - b.xmax) < 1e-9);
          CHECK(std::abs(a.ymax - b.ymax) < 1e-9);
          CHECK(a.c == b.c);
        }
      }
    }
  }
}

TEST_CASE("detector: pyramid geometry, a cell's window is the image region it sees") {
  const fs::path dir = sand::test::temp_dir("det_probe");
  python("reference.py probe-model --out " + (dir / "probe.onnx").string());
  Detector det(dir / "probe.onnx");
  // A red square of 90 px at (300, 170) on black; at scale 224 / 120 a window is 120 image
  // pixels, so the cell seeing the most red is the one whose window best covers the square.
  cv::Mat img(480, 640, CV_8UC3, cv::Scalar(0, 0, 0));
  const cv::Rect sq(300, 170, 90, 90);
  img(sq).setTo(cv::Scalar(0, 0, 255));  // BGR: red
  const double s = 224.0 / 120.0;
  const Pyramid p = det.run(img, {s, 1.0});
  const Level& lv = p.levels[0];
  CHECK(lv.resized_width == static_cast<int>(std::lround(640 * s)));
  CHECK(lv.geometry.rows == cells_along(lv.resized_height, 224));
  int br = 0, bc = 0;
  for (int r = 0; r < lv.geometry.rows; ++r)
    for (int c = 0; c < lv.geometry.cols; ++c)
      if (lv.class_at(1, r, c) > lv.class_at(1, br, bc)) br = r, bc = c;
  const Box win = cell_window(lv.geometry, br, bc, 224);
  CAPTURE(win.xmin);
  CAPTURE(win.ymin);
  CHECK(win.xmax - win.xmin == doctest::Approx(120.0).epsilon(0.01));
  // The square lies inside the best window (a stride of 32 / s = 17 px allows that much slack).
  CHECK(win.xmin <= sq.x + 1);
  CHECK(win.ymin <= sq.y + 1);
  CHECK(win.xmax >= sq.x + sq.width - 1);
  CHECK(win.ymax >= sq.y + sq.height - 1);
  // The probe's value there is the red fraction of that window: (90 x 90) / (120 x 120).
  CHECK(lv.class_at(1, br, bc) == doctest::Approx(90.0 * 90.0 / (120.0 * 120.0)).epsilon(0.08));
  // And far from the square a cell sees nothing.
  CHECK(lv.class_at(1, 0, 0) < 1e-6f);
  // The decoded box of that cell is centred on its window, long side box_fill x window, aspect
  // bin 3 (ratio 1) as the probe says.
  DecodeOptions o;
  o.top_k = 1;
  const Box b = decode_boxes(p, det.config(), o).at(100).front();
  CHECK(0.5 * (b.xmin + b.xmax) == doctest::Approx(0.5 * (win.xmin + win.xmax)));
  CHECK(0.5 * (b.ymin + b.ymax) == doctest::Approx(0.5 * (win.ymin + win.ymax)));
  CHECK(b.xmax - b.xmin == doctest::Approx(0.7 * 120.0).epsilon(0.01));
  CHECK(b.ymax - b.ymin == doctest::Approx(b.xmax - b.xmin).epsilon(0.01));  // sx, sy differ by rounding
}

TEST_CASE("detector: default pyramid covers 40 px to the image height") {
  const auto s = default_scales(224, 40, 480);
  REQUIRE(s.size() == 7u);
  CHECK(s.front() == doctest::Approx(2.8));
  CHECK(224 / s.back() >= 480 / 0.75 - 1e-6);
  // Every object size from 40 to 480 px fills [0.4, 1] of a level's window, and sizes away from
  // the two ends (45 to 453 px) that of two levels.
  for (double box = 40; box <= 480; box *= 1.05) {
    int levels = 0;
    for (double sc : s) {
      const double fill = box / (224 / sc);
      levels += fill >= 0.4 && fill <= 1.0;
    }
    CAPTURE(box);
    CHECK(levels >= (box >= 45 && box <= 453 ? 2 : 1));
  }
  CHECK_THROWS_AS(default_scales(224, 0, 480), std::invalid_argument);
}

TEST_CASE("detector: aspect bins and cell windows") {
  const std::vector<double> c(kAspectLog2Centres.begin(), kAspectLog2Centres.end());
  CHECK(aspect_bin(100, 100, c) == 3);
  CHECK(aspect_bin(200, 100, c) == 5);
  CHECK(aspect_bin(100, 300, c) == 0);
  CHECK(aspect_bin(1000, 10, c) == 6);
  CHECK(aspect_bin(118, 100, c) == 3);  // log2 1.18 = 0.239 < 0.25
  CHECK(aspect_bin(120, 100, c) == 4);  // log2 1.2 = 0.263
  CHECK_THROWS_AS(aspect_bin(0, 10, c), std::invalid_argument);
  CHECK(cells_along(224, 224) == 1);
  CHECK(cells_along(255, 224) == 1);
  CHECK(cells_along(256, 224) == 2);
  CHECK(cells_along(200, 224) <= 0);
  const LevelGeometry g{2.0, 2.0, 5, 5};
  const Box w = cell_window(g, 1, 2, 224);
  CHECK(w.xmin == 32.0);
  CHECK(w.xmax == (64.0 + 224.0) / 2.0);
  CHECK(w.ymin == 16.0);
}

TEST_CASE("detector: bad input gives clear errors") {
  const fs::path dir = sand::test::temp_dir("det_bad");
  python("reference.py probe-model --out " + (dir / "probe.onnx").string());
  SUBCASE("missing ONNX or configuration") {
    CHECK_THROWS_WITH_AS(Detector(dir / "nope.onnx"), doctest::Contains("no such detector model"), sand::Error);
    fs::copy_file(dir / "probe.onnx", dir / "lonely.onnx");
    CHECK_THROWS_WITH_AS(Detector(dir / "lonely.onnx"), doctest::Contains("no such detector configuration"), sand::Error);
  }
  SUBCASE("corrupt ONNX") {
    std::ofstream(dir / "bad.onnx") << "this is not a protobuf";
    fs::copy_file(dir / "probe.json", dir / "bad.json");
    CHECK_THROWS_WITH_AS(Detector(dir / "bad.onnx"), doctest::Contains("cannot load as ONNX"), sand::Error);
  }
  SUBCASE("class count not matching the configuration") {
    nlohmann::json cfg = nlohmann::json::parse(slurp(dir / "probe.json"));
    cfg["classes"].push_back({{"index", 2}, {"obj_id", 7}, {"name", "extra"}});
    std::ofstream(dir / "two.json") << cfg.dump();
    CHECK_THROWS_WITH_AS(Detector(dir / "probe.onnx", dir / "two.json"), doctest::Contains("do not match"), sand::Error);
    cfg["classes"] = nlohmann::json::array({{{"index", 2}, {"obj_id", 7}}});
    std::ofstream(dir / "idx.json") << cfg.dump();
    CHECK_THROWS_WITH_AS(Detector(dir / "probe.onnx", dir / "idx.json"), doctest::Contains("expected 1"), sand::Error);
  }
  SUBCASE("ids and sizes that are not whole numbers an int holds (a cast of 1e20 was undefined)") {
    const nlohmann::json good = nlohmann::json::parse(slurp(dir / "probe.json"));
    const auto bad = [&](const std::function<void(nlohmann::json&)>& change, const std::string& needle) {
      nlohmann::json cfg = good;
      change(cfg);
      std::ofstream(dir / "big.json") << cfg.dump();
      CHECK_THROWS_WITH_AS(read_detector_config(dir / "big.json"), doctest::Contains(((dir / "big.json").string() + ": " + needle).c_str()),
                           sand::Error);
    };
    bad([](nlohmann::json& c) { c["classes"][0]["obj_id"] = 1e20; }, "\"obj_id\" must be a whole number >= 0, got 1e+20");
    bad([](nlohmann::json& c) { c["classes"][0]["obj_id"] = 8.5; }, "\"obj_id\" must be a whole number >= 0, got 8.5");
    bad([](nlohmann::json& c) { c["classes"][0]["index"] = -1e12; }, "\"index\" must be a whole number >= 0");
    bad([](nlohmann::json& c) { c["input_size"] = 1e300; }, "\"input_size\" must be a whole number >= 0, got 1e+300");
    bad([](nlohmann::json& c) { c["input_size"] = 48; }, "\"input_size\" must be a positive multiple of 32, got 48");
  }
  SUBCASE("images of unexpected type or channels, bad scales") {
    Detector det(dir / "probe.onnx");
    CHECK_THROWS_WITH_AS(det.run(cv::Mat(), {1.0}), doctest::Contains("empty image"), sand::Error);
    CHECK_THROWS_WITH_AS(det.run(cv::Mat(100, 100, CV_8UC1, cv::Scalar(0)), {1.0}), doctest::Contains("1 channel"), sand::Error);
    CHECK_THROWS_WITH_AS(det.run(cv::Mat(100, 100, CV_16UC3, cv::Scalar(0)), {1.0}), doctest::Contains("8-bit colour"), sand::Error);
    CHECK_THROWS_WITH_AS(det.run(cv::Mat(100, 100, CV_8UC3, cv::Scalar(0)), {0.0}), doctest::Contains("must be > 0"), sand::Error);
    CHECK_THROWS_WITH_AS(det.run(cv::Mat(100, 100, CV_8UC3, cv::Scalar(0)), {200.0}), doctest::Contains("too large"), sand::Error);
    CHECK_NOTHROW(det.run(cv::Mat(100, 100, CV_8UC4, cv::Scalar(0)), {1.0}));
    DecodeOptions o;
    o.obj_ids = {5};
    CHECK_THROWS_WITH_AS(decode_boxes(det.run(cv::Mat(300, 300, CV_8UC3), {1.0}), det.config(), o),
                         doctest::Contains("not a class"), sand::Error);
  }
  SUBCASE("the command line") {
    std::string out;
    cv::imwrite((dir / "gray.png").string(), cv::Mat(64, 64, CV_8UC1, cv::Scalar(9)));
    const std::string model = " --model " + (dir / "probe.onnx").string();
    CHECK(sand::test::run_sand("detect --rgb " + (dir / "gray.png").string() + model + " --out " + (dir / "b.json").string(), out) == 2);
    CHECK(out.find("sand: error: ") != std::string::npos);
    CHECK(out.find("1 channel") != std::string::npos);
    cv::imwrite((dir / "colour.png").string(), cv::Mat(64, 64, CV_8UC3, cv::Scalar(9, 9, 9)));
    CHECK(sand::test::run_sand("detect --rgb " + (dir / "colour.png").string() + " --model " + (dir / "x.onnx").string() +
                               " --out " + (dir / "b.json").string(), out) == 2);
    CHECK(out.find("no such detector model") != std::string::npos);
  }
}

TEST_CASE("detector: sand detect writes boxes that sand estimate reads, and a heatmap picture") {
  const fs::path dir = sand::test::temp_dir("det_cli");
  python("reference.py probe-model --out " + (dir / "probe.onnx").string());
  std::string out;
  const std::string args = "detect --dataset " + sand::test::ycbv() + " --scene 0 --frame 1 --model " +
                           (dir / "probe.onnx").string() + " --objects 100 --top-k 50 --out " + (dir / "b.json").string() +
                           " --heatmaps " + (dir / "h.png").string();
  const int rc = sand::test::run_sand(args, out);
  INFO(out);
  REQUIRE(rc == 0);
  const BoxMap boxes = read_boxes_json(dir / "b.json");
  REQUIRE(boxes.count(100));
  CHECK(boxes.at(100).size() == 50u);
  for (size_t i = 1; i < boxes.at(100).size(); ++i) CHECK(boxes.at(100)[i - 1].c >= boxes.at(100)[i].c);
  for (const Box& b : boxes.at(100)) {
    CHECK(b.xmin >= 0);
    CHECK(b.xmax <= 640);
    CHECK(b.ymax <= 480);
  }
  const cv::Mat h = cv::imread((dir / "h.png").string());
  CHECK(h.cols > 7 * 100);  // seven levels side by side
}

TEST_CASE("make-train-data: deterministic by seed, labels agree with the images") {
  const fs::path dir = sand::test::temp_dir("det_data");
  TrainDataOptions o;
  o.objects = find_train_objects({sand::test::assets() / "ycbv-real" / "models", sand::test::assets() / "lmo-models" / "models"}, {0, 100});
  REQUIRE(o.objects.size() == 14u);
  CHECK_THROWS_WITH_AS(find_train_objects({sand::test::assets() / "ycbv-real" / "models", sand::test::assets() / "lmo-models" / "models"}, {}),
                       doctest::Contains("already taken"), sand::Error);
  o.objects.resize(3);
  o.per_class = 2;
  o.background = 2;
  o.size = 96;
  make_train_data(o, dir / "a");
  make_train_data(o, dir / "b");
  o.seed = 2;
  make_train_data(o, dir / "c");
  CHECK_THROWS_WITH_AS(make_train_data(o, dir / "c"), doctest::Contains("already holds"), sand::Error);
  const std::string la = slurp(dir / "a" / "labels.csv");
  CHECK(la == slurp(dir / "b" / "labels.csv"));
  CHECK(la != slurp(dir / "c" / "labels.csv"));
  CHECK(slurp(dir / "a" / "images" / "000001.png") == slurp(dir / "b" / "images" / "000001.png"));
  // Rows: 3 classes x 2 then 2 backgrounds; boxes inside the crop with the bin of their shape.
  const std::vector<double> c(kAspectLog2Centres.begin(), kAspectLog2Centres.end());
  int n = 0;
  for (const auto& f : label_rows(la)) {
    CAPTURE(f[0]);
    REQUIRE(f.size() == 12u);
    CHECK(f[10] == "render");
    const int cls = std::stoi(f[1]);
    CHECK(cls == (n < 6 ? n / 2 + 1 : 0));
    const cv::Mat img = cv::imread((dir / "a" / f[0]).string(), cv::IMREAD_UNCHANGED);
    CHECK(img.cols == 96);
    CHECK(img.channels() == 3);
    if (cls > 0) {
      CHECK(std::stoi(f[2]) == o.objects[static_cast<size_t>(cls - 1)].obj_id);
      const int x0 = std::stoi(f[4]), y0 = std::stoi(f[5]), x1 = std::stoi(f[6]), y1 = std::stoi(f[7]);
      CHECK(0 <= x0);
      CHECK(x0 < x1);
      CHECK(x1 <= 96);
      CHECK(y1 <= 96);
      CHECK(std::stoi(f[3]) == aspect_bin(x1 - x0, y1 - y0, c));
      CHECK(std::stod(f[8]) >= o.min_visib - 1e-3);
      CHECK(std::stod(f[9]) <= 1.0);
      CHECK(std::stod(f[9]) >= 0.3);  // 0.4 x S by the projected box; the visible box may shrink a little
    } else {
      CHECK(f[3] == "-1");
    }
    ++n;
  }
  CHECK(n == 8);
}

TEST_CASE("training tool smoke test: make-train-data, train.py one epoch, calibration, provenance, ONNX export, loaded by sand") {
  const fs::path dir = sand::test::temp_dir("det_train");
  std::string out;
  const std::string models = (sand::test::assets() / "ycbv-real" / "models").string();
  int rc = sand::test::run_sand("make-train-data --out " + (dir / "data").string() + " --models " + models +
                                " --per-class 3 --background 4 --seed 5 --quiet", out);
  INFO(out);
  REQUIRE(rc == 0);
  REQUIRE(sand::test::run_sand("make-train-data --out " + (dir / "calib").string() + " --models " + models +
                                   " --per-class 4 --background 6 --seed 6 --quiet", out) == 0);
  python("train.py --data " + (dir / "data").string() + " --calib " + (dir / "calib").string() + " --out " +
         (dir / "smoke.onnx").string() + " --epochs 1 --batch 8 --width 0.0625 --seed 1 --threads 2" +
         " --recipe '{\"seed\": \"5\"}' --commit abc123");
  const nlohmann::json cfg = nlohmann::json::parse(slurp(dir / "smoke.json"));
  CHECK(cfg["classes"].size() == 6u);
  CHECK(cfg["validation"]["class_acc"].is_number());
  CHECK(cfg["data"]["images"] == 22);
  CHECK(cfg["training"]["epochs_run"] == 1);
  // Provenance: folders as given, the recipe and commit as passed, SHA-256 of the data folder
  // (each file in sorted relative-path order: path, NUL, bytes) and of each class's model file,
  // computed here with our own SHA-256, not train.py's hashlib.
  CHECK(cfg["data"]["folder"] == (dir / "data").string());
  CHECK(cfg["provenance"]["recipe"] == nlohmann::json{{"seed", "5"}});
  CHECK(cfg["provenance"]["commit"] == "abc123");
  const auto folder_hash = [](const fs::path& root) {
    std::vector<std::string> rel;
    for (const auto& e : fs::recursive_directory_iterator(root))
      if (e.is_regular_file()) rel.push_back(fs::relative(e.path(), root).string());
    std::sort(rel.begin(), rel.end());
    Sha256 h;
    for (const std::string& r : rel) {
      h.update(r);
      h.update(std::string_view("\0", 1));
      h.update(slurp(root / r));
    }
    const auto d = h.final();
    return to_hex(d);
  };
  CHECK(cfg["data"]["sha256"] == folder_hash(dir / "data"));
  for (const auto& c : cfg["classes"]) {
    CAPTURE(c.dump());
    CHECK(c["sha256"] == sha256_file_hex(fs::path(models) / c["model"].get<std::string>()));
  }
  // Calibration on the held-out folder: half fitted, half measured; figures in range.
  const nlohmann::json& cal = cfg["calibration"];
  CHECK(cal["folder"] == (dir / "calib").string());
  CHECK(cal["sha256"] == folder_hash(dir / "calib"));
  CHECK(cal["fit_images"].get<int>() + cal["test_images"].get<int>() == 30);
  CHECK(cal["temperature"].get<double>() > 0.2);
  CHECK(cal["temperature"].get<double>() < 9);
  CHECK(cal["before"]["temperature"] == 1.0);
  for (const char* k : {"before", "after"}) {
    CAPTURE(k);
    CHECK(cal[k]["ece_top"].get<double>() >= 0);
    CHECK(cal[k]["ece_top"].get<double>() <= 1);
    int n = 0;
    for (const auto& bin : cal[k]["reliability"]) n += bin["n"].get<int>();
    CHECK(n == cal["test_images"].get<int>());
  }
  Detector det(dir / "smoke.onnx");
  const Pyramid p = det.run(cv::imread((sand::test::assets() / "ycbv-real" / "test" / "000000" / "rgb" / "000001.png").string()), {0.5});
  CHECK(p.levels.at(0).geometry.rows == 1);  // 240 rows: floor(240 / 32) - 6
  CHECK(p.levels.at(0).geometry.cols == 4);  // 320 columns: floor(320 / 32) - 6
  double sum = 0;
  for (int k = 0; k <= 6; ++k) sum += p.levels[0].class_at(k, 0, 0);
  CHECK(sum == doctest::Approx(1.0).epsilon(1e-4));
}

// Bug fixed: crops cut from one scene share its objects, background and lighting, and train.py
// split them per crop, so near-copies sat on both sides (a model trained so scored 0.94 on its
// validation crops, 0.80 on crops of fresh scenes). Now whole scenes are held out.
TEST_CASE("train.py holds out whole scenes: no scene has crops on both sides of the split") {
  const fs::path dir = sand::test::temp_dir("det_split");
  std::string out;
  const std::string models = (sand::test::assets() / "ycbv-real" / "models").string();
  REQUIRE(sand::test::run_sand("make-scenes --quiet --seed 31 --scenes 4 --width 320 --height 240 --models " + models +
                                   " --out " + (dir / "ds").string(), out) == 0);
  REQUIRE(sand::test::run_sand("make-train-data --quiet --models " + models + " --scenes " + (dir / "ds").string() +
                                   " --scene-fraction 0.5 --per-class 6 --background 6 --size 64 --seed 3 --out " +
                                   (dir / "data").string(), out) == 0);
  std::set<int> in_csv;
  int rendered = 0;
  for (const auto& f : label_rows(slurp(dir / "data" / "labels.csv"))) {
    REQUIRE(f.size() == 12u);
    if (f[10] == "scene") in_csv.insert(std::stoi(f[11]));
    else rendered += 1;
  }
  REQUIRE(in_csv.size() >= 2);  // 4 scenes of 3-6 objects: most classes have instances
  REQUIRE(rendered > 0);
  python("train.py --data " + (dir / "data").string() + " --out " + (dir / "split.onnx").string() +
         " --epochs 1 --batch 8 --width 0.0625 --seed 1 --threads 2 --val-fraction 0.25");
  const nlohmann::json cfg = nlohmann::json::parse(slurp(dir / "split.json"));
  const auto train = cfg["data"]["scenes_train"].get<std::vector<int>>();
  const auto val = cfg["data"]["scenes_val"].get<std::vector<int>>();
  CHECK_FALSE(train.empty());
  CHECK_FALSE(val.empty());
  std::set<int> both(train.begin(), train.end());
  for (int s : val) CHECK_FALSE(both.count(s));  // disjoint
  both.insert(val.begin(), val.end());
  CHECK(both == in_csv);
  CHECK(cfg["data"]["val"].get<int>() > 0);
  CHECK(cfg["data"]["train"].get<int>() + cfg["data"]["val"].get<int>() == cfg["data"]["images"].get<int>());
}

// The shipped model (tools/train_detector.sh wrote it; CI does not train). Two checks that can
// fail: on fresh crops of the training distribution (seeds the training never saw; scene crops
// as the model's JSON says it was trained, from fresh scenes) the class of each crop's single cell
// is right about as often as the held-out validation recorded in the model's JSON said, within
// 2.5 standard errors of 210 crops (0.075 at an accuracy near 0.77). The crops here have
// procedural backgrounds only (CI does not install the photograph packages; 30 % of the training
// backgrounds were procedural). Models so far: 0.933 recorded / no scene crops; 0.906 recorded /
// 0.871 here (scene crops, procedural backgrounds); 0.766 recorded / 0.733 here (the
// photographic recipe, whose validation crops hold photographs, occluders and camera effects).
// On the bundled real frames every present object has a good box (IoU > 0.5 with bbox_visib)
// among its 300 best, the mug among its 20 best (what the models reached: see docs/detector.md;
// the synthetic-to-real gap is large).
TEST_CASE("detector: the shipped model classifies fresh training-like crops and boxes the real objects") {
  const fs::path onnx = sand::test::assets() / "detector" / "sand_fcn.onnx";
  Detector det(onnx);
  const DetectorConfig& cfg = det.config();
  std::vector<int> ids;
  for (const auto& c : cfg.classes) ids.push_back(c.obj_id);
  CHECK(ids == std::vector<int>{5, 8, 9, 10, 14, 21, 101, 105, 106, 108, 109, 110, 111, 112});
  const int S = cfg.input_size;

  const fs::path dir = sand::test::temp_dir("det_shipped");
  TrainDataOptions o;
  o.objects = find_train_objects({sand::test::assets() / "ycbv-real" / "models", sand::test::assets() / "lmo-models" / "models"}, {0, 100});
  o.per_class = 14;
  o.background = 14;
  o.size = S;
  o.seed = 90210;
  const nlohmann::json model_json = nlohmann::json::parse(slurp(fs::path(onnx).replace_extension(".json")));
  const nlohmann::json& gen = model_json.at("data").at("generator");
  if (gen.contains("scenes") && !gen["scenes"].is_null() && gen.value("scene_fraction", 0.0) > 0) {
    std::string out;
    REQUIRE(sand::test::run_sand("make-scenes --out " + (dir / "scenes").string() + " --seed 90210 --scenes 8 --quiet", out) == 0);
    o.scenes = dir / "scenes";
    o.scene_fraction = gen["scene_fraction"].get<double>();
  }
  make_train_data(o, dir / "crops");
  int n = 0, right = 0;
  for (const auto& f : label_rows(slurp(dir / "crops" / "labels.csv"))) {
    const std::string& file = f.at(0);
    const std::string& cls = f.at(1);
    const Pyramid p = det.run(cv::imread((dir / "crops" / file).string()), {1.0});
    REQUIRE(p.levels.at(0).geometry.rows == 1);
    int best = 0;
    for (int k = 1; k <= static_cast<int>(cfg.classes.size()); ++k)
      if (p.levels[0].class_at(k, 0, 0) > p.levels[0].class_at(best, 0, 0)) best = k;
    right += best == std::stoi(cls);
    ++n;
  }
  REQUIRE(n == 15 * 14);
  const double acc = double(right) / n;
  const double recorded = model_json.at("validation").at("class_acc").get<double>();
  MESSAGE("shipped model, fresh crops: class accuracy " << acc << " (its validation recorded " << recorded << ")");
  CHECK(acc >= recorded - 0.075);

  const BopDataset ds(sand::test::ycbv());
  for (int im : {1, 2}) {
    const Frame f = ds.load_frame(0, im);
    DetectOptions opt;
    opt.decode.obj_ids = {8, 14, 21};
    opt.decode.top_k = 300;
    const Detection d = detect(det, f.rgb, opt);
    const BoxMap gt = gt_boxes(f, read_gt_info_boxes(ds.scene_dir(0) / "scene_gt_info.json", im));
    for (int id : {8, 14, 21}) {
      CAPTURE(im);
      CAPTURE(id);
      double best = 0, best20 = 0;
      const auto& list = d.boxes.at(id);
      for (size_t k = 0; k < list.size(); ++k) {
        const double v = sand::box_iou(list[k], gt.at(id).at(0));
        best = std::max(best, v);
        if (k < 20) best20 = std::max(best20, v);
      }
      CHECK(best > 0.5);
      if (id == 14) CHECK(best20 > 0.5);
    }
  }
}

// The background images' near misses (train_data.hpp, kNearMiss*): every object placed is small,
// off-centre or seen in part, and the parts (larger than the crop) are there, about half of the
// backgrounds (kNearMissShare of them hold near misses, 1-3 each, kNearMissPartShare of those
// parts). The fill column says which: the largest near miss's long side / S.
TEST_CASE("make-train-data: background near misses are small, off-centre or parts larger than the crop") {
  const fs::path dir = sand::test::temp_dir("det_near");
  TrainDataOptions o;
  o.objects = find_train_objects({sand::test::assets() / "ycbv-real" / "models"}, {0});
  o.objects.resize(3);
  o.per_class = 0;
  o.background = 60;
  o.size = 48;
  make_train_data(o, dir / "a");
  int none = 0, parts = 0, smaller = 0;
  const auto in = [](double v, const std::array<double, 2>& r) { return v >= r[0] - 1e-3 && v <= r[1] + 1e-3; };
  for (const auto& f : label_rows(slurp(dir / "a" / "labels.csv"))) {
    CAPTURE(f[0]);
    CHECK(f[1] == "0");
    const double fill = std::stod(f[9]);
    if (fill == 0) {
      ++none;
    } else if (fill > 1.0) {
      CHECK(in(fill, kNearMissPart));
      ++parts;
    } else {
      CHECK((in(fill, kNearMissSmall) || in(fill, kNearMissOff)));
      ++smaller;
    }
  }
  MESSAGE("60 backgrounds: " << none << " without objects, " << smaller << " with small or off-centre ones, " << parts << " with parts");
  CHECK(none >= 8);     // expected 20 of 60
  CHECK(parts >= 16);   // expected 28
  CHECK(smaller >= 4);  // expected 12
}

TEST_CASE("make-train-data --scenes: crops around a synthetic scene's instances, deterministic, labels inside the crop") {
  const fs::path dir = sand::test::temp_dir("det_scenes");
  std::string out;
  REQUIRE(sand::test::run_sand("make-scenes --quiet --seed 77 --scenes 1 --views 2 --out " +
                                   (dir / "ds").string(), out) == 0);
  const BopDataset ds(dir / "ds");
  std::set<int> present;
  for (const auto& [im, list] : ds.scene_gt(0))
    for (const auto& g : list) present.insert(g.obj_id);
  TrainDataOptions o;
  o.objects = find_train_objects({sand::test::assets() / "ycbv-real" / "models", sand::test::assets() / "lmo-models" / "models"}, {0, 100});
  o.per_class = 3;
  o.background = 24;
  o.size = 64;
  o.scenes = dir / "ds";
  o.scene_fraction = 1.0;
  make_train_data(o, dir / "a");
  make_train_data(o, dir / "b");
  const std::string la = slurp(dir / "a" / "labels.csv");
  CHECK(la == slurp(dir / "b" / "labels.csv"));
  CHECK(slurp(dir / "a" / "images" / "000000.png") == slurp(dir / "b" / "images" / "000000.png"));
  const nlohmann::json meta = nlohmann::json::parse(slurp(dir / "a" / "dataset.json"));
  CHECK(meta["scene_fraction"] == 1.0);
  // Positives of classes with instances are scene crops (visib_fract written as 1); their box
  // lies in the crop with a fill in [fill_min, fill_max] unless the crop edge cut it.
  int scene_crops = 0, backgrounds_from_scenes = 0, parts = 0;
  for (const auto& f : label_rows(la)) {
    CAPTURE(f[0]);
    REQUIRE(f.size() == 12u);
    const int cls = std::stoi(f[1]);
    CHECK(f[11] == (f[10] == "scene" ? "0" : "-1"));  // the dataset's one scene
    if (cls == 0 && f[10] == "scene") {
      // A clear window (fill 0) or a part of an instance, as much larger than the window as
      // sand::detector::kNearMissPart says.
      ++backgrounds_from_scenes;
      const double fill = std::stod(f[9]);
      if (fill > 0) {
        ++parts;
        CHECK(fill >= kNearMissPart[0] - 1e-3);
        CHECK(fill <= kNearMissPart[1] + 1e-3);
      }
      continue;
    }
    if (cls == 0) continue;
    CHECK(f[10] == (present.count(std::stoi(f[2])) ? "scene" : "render"));
    if (f[10] != "scene") continue;
    ++scene_crops;
    const int x0 = std::stoi(f[4]), y0 = std::stoi(f[5]), x1 = std::stoi(f[6]), y1 = std::stoi(f[7]);
    CHECK(0 <= x0);
    CHECK(x0 < x1);
    CHECK(x1 <= 64);
    CHECK(y1 <= 64);
    CHECK(std::stod(f[9]) <= o.fill_max + 1.0 / 64);
    const bool cut = x0 == 0 || y0 == 0 || x1 == 64 || y1 == 64;
    if (!cut) CHECK(std::stod(f[9]) >= o.fill_min - 1.0 / 64);
  }
  CHECK(scene_crops == 3 * static_cast<int>(present.size()));
  CHECK(backgrounds_from_scenes > 0);  // 20 tries per background: most find a clear window
  CHECK(parts > 0);
  CHECK(parts < backgrounds_from_scenes);
  o.scenes = dir / "nothing";
  CHECK_THROWS_AS(make_train_data(o, dir / "c"), sand::Error);
}

// The shipped model comes from the committed script: its JSON records the recipe the script ran
// with, and the script's recipe lines today hold the same values; the figures the training and
// calibration recorded agree with that recipe (seeds, counts, sizes, epochs), the data folders
// are named relative to the run folder (not a path of one machine), the data's SHA-256 and the
// commit are recorded, and each class names its model file and that file's SHA-256.
TEST_CASE("detector: the shipped configuration records tools/train_detector.sh's recipe, data checksums and commit") {
  const std::string script = slurp(fs::path(SAND_ASSETS_DIR) / ".." / "tools" / "train_detector.sh");
  const size_t a = script.find("# --- recipe"), b = script.find("# --- end recipe ---");
  REQUIRE(a != std::string::npos);
  REQUIRE(b != std::string::npos);
  std::map<std::string, std::string> recipe;
  std::istringstream block(script.substr(a, b - a));
  for (std::string line; std::getline(block, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream words(line);
    for (std::string w; words >> w;) {
      const size_t eq = w.find('=');
      REQUIRE(eq != std::string::npos);
      recipe[w.substr(0, eq)] = w.substr(eq + 1);
    }
  }
  REQUIRE(recipe.size() >= 10u);
  const nlohmann::json cfg = nlohmann::json::parse(slurp(sand::test::assets() / "detector" / "sand_fcn.json"));
  const nlohmann::json& recorded = cfg.at("provenance").at("recipe");
  for (const auto& [k, v] : recipe) {
    CAPTURE(k);
    REQUIRE(recorded.contains(k));
    CHECK(recorded[k].get<std::string>() == v);
  }
  CHECK(recorded.size() == recipe.size());
  const auto num = [&](const std::string& k) { return std::stod(recipe.at(k)); };
  const nlohmann::json& gen = cfg.at("data").at("generator");
  const nlohmann::json& cal = cfg.at("calibration");
  CHECK(gen.at("seed").get<double>() == num("seed"));
  CHECK(gen.at("per_class").get<double>() == num("per_class"));
  CHECK(gen.at("background").get<double>() == num("background"));
  CHECK(gen.at("size").get<double>() == num("size"));
  CHECK(cfg.at("input_size").get<double>() == num("size"));
  CHECK(gen.at("scene_fraction").get<double>() == doctest::Approx(num("scene_fraction")));
  CHECK(gen.at("photo_fraction").get<double>() == doctest::Approx(num("photo_fraction")));
  CHECK(gen.at("patch_fraction").get<double>() == doctest::Approx(num("patch_fraction")));
  CHECK(gen.at("fill").at(0).get<double>() == doctest::Approx(num("fill_min")));
  CHECK(gen.at("fill").at(1).get<double>() == doctest::Approx(num("fill_max")));
  CHECK(gen.at("centre_jitter").get<double>() == doctest::Approx(num("jitter")));
  CHECK(cal.at("generator").at("fill") == gen.at("fill"));
  CHECK(cfg.at("width").get<double>() == doctest::Approx(num("width")));
  CHECK(cfg.at("training").at("epochs").get<double>() == num("epochs"));
  CHECK(cfg.at("seed").get<double>() == num("seed"));
  CHECK(cfg.at("data").at("folder") == "train_data");
  CHECK(gen.at("scenes") == "scenes");
  CHECK(cal.at("folder") == "calib_data");
  CHECK(cal.at("generator").at("seed").get<double>() == num("calib_seed"));
  CHECK(cal.at("generator").at("per_class").get<double>() == num("calib_per_class"));
  CHECK(cal.at("generator").at("background").get<double>() == num("calib_background"));
  CHECK(cal.at("temperature").get<double>() > 0);
  // The calibration photographs are not the training ones.
  std::set<std::string> train_photos;
  for (const auto& p : gen.at("photos")) train_photos.insert(p.get<std::string>());
  CHECK_FALSE(train_photos.empty());
  for (const auto& p : cal.at("generator").at("photos")) CHECK_FALSE(train_photos.count(p.get<std::string>()));
  const auto is_sha256 = [](const nlohmann::json& j) {
    const std::string s = j.get<std::string>();
    return s.size() == 64 && s.find_first_not_of("0123456789abcdef") == std::string::npos;
  };
  CHECK(is_sha256(cfg.at("data").at("sha256")));
  CHECK(is_sha256(cal.at("sha256")));
  const std::string commit = cfg.at("provenance").at("commit").get<std::string>();
  CHECK(commit.size() >= 40u);
  CHECK(commit.substr(0, 40).find_first_not_of("0123456789abcdef") == std::string::npos);
  for (const auto& c : cfg.at("classes")) {
    CAPTURE(c.dump());
    CHECK(is_sha256(c.at("sha256")));
    const int id = c.at("obj_id").get<int>();
    const fs::path model = id > 100 ? sand::test::assets() / "lmo-models" / "models" / c.at("model").get<std::string>()
                                    : sand::test::assets() / "ycbv-real" / "models" / c.at("model").get<std::string>();
    CHECK(fs::exists(model));
    CHECK(c.at("model").get<std::string>() == "obj_" + bop_id6(id > 100 ? id - 100 : id) + model.extension().string());
  }
}

// Photograph backgrounds: a folder holding one PNG and one GIMP pattern, both of a colour no
// procedural background favours (magenta: red and blue high, green low); with photo_fraction 1
// the background images take it (through white balance, exposure and the response curve, the
// hue survives), with no photographs they do not; the pattern reader reads the pixels the test
// wrote; bad places are clear errors.
TEST_CASE("make-train-data --photos: backgrounds from photographs and GIMP patterns, deterministic, clear errors") {
  const fs::path dir = sand::test::temp_dir("det_photos");
  fs::create_directories(dir / "photos" / "sub");
  cv::Mat png(300, 400, CV_8UC3, cv::Scalar(200, 40, 210));  // BGR
  cv::randu(png(cv::Rect(0, 0, 200, 150)), cv::Scalar(170, 20, 180), cv::Scalar(230, 60, 240));
  REQUIRE(cv::imwrite((dir / "photos" / "a.png").string(), png));
  {  // GIMP pattern, 3 bytes per pixel, 40 x 30 RGB (220, 30, 190), name "m"
    std::ofstream pat(dir / "photos" / "sub" / "b.pat", std::ios::binary);
    const auto word = [&](uint32_t v) { for (int s = 24; s >= 0; s -= 8) pat.put(static_cast<char>((v >> s) & 0xff)); };
    word(26), word(1), word(40), word(30), word(3);
    pat << "GPAT" << "m" << '\0';
    for (int i = 0; i < 40 * 30; ++i) pat.put(static_cast<char>(220)), pat.put(static_cast<char>(30)), pat.put(static_cast<char>(190));
  }
  std::ofstream(dir / "photos" / "notes.txt") << "not an image\n";
  const std::vector<fs::path> photos = find_photos({dir / "photos"});
  REQUIRE(photos.size() == 2u);
  CHECK(photos[0].filename() == "a.png");
  CHECK(photos[1].filename() == "b.pat");
  CHECK(find_photos({dir / "photos" / "sub" / "b.pat"}).size() == 1u);
  CHECK_THROWS_WITH_AS(find_photos({dir / "nowhere"}), doctest::Contains("no such folder or image"), sand::Error);
  fs::create_directories(dir / "empty");
  CHECK_THROWS_WITH_AS(find_photos({dir / "empty"}), doctest::Contains("no .jpg"), sand::Error);
  CHECK_THROWS_WITH_AS(find_photos({dir / "photos" / "notes.txt"}), doctest::Contains("not a .jpg"), sand::Error);

  TrainDataOptions o;
  o.objects = find_train_objects({sand::test::assets() / "ycbv-real" / "models"}, {});
  o.objects.resize(1);
  o.per_class = 0;
  o.background = 24;
  o.size = 64;
  o.patch_fraction = 0;
  // Of the backgrounds no part of an object covers (fill <= 1: none, or small or off-centre ones).
  const auto magenta_share = [&](const fs::path& data) {
    int n = 0, magenta = 0;
    for (const auto& f : label_rows(slurp(data / "labels.csv"))) {
      if (std::stod(f.at(9)) > 1.0) continue;
      const cv::Scalar m = cv::mean(cv::imread((data / f[0]).string(), cv::IMREAD_COLOR));
      magenta += m[0] > m[1] + 60 && m[2] > m[1] + 60;
      ++n;
    }
    REQUIRE(n >= 8);
    return double(magenta) / n;
  };
  make_train_data(o, dir / "none");
  o.photos = photos;
  o.photo_fraction = 1.0;
  make_train_data(o, dir / "a");
  make_train_data(o, dir / "b");
  CHECK(slurp(dir / "a" / "labels.csv") == slurp(dir / "b" / "labels.csv"));
  for (const char* im : {"000000.png", "000007.png", "000023.png"})
    CHECK(slurp(dir / "a" / "images" / im) == slurp(dir / "b" / "images" / im));
  const double with = magenta_share(dir / "a"), without = magenta_share(dir / "none");
  MESSAGE("magenta backgrounds: " << with << " with the photographs, " << without << " without");
  CHECK(with >= 0.75);  // some hold 1-3 small or off-centre objects
  CHECK(without <= 0.25);
  const nlohmann::json meta = nlohmann::json::parse(slurp(dir / "a" / "dataset.json"));
  CHECK(meta.at("photos").size() == 2u);
  CHECK(meta.at("photo_fraction").get<double>() == 1.0);
  o.photos = {dir / "photos" / "notes.png"};
  CHECK_THROWS_WITH_AS(make_train_data(o, dir / "c"), doctest::Contains("cannot read the photograph"), sand::Error);
}
