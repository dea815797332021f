// `sand estimate`: stage 2 (the GPU particle filter) on one RGB-D frame, from boxes (ground truth,
// optionally made imperfect, a detector's JSON, or stage 1 run first), with poses written as BOP
// CSV / JSON, an overlay PNG, and a table per object with ADD / ADD-S against ground truth when
// there is some. The pipeline is the library's (sand/estimator.hpp, sand/pipeline.hpp); this file
// parses the flags into its configuration, finds the frame and the boxes, and prints.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>

#include "common.hpp"
#include "estimate_report.hpp"
#include "sand/engine/error.hpp"
#include "sand/estimate_config.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/frame_files.hpp"
#include "sand/io/results.hpp"
#include "sand/pipeline.hpp"

namespace sand::app {

namespace {
// --search's help, from the presets themselves so that it cannot go stale.
std::string search_help() {
  const FilterParams s = sand_defaults(), p{};
  const auto n = [](double v) { return std::to_string(static_cast<long long>(std::lround(v))); };
  return "sand (default): each object's " + n(s.particles) + " particles start from the best of " + n(s.proposals) +
         " candidate poses (rotations at its " + n(s.proposal_boxes) + " most confident boxes, " + n(s.proposal_depths) +
         " depths each) as " + n(s.modes) + " populations seeded at least " + n(s.mode_separation_deg) +
         " degrees apart, each stopping when its best weight stops rising; once an object is found, its other "
         "populations search its pose's near-symmetric turns (up to " + n(s.symmetry_turns) +
         ") and the weight decides between them (SPEC 3b). paper: " + n(p.particles) + " particles of uniformly random rotation, " + n(p.max_iterations) +
         " iterations (SPEC 3a)";
}

namespace fs = std::filesystem;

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
  std::string detector_model = default_detector_model().string();  // --boxes detector
  // What the run uses: the preset of --weight / --search, then --config, then the flags given.
  EstimateConfig cfg;
  std::string out_csv, out_json, overlay;
  bool quiet = false;
  bool score_gt = false;
  bool all_frames = false;
};

// What a run keeps for all its frames: the dataset, the models (meshes loaded once), the device,
// and stage 1's network with --boxes detector.
struct Session {
  explicit Session(const EstimateArgs& args) : a(args) {
    if (a.dataset.empty()) {
      if (a.depth.empty() || a.camera.empty() || a.models.empty())
        throw Error("give either --dataset, or --depth, --camera and --models (and --rgb for the overlay)");
      return;
    }
    if (!a.depth.empty() || !a.camera.empty() || !a.models.empty() || !a.rgb.empty())
      throw Error("--dataset and --rgb/--depth/--camera/--models exclude each other");
    dataset.emplace(a.dataset);
    models = std::make_unique<ModelLibrary>(*dataset);
  }

  Frame load(int scene, int im) {
    if (dataset) return dataset->load_frame(scene, im);
    Frame f = load_frame_files(a.depth, a.camera, a.rgb);
    if (!models) models = std::make_unique<ModelLibrary>(a.models);
    return f;
  }

  Estimator& stage2() {
    if (pipeline) return pipeline->estimator();
    if (a.boxes == "detector") {
      pipeline = std::make_unique<Pipeline>(a.cfg, a.detector_model, context_options(a.device));
      return pipeline->estimator();
    }
    if (!estimator) estimator = std::make_unique<Estimator>(a.cfg, context_options(a.device));
    return *estimator;
  }

  // The detector's classes bound to the models (once: the models do not change between frames),
  // what did not bind told on stderr.
  void bind() {
    if (bound) return;
    for (const std::string& line : pipeline->bind(*models).notes()) std::fprintf(stderr, "%s\n", line.c_str());
    bound = true;
  }

