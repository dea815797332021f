// The library's entry points in process: sand::ModelLibrary, the frame readers
// (sand/io/frame_files.hpp), sand::Estimator (stage 2) and sand::Pipeline (both stages). What the
// command line adds to them (flags, tables, files) is tested through `sand estimate`.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>

#include <opencv2/imgcodecs.hpp>

#include "sand/baseline/baseline.hpp"
#include "sand/engine/error.hpp"
#include "sand/estimator.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/frame_files.hpp"
#include "sand/io/model_points.hpp"
#include "sand/pipeline.hpp"
#include "sand/stage2/observed_colour.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using sand::test::error_of;
using sand::test::write_file;
using sand::test::ycbv;

namespace {

// A configuration small enough for a test: few particles, proposals and iterations.
sand::EstimateConfig small_config(bool detector_boxes = false) {
  sand::EstimateConfig c = sand::preset_config(sand::WeightKind::sand, sand::SearchKind::sand, detector_boxes);
  c.filter.particles = 32;
  c.filter.proposals = 256;
  c.filter.max_iterations = 6;
  return c;
}

sand::ContextOptions validated() {
  sand::ContextOptions o;
  o.device = sand::resolve_device_request("");
  o.validation = true;
  return o;
}

fs::path frame_dir() { return fs::path(ycbv()) / "test/000000"; }

// Real frame 1 with its models and ground-truth boxes.
struct RealFrame1 {
  sand::BopDataset ds{ycbv()};
  sand::Frame frame = ds.load_frame(0, 1);
  sand::ModelLibrary models{ds};
  sand::BoxMap gt = sand::gt_boxes(ds, frame);
};

}  // namespace

TEST_CASE("models: a folder's ids are its obj_XXXXXX files, a dataset's its models_info; meshes load once") {
  const fs::path dir = sand::test::temp_dir("modellib");
  fs::copy_file(fs::path(ycbv()) / "models/obj_000021.glb", dir / "obj_000021.glb");
  fs::copy_file(fs::path(ycbv()) / "models/obj_000008.glb", dir / "obj_000077.glb");
  write_file(dir / "obj_12.glb", "not a model id");
  sand::ModelLibrary folder(dir);
  CHECK(folder.ids() == std::set<int>{21, 77});
  CHECK(folder.info(21) == nullptr);  // no models_info.json
  CHECK(folder.name(21).empty());
  const sand::Mesh& m = folder.mesh(21);
  CHECK(&folder.mesh(21) == &m);
  CHECK_FALSE(m.positions.empty());
  CHECK(error_of([&] { (void)folder.path(5); }).find("no model obj_000005") != std::string::npos);
  CHECK(error_of([&] { sand::ModelLibrary bad(dir / "none"); }).find("not a folder") != std::string::npos);
  // One rule for the file of an id, in a folder as in a dataset: .glb before .gltf before .ply.
  write_file(dir / "obj_000021.ply", "ply");
  CHECK(sand::find_model_file(dir, 21) == dir / "obj_000021.glb");
  CHECK(folder.path(21) == dir / "obj_000021.glb");
  fs::remove(dir / "obj_000021.glb");
  CHECK(sand::find_model_file(dir, 21) == dir / "obj_000021.ply");
  CHECK_FALSE(sand::find_model_file(dir, 5));

  const sand::BopDataset ds(ycbv());
  sand::ModelLibrary lib(ds);
  CHECK(lib.ids().size() == ds.models().size());
  REQUIRE(lib.info(14) != nullptr);
  CHECK(lib.name(14) == "025_mug");
  CHECK(lib.folder() == ds.root() / "models");
  // ADD's points: models_eval/ where the dataset has it.
  const auto eval = ds.model_eval_path(14);
  REQUIRE(eval);
  CHECK(lib.eval_points(14).size() == sand::load_model_points(*eval).size());
}

