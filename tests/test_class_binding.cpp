// Detector classes bound to a dataset's models by content (detector/include/sand/detector/
// class_binding.hpp): the binding rules on small files of known SHA-256 (the FIPS example
// messages), and the command line on a real BOP LM-O layout (ids 1..12, the models as they
// come) that the shipped detector, trained with LM-O as 101..112, must work on without a map.
#include <doctest/doctest.h>

#include <fstream>
#include <set>
#include <string>

#include <opencv2/imgcodecs.hpp>

#include "sand/core/json_file.hpp"
#include "sand/detector/class_binding.hpp"
#include "sand/engine/error.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/results.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using namespace sand::detector;
using sand::test::error_of;
using sand::test::run_sand;

namespace {

// FIPS 180 example digests: of "abc" and of the empty message.
const char* kAbc = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
const char* kEmpty = "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855";

ClassInfo cls(int index, int obj_id, const std::string& name, const std::string& model, const std::string& sha) {
  ClassInfo c;
  c.index = index;
  c.obj_id = obj_id;
  c.name = name;
  c.model = model;
  c.sha256 = sha;
  return c;
}

// Two classes trained as 101 ("abc") and 102 (empty file), and a models folder whose files
// 7 = "abc", 3 = "", 9 = "xyz" (no class's).
struct Fixture {
  fs::path dir = sand::test::temp_dir("bind");
  DetectorConfig config;
  std::map<int, fs::path> files;
  Fixture() {
    config.file = dir / "det.json";
    config.classes = {cls(1, 101, "ape", "obj_000001.ply", kAbc), cls(2, 102, "can", "obj_000005.ply", kEmpty)};
    add(7, "abc");
    add(3, "");
    add(9, "xyz");
  }
  void add(int id, const std::string& bytes) {
    const fs::path f = dir / ("obj_00000" + std::to_string(id) + ".ply");
    sand::test::write_file(f, bytes);
    files[id] = f;
  }
  ClassBinding bind(const std::string& map = "") const { return bind_classes(config, dir, files, parse_class_map(map)); }
};

std::string joined(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += l + "\n";
  return s;
}

}  // namespace

TEST_CASE("class binding: by content, whatever the ids; boxes renamed to the dataset's ids") {
  Fixture f;
  const ClassBinding b = f.bind();
  REQUIRE(b.classes.size() == 2u);
  CHECK(b.classes[0].obj_id == 7);
  CHECK(b.classes[0].by == BoundBy::sha256);
  CHECK(b.classes[1].obj_id == 3);
  CHECK(b.obj_ids() == std::vector<int>{7, 3});
  CHECK(b.id_map() == std::map<int, int>{{101, 7}, {102, 3}});
  // The heatmap picture's rows name the dataset's ids (they named the training ids before).
  CHECK(heatmap_row_labels(f.config, {102, 101}, b.id_map()) == std::vector<std::string>{"max over classes", "3 can", "7 ape"});
  CHECK(heatmap_row_labels(f.config, {101}) == std::vector<std::string>{"max over classes", "101 ape"});
  CHECK(b.unbound_models == std::vector<int>{9});
  CHECK(b.class_id(7) == 101);
  CHECK(b.class_id(3) == 102);
  CHECK_FALSE(b.class_id(9));
  CHECK_FALSE(b.class_id(101));  // the training id means nothing to this dataset
  sand::BoxMap by_class{{101, {sand::Box{1, 2, 3, 4, 0.5}}}, {102, {sand::Box{5, 6, 7, 8, 0.25}}}};
  const sand::BoxMap out = b.to_dataset_ids(by_class);
  REQUIRE(out.size() == 2u);
  CHECK(sand::test::same_box(out.at(7).at(0), by_class.at(101).at(0)));
  CHECK(sand::test::same_box(out.at(3).at(0), by_class.at(102).at(0)));
  // The model no class is bound to is named; all classes bound: no "skipped" line, no warning.
  const std::string notes = joined(b.notes());
  CHECK(notes.find("bound to no detector class") != std::string::npos);
  CHECK(notes.find("9 (obj_000009.ply)") != std::string::npos);
  CHECK(notes.find("skipped") == std::string::npos);
  CHECK(notes.find("warning") == std::string::npos);
  // One byte changed: the class binds to nothing and is named as skipped.
  f.add(7, "abd");
  const ClassBinding e = f.bind();
  CHECK_FALSE(e.classes[0].obj_id);
  CHECK(e.obj_ids() == std::vector<int>{3});
  CHECK(e.id_map() == std::map<int, int>{{102, 3}});
  CHECK(e.unbound_models == std::vector<int>{7, 9});
  CHECK(e.to_dataset_ids(by_class).size() == 1u);
  const std::string n2 = joined(e.notes());
  CHECK(n2.find("skipped: ape (obj_000001.ply)") != std::string::npos);
}

