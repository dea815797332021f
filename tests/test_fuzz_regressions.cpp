// The inputs of fuzz/regressions/<harness>/ (tools/fuzz.sh's harnesses, fuzz/): each once made a
// reader do something undefined (UBSan: a cast of a value the type cannot hold), accept a value
// it cannot hold, throw an error that did not name the file, or allocate gigabytes. Each must now
// be one sand::Error naming the file and the value; and every file there must be listed here, so that a new
// regression input cannot go untested.
#include <doctest/doctest.h>

#include <filesystem>
#include <functional>
#include <map>
#include <set>
#include <string>

#include "sand/engine/error.hpp"
#include "sand/eval/eval.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/frame_files.hpp"
#include "sand/io/model_points.hpp"
#include "sand/io/results.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using sand::test::error_of;

namespace {

fs::path regressions() { return sand::test::assets().parent_path() / "fuzz" / "regressions"; }

// A copy of the real dataset with `file` as test/000000/<name>.
fs::path dataset_with(const fs::path& file, const std::string& name) {
  const fs::path ds = sand::test::dataset_copy("fuzzreg");
  fs::copy_file(file, ds / "test/000000" / name, fs::copy_options::overwrite_existing);
  return ds;
}

struct Case {
  std::function<std::string(const fs::path&)> run;  // the reader's error message on the file
  std::string named;                                  // the file whose name the message must hold
  std::string needle;                                 // what it must say
};

// Per regression file (harness/name): how the reader is run on it, and the error it must give.
std::map<std::string, std::function<Case(const fs::path&)>> cases() {
  const auto scene_gt = [](const std::string& needle) {
    return [needle](const fs::path& f) {
      const fs::path ds = dataset_with(f, "scene_gt.json");
      const std::string gt = (ds / "test/000000/scene_gt.json").string();
      return Case{[ds](const fs::path&) { return error_of([&] { (void)sand::BopDataset(ds).scene_gt(0); }); }, gt, needle};
    };
  };
  const auto direct = [](std::function<void(const fs::path&)> read, const std::string& needle) {
    return [read, needle](const fs::path& f) {
      return Case{[read](const fs::path& p) { return error_of([&] { read(p); }); }, f.string(), needle};
    };
  };
  const auto results = [](const fs::path& p) { (void)sand::read_results_file(p); };
  return {
      {"bop_json/gt_obj_id_1e12.json", scene_gt("frame \"1\" entry 0 \"obj_id\" must be a whole number >= 0, got 1000000000000.0")},
      {"bop_json/gt_t_1e300.json", scene_gt("frame \"1\" entry 0 \"cam_t_m2c\" 1e+300 mm is out of range")},
      {"bop_json/gt_info_count.json",
       [](const fs::path& f) {
         const fs::path ds = dataset_with(f, "scene_gt_info.json");
         const std::string info = (ds / "test/000000/scene_gt_info.json").string();
         return Case{[ds](const fs::path&) {
                       const sand::BopDataset d(ds);
                       return error_of([&] { (void)sand::gt_boxes(d, d.load_frame(0, 1)); });
                     },
                     info, "frame 1 has 2 entries, scene_gt.json 3"};
       }},
      {"io_json/camera_width_1e30.json", direct([](const fs::path& p) {
         double scale = 0;
         (void)sand::read_camera_file(p, scale);
       }, "\"width\" must be a whole number of pixels > 0, got 1e+30")},
      {"io_json/results_iterations_-1.json", direct(results, "frame 0 object 0 \"iterations\" must be a whole number in [0, 4294967295], got -1")},
      {"io_json/results_scene_id_1e40.json", direct(results, "frame 0 \"scene_id\" must be a whole number in [0, 2147483647], got 1e+40")},
      {"io_json/results_t_1e300.json", direct(results, "frame 0 object 0 \"t_m\" must hold 3 finite numbers (single precision)")},
      {"mesh_ply/points_1e300.xyz", direct([](const fs::path& p) { (void)sand::load_model_points(p); },
                                           "line 2 is not three finite numbers x y z")},
      {"results_csv/t_1e300.csv", direct(results, "line 2: t: 1e+300 mm is out of range")},
      // A 142-byte TIFF (named .png: OpenCV goes by the bytes) whose header claims 14850 x 65281
      // 32-bit pixels: the decoder allocated 3.9 GB before reading any of them.
      {"image/tiff_14850x65281.png", direct([](const fs::path& p) { (void)sand::read_depth_png(p, 0.1); },
                                            "TIFF image of 14850 x 65281 pixels is larger than sand reads")},
      // A TIFF whose directory gives ImageLength twice, 65281 then 1: the size check read the
      // last, libtiff the first, and the decoder allocated 3.9 GB again.
      {"image/tiff_image_length_twice.png", direct([](const fs::path& p) { (void)sand::read_depth_png(p, 0.1); },
                                                   "TIFF header gives ImageLength twice")},
      // An OpenEXR header whose attribute name holds a newline: the message quoted it as it was.
      {"image/exr_attribute_newline.png", direct([](const fs::path& p) { (void)sand::read_depth_png(p, 0.1); },
                                                 "OpenEXR header attribute \"????\" runs past the end of the file")},
  };
}

}  // namespace

TEST_CASE("fuzz regressions: each input that once broke a reader is now one error naming the file and the value") {
  const auto table = cases();
  std::set<std::string> seen;
  for (const auto& entry : fs::recursive_directory_iterator(regressions())) {
    if (!entry.is_regular_file()) continue;
    const std::string key = fs::relative(entry.path(), regressions()).generic_string();
    CAPTURE(key);
    seen.insert(key);
    const auto it = table.find(key);
    REQUIRE_MESSAGE(it != table.end(), "a regression input without a case here");
    const Case c = it->second(entry.path());
    const std::string msg = c.run(entry.path());
    CAPTURE(msg);
    CHECK(msg.find(c.named) != std::string::npos);
    CHECK(msg.find(c.needle) != std::string::npos);
    CHECK(msg.find('\n') == std::string::npos);
  }
  CHECK(seen.size() == table.size());  // and no case whose file is gone
}