TEST_CASE("frame files: explicit files give the dataset's frame; bad cameras and arrays are clear errors") {
  const fs::path dir = sand::test::temp_dir("framefiles");
  const fs::path cam = dir / "camera.json";
  write_file(cam, R"({"cam_K": [1066.778, 0.0, 312.9869, 0.0, 1067.487, 241.3109, 0.0, 0.0, 1.0], "depth_scale": 0.1})");
  const sand::Frame f = sand::load_frame_files(frame_dir() / "depth/000001.png", cam, frame_dir() / "rgb/000001.png");
  const sand::Frame g = sand::BopDataset(ycbv()).load_frame(0, 1);
  CHECK(f.K.width == 640);  // from the colour image: the camera file has no size
  CHECK(f.depth.depth == g.depth.depth);
  CHECK(cv::norm(f.rgb, g.rgb, cv::NORM_INF) == 0);
  // Without a colour image the size must be in the file.
  CHECK(error_of([&] { (void)sand::load_frame_files(frame_dir() / "depth/000001.png", cam); }).find("no \"width\"") !=
        std::string::npos);
  write_file(dir / "bad.json", R"({"cam_K": [0, 0, 312, 0, 1067, 241, 0, 0, 1], "width": 640, "height": 480})");
  CHECK(error_of([&] { (void)sand::load_frame_files(frame_dir() / "depth/000001.png", dir / "bad.json"); })
            .find("with fx, fy > 0") != std::string::npos);
  write_file(dir / "scale.json", R"({"cam_K": [1066, 0, 312, 0, 1067, 241, 0, 0, 1], "width": 640, "height": 480, "depth_scale": -1})");
  CHECK(error_of([&] { (void)sand::load_frame_files(frame_dir() / "depth/000001.png", dir / "scale.json"); })
            .find("\"depth_scale\" must be > 0") != std::string::npos);
  // An 8-bit image is not depth.
  CHECK(error_of([&] { (void)sand::read_depth_file(frame_dir() / "rgb/000001.png", 1.0); }).find("16-bit PNG") !=
        std::string::npos);

  // From memory: the same checks as the files.
  sand::DepthImage d = g.depth;
  CHECK(sand::make_frame(d, g.K, g.rgb).depth.depth == g.depth.depth);
  d.depth[100 * 640 + 200] = std::nanf("");
  CHECK(error_of([&] { (void)sand::make_frame(d, g.K); }).find("depth at pixel (200, 100)") != std::string::npos);
  d.depth[100 * 640 + 200] = INFINITY;
  CHECK(error_of([&] { (void)sand::make_frame(d, g.K); }).find("depth at pixel (200, 100)") != std::string::npos);
  sand::Intrinsics small = g.K;
  small.width = 320;
  CHECK(error_of([&] { (void)sand::make_frame(g.depth, small); }).find("depth is 640x480, the camera is 320x") !=
        std::string::npos);
  sand::Intrinsics nofx = g.K;
  nofx.cam.fx = 0;
  CHECK(error_of([&] { (void)sand::make_frame(g.depth, nofx); }).find("fx and fy must be > 0") != std::string::npos);
  CHECK(error_of([&] { (void)sand::make_frame(g.depth, g.K, cv::Mat(480, 640, CV_8UC1)); }).find("3 channels") !=
        std::string::npos);
}