TEST_CASE("class binding: the classes to decode for given dataset ids, for all, and the errors") {
  Fixture f;
  const ClassBinding b = f.bind();
  // Dataset ids 7 and 3 are the configuration's 101 and 102, in the order asked.
  CHECK(b.classes_to_decode({3, 7}) == std::vector<int>{102, 101});
  CHECK(b.classes_to_decode({}) == std::vector<int>{101, 102});
  // Model 9 has no class; 101 is a training id, not one of the dataset's.
  for (int id : {9, 101}) {
    INFO("id ", id);
    const std::string e = error_of([&] { (void)b.classes_to_decode({7, id}); });
    CHECK(e.find("object " + std::to_string(id) + " is not a class of the detector") != std::string::npos);
    CHECK(e.find("--class-map CLASS=" + std::to_string(id)) != std::string::npos);
  }
  // Nothing bound: asking for every class is an error, not an empty decode (which decodes all).
  f.add(7, "abd");
  f.add(3, "q");
  const ClassBinding none = f.bind();
  CHECK(none.obj_ids().empty());
  CHECK(error_of([&] { (void)none.classes_to_decode({}); }).find("no model is bound to a class of the detector") !=
        std::string::npos);
}

TEST_CASE("class binding: --class-map wins over hashes; conflicts and unknown names are errors") {
  Fixture f;
  // By name or by model file name; the map binds over the hash.
  ClassBinding b = f.bind("ape=9");
  CHECK(b.classes[0].obj_id == 9);
  CHECK(b.classes[0].by == BoundBy::class_map);
  CHECK(b.classes[1].obj_id == 3);
  CHECK(b.unbound_models == std::vector<int>{7});
  b = f.bind(" obj_000005.ply = 9 , ape=none");
  CHECK_FALSE(b.classes[0].obj_id);
  CHECK(b.classes[1].obj_id == 9);
  CHECK(b.unbound_models == std::vector<int>{3, 7});
  // Two classes on one model: the map's and a hash's.
  CHECK(error_of([&] { (void)f.bind("can=7"); }).find("are both bound to model 7") != std::string::npos);
  CHECK_NOTHROW((void)f.bind("can=7,ape=none"));
  // Unknown class, unknown id, a class twice, a model file name two classes share.
  CHECK(error_of([&] { (void)f.bind("cat=7"); }).find("is named \"cat\"") != std::string::npos);
  CHECK(error_of([&] { (void)f.bind("ape=42"); }).find("has no model 42") != std::string::npos);
  CHECK(error_of([&] { (void)f.bind("ape=9,obj_000001.ply=3"); }).find("mapped twice") != std::string::npos);
  Fixture g;
  g.config.classes[1].model = "obj_000001.ply";
  CHECK(error_of([&] { (void)g.bind("obj_000001.ply=9"); }).find("is the model file of 2 classes") != std::string::npos);
  // A model twice in the dataset (identical files): which is the class's is for the map to say.
  f.add(8, "abc");
  CHECK(error_of([&] { (void)f.bind(); }).find("matches 2 models") != std::string::npos);
  b = f.bind("ape=8");
  CHECK(b.classes[0].obj_id == 8);
  CHECK(b.unbound_models == std::vector<int>{7, 9});
  // Two classes with the same hash (one model trained twice) bind one model: an error.
  Fixture h;
  h.config.classes[1].sha256 = kAbc;
  CHECK(error_of([&] { (void)h.bind(); }).find("are both bound to model 7") != std::string::npos);
}

TEST_CASE("class binding: the map's syntax") {
  CHECK(parse_class_map("").empty());
  const auto m = parse_class_map("025_mug=3,lmo-models/obj_000001=none,obj_000005.ply=12");
  REQUIRE(m.size() == 3u);
  CHECK(m[0].klass == "025_mug");
  CHECK(m[0].obj_id == 3);
  CHECK(m[1].klass == "lmo-models/obj_000001");
  CHECK_FALSE(m[1].obj_id);
  CHECK(m[2].obj_id == 12);
  for (const char* bad : {"025_mug", "=3", "025_mug=", "025_mug=x", "025_mug=-1", "a=1,,b=2", "a=99999999999"}) {
    CAPTURE(bad);
    CHECK(error_of([&] { (void)parse_class_map(bad); }).find("class map: ") == 0);
  }
}

