// `sand estimate`: stage 2 (the GPU particle filter) on one RGB-D frame, from boxes (ground truth,
// optionally made imperfect, or a detector's JSON), with poses written as BOP CSV / JSON, an
// overlay PNG, and a table per object with ADD / ADD-S against ground truth when there is some.
#include <chrono>
#include <cmath>
#include <cstdio>

#include <unistd.h>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <regex>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common.hpp"
#include "overlay.hpp"
#include "sand/bop.hpp"
#include "sand/json_file.hpp"
#include "sand/boxes.hpp"
#include "sand/detector/detector.hpp"
#include "sand/engine/error.hpp"
#include "sand/estimate_config.hpp"
#include "sand/filter.hpp"
#include "sand/observed_colour.hpp"
#include "sand/results.hpp"

namespace sand::app {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// The flags that set configuration fields; applied in the callback over the preset and --config.
struct EstimateFlags {
  WeightKind weight = WeightKind::sand;
  SearchKind search = SearchKind::sand;
  uint32_t particles = 0;
  double presence = 0, min_peak = 0;
  size_t top_k = 0;
  uint64_t seed = 1;
  std::string config;
  bool print_config = false;
};

struct EstimateArgs {
  DeviceFlags device;
  std::string dataset;
  int scene = 0, frame = 1;
  std::string rgb, depth, camera, models;
  std::string boxes = "detector", objects;
  // --boxes detector: stage 1's model (its options are in cfg.detector).
  std::string detector_model = std::string(SAND_ASSETS_DIR) + "/detector/sand_fcn.onnx";
  std::shared_ptr<detector::Detector> detector;  // loaded once, shared by the frames of --all-frames
  // What the run uses: the preset of --weight / --search, then --config, then the flags given.
  EstimateConfig cfg;
  std::string out_csv, out_json, overlay;
  bool quiet = false;
  bool score_gt = false;
  bool all_frames = false;
};

// One frame with what is known about its objects, from a BOP dataset or from explicit files.
struct Input {
  Frame frame;
  std::optional<BopDataset> dataset;
  fs::path models_dir;                 // explicit mode: obj_XXXXXX.{glb,gltf,ply}
  std::map<int, ModelInfo> info;       // may lack ids in explicit mode (no models_info.json)
  std::set<int> known_ids;             // ids with a model
  std::string source;                  // for messages

