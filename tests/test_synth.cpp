// The synthetic benchmark generator (sand make-scenes): the sensor model's statistics and holes,
// stable resting poses, non-interpenetrating placement, determinism, and BOP validity of what it
// writes (read back by BopDataset, ground truth consistent with the written depth and masks).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <map>
#include <set>

#include <opencv2/imgcodecs.hpp>

#include "sand/detector/class_binding.hpp"
#include "sand/engine/cpu_raster.hpp"
#include "sand/engine/error.hpp"
#include "sand/io/bop.hpp"
#include "sand/synth/placement.hpp"
#include "sand/synth/scene_writer.hpp"
#include "sand/synth/sensor_model.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using namespace sand;
using namespace sand::synth;

namespace {

PinholeCamera test_camera(int w, int h) { return {575.0, 575.0, (w - 1) / 2.0, (h - 1) / 2.0}; }

// A plane at depth z0 seen by `cam`, tilted by `tilt` radians about the image's vertical axis.
DepthImage plane(int w, int h, const PinholeCamera& cam, double z0, double tilt = 0.0) {
  DepthImage d{w, h, std::vector<float>(static_cast<size_t>(w) * h)};
  // Plane through (0, 0, z0) with normal (sin t, 0, -cos t): points p with n.p = n.(0,0,z0).
  const glm::dvec3 n(std::sin(tilt), 0, -std::cos(tilt));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const glm::dvec3 ray((x - cam.cx) / cam.fx, (y - cam.cy) / cam.fy, 1.0);
      const double t = glm::dot(n, glm::dvec3(0, 0, z0)) / glm::dot(n, ray);
      d.depth[static_cast<size_t>(y) * w + x] = static_cast<float>(t);
    }
  return d;
}

std::vector<ObjectSpec> small_set() { return select_objects(default_object_set(test::assets()), {101, 108, 8, 14}); }

GeneratorOptions small_options() {
  GeneratorOptions o;
  o.width = 160;
  o.height = 120;
  o.scenes = 1;
  o.min_objects = 3;
  o.max_objects = 4;
  o.texture_size = 128;
  return o;
}

}  // namespace

TEST_CASE("synth sensor: axial noise on a flat plane has the model's standard deviation") {
  const int w = 320, h = 240;
  const PinholeCamera cam = test_camera(w, h);
  SensorModelParams p;
  p.dropout_prob = 0;
  p.dropout_blobs_per_mpx = 0;
  for (double z : {0.7, 1.0, 2.0}) {
    CAPTURE(z);
    Rng rng(derive_seed(7, static_cast<uint64_t>(z * 100)));
    const DepthImage out = apply_sensor_model(plane(w, h, cam, z), cam, p, rng);
    double sum = 0, sum2 = 0;
    size_t n = 0;
    for (float v : out.depth)
      if (v > 0) {
        sum += v - z;
        sum2 += (v - z) * (v - z);
        ++n;
      }
    REQUIRE(n > static_cast<size_t>(w * h * 9 / 10));
    const double count = static_cast<double>(n);
    const double mean = sum / count, sd = std::sqrt(sum2 / count - mean * mean);
    // At the centre the ray is the normal; at the border of a 320 px image theta is 15 degrees,
    // where the angle term of sigma_z is < 1% of it.
    const double model = axial_sigma(p, z, 0.0);
    CHECK(sd == doctest::Approx(model).epsilon(0.10));
    CHECK(std::abs(mean) < 0.1 * model);
  }
}

TEST_CASE("synth sensor: depth is quantised in 1/8 pixel disparity steps") {
  const int w = 64, h = 48;
  const PinholeCamera cam = test_camera(w, h);
  SensorModelParams p;
  Rng rng(3);
  const DepthImage out = apply_sensor_model(plane(w, h, cam, 1.3, 0.5), cam, p, rng);
  size_t n = 0;
  for (float v : out.depth) {
    if (v <= 0) continue;
    const double steps = cam.fx * p.baseline_m / v / p.disparity_step_px;
    CHECK(std::abs(steps - std::round(steps)) < 2e-3);
    ++n;
  }
  CHECK(n > 0);
  CHECK(quantisation_step(p, 575.0, 1.0) == doctest::Approx(0.0029).epsilon(0.02));
}