  const EstimateArgs& a;
  bool bound = false;
  std::optional<BopDataset> dataset;
  std::unique_ptr<ModelLibrary> models;
  std::unique_ptr<Pipeline> pipeline;    // --boxes detector
  std::unique_ptr<Estimator> estimator;  // other boxes
};

// One frame: its boxes, stage 2, the tables, the files asked for.
FrameResult estimate_frame(Session& s, int scene, int im, const std::string& overlay) {
  const EstimateArgs& a = s.a;
  const Frame frame = s.load(scene, im);
  const std::string source = s.dataset ? a.dataset + " scene " + std::to_string(scene) + " frame " + std::to_string(im) : a.depth;
  EstimateOptions opt;
  opt.objects = parse_id_list(a.objects, "--objects");
  opt.progress = progress_line(a.quiet);
  opt.score_gt = a.score_gt;
  BoxMap boxes;
  double stage1_s = 0;
  if (a.boxes == "detector") {
    if (frame.rgb.empty())
      throw Error("--boxes detector needs the colour image (--rgb, or a dataset frame with rgb/); give --boxes gt or a boxes JSON file");
    s.stage2();
    s.bind();
    const Stage1 st = s.pipeline->detect(frame, *s.models, opt.objects);
    print_stage1(st, a.cfg.detector.min_peak);
    boxes = st.boxes;
    stage1_s = st.seconds;
  } else if (a.boxes == "gt") {
    if (!s.dataset) throw Error("--boxes gt needs --dataset (ground truth); give a boxes JSON file instead");
    boxes = gt_boxes(*s.dataset, frame);
  } else {
    boxes = read_boxes_json(a.boxes, s.models->ids());
  }
  if (opt.objects.empty() && boxes.empty() && a.boxes != "detector")
    throw Error("no objects to look for (no boxes in " + (a.boxes == "gt" ? source : a.boxes) + ")");
  FrameEstimate e = s.stage2().estimate(frame, boxes, *s.models, opt);
  e.result.time_s += stage1_s;
  if (!a.quiet && e.queries > 0) std::fprintf(stderr, "\n");
  if (a.score_gt && e.queries > 0) print_gt_scores(e.gt_scores);
  print_table(e.result, *s.models);
  print_stage2(e, a.cfg.filter.particles);
  if (!overlay.empty()) write_overlay(overlay, frame, e, *s.models);
  return e.result;
}

void run_estimate(const EstimateArgs& a) {
  Session s(a);
  std::vector<std::pair<int, int>> todo;
  if (!a.all_frames) {
    todo.emplace_back(a.scene, a.frame);
  } else {
    if (!s.dataset) throw Error("--all-frames needs --dataset");
    if (!a.overlay.empty() && !fs::is_directory(a.overlay))
      throw Error("--overlay " + a.overlay + ": with --all-frames it names an existing folder (one PNG per frame)");
    for (int scene : s.dataset->scenes())
      for (int im : s.dataset->frames(scene)) todo.emplace_back(scene, im);
    if (todo.empty()) throw Error(a.dataset + ": no frames (no scene_camera.json entries under test/)");
  }
  std::vector<FrameResult> frames;
  double total_s = 0;
  size_t objects = 0;
  for (size_t k = 0; k < todo.size(); ++k) {
    const auto [scene, im] = todo[k];
    std::string overlay = a.overlay;
    if (a.all_frames) {
      if (!a.overlay.empty()) overlay = (fs::path(a.overlay) / (bop_id6(scene) + "_" + bop_id6(im) + ".png")).string();
      std::printf("== frame %zu/%zu: scene %d, image %d\n", k + 1, todo.size(), scene, im);
      std::fflush(stdout);
    }
    frames.push_back(estimate_frame(s, scene, im, overlay));
    total_s += frames.back().time_s;
    objects += frames.back().objects.size();
  }
  if (!a.out_csv.empty()) write_bop_csv(a.out_csv, frames);
  if (!a.out_json.empty()) write_results_json(a.out_json, frames, filter_json(a.cfg.filter));
  if (a.all_frames)
    std::printf("all frames: %zu frames, %zu objects, %s %.1f s in all, %.2f s per frame\n", frames.size(), objects,
                a.boxes == "detector" ? "stages 1 + 2" : "stage 2", total_s, total_s / static_cast<double>(frames.size()));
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
  cmd->add_option("--rgb", a->rgb, "Without --dataset: 8-bit colour image, PNG/JPEG/TIFF/EXR up to 4096 x 4096 pixels (colour term, detector, overlay)")->group(in);
  cmd->add_option("--depth", a->depth, "Without --dataset: depth, 16-bit PNG (depth_scale mm) or 32-bit float TIFF/EXR (metres)")->group(in);
  cmd->add_option("--camera", a->camera, "Without --dataset: camera JSON {cam_K: [9], depth_scale: mm per unit, width, height}")->group(in);
  cmd->add_option("--models", a->models, "Without --dataset: folder of obj_XXXXXX.{glb,gltf,ply} (+ models_info.json)")->group(in);
  const char* bx = "Boxes";
  cmd->add_option("--boxes", a->boxes, "detector (stage 1 on the RGB image: both stages from RGB-D alone), gt (ground-truth bbox_visib, or mask_visib: stage 2 alone) or a JSON file {\"<obj_id>\": [{xmin, ymin, xmax, ymax, c}]} (sand detect writes one); boxes are clipped to the image")->capture_default_str()->group(bx);
  cmd->add_option("--objects", a->objects, "Objects to look for, e.g. 8,14,21. Default: every object with boxes; with --boxes detector, every detector class bound to a model whose best confidence reaches --min-peak (each class is bound to the model file with the SHA-256 its configuration records, whatever its id; by hand: --config's detector.class_map, as sand detect --class-map)")->group(bx);
  cmd->add_option("--detector", a->detector_model, "With --boxes detector: the stage-1 model (NAME.onnx, configuration NAME.json beside it)")->capture_default_str()->group(bx);
  auto flags = std::make_shared<EstimateFlags>();
  cmd->add_option("--min-peak", flags->min_peak, "With --boxes detector and no --objects: look for the classes whose best box confidence is at least this (0..1; default 0.2)")->check(CLI::Range(0.0, 1.0))->group(bx);
  cmd->add_option("--top-k", flags->top_k, "With --boxes detector: the K most confident boxes per class go to stage 2 (0 = every cell of every pyramid level; default 100)")->group(bx);
  const char* g = "Filter (the rest of its parameters: --config)";
  static const std::map<std::string, WeightKind> weights{{"paper", WeightKind::paper}, {"sand", WeightKind::sand}};
  cmd->add_option("--weight", flags->weight, "sand (default): a hypothesis also loses where the camera sees through it and wins where its colour agrees, occluded samples count for little (SPEC 3b). paper: the paper's eq. 9, depth inliers only (SPEC 3a)")->transform(CLI::CheckedTransformer(weights, CLI::ignore_case))->group(g);
  static const std::map<std::string, SearchKind> searches{{"paper", SearchKind::paper}, {"sand", SearchKind::sand}};
  cmd->add_option("--search", flags->search, search_help())->transform(CLI::CheckedTransformer(searches, CLI::ignore_case))->group(g);
  cmd->add_option("--particles", flags->particles, "Particles per object (default: 256 with --search sand, 625 with paper)")->group(g);
  cmd->add_option("--presence", flags->presence, "An object whose best weight is under this is reported absent (default: 1.6 with --weight sand; 0.6 with paper, 2 with paper and --boxes detector)")->group(g);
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
    validate(a->cfg);
    if (flags->print_config) {
      std::fputs(config_json(a->cfg).c_str(), stdout);
      return;
    }
    run_estimate(*a);
  });
}

}  // namespace sand::app