TEST_CASE("class binding: a configuration without hashes binds by obj_id, with a warning") {
  Fixture f;
  f.config.classes = {cls(1, 7, "seven", "", ""), cls(2, 100, "hundred", "", "")};
  const ClassBinding b = f.bind();
  CHECK(b.classes[0].obj_id == 7);
  CHECK(b.classes[0].by == BoundBy::obj_id);
  CHECK_FALSE(b.classes[1].obj_id);
  CHECK(b.legacy().size() == 2u);
  CHECK(b.obj_ids() == std::vector<int>{7});
  // As before class binding, an id the configuration names is asked for even without a model.
  CHECK(b.class_id(100) == 100);
  CHECK(b.to_dataset_ids({{100, {sand::Box{0, 0, 1, 1, 1}}}}).count(100) == 1u);
  const std::string notes = joined(b.notes());
  CHECK(notes.find("warning: 2 class(es)") != std::string::npos);
  CHECK(notes.find("no \"sha256\"") != std::string::npos);
  CHECK(notes.find("bound to no detector class") != std::string::npos);  // 3 and 9
}

namespace {

// A BOP layout with the LM-O models as they come (obj_000001.ply ..., ids 1..12) and one frame:
// the real YCB-Video colour and depth image of assets/ycbv-real frame 1 with its camera (the
// frame is only something to run on; no LM-O object is in it).
fs::path lmo_layout(const std::string& tag) {
  const fs::path root = sand::test::temp_dir(tag) / "lmo";
  const fs::path src = sand::test::assets() / "lmo-models";
  fs::create_directories(root / "models");
  for (const auto& e : fs::directory_iterator(src / "models")) fs::copy_file(e.path(), root / "models" / e.path().filename());
  const fs::path ycbv = sand::test::assets() / "ycbv-real" / "test" / "000000";
  const fs::path scene = root / "test" / "000000";
  fs::create_directories(scene / "rgb");
  fs::create_directories(scene / "depth");
  fs::copy_file(ycbv / "rgb" / "000001.png", scene / "rgb" / "000001.png");
  fs::copy_file(ycbv / "depth" / "000001.png", scene / "depth" / "000001.png");
  nlohmann::json cam = sand::read_json_file(ycbv / "scene_camera.json");
  sand::write_json_file(scene / "scene_camera.json", nlohmann::json{{"1", cam["1"]}});
  return root;
}

const std::set<int> kLmoIds{1, 5, 6, 8, 9, 10, 11, 12};

}  // namespace

TEST_CASE("class binding cli: a real LM-O layout (ids 1..12) runs sand detect and sand estimate without a class map") {
  const fs::path ds = lmo_layout("bind_lmo");
  const fs::path dir = ds.parent_path();
  std::string out;
  int rc = run_sand("detect --dataset " + ds.string() + " --top-k 20 --out " + (dir / "b.json").string(), out);
  INFO(out);
  REQUIRE(rc == 0);
  CHECK(out.find("error") == std::string::npos);
  const sand::BoxMap boxes = sand::read_boxes_json(dir / "b.json");
  std::set<int> ids;
  for (const auto& [id, list] : boxes) {
    ids.insert(id);
    CHECK(list.size() == 20u);
  }
  CHECK(ids == kLmoIds);  // every LM-O class, under the dataset's ids (not 101..112)
  // The six YCB-Video classes have no model here: named, on one line.
  const size_t line = out.find("detector classes bound to no model of");
  REQUIRE(line != std::string::npos);
  const std::string skipped = out.substr(line, out.find('\n', line) - line);
  for (const char* name : {"006_mustard_bottle", "009_gelatin_box", "010_potted_meat_can", "011_banana", "025_mug", "061_foam_brick"})
    CHECK(skipped.find(name) != std::string::npos);
  CHECK(skipped.find("lmo-models") == std::string::npos);
  CHECK(out.find("bound to no detector class") == std::string::npos);  // every model has its class

  // Both stages, the classes stage 1 picks by itself; small filter settings (the poses are not
  // the point: the objects stage 2 looks for and their ids are).
  const std::string small = " --particles 16 --presence 0 --min-peak 0" +
                            sand::test::filter_config("\"max_iterations\": 2, \"tile_size\": 32, \"proposals\": 64");
  rc = run_sand("estimate --quiet --dataset " + ds.string() + " --scene 0 --frame 1 --boxes detector" + small +
                    " --out-json " + (dir / "r.json").string(), out);
  INFO(out);
  REQUIRE(rc == 0);
  const auto frames = sand::read_results_json(dir / "r.json");
  REQUIRE(frames.size() == 1u);
  std::set<int> looked;
  for (const auto& o : frames[0].objects) looked.insert(o.estimate.obj_id);
  CHECK(looked == kLmoIds);
}