TEST_CASE("synth sensor: holes in the projector's shadow, at grazing angles and out of range") {
  SensorModelParams p;
  p.noise = false;
  p.edge_band_px = 0;
  const int w = 200, h = 100;
  const PinholeCamera cam = test_camera(w, h);
  SUBCASE("shadow left of a near box, width fx b (1/z_near - 1/z_far)") {
    DepthImage d = plane(w, h, cam, 1.5);
    for (int y = 30; y < 70; ++y)
      for (int x = 100; x < 140; ++x) d.depth[static_cast<size_t>(y) * w + x] = 0.8f;
    Rng rng(1);
    const DepthImage out = apply_sensor_model(d, cam, p, rng);
    const int band = static_cast<int>(cam.fx * p.baseline_m * (1 / 0.8 - 1 / 1.5));  // 25 px
    REQUIRE(band == 25);
    for (int y = 31; y < 69; ++y) {
      CAPTURE(y);
      for (int x = 100 - band + 1; x < 100; ++x) CHECK(out.at(x, y) == 0.0f);  // shadowed
      CHECK(out.at(100 - band - 2, y) > 0.0f);                                 // lit again
      for (int x = 140; x < 140 + band; ++x) CHECK(out.at(x, y) > 0.0f);       // right side lit
      CHECK(out.at(120, y) > 0.0f);                                            // the box itself
    }
  }
  SUBCASE("grazing angle") {
    Rng rng(2);
    const DepthImage steep = apply_sensor_model(plane(w, h, cam, 1.0, 80 * M_PI / 180), cam, p, rng);
    const DepthImage fine = apply_sensor_model(plane(w, h, cam, 1.0, 60 * M_PI / 180), cam, p, rng);
    CHECK(steep.at(w / 2, h / 2) == 0.0f);
    CHECK(fine.at(w / 2, h / 2) > 0.0f);
  }
  SUBCASE("range") {
    Rng rng(3);
    CHECK(apply_sensor_model(plane(w, h, cam, 0.4), cam, p, rng).at(w / 2, h / 2) == 0.0f);
    CHECK(apply_sensor_model(plane(w, h, cam, 5.5), cam, p, rng).at(w / 2, h / 2) == 0.0f);
    CHECK(apply_sensor_model(plane(w, h, cam, 3.0), cam, p, rng).at(w / 2, h / 2) > 0.0f);
  }
  SUBCASE("same seed, same image; another seed, another") {
    SensorModelParams q;
    Rng a(5), b(5), c(6);
    const DepthImage d = plane(w, h, cam, 1.2, 0.3);
    const DepthImage da = apply_sensor_model(d, cam, q, a), db = apply_sensor_model(d, cam, q, b),
                     dc = apply_sensor_model(d, cam, q, c);
    CHECK(da.depth == db.depth);
    CHECK(da.depth != dc.depth);
  }
}

TEST_CASE("synth placement: stable poses of a box are its faces, the largest first") {
  const Mesh box = test::box_mesh({0.05f, 0.03f, 0.01f});
  const std::vector<StablePose> poses = stable_poses(box);
  REQUIRE(poses.size() == 6);
  double total = 0;
  for (const StablePose& p : poses) total += p.probability;
  CHECK(total == doctest::Approx(1.0));
  for (int i = 0; i < 2; ++i) {
    CHECK(std::abs(poses[static_cast<size_t>(i)].up.z) == doctest::Approx(1.0).epsilon(1e-6));
    CHECK(poses[static_cast<size_t>(i)].height == doctest::Approx(0.01).epsilon(1e-4));
  }
  CHECK(poses[4].probability < poses[2].probability);  // the small +-x faces last
  CHECK(std::abs(poses[5].up.x) == doctest::Approx(1.0).epsilon(1e-6));
}