// Issue 26's untried bad input for explicit files (--depth, --rgb, --camera): one sand::Error each,
// naming the file and the value.
TEST_CASE("frame files: malformed --camera JSON, fx <= 0, +Inf depth, undecodable or 3-channel images name the file") {
  const fs::path dir = sand::test::temp_dir("framebad");
  const fs::path depth = frame_dir() / "depth/000001.png", rgb = frame_dir() / "rgb/000001.png";
  const auto expect = [](const std::string& e, const std::string& a, const std::string& b) {
    CAPTURE(e);
    CHECK(e.find(a) != std::string::npos);
    CHECK(e.find(b) != std::string::npos);
    CHECK(e.find('\n') == std::string::npos);
  };
  const auto camera_error = [&](const std::string& text) {
    const fs::path cam = dir / "camera.json";
    write_file(cam, text);
    return error_of([&] { (void)sand::load_frame_files(depth, cam, rgb); });
  };
  const std::string cam = (dir / "camera.json").string();
  SUBCASE("--camera JSON syntax") {
    expect(camera_error(R"({"cam_K": [1066.778, 0.0, 312.9869, 0.0, 1067.487,)"), cam, "malformed JSON");
    expect(camera_error("[1066.778, 0, 312.9, 0, 1067.4, 241.3, 0, 0, 1]"), cam, "\"cam_K\" must be 9 numbers");
    expect(camera_error(R"({"cam_K": "1066.778 0 312.9 0 1067.4 241.3 0 0 1"})"), cam, "\"cam_K\" must be 9 numbers");
  }
  SUBCASE("fx <= 0 or an entry that is not a number in --camera") {
    expect(camera_error(R"({"cam_K": [-1066.778, 0, 312.9, 0, 1067.4, 241.3, 0, 0, 1]})"), cam, "with fx, fy > 0");
    expect(camera_error(R"({"cam_K": [1066.778, 0, 312.9, 0, 0, 241.3, 0, 0, 1]})"), cam, "with fx, fy > 0");
    expect(camera_error(R"({"cam_K": [1e999, 0, 312.9, 0, 1067.4, 241.3, 0, 0, 1]})"), cam, "number overflow parsing '1e999'");
    expect(camera_error(R"({"cam_K": [1066.778, 0, "312.9", 0, 1067.4, 241.3, 0, 0, 1]})"), cam, "\"cam_K\" must hold finite numbers");
    expect(camera_error(R"({"cam_K": [1066.778, 0, null, 0, 1067.4, 241.3, 0, 0, 1]})"), cam, "\"cam_K\" must hold finite numbers");
  }
  SUBCASE("--camera width or height that is not a pixel count") {
    const std::string K = R"("cam_K": [1066.778, 0, 312.9, 0, 1067.4, 241.3, 0, 0, 1])";
    expect(camera_error("{" + K + R"(, "width": 1e30, "height": 480})"), cam, "\"width\" must be a whole number");
    expect(camera_error("{" + K + R"(, "width": 640, "height": 479.5})"), cam, "\"height\" must be a whole number");
    expect(camera_error("{" + K + R"(, "width": 640, "height": -480})"), cam, "\"height\" must be a whole number");
  }
  const fs::path good_cam = dir / "good.json";
  write_file(good_cam, R"({"cam_K": [1066.778, 0, 312.9869, 0, 1067.487, 241.3109, 0, 0, 1], "depth_scale": 0.1, "width": 640, "height": 480})");
  SUBCASE("+Inf depth in a float image") {
    cv::Mat d(480, 640, CV_32F, cv::Scalar(0.8f));
    d.at<float>(7, 300) = INFINITY;
    const fs::path tif = dir / "inf.tiff";
    REQUIRE(cv::imwrite(tif.string(), d));
    expect(error_of([&] { (void)sand::load_frame_files(tif, good_cam); }), tif.string(), "depth at pixel (300, 7) is inf");
  }
  SUBCASE("a depth file that does not decode") {
    write_file(dir / "d.png", "\x89PNG\r\n\x1a\n and no more");
    expect(error_of([&] { (void)sand::load_frame_files(dir / "d.png", good_cam); }), (dir / "d.png").string(),
           "PNG header has no IHDR chunk");
  }
  SUBCASE("8-bit, 3-channel or 4-channel depth") {
    for (const int type : {CV_8UC1, CV_16UC3, CV_16UC4, CV_32FC3}) {
      CAPTURE(type);
      const fs::path f = dir / (type == CV_32FC3 ? "d.tiff" : "d.png");
      REQUIRE(cv::imwrite(f.string(), cv::Mat(480, 640, type, cv::Scalar::all(8000))));
      expect(error_of([&] { (void)sand::load_frame_files(f, good_cam); }), f.string(), "depth must be a 16-bit PNG");
    }
  }
  SUBCASE("a colour image that does not decode") {
    std::string bytes = sand::test::read_file(rgb);
    bytes.resize(bytes.size() / 3);
    write_file(dir / "rgb.png", bytes);
    expect(error_of([&] { (void)sand::load_frame_files(depth, good_cam, dir / "rgb.png"); }), (dir / "rgb.png").string(),
           "cannot decode image");
  }
}