  fs::path model_path(int id) const;
  std::string name(int id) const { return info.count(id) ? info.at(id).name : ""; }
};

fs::path Input::model_path(int id) const {
  if (dataset) return dataset->model_path(id);
  for (const char* ext : {".glb", ".gltf", ".ply"})
    if (fs::path p = models_dir / ("obj_" + bop_id6(id) + ext); fs::exists(p)) return p;
  throw Error(models_dir.string() + ": no model obj_" + bop_id6(id) + ".{glb,gltf,ply}");
}

// --- explicit files ---------------------------------------------------------------------------

nlohmann::json read_camera_json(const fs::path& file) { return read_json_file(file); }

// {"cam_K": [fx, 0, cx, 0, fy, cy, 0, 0, 1], "depth_scale": mm per unit (1), "width", "height"}.
Intrinsics parse_camera_file(const fs::path& file, double& depth_scale, cv::Size fallback) {
  const nlohmann::json j = read_camera_json(file);
  const auto num = [&](const char* key, double dflt, bool required) {
    if (!j.is_object() || !j.contains(key)) {
      if (required) throw Error(file.string() + ": no \"" + key + "\"");
      return dflt;
    }
    if (!j[key].is_number() || !std::isfinite(j[key].get<double>()))
      throw Error(file.string() + ": \"" + key + "\" must be a finite number, got " + j[key].dump());
    return j[key].get<double>();
  };
  if (!j.is_object() || !j.contains("cam_K") || !j["cam_K"].is_array() || j["cam_K"].size() != 9)
    throw Error(file.string() + ": \"cam_K\" must be 9 numbers [fx, 0, cx, 0, fy, cy, 0, 0, 1]");
  double k[9];
  for (size_t i = 0; i < 9; ++i) {
    if (!j["cam_K"][i].is_number()) throw Error(file.string() + ": \"cam_K\" must hold numbers");
    k[i] = j["cam_K"][i].get<double>();
  }
  if (k[1] != 0 || k[3] != 0 || k[6] != 0 || k[7] != 0 || k[8] != 1 || !(k[0] > 0) || !(k[4] > 0))
    throw Error(file.string() + ": \"cam_K\" is not [fx, 0, cx, 0, fy, cy, 0, 0, 1] with fx, fy > 0");
  depth_scale = num("depth_scale", 1.0, false);
  if (!(depth_scale > 0)) throw Error(file.string() + ": \"depth_scale\" must be > 0");
  Intrinsics K;
  K.cam = PinholeCamera{k[0], k[4], k[2], k[5]};
  K.width = static_cast<int>(num("width", fallback.width, fallback.width <= 0));
  K.height = static_cast<int>(num("height", fallback.height, fallback.height <= 0));
  if (K.width <= 0 || K.height <= 0) throw Error(file.string() + ": \"width\" and \"height\" must be > 0");
  return K;
}

// A 16-bit PNG in units of depth_scale mm, or a 32-bit float image (TIFF, EXR) in metres. Every
// value must be finite and >= 0: a NaN would silently poison the inlier test.
DepthImage read_depth_file(const fs::path& file, double depth_scale) {
  if (!fs::exists(file)) throw Error(file.string() + ": no such file");
  const cv::Mat raw = cv::imread(file.string(), cv::IMREAD_ANYDEPTH);
  if (raw.empty()) throw Error(file.string() + ": cannot decode depth image");
  if (raw.channels() != 1 || (raw.depth() != CV_16U && raw.depth() != CV_32F))
    throw Error(file.string() + ": depth must be a 16-bit PNG (depth_scale mm) or a 32-bit float image (metres)");
  // 16-bit: the BOP reader's conversion, so explicit files and datasets give identical metres.
  if (raw.depth() == CV_16U) return read_depth_png(file, depth_scale);
  DepthImage d{raw.cols, raw.rows, {}};
  d.depth.assign(raw.begin<float>(), raw.end<float>());
  for (size_t i = 0; i < d.depth.size(); ++i)
    if (!std::isfinite(d.depth[i]) || d.depth[i] < 0)
      throw Error(file.string() + ": depth at pixel (" + std::to_string(i % size_t(d.width)) + ", " +
                  std::to_string(i / size_t(d.width)) + ") is " + std::to_string(d.depth[i]) + ", not a finite value >= 0");
  return d;
}

void check_size(const fs::path& file, int w, int h, const Intrinsics& K, const fs::path& camera, const char* what) {
  if (w != K.width || h != K.height)
    throw Error(file.string() + ": " + what + " is " + std::to_string(w) + "x" + std::to_string(h) + ", the camera (" +
                camera.string() + ") is " + std::to_string(K.width) + "x" + std::to_string(K.height));
}

Input load_explicit(const EstimateArgs& a) {
  if (a.depth.empty() || a.camera.empty() || a.models.empty())
    throw Error("give either --dataset, or --depth, --camera and --models (and --rgb for the overlay)");
  Input in;
  in.source = a.depth;
  cv::Mat rgb;
  if (!a.rgb.empty()) {
    rgb = cv::imread(a.rgb, cv::IMREAD_COLOR);
    if (rgb.empty()) throw Error(a.rgb + ": cannot decode image");
  }
  in.frame.K = parse_camera_file(a.camera, in.frame.depth_scale, rgb.size());
  in.frame.depth = read_depth_file(a.depth, in.frame.depth_scale);
  check_size(a.depth, in.frame.depth.width, in.frame.depth.height, in.frame.K, a.camera, "depth");
  if (!rgb.empty()) check_size(a.rgb, rgb.cols, rgb.rows, in.frame.K, a.camera, "image");
  in.frame.rgb = rgb;
  in.models_dir = a.models;
  if (!fs::is_directory(in.models_dir)) throw Error(a.models + ": not a folder");
  if (fs::exists(in.models_dir / "models_info.json")) in.info = read_models_info(in.models_dir / "models_info.json");
  const std::regex name(R"(obj_(\d{6})\.(glb|gltf|ply))");
  for (const auto& e : fs::directory_iterator(in.models_dir)) {
    std::smatch m;
    const std::string file = e.path().filename().string();
    if (std::regex_match(file, m, name)) in.known_ids.insert(std::stoi(m[1]));
  }
  return in;
}

Input load_input(const EstimateArgs& a) {
  if (a.dataset.empty()) return load_explicit(a);
  if (!a.depth.empty() || !a.camera.empty() || !a.models.empty() || !a.rgb.empty())
    throw Error("--dataset and --rgb/--depth/--camera/--models exclude each other");
  Input in;
  in.dataset.emplace(a.dataset);
  in.frame = in.dataset->load_frame(a.scene, a.frame);
  in.info = in.dataset->models();
  for (const auto& [id, info] : in.info) in.known_ids.insert(id);
  in.source = a.dataset + " scene " + std::to_string(a.scene) + " frame " + std::to_string(a.frame);
  return in;
}

// --- boxes and queries ------------------------------------------------------------------------

// Stage 1 on the frame's colour image. Without --objects: the classes that have a model here and
// whose best confidence reaches --min-peak (stage 2 then decides presence); with --objects: those
// classes, whatever their confidence.
BoxMap detector_boxes(const EstimateArgs& a, const Input& in, double& stage1_s) {
  if (in.frame.rgb.empty())
    throw Error("--boxes detector needs the colour image (--rgb, or a dataset frame with rgb/); give --boxes gt or a boxes JSON file");
  const std::shared_ptr<detector::Detector> loaded =
      a.detector ? a.detector : std::make_shared<detector::Detector>(a.detector_model);
  detector::Detector& det = *loaded;
  detector::DetectOptions opt;
  opt.min_box = a.cfg.detector.min_box;
  opt.decode.top_k = a.cfg.detector.top_k;
  std::vector<int> wanted = a.objects.empty() ? std::vector<int>{} : parse_id_list(a.objects, "--objects");
  std::set<int> classes;
  for (const auto& c : det.config().classes) classes.insert(c.obj_id);
  if (wanted.empty()) {
    opt.decode.obj_ids = detector::classes_with_models(det.config(), in.known_ids);
    if (opt.decode.obj_ids.empty())
      throw Error(a.detector_model + ": none of the detector's classes has a model in " + (in.dataset ? a.dataset + "/models" : a.models));
    opt.min_peak = a.cfg.detector.min_peak;
  } else {
    for (int id : wanted) {
      if (!in.known_ids.count(id))
        throw Error("object " + std::to_string(id) + " has no model in " + (in.dataset ? a.dataset + "/models" : a.models));
      if (!classes.count(id))
        throw Error("--objects: object " + std::to_string(id) + " is not a class of the detector " + a.detector_model +
                    "; give --boxes gt or a boxes JSON file for it");
    }
    opt.decode.obj_ids = wanted;
  }
  const detector::Detection d = detector::detect(det, in.frame.rgb, opt);
  stage1_s = (d.network_ms + d.decode_ms) / 1000.0;
  std::printf("stage 1: %zu pyramid levels, %.2f s; %zu of %zu classes", d.pyramid.levels.size(), stage1_s,
              d.boxes.size(), opt.decode.obj_ids.size());
  if (wanted.empty()) std::printf(" reach --min-peak %.2f", a.cfg.detector.min_peak);
  std::printf(":");
  for (const auto& [id, list] : d.boxes) std::printf(" %d (c %.2f)", id, list.empty() ? 0.0 : list.front().c);
  std::printf("\n");
  std::fflush(stdout);
  return d.boxes;
}

BoxMap input_boxes(const EstimateArgs& a, const Input& in, double& stage1_s) {
  BoxMap boxes;
  stage1_s = 0;
  if (a.boxes == "detector") {
    boxes = detector_boxes(a, in, stage1_s);
  } else if (a.boxes == "gt") {
    if (!in.dataset) throw Error("--boxes gt needs --dataset (ground truth); give a boxes JSON file instead");
    const auto info = read_gt_info_boxes(in.dataset->scene_dir(a.scene) / "scene_gt_info.json", a.frame);
    boxes = gt_boxes(in.frame, info);
  } else {
    boxes = read_boxes_json(a.boxes, in.known_ids);
  }
  return perturb_boxes(boxes, a.cfg.box_noise, in.frame.K.width, in.frame.K.height);
}

ObjectEstimate absent(int obj_id, std::string reason) {
  ObjectEstimate e;
  e.obj_id = obj_id;
  e.reason = std::move(reason);
  return e;
}

// The objects to look for, in order, each either a query (with its mesh) or absent already.
struct Plan {
  std::vector<int> ids;
  std::vector<ObjectQuery> queries;
  std::vector<Mesh> meshes;                 // per query
  std::vector<std::string> mesh_files;      // per mesh, the file it was loaded from
  std::map<int, ObjectEstimate> skipped;    // absent before the filter, with the reason
  std::map<int, size_t> query_of;
};

Plan make_plan(const EstimateArgs& a, const Input& in, const BoxMap& boxes) {
  Plan p;
  if (!a.objects.empty()) p.ids = parse_id_list(a.objects, "--objects");
  else for (const auto& [id, list] : boxes) p.ids.push_back(id);
  if (p.ids.empty() && a.boxes != "detector")
    throw Error("no objects to look for (no boxes in " + (a.boxes == "gt" ? in.source : a.boxes) + ")");
  for (int id : p.ids) {
    if (!in.known_ids.count(id))
      throw Error("object " + std::to_string(id) + " has no model in " + (in.dataset ? a.dataset + "/models" : a.models));
    const auto it = boxes.find(id);
    const std::vector<Box> clipped =
        clip_boxes(it == boxes.end() ? std::vector<Box>{} : it->second, in.frame.K.width, in.frame.K.height);
    if (clipped.empty()) {
      const bool had = it != boxes.end() && !it->second.empty();
      p.skipped[id] = absent(id, had ? "every box lies outside the image" : "no box for this object");
      continue;
    }
    p.query_of[id] = p.queries.size();
    p.queries.push_back(ObjectQuery{id, static_cast<uint32_t>(p.meshes.size()), clipped});
    p.mesh_files.push_back(in.model_path(id).string());
    p.meshes.push_back(load_mesh(p.mesh_files.back()));
  }
  return p;
}

// --- running and reporting --------------------------------------------------------------------

ProgressFn progress_line(bool quiet) {
  if (quiet) return {};
  // A terminal gets one line rewritten in place; a log file gets a line every 25 iterations.
  const bool tty = isatty(fileno(stderr)) != 0;
  return [tty](const Progress& p) {
    const bool last = p.iteration == p.max_iterations || p.active_objects == 0;
    if (!tty && p.iteration % 25 != 0 && !last) return;
    std::fprintf(stderr, "%s  iteration %4u/%u  active objects %u  best mean weight %.3f   %s", tty ? "\r" : "",
                 p.iteration, p.max_iterations, p.active_objects, p.best_mean_weight, tty ? "" : "\n");
    std::fflush(stderr);
  };
}

// --score-gt: the weight of the ground-truth pose next to the estimate's, by the same GPU pass. The
// estimate is scored with the box its particle carries; the ground-truth pose with every box of
// the object (as many as there are particle slots), and the best of those is reported with the
// box's index and confidence, and also with the estimate's box. W(gt) > W(estimate) means the
// search missed the true pose; W(gt) <= W(estimate) for every box means the weight itself
// prefers the estimate.
void print_gt_scores(ParticleFilter& filter, const Observation& obs, const Input& in, const Plan& p,
                     const std::vector<ObjectEstimate>& est) {
  filter.load(obs, p.queries);
  std::vector<gpu::Particle> parts = filter.particles();
  const auto& objects = filter.objects();
  std::vector<uint32_t> first_box(p.queries.size(), 0);
  for (size_t o = 1; o < p.queries.size(); ++o)
    first_box[o] = first_box[o - 1] + static_cast<uint32_t>(p.queries[o - 1].boxes.size());
  std::vector<int> gt_of(p.queries.size(), -1);
  std::vector<uint32_t> scored(p.queries.size(), 0);  // boxes the ground truth was scored with
  for (size_t o = 0; o < p.queries.size(); ++o) {
    for (size_t g = 0; g < in.frame.gt.size(); ++g)
      if (in.frame.gt[g].obj_id == p.queries[o].obj_id) gt_of[o] = static_cast<int>(g);
    if (gt_of[o] < 0 || objects[o].range.y < 3 || est[o].iterations == 0) continue;
    const uint32_t first = objects[o].range.x, count = objects[o].range.y;
    const uint32_t own = first_box[o] + est[o].box_index, ob = static_cast<uint32_t>(o);
    const glm::mat4& gt = in.frame.gt[static_cast<size_t>(gt_of[o])].T_cam_obj;
    parts[first] = make_particle(est[o].T_cam_obj, own, ob);
    parts[first + 1] = make_particle(gt, own, ob);
    scored[o] = std::min<uint32_t>(count - 2, static_cast<uint32_t>(p.queries[o].boxes.size()));
    for (uint32_t j = 0; j < scored[o]; ++j) parts[first + 2 + j] = make_particle(gt, first_box[o] + j, ob);
  }
  filter.set_particles(parts);
  filter.score();
  const std::vector<gpu::TileScore> sc = filter.scores();
  std::printf("%-7s %9s %9s %12s %9s %6s %6s   %-24s %-24s\n", "obj_id", "W(est)", "W(gt)", "W(gt) best", "box", "c",
              "boxes", "estimate: N_b N_r Nib Nin", "gt, best box: same");
  for (size_t o = 0; o < p.queries.size(); ++o) {
    if (scored[o] == 0) {
      std::printf("%-7d %9s   (no ground truth, or it did not run)\n", p.queries[o].obj_id, "-");
      continue;
    }
    const uint32_t first = objects[o].range.x;
    uint32_t best = 0;
    for (uint32_t j = 1; j < scored[o]; ++j)
      if (sc[first + 2 + j].weight.x > sc[first + 2 + best].weight.x) best = j;
    const gpu::TileScore& e = sc[first];
    const gpu::TileScore& g = sc[first + 2 + best];
    char es[64], gs[64];
    std::snprintf(es, sizeof es, "%u %u %u %u", e.n_b, e.n_r, e.n_in_box, e.n_in);
    std::snprintf(gs, sizeof gs, "%u %u %u %u", g.n_b, g.n_r, g.n_in_box, g.n_in);
    std::printf("%-7d %9.3f %9.3f %12.3f %9u %6.3f %6u   %-24s %-24s\n", p.queries[o].obj_id, e.weight.x,
                sc[first + 1].weight.x, g.weight.x, best, p.queries[o].boxes[best].c, scored[o], es, gs);
  }
  std::printf("(W(gt): the ground-truth pose with the estimate's box; W(gt) best: with the best of the object's "
              "first `boxes` boxes, index `box`, confidence c)\n");
}

struct Timing {
  double setup_s = 0, estimate_s = 0;
};

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// What stage 2 made of the plan's queries (in query order).
struct Stage2 {
  std::vector<ObjectEstimate> est;
  Timing t;
  std::string device;
};

// Stage 2: the filter on every query at once.
Stage2 run_stage2(const EstimateArgs& a, const Input& in, const Plan& p) {
  Stage2 s;
  if (p.queries.empty()) return s;
  const Context ctx(context_options(a.device));
  s.device = ctx.chosen().name;
  auto t0 = Clock::now();
  ParticleFilter filter(ctx, p.meshes, a.cfg.filter);
  s.t.setup_s = seconds_since(t0);
  const std::vector<glm::vec4> colour =
      a.cfg.filter.weight == WeightKind::sand ? observed_colour(in.frame.rgb, in.frame.depth) : std::vector<glm::vec4>{};
  const Observation obs{&in.frame.depth, in.frame.K, &colour};
  t0 = Clock::now();
  s.est = filter.estimate(obs, p.queries, progress_line(a.quiet));
  s.t.estimate_s = seconds_since(t0);
  if (!a.quiet) std::fprintf(stderr, "\n");
  if (a.score_gt) print_gt_scores(filter, obs, in, p, s.est);
  if (ctx.validation_enabled() && ctx.validation_errors() > 0)
    throw Error(std::to_string(ctx.validation_errors()) + " Vulkan validation error(s)");
  return s;
}

// ADD (ADD-S for symmetric objects) against the nearest ground-truth instance of the object.
void evaluate(ObjectResult& r, const Input& in) {
  if (!in.dataset || r.estimate.iterations == 0) return;
  const bool sym = in.info.count(r.estimate.obj_id) && in.info.at(r.estimate.obj_id).symmetric;
  std::optional<std::vector<glm::vec3>> points;
  score_against_gt(r, in.frame.gt, sym, [&]() -> const std::vector<glm::vec3>& {
    if (!points) points = model_points(*in.dataset, r.estimate.obj_id);
    return *points;
  });
}

void print_table(const FrameResult& f, const Input& in) {
  std::printf("%-7s %-22s %-7s %7s %7s %6s %5s %-6s %9s %6s %9s  %s\n", "obj_id", "name", "present", "best", "mean",
              "iters", "conv", "metric", "error(mm)", "<0.1d", "ADD-S(mm)", "reason");
  for (const ObjectResult& r : f.objects) {
    const ObjectEstimate& e = r.estimate;
    char err[32] = "-", ok[8] = "-", adds[32] = "-";
    if (r.adds_m) std::snprintf(adds, sizeof adds, "%.1f", *r.adds_m * 1000);
    if (r.error_m) {
      std::snprintf(err, sizeof err, "%.1f", *r.error_m * 1000);
      const double d = in.info.count(e.obj_id) ? in.info.at(e.obj_id).diameter : 0;
      if (d > 0) std::snprintf(ok, sizeof ok, "%s", *r.error_m < 0.1 * d ? "yes" : "no");
    }
    std::printf("%-7d %-22s %-7s %7.3f %7.3f %6u %5s %-6s %9s %6s %9s  %s\n", e.obj_id, r.name.c_str(), e.present ? "yes" : "no",
                e.best_weight, e.mean_weight, e.iterations, e.converged ? "yes" : "no", r.error_m ? r.metric.c_str() : "-", err,
                ok, adds, e.reason.c_str());
  }
}

void write_outputs(const EstimateArgs& a, const Input& in, const Plan& p, const FrameResult& f) {
  if (!a.out_csv.empty()) write_bop_csv(a.out_csv, std::span(&f, 1));
  if (!a.out_json.empty()) write_results_json(a.out_json, std::span(&f, 1), &a.cfg.filter);
  if (a.overlay.empty()) return;
  std::vector<OverlayItem> items;
  for (const ObjectResult& r : f.objects) {
    OverlayItem item;
    item.estimate = r.estimate;
    if (const auto q = p.query_of.find(r.estimate.obj_id); q != p.query_of.end()) {
      item.mesh = &p.meshes[p.queries[q->second].mesh];
      const auto& list = p.queries[q->second].boxes;
      item.input_box = *std::max_element(list.begin(), list.end(), [](const Box& x, const Box& y) { return x.c < y.c; });
    }
    items.push_back(item);
  }
  cv::Mat base = in.frame.rgb;
  if (base.empty()) {
    const cv::Mat d(in.frame.K.height, in.frame.K.width, CV_32F, const_cast<float*>(in.frame.depth.depth.data()));
    base = colorize_depth(d, 0.3, 2.0);
  }
  write_image(a.overlay, draw_overlay(base, in.frame.K, items));
}

FrameResult estimate_frame(const EstimateArgs& a) {
  const Input in = load_input(a);
  double stage1_s = 0;
  const BoxMap boxes = input_boxes(a, in, stage1_s);
  const Plan plan = make_plan(a, in, boxes);
  const Stage2 st = run_stage2(a, in, plan);
  const Timing& t = st.t;
  FrameResult f{in.frame.scene, in.frame.im_id, stage1_s + t.estimate_s, {}};
  for (int id : plan.ids) {
    ObjectResult r;
    const auto q = plan.query_of.find(id);
    r.estimate = q != plan.query_of.end() ? st.est.at(q->second) : plan.skipped.at(id);
    r.name = in.name(id);
    evaluate(r, in);
    f.objects.push_back(r);
  }
  print_table(f, in);
  std::printf("stage 2: %.3f s for %zu object(s) x %u particles (setup %.3f s: LOD and pipelines)%s%s\n", t.estimate_s,
              plan.queries.size(), a.cfg.filter.particles, t.setup_s, st.device.empty() ? "" : ", device ", st.device.c_str());
  write_outputs(a, in, plan, f);
  return f;
}

// --all-frames: every frame of every scene of the dataset, one after the other (each with its own
// filter, the same seed), one CSV and one JSON for all of them, overlays into a folder.
void run_all_frames(const EstimateArgs& a) {
  if (a.dataset.empty()) throw Error("--all-frames needs --dataset");
  if (!a.overlay.empty() && !fs::is_directory(a.overlay))
    throw Error("--overlay " + a.overlay + ": with --all-frames it names an existing folder (one PNG per frame)");
  const BopDataset ds(a.dataset);
  std::vector<std::pair<int, int>> todo;
  for (int scene : ds.scenes())
    for (int im : ds.frames(scene)) todo.emplace_back(scene, im);
  if (todo.empty()) throw Error(a.dataset + ": no frames (no scene_camera.json entries under test/)");
  std::vector<FrameResult> frames;
  double total_s = 0;
  size_t objects = 0;
  for (size_t k = 0; k < todo.size(); ++k) {
    EstimateArgs b = a;
    b.scene = todo[k].first;
    b.frame = todo[k].second;
    b.out_csv.clear();
    b.out_json.clear();
    if (!a.overlay.empty()) b.overlay = (fs::path(a.overlay) / (bop_id6(b.scene) + "_" + bop_id6(b.frame) + ".png")).string();
    std::printf("== frame %zu/%zu: scene %d, image %d\n", k + 1, todo.size(), b.scene, b.frame);
    std::fflush(stdout);
    frames.push_back(estimate_frame(b));
    total_s += frames.back().time_s;
    objects += frames.back().objects.size();
  }
  if (!a.out_csv.empty()) write_bop_csv(a.out_csv, frames);
  if (!a.out_json.empty()) write_results_json(a.out_json, frames, &a.cfg.filter);
  std::printf("all frames: %zu frames, %zu objects, %s %.1f s in all, %.2f s per frame\n", frames.size(), objects,
              a.boxes == "detector" ? "stages 1 + 2" : "stage 2", total_s, total_s / static_cast<double>(frames.size()));
}

void run_estimate(const EstimateArgs& a) {
  if (!a.all_frames) {
    estimate_frame(a);
    return;
  }
  EstimateArgs b = a;  // the detector is loaded once for all frames
  if (b.boxes == "detector") b.detector = std::make_shared<detector::Detector>(b.detector_model);
  run_all_frames(b);
}

}  // namespace