TEST_CASE("synth placement: the real models rest stably, touch the table and do not interpenetrate") {
  // Loaded once: doctest runs the test case again for each subcase.
  static const SceneGenerator gen(default_object_set(test::assets()), GeneratorOptions{});
  const std::vector<ObjectSpec>& set = gen.objects();
  const GeneratorOptions& o = gen.options();
  SUBCASE("every model's most likely pose is stable: its centre of mass above the contact polygon") {
    for (size_t i = 0; i < set.size(); ++i) {
      CAPTURE(set[i].name);
      const Mesh& m = gen.meshes()[i];
      REQUIRE(!gen.stable_poses()[i].empty());
      const glm::dmat4 T = resting_pose(m, gen.stable_poses()[i][0], 0.3, {0, 0});
      std::vector<glm::dvec2> contact;
      double lowest = 1e9;
      for (const glm::vec3& v : m.positions) {
        const glm::dvec4 q = T * glm::dvec4(glm::dvec3(v), 1);
        lowest = std::min(lowest, q.z);
        if (q.z < 0.002) contact.emplace_back(q.x, q.y);
      }
      CHECK(std::abs(lowest) < 1e-6);
      const glm::dvec4 c = T * glm::dvec4(centre_of_mass(m), 1);
      const Polygon hull = convex_hull_2d(contact);
      REQUIRE(hull.size() >= 3);
      CHECK(polygon_separation(hull, Polygon{glm::dvec2(c.x, c.y)}) < 0);  // inside
    }
  }
  SUBCASE("scenes 0-9: objects on the table, footprints apart (a 1 mm occupancy grid)") {
    for (int s = 0; s < 10; ++s) {
      CAPTURE(s);
      const SceneGenerator::Layout l = gen.layout(s);
      CHECK(l.placements.size() >= 3);
      CHECK(l.placements.size() <= 8);
      std::map<std::pair<long, long>, size_t> owner;
      size_t clashes = 0;
      for (size_t k = 0; k < l.placements.size(); ++k) {
        const Mesh& m = gen.meshes()[l.placements[k].model];
        double lowest = 1e9;
        const auto mark = [&](const glm::dvec4& q) {
          const auto cell = std::make_pair(std::lround(std::floor(q.x * 1000)), std::lround(std::floor(q.y * 1000)));
          const auto [it, fresh] = owner.emplace(cell, k);
          clashes += !fresh && it->second != k;
        };
        for (size_t t = 0; t + 2 < m.indices.size(); t += 3) {
          glm::dvec3 c(0.0);
          for (int j = 0; j < 3; ++j) c += glm::dvec3(m.positions[m.indices[t + static_cast<size_t>(j)]]) / 3.0;
          mark(l.placements[k].T_table_obj * glm::dvec4(c, 1));
        }
        for (const glm::vec3& v : m.positions) {
          const glm::dvec4 q = l.placements[k].T_table_obj * glm::dvec4(glm::dvec3(v), 1);
          lowest = std::min(lowest, q.z);
          mark(q);
        }
        CHECK(lowest > -1e-6);   // nothing below the table
        CHECK(lowest < 1e-3);    // touches it within 1 mm
        for (size_t j = 0; j < k; ++j)
          CHECK(polygon_separation(l.placements[k].footprint, l.placements[j].footprint) >= o.placement.min_gap - 1e-9);
      }
      CHECK(clashes == 0);
    }
  }
}