TEST_CASE("estimator: the filter's estimates in the order asked, absent objects with the reason, ADD against ground truth") {
  const sand::BopDataset ds(ycbv());
  const sand::Frame frame = ds.load_frame(0, 1);
  sand::ModelLibrary models(ds);
  const sand::BoxMap gt = sand::gt_boxes(ds, frame);
  REQUIRE(gt.count(21));
  const sand::EstimateConfig cfg = small_config();
  sand::Estimator est(cfg, validated());

  sand::BoxMap boxes;
  boxes[21] = gt.at(21);
  boxes[8] = {{700, 10, 800, 80, 0.9}};  // outside the 640 x 480 image
  sand::EstimateOptions opt;
  opt.objects = {21, 8, 14};  // 14: no box at all
  const sand::FrameEstimate e = est.estimate(frame, boxes, models, opt);
  REQUIRE(e.result.objects.size() == 3);
  CHECK(e.result.objects[0].estimate.obj_id == 21);
  CHECK(e.result.objects[1].estimate.reason == "every box lies outside the image");
  CHECK(e.result.objects[2].estimate.reason == "no box for this object");
  CHECK(e.result.objects[1].estimate.iterations == 0);
  CHECK(e.queries == 1);
  CHECK(e.result.objects[0].name == "061_foam_brick");
  CHECK(e.input_box.count(21) == 1);
  CHECK(e.input_box.count(8) == 0);
  // Evaluated against the frame's ground truth with the dataset's models_eval points.
  REQUIRE(e.result.objects[0].error_m);
  CHECK(e.result.objects[0].metric == "ADD-S");  // the foam brick is symmetric in models_info
  CHECK(std::isfinite(*e.result.objects[0].error_m));

  // The Estimator adds nothing to the filter but the seeds (config.seeds: sand::Baseline's FPFH
  // fit of each box): the same poses as ParticleFilter::estimate on the same query with those
  // seeds, colour and seed.
  REQUIRE(cfg.seeds.fpfh);
  sand::ParticleFilter filter(sand::test::gpu(), std::vector<sand::Mesh>{models.mesh(21)}, cfg.filter);
  const std::vector<glm::vec4> colour = sand::observed_colour(frame.rgb, frame.depth);
  const sand::Observation obs{&frame.depth, frame.K, &colour};
  std::vector<sand::ObjectQuery> q{{21, 0, sand::clip_boxes(gt.at(21), 640, 480)}};
  sand::BaselineParams bp;
  bp.method = sand::BaselineMethod::heatmap_fpfh;
  bp.boxes = cfg.filter.proposal_boxes;
  bp.seed = cfg.filter.seed;
  for (const sand::BaselineFit& f : sand::Baseline(bp).fit_each(frame, q[0].boxes, models.mesh(21)))
    q[0].seeds.push_back({f.box_index, f.T_cam_obj});
  CHECK(e.seeds == q[0].seeds.size());
  const std::vector<sand::ObjectEstimate> direct = filter.estimate(obs, q);
  REQUIRE(direct.size() == 1);
  CHECK(direct[0].T_cam_obj == e.result.objects[0].estimate.T_cam_obj);
  CHECK(direct[0].best_weight == e.result.objects[0].estimate.best_weight);
  CHECK(direct[0].iterations == e.result.objects[0].estimate.iterations);

  // Without objects: every id of the boxes, ascending; nothing to look for is an empty result.
  const sand::FrameEstimate all = est.estimate(frame, {{8, {{700, 10, 800, 80, 0.9}}}}, models);
  REQUIRE(all.result.objects.size() == 1);
  CHECK(all.queries == 0);
  CHECK(all.device.empty());
  CHECK(est.estimate(frame, {}, models).result.objects.empty());
  CHECK(error_of([&] { (void)est.estimate(frame, {{99, {{10, 10, 50, 50, 1.0}}}}, models); })
            .find("object 99 has no model in " + (ds.root() / "models").string()) != std::string::npos);
  CHECK(est.context().validation_errors() == 0);
}