TEST_CASE("class binding cli: --class-map, its errors, and an edited model that no longer binds") {
  const fs::path ds = lmo_layout("bind_map");
  const fs::path dir = ds.parent_path();
  const std::string detect = "detect --quiet --dataset " + ds.string() + " --top-k 10 --out " + (dir / "b.json").string();
  std::string out;
  // The mug's boxes under LM-O id 1 (its own model unbound there): the same boxes the mug class
  // gives on the YCB-Video frame the layout's image is.
  REQUIRE(run_sand("detect --quiet --dataset " + sand::test::ycbv() + " --objects 14 --top-k 10 --out " + (dir / "mug.json").string(), out) == 0);
  int rc = run_sand(detect + " --objects 1 --class-map 025_mug=1,obj_000001.ply=none", out);
  INFO(out);
  REQUIRE(rc == 0);
  const sand::BoxMap mapped = sand::read_boxes_json(dir / "b.json");
  const sand::BoxMap mug = sand::read_boxes_json(dir / "mug.json");
  REQUIRE(mapped.count(1));
  REQUIRE(mug.count(14));
  REQUIRE(mapped.at(1).size() == mug.at(14).size());
  for (size_t i = 0; i < mug.at(14).size(); ++i) CHECK(sand::test::same_box(mapped.at(1)[i], mug.at(14)[i]));
  // The ape class, unbound by the map, is named as skipped.
  CHECK(out.find("skipped: ") != std::string::npos);
  CHECK(out.find("lmo-models/obj_000001 (obj_000001.ply)") != std::string::npos);
  // Errors: two classes on one model, an unknown class, an id the dataset has no model of, a
  // class map without a dataset.
  sand::test::expect_sand_error(detect + " --class-map 025_mug=1", "are both bound to model 1");
  sand::test::expect_sand_error(detect + " --class-map 999_nothing=1", "is named \"999_nothing\"");
  sand::test::expect_sand_error(detect + " --class-map 025_mug=2", "has no model 2");
  sand::test::expect_sand_error("detect --rgb " + (ds / "test" / "000000" / "rgb" / "000001.png").string() + " --out " +
                                    (dir / "x.json").string() + " --class-map 025_mug=1",
                                "--class-map needs --dataset");
  // sand estimate takes the map in its configuration (detector.class_map), and binds by it.
  const fs::path cfg = dir / "map.json";
  sand::test::write_file(cfg, "{\"detector\": {\"class_map\": \"025_mug=1\"}}\n");
  sand::test::expect_sand_error("estimate --quiet --dataset " + ds.string() + " --boxes detector --config " + cfg.string(),
                                "are both bound to model 1");
  sand::test::write_file(cfg, "{\"detector\": {\"class_map\": \"025_mug\"}}\n");
  sand::test::expect_sand_error("estimate --quiet --dataset " + ds.string() + " --boxes detector --config " + cfg.string(),
                                "class map: \"025_mug\" has no '='");
  sand::test::write_file(cfg, "{\"detector\": {\"class_map\": 3}}\n");
  sand::test::expect_sand_error("estimate --quiet --dataset " + ds.string() + " --config " + cfg.string(), "must be a string");

  // One byte of obj_000005.ply changed: the can's class binds to nothing, both are named.
  const fs::path can = ds / "models" / "obj_000005.ply";
  std::string bytes = sand::test::read_file(can);
  REQUIRE(bytes.size() > 1000);
  bytes.back() = static_cast<char>(bytes.back() ^ 1);
  sand::test::write_file(can, bytes);
  rc = run_sand(detect, out);
  INFO(out);
  REQUIRE(rc == 0);
  std::set<int> ids;
  for (const auto& [id, list] : sand::read_boxes_json(dir / "b.json")) ids.insert(id);
  std::set<int> expected = kLmoIds;
  expected.erase(5);
  CHECK(ids == expected);
  const size_t line = out.find("detector classes bound to no model of");
  REQUIRE(line != std::string::npos);
  CHECK(out.substr(line, out.find('\n', line) - line).find("lmo-models/obj_000005 (obj_000005.ply)") != std::string::npos);
  CHECK(out.find("bound to no detector class (stage 1 finds none of them): 5 (obj_000005.ply)") != std::string::npos);
  // Asked for by id, it is a clear error; the map binds it again.
  sand::test::expect_sand_error(detect + " --objects 5", "no class is bound to model 5");
  REQUIRE(run_sand(detect + " --objects 5 --class-map lmo-models/obj_000005=5", out) == 0);
  CHECK(sand::read_boxes_json(dir / "b.json").count(5) == 1u);
}