TEST_CASE("synth scenes: same seed gives a byte-identical dataset, BopDataset reads it, ground truth fits the depth") {
  const fs::path a = test::temp_dir("synth_a"), b = test::temp_dir("synth_b");
  for (const fs::path& out : {a, b}) {
    SceneGenerator gen(small_set(), small_options());
    gen.begin(out);
    auto renderer = cpu_scene_renderer();
    const SceneResult r = gen.write_scene(0, out, *renderer);
    gen.finish(out, std::span(&r, 1));
  }
  CHECK(sand::test::check_same_files(a, b) > 15);

  const BopDataset ds(a);
  CHECK(ds.models().size() == 4);
  CHECK(ds.model_info(14).name == "025_mug");
  CHECK(ds.model_info(108).name == "driller");
  // The models are their sources byte for byte, so the shipped detector's classes (trained with
  // these ids) bind to them by SHA-256 under the same ids (sand/detector/class_binding.hpp).
  CHECK(test::read_file(a / "models" / "obj_000108.ply") == test::read_file(test::assets() / "lmo-models" / "models" / "obj_000008.ply"));
  CHECK(test::read_file(a / "models" / "obj_000014.glb") == test::read_file(test::assets() / "ycbv-real" / "models" / "obj_000014.glb"));
  {
    const auto config = detector::read_detector_config(test::assets() / "detector" / "sand_fcn.json");
    std::set<int> ids;
    for (const auto& [id, info] : ds.models()) ids.insert(id);
    const auto binding = detector::bind_classes(config, a / "models", detector::model_files(a / "models", ids));
    CHECK(binding.obj_ids() == std::vector<int>{8, 14, 101, 108});  // the configuration's order
    for (const auto& c : binding.classes)
      if (c.obj_id) {
        CHECK(c.by == detector::BoundBy::sha256);
        CHECK(*c.obj_id == c.class_id);
      }
    CHECK(binding.unbound_models.empty());
  }
  REQUIRE(ds.scenes() == std::vector<int>{0});
  REQUIRE(ds.frames(0) == std::vector<int>{0});
  const Frame f = ds.load_frame(0, 0);
  CHECK(f.K.width == 160);
  CHECK(f.depth_scale == 0.1);
  REQUIRE(f.gt.size() >= 3);
  const auto info = ds.scene_gt_info(0);
  REQUIRE(info);
  REQUIRE(info->at(0).size() == f.gt.size());
  size_t good = 0, checked = 0;
  const SensorModelParams sensor;
  for (size_t k = 0; k < f.gt.size(); ++k) {
    CAPTURE(k);
    const cv::Mat mask = cv::imread((ds.scene_dir(0) / "mask" / ("000000_" + std::string(5, '0') + std::to_string(k) + ".png")).string(),
                                    cv::IMREAD_GRAYSCALE);
    REQUIRE(!f.mask_visib[k].empty());
    REQUIRE(!mask.empty());
    const double visib = cv::countNonZero(f.mask_visib[k]), all = cv::countNonZero(mask);
    const double vf = info->at(0)[k].visib_fract;
    CHECK(vf >= 0.0);
    CHECK(vf <= 1.0);
    CHECK(vf == doctest::Approx(all > 0 ? visib / all : 0.0));
    CHECK(cv::countNonZero(f.mask_visib[k] & ~mask) == 0);  // visible part inside the silhouette
    // The ground-truth pose rendered alone matches the written depth where visible and measured.
    const DepthImage r = cpu_render_image(load_mesh(ds.model_path(f.gt[k].obj_id)), f.gt[k].T_cam_obj, f.K);
    for (int y = 0; y < f.K.height; ++y)
      for (int x = 0; x < f.K.width; ++x) {
        const float d = f.depth.at(x, y), z = r.at(x, y);
        if (!f.mask_visib[k].at<uint8_t>(y, x) || d <= 0) continue;
        CHECK(z > 0);
        ++checked;
        good += std::abs(d - z) < 3 * axial_sigma(sensor, z, 0) + quantisation_step(sensor, f.K.cam.fx, z);
      }
  }
  // Lateral noise moves rims onto the background: most, not all, pixels agree.
  CHECK(checked > 500);
  CHECK(static_cast<double>(good) / static_cast<double>(checked) > 0.85);
}