TEST_CASE("estimator: the per-run model cache changes nothing; a filter from FilterModels is the filter from meshes") {
  const sand::BopDataset ds(ycbv());
  sand::ModelLibrary models(ds);
  const sand::EstimateConfig cfg = small_config();
  const sand::Frame f1 = ds.load_frame(0, 1), f2 = ds.load_frame(0, 2);
  const sand::BoxMap b1 = sand::gt_boxes(ds, f1), b2 = sand::gt_boxes(ds, f2);
  sand::EstimateOptions opt;
  opt.objects = {21, 14};
  REQUIRE(b1.count(21));
  REQUIRE(b2.count(21));

  // An estimator that saw frame 1 (and cached the models' LODs there) gives on frame 2 what a new
  // estimator gives on frame 2 alone.
  sand::Estimator warm(cfg, validated());
  (void)warm.estimate(f1, b1, models, opt);
  const sand::FrameEstimate again = warm.estimate(f2, b2, models, opt);
  sand::Estimator cold(cfg, validated());
  const sand::FrameEstimate fresh = cold.estimate(f2, b2, models, opt);
  REQUIRE(again.result.objects.size() == fresh.result.objects.size());
  for (size_t i = 0; i < fresh.result.objects.size(); ++i) {
    const sand::ObjectEstimate &a = again.result.objects[i].estimate, &b = fresh.result.objects[i].estimate;
    CHECK(a.obj_id == b.obj_id);
    CHECK(a.T_cam_obj == b.T_cam_obj);
    CHECK(a.best_weight == b.best_weight);
    CHECK(a.iterations == b.iterations);
    CHECK(sand::pose_json(a) == sand::pose_json(b));
  }

  // make_filter_model is what the filter makes of a mesh: the same LOD and albedo.
  const sand::Mesh& mesh = models.mesh(14);
  const sand::FilterModel m = sand::make_filter_model(mesh, cfg.filter.lod_triangles);
  sand::ParticleFilter from_mesh(sand::test::gpu(), std::vector<sand::Mesh>{mesh}, cfg.filter);
  sand::ParticleFilter from_model(sand::test::gpu(), std::vector<sand::FilterModel>{m}, cfg.filter);
  CHECK(from_mesh.lod(0).positions == m.lod.positions);
  CHECK(from_mesh.lod(0).indices == m.lod.indices);
  CHECK(from_mesh.albedo(0) == m.albedo);
  CHECK(from_model.lod(0).positions == m.lod.positions);
  CHECK(from_model.albedo(0) == m.albedo);
  CHECK(m.lod.triangle_count() <= cfg.filter.lod_triangles);

  sand::Mesh empty;
  empty.name = "nothing";
  CHECK(error_of([&] { (void)sand::make_filter_model(empty, 1000); }) == "model 'nothing' has no triangles");
  sand::FilterModel bad = m;
  bad.albedo.pop_back();
  CHECK(error_of([&] { sand::ParticleFilter f(sand::test::gpu(), std::vector<sand::FilterModel>{bad}, cfg.filter); })
            .find("albedo entries for") != std::string::npos);
  CHECK(warm.context().validation_errors() == 0);
  CHECK(cold.context().validation_errors() == 0);
}

TEST_CASE("estimator: a configuration it cannot run is refused by field name, before the device opens") {
  sand::EstimateConfig c = small_config();
  c.filter.particles = 0;
  CHECK(error_of([&] { sand::Estimator e(c); }) == "filter.particles must be at least 1, got 0");
  c = small_config();
  c.filter.proposals = 0;  // modes 2 needs proposals
  CHECK(error_of([&] { sand::Estimator e(c); }).find("filter.modes") != std::string::npos);
}

TEST_CASE("pipeline: stage 1 picks the classes with models, or exactly the objects asked for") {
  const sand::BopDataset ds(ycbv());
  const sand::Frame frame = ds.load_frame(0, 1);
  sand::ModelLibrary models(ds);
  sand::Pipeline p(small_config(true), sand::default_detector_model(), validated());
  const sand::Stage1 asked = p.detect(frame, models, {21, 8});
  CHECK(asked.classes == std::vector<int>{21, 8});
  CHECK(asked.boxes.size() == 2);
  CHECK_FALSE(asked.thresholded);
  CHECK(asked.boxes.at(21).size() == small_config(true).detector.top_k);
  sand::EstimateConfig strict = small_config(true);
  strict.detector.min_peak = 1.0;  // above every softmax output here
  sand::Pipeline q(strict, sand::default_detector_model(), validated());
  const sand::Stage1 none = q.detect(frame, models);
  CHECK(none.thresholded);
  CHECK(none.boxes.empty());
  CHECK(q.estimate(frame, models).result.objects.empty());
  CHECK(error_of([&] { (void)p.detect(frame, models, {77}); }).find("object 77 has no model") != std::string::npos);
  sand::Frame grey = frame;
  grey.rgb = cv::Mat();
  CHECK(error_of([&] { (void)p.detect(grey, models); }).find("colour image") != std::string::npos);
  // Both stages: the time counts stage 1 too.
  const sand::FrameEstimate e = p.estimate(frame, models, {{21}, {}, false});
  REQUIRE(e.result.objects.size() == 1);
  CHECK(e.result.time_s > e.stage2_s);
  CHECK(p.estimator().context().validation_errors() == 0);
}