void register_estimate(CLI::App& app) {
  auto* cmd = app.add_subcommand("estimate",
      "Stage 2 on one RGB-D frame (stage 1 first with --boxes detector): the GPU particle filter refines boxes into "
      "6-DoF poses and decides each object's presence by the weight of its best pose. Prints per object the weights, iterations and, with ground truth, ADD (ADD-S for symmetric "
      "objects) in mm; writes BOP CSV, JSON and an overlay PNG on request");
  auto a = std::make_shared<EstimateArgs>();
  const char* in = "Input";
  cmd->add_option("--dataset", a->dataset, "BOP dataset folder (models/, test/<scene>/...)")->group(in);
  cmd->add_option("--scene", a->scene, "Scene id (folder test/%06d)")->capture_default_str()->group(in);
  cmd->add_option("--frame", a->frame, "Image id within the scene")->capture_default_str()->group(in);
  cmd->add_option("--rgb", a->rgb, "Without --dataset: colour image (for the overlay)")->group(in);
  cmd->add_option("--depth", a->depth, "Without --dataset: depth, 16-bit PNG (depth_scale mm) or 32-bit float TIFF/EXR (metres)")->group(in);
  cmd->add_option("--camera", a->camera, "Without --dataset: camera JSON {cam_K: [9], depth_scale: mm per unit, width, height}")->group(in);
  cmd->add_option("--models", a->models, "Without --dataset: folder of obj_XXXXXX.{glb,gltf,ply} (+ models_info.json)")->group(in);
  const char* bx = "Boxes";
  cmd->add_option("--boxes", a->boxes, "detector (stage 1 on the RGB image: both stages from RGB-D alone), gt (ground-truth bbox_visib, or mask_visib: stage 2 alone) or a JSON file {\"<obj_id>\": [{xmin, ymin, xmax, ymax, c}]} (sand detect writes one); boxes are clipped to the image")->capture_default_str()->group(bx);
  cmd->add_option("--objects", a->objects, "Objects to look for, e.g. 8,14,21. Default: every object with boxes; with --boxes detector, every detector class with a model whose best confidence reaches --min-peak")->group(bx);
  cmd->add_option("--detector", a->detector_model, "With --boxes detector: the stage-1 model (NAME.onnx, configuration NAME.json beside it)")->capture_default_str()->group(bx);
  auto flags = std::make_shared<EstimateFlags>();
  cmd->add_option("--min-peak", flags->min_peak, "With --boxes detector and no --objects: look for the classes whose best box confidence is at least this (0..1; default 0.2)")->check(CLI::Range(0.0, 1.0))->group(bx);
  cmd->add_option("--top-k", flags->top_k, "With --boxes detector: the K most confident boxes per class go to stage 2 (0 = every cell of every pyramid level; default 100)")->group(bx);
  const char* g = "Filter (the rest of its parameters: --config)";
  static const std::map<std::string, WeightKind> weights{{"paper", WeightKind::paper}, {"sand", WeightKind::sand}};
  cmd->add_option("--weight", flags->weight, "sand (default): a hypothesis also loses where the camera sees through it and wins where its colour agrees, occluded samples count for little (SPEC 3b). paper: the paper's eq. 9, depth inliers only (SPEC 3a)")->transform(CLI::CheckedTransformer(weights, CLI::ignore_case))->group(g);
  static const std::map<std::string, SearchKind> searches{{"paper", SearchKind::paper}, {"sand", SearchKind::sand}};
  cmd->add_option("--search", flags->search, "sand (default): each object's 256 particles start from the best of 4096 candidate poses (rotations at its 8 most confident boxes, two depths each) as two populations seeded 30 degrees apart, each stopping when its best weight stops rising (SPEC 3b). paper: 625 particles of uniformly random rotation, 200 iterations (SPEC 3a)")->transform(CLI::CheckedTransformer(searches, CLI::ignore_case))->group(g);
  cmd->add_option("--particles", flags->particles, "Particles per object (default: 256 with --search sand, 625 with paper)")->group(g);
  cmd->add_option("--presence", flags->presence, "An object whose best weight is under this is reported absent (default: 1.2 with --weight sand; 0.6 with paper, 2 with paper and --boxes detector)")->group(g);
  cmd->add_option("--config", flags->config, "JSON file of parameters: {\"filter\": {...}, \"detector\": {...}, \"box_noise\": {...}}, the keys --print-config prints (any subset; sand/estimate_config.hpp). Applied over the --weight/--search preset; the flags above win over it")->group(g);
  cmd->add_flag("--print-config", flags->print_config, "Print the configuration this run would use (JSON, every key) and exit")->group(g);
  cmd->add_option("--seed", flags->seed, "Random seed of the filter and of the box noise (default 1)");
  cmd->add_option("--out-csv", a->out_csv, "BOP results CSV (present objects only; t in mm; time = seconds of stage 1 (with --boxes detector) plus stage 2)");
  cmd->add_option("--out-json", a->out_json, "JSON with every object's pose (t in m and mm), weights, reason, refined box");
  cmd->add_option("--overlay", a->overlay, "PNG of the estimated models' outlines and refined boxes on the RGB image");
  cmd->add_flag("--quiet", a->quiet, "No progress line on stderr");
  cmd->add_flag("--all-frames", a->all_frames, "With --dataset: every frame of every scene in turn (--scene/--frame ignored); --out-csv/--out-json hold all frames, --overlay names a folder (one PNG per frame)")->group(in);
  cmd->add_flag("--score-gt", a->score_gt, "Also score the ground-truth pose (needs --dataset) with the same weight as the estimate and print both: tells a search failure (W(gt) > W(est)) from a weight that prefers a wrong pose");
  add_device_flags(*cmd, a->device);
  cmd->callback([a, cmd, flags] {
    const auto given = [&](const char* opt) { return cmd->get_option(opt)->count() > 0; };
    a->cfg = preset_config(flags->weight, flags->search, a->boxes == "detector");
    if (!flags->config.empty()) apply_config_file(flags->config, a->cfg);
    if (given("--weight")) a->cfg.filter.weight = flags->weight;
    if (given("--particles")) a->cfg.filter.particles = flags->particles;
    if (given("--presence")) a->cfg.filter.presence_threshold = flags->presence;
    if (given("--seed")) a->cfg.filter.seed = flags->seed;
    if (given("--min-peak")) a->cfg.detector.min_peak = flags->min_peak;
    if (given("--top-k")) a->cfg.detector.top_k = flags->top_k;
    a->cfg.box_noise.seed = a->cfg.filter.seed;
    validate(a->cfg);
    if (flags->print_config) {
      std::fputs(config_json(a->cfg).c_str(), stdout);
      return;
    }
    run_estimate(*a);
  });
}

}  // namespace sand::app