TEST_CASE("synth scenes: scene k does not depend on how many scenes are made") {
  GeneratorOptions o = small_options();
  const SceneGenerator g1(small_set(), o);
  o.scenes = 50;
  o.views = 3;
  const SceneGenerator g2(small_set(), o);
  for (int s : {0, 3}) {
    const auto l1 = g1.layout(s), l2 = g2.layout(s);
    REQUIRE(l1.placements.size() == l2.placements.size());
    for (size_t k = 0; k < l1.placements.size(); ++k) CHECK(l1.placements[k].T_table_obj == l2.placements[k].T_table_obj);
  }
  CHECK(g1.layout(0).placements[0].T_table_obj != g1.layout(1).placements[0].T_table_obj);
}

TEST_CASE("synth scenes: the object set") {
  const std::vector<ObjectSpec> set = default_object_set(test::assets());
  REQUIRE(set.size() == 14);
  std::set<int> ids;
  for (const ObjectSpec& o : set) ids.insert(o.obj_id);
  CHECK(ids.size() == 14);
  CHECK(ids == std::set<int>{5, 8, 9, 10, 14, 21, 101, 105, 106, 108, 109, 110, 111, 112});
  CHECK(set[4].name == "025_mug");
  CHECK(set[11].info.contains("symmetries_discrete"));  // eggbox
  CHECK(set[5].info["symmetric"] == true);              // foam brick
  CHECK_THROWS_WITH_AS(select_objects(set, {5, 99}), doctest::Contains("unknown object id 99"), Error);
}

TEST_CASE("synth cli: sand make-scenes writes a dataset that sand estimate runs on with --boxes gt") {
  const fs::path out = test::temp_dir("synth_cli") / "ds";
  std::string log;
  REQUIRE(test::run_sand("make-scenes --seed 3 --scenes 2 --width 320 --height 240 --objects 101,108,5,14 --max-objects 3 "
                         "--renderer gpu --validation --out " + out.string(), log) == 0);
  INFO(log);
  CHECK(log.find("visib_fract") != std::string::npos);
  CHECK(log.find("[vulkan]") == std::string::npos);
  CHECK(fs::exists(out / "test/000001/scene_gt_info.json"));
  CHECK(fs::exists(out / "test_targets_bop19.json"));
  std::string est;
  const int rc = test::run_sand("estimate --quiet --dataset " + out.string() +
                                    " --scene 1 --frame 0 --boxes gt --particles 40" +
                                    test::filter_config("\"max_iterations\": 8"), est);
  INFO(est);
  CHECK(rc == 0);
  CHECK(est.find("obj_id") != std::string::npos);
}

TEST_CASE("synth cli: bad input gives a clear error and exit code 2") {
  const fs::path tmp = test::temp_dir("synth_bad");
  const auto expect_error = [](const std::string& args, const std::string& needle) {
    std::string out;
    const int rc = test::run_sand(args, out);
    INFO("sand ", args, " -> ", rc, ": ", out);
    CHECK(rc == 2);
    CHECK(out.find("sand: error: ") != std::string::npos);
    CHECK(out.find(needle) != std::string::npos);
  };
  SUBCASE("unknown object id") { expect_error("make-scenes --scenes 1 --objects 5,99 --out " + (tmp / "a").string(), "unknown object id 99"); }
  SUBCASE("malformed object list") { expect_error("make-scenes --scenes 1 --objects 5,x --out " + (tmp / "b").string(), "\"x\""); }
  SUBCASE("output under a file") {
    std::ofstream(tmp / "file") << "x";
    expect_error("make-scenes --scenes 1 --renderer cpu --objects 5,8,9 --out " + (tmp / "file" / "ds").string(), "cannot create");
  }
  SUBCASE("too few objects") { expect_error("make-scenes --scenes 1 --min-objects 0 --out " + (tmp / "c").string(), "--min-objects"); }
  SUBCASE("missing models folder") { expect_error("make-scenes --models /nonexistent/models --out " + (tmp / "d").string(), "/nonexistent/models"); }
}