TEST_CASE("estimator: config.seeds gives the filter one FPFH fit per box with points, counted and timed") {
  RealFrame1 r;
  auto& [ds, frame, models, gt] = r;
  sand::EstimateConfig cfg = small_config();
  cfg.filter.max_iterations = 1;
  cfg.seeds.fpfh = false;
  const sand::FrameEstimate a = sand::Estimator(cfg, validated()).estimate(frame, gt, models);
  CHECK(a.seeds == 0);
  CHECK(a.seeds_s == 0);
  cfg.seeds.fpfh = true;
  const sand::FrameEstimate b = sand::Estimator(cfg, validated()).estimate(frame, gt, models);
  // As many as sand::Baseline's heatmap-fpfh fits on the same (clipped) boxes.
  sand::BaselineParams bp;
  bp.method = sand::BaselineMethod::heatmap_fpfh;
  bp.boxes = cfg.filter.proposal_boxes;
  sand::Baseline fpfh(bp);
  size_t fits = 0;
  for (const auto& [id, boxes] : gt) fits += fpfh.fit_each(frame, sand::clip_boxes(boxes, 640, 480), models.mesh(id)).size();
  CHECK(fits >= gt.size());  // every object of the real frame has points in its box
  CHECK(b.seeds == fits);
  CHECK(b.seeds_s > 0);
  CHECK(b.seeds_s <= b.stage2_s);
  // Without proposals there is nothing for them to join: none are made.
  cfg.filter.proposals = 0;
  cfg.filter.modes = 1;
  const sand::FrameEstimate c = sand::Estimator(cfg, validated()).estimate(frame, gt, models);
  CHECK(c.seeds == 0);
}

TEST_CASE("estimator: the ICP polish (config.polish) replaces an estimate only by a pose the weight scores no lower") {
  RealFrame1 r;
  auto& [ds, frame, models, gt] = r;
  sand::EstimateConfig cfg = small_config();
  sand::Estimator plain(cfg, validated());
  const sand::FrameEstimate a = plain.estimate(frame, gt, models);
  CHECK(a.polished == 0);
  CHECK(a.polish_s == 0);
  cfg.polish.icp = true;
  sand::Estimator polishing(cfg, validated());
  const sand::FrameEstimate b = polishing.estimate(frame, gt, models);
  REQUIRE(a.result.objects.size() == b.result.objects.size());
  size_t changed = 0, present = 0;
  for (size_t i = 0; i < a.result.objects.size(); ++i) {
    const sand::ObjectEstimate &x = a.result.objects[i].estimate, &y = b.result.objects[i].estimate;
    // The search is the same (same seed); only the pose of a replaced estimate differs.
    CHECK(x.best_weight == y.best_weight);
    CHECK(x.iterations == y.iterations);
    present += x.present;
    changed += x.T_cam_obj != y.T_cam_obj;
  }
  CHECK(changed == b.polished);
  CHECK(b.polished <= present);
  CHECK(b.polish_s > 0);
  // The weights of the poses it kept, re-scored in one pass: never below the estimate's.
  sand::ParticleFilter filter(sand::test::gpu(), std::vector<sand::Mesh>{models.mesh(8), models.mesh(14), models.mesh(21)},
                              cfg.filter);
  const std::vector<glm::vec4> colour = sand::observed_colour(frame.rgb, frame.depth);
  const sand::Observation obs{&frame.depth, frame.K, &colour};
  std::vector<sand::ObjectQuery> q;
  for (uint32_t m = 0; m < 3; ++m) {
    const int id = std::vector<int>{8, 14, 21}[m];
    q.push_back({id, m, sand::clip_boxes(gt.at(id), 640, 480)});
  }
  filter.load(obs, q);
  std::vector<sand::gpu::Particle> parts = filter.particles();
  for (uint32_t o = 0; o < 3; ++o) {
    const uint32_t first = filter.objects()[o].range.x;
    const auto& before = a.result.objects[o].estimate;
    const auto& after = b.result.objects[o].estimate;
    parts[first] = sand::make_particle(before.T_cam_obj, o + before.box_index, o);
    parts[first + 1] = sand::make_particle(after.T_cam_obj, o + after.box_index, o);
  }
  filter.set_particles(parts);
  filter.score();
  const std::vector<sand::gpu::TileScore> sc = filter.scores();
  for (uint32_t o = 0; o < 3; ++o) {
    const uint32_t first = filter.objects()[o].range.x;
    CHECK(sc[first + 1].weight.x >= sc[first].weight.x);
  }
  cfg.polish.iterations = 0;
  CHECK(error_of([&] { sand::validate(cfg); }).find("polish.iterations") != std::string::npos);
}
