// `sand baseline`: the paper's baselines (sand/baseline/baseline.hpp) in place of stage 2, on the
// same frames and boxes as `sand estimate`, written as BOP CSV / JSON that `sand eval` scores.
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>

#include "common.hpp"
#include "estimate_report.hpp"
#include "sand/baseline/baseline.hpp"
#include "sand/engine/error.hpp"
#include "sand/estimate_config.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/results.hpp"
#include "sand/pipeline.hpp"

namespace sand::app {

namespace {

struct BaselineArgs {
  DeviceFlags device;
  std::string dataset;
  int scene = 0, frame = 1;
  bool all_frames = false;
  std::string boxes = "detector", objects;
  std::string detector_model = default_detector_model().string();
  double min_peak = -1;
  BaselineParams params;
  std::string out_csv, out_json;
};

void print_fits(const FrameResult& f, const ModelLibrary& models) {
  std::printf("%-7s %-22s %-7s %7s %8s %6s %4s %-6s %9s %6s %9s  %s\n", "obj_id", "name", "present", "fitness", "rmse(mm)",
              "starts", "box", "metric", "error(mm)", "<0.1d", "ADD-S(mm)", "reason");
  for (const ObjectResult& r : f.objects) {
    const ObjectEstimate& e = r.estimate;
    const ErrorCells c = error_cells(r, models);
    std::printf("%-7d %-22s %-7s %7.3f %8.2f %6u %4u %-6s %9s %6s %9s  %s\n", e.obj_id, r.name.c_str(), e.present ? "yes" : "no",
                e.best_weight, e.mean_weight * 1000, e.iterations, e.box_index, r.error_m ? r.metric.c_str() : "-",
                c.error.c_str(), c.within.c_str(), c.adds.c_str(), e.reason.c_str());
  }
}

void run_baseline(const BaselineArgs& a) {
  BopDataset dataset(a.dataset);
  ModelLibrary models(dataset);
  Baseline baseline(a.params);
  std::unique_ptr<Pipeline> pipeline;  // --boxes detector: stage 1
  if (a.boxes == "detector") {
    EstimateConfig cfg = preset_config(WeightKind::sand, SearchKind::sand, true);
    if (a.min_peak >= 0) cfg.detector.min_peak = a.min_peak;
    pipeline = std::make_unique<Pipeline>(cfg, a.detector_model, context_options(a.device));
    // The classes bound to the dataset's models by their SHA-256 (sand/detector/class_binding.hpp).
    for (const std::string& line : pipeline->bind(models).notes()) std::fprintf(stderr, "%s\n", line.c_str());
  }
  std::vector<std::pair<int, int>> todo;
  if (a.all_frames) {
    for (int scene : dataset.scenes())
      for (int im : dataset.frames(scene)) todo.emplace_back(scene, im);
    if (todo.empty()) throw Error(a.dataset + ": no frames (no scene_camera.json entries under test/)");
  } else {
    todo.emplace_back(a.scene, a.frame);
  }
  const std::vector<int> objects = parse_id_list(a.objects, "--objects");
  std::vector<FrameResult> frames;
  double total_s = 0;
  for (size_t k = 0; k < todo.size(); ++k) {
    const auto [scene, im] = todo[k];
    if (a.all_frames) std::printf("== frame %zu/%zu: scene %d, image %d\n", k + 1, todo.size(), scene, im);
    const Frame frame = dataset.load_frame(scene, im);
    BoxMap boxes;
    double stage1_s = 0;
    if (a.boxes == "detector") {
      if (frame.rgb.empty()) throw Error("--boxes detector needs the frame's colour image; give --boxes gt or a boxes JSON file");
      const Stage1 st = pipeline->detect(frame, models, objects);
      print_stage1(st, pipeline->estimator().config().detector.min_peak);
      boxes = st.boxes;
      stage1_s = st.seconds;
    } else if (a.boxes == "gt") {
      boxes = gt_boxes(dataset, frame);
    } else {
      boxes = read_boxes_json(a.boxes, models.ids());
    }
    for (auto& [id, list] : boxes) list = clip_boxes(list, frame.K.width, frame.K.height);
    FrameResult r = baseline.run(frame, boxes, models, objects);
    r.time_s += stage1_s;
    print_fits(r, models);
    std::printf("%s: %.2f s (stage 1 %.2f s)\n", to_string(a.params.method), r.time_s, stage1_s);
    std::fflush(stdout);
    total_s += r.time_s;
    frames.push_back(std::move(r));
  }
  if (!a.out_csv.empty()) write_bop_csv(a.out_csv, frames);
  if (!a.out_json.empty())
    write_results_json(a.out_json, frames, "{\"method\": \"" + std::string(to_string(a.params.method)) + "\"}");
  if (a.all_frames)
    std::printf("all frames: %zu frames, %.1f s in all, %.2f s per frame\n", frames.size(), total_s,
                total_s / static_cast<double>(frames.size()));
}

}  // namespace

void register_baseline(CLI::App& app) {
  auto* cmd = app.add_subcommand("baseline",
      "The paper's baselines in place of stage 2 (Open3D registration), on the same frames and boxes as sand estimate: "
      "topbox-icp (the most confident box per object, point-to-plane ICP from its median depth with a fixed orientation), "
      "heatmap-icp (the same ICP from each of the object's most confident heatmap boxes, best by fitness), heatmap-fpfh "
      "(FPFH features + RANSAC, then ICP, per box). Writes BOP CSV (score = fitness, time = seconds per frame) that sand "
      "eval scores");
  auto a = std::make_shared<BaselineArgs>();
  static const std::map<std::string, BaselineMethod> methods{{"topbox-icp", BaselineMethod::topbox_icp},
                                                             {"heatmap-icp", BaselineMethod::heatmap_icp},
                                                             {"heatmap-fpfh", BaselineMethod::heatmap_fpfh}};
  cmd->add_option("--method", a->params.method, "topbox-icp, heatmap-icp or heatmap-fpfh")
      ->required()
      ->transform(CLI::CheckedTransformer(methods, CLI::ignore_case));
  cmd->add_option("--dataset", a->dataset, "BOP dataset folder (models/, test/<scene>/...)")->required();
  cmd->add_option("--scene", a->scene, "Scene id (folder test/%06d)")->capture_default_str();
  cmd->add_option("--frame", a->frame, "Image id within the scene")->capture_default_str();
  cmd->add_flag("--all-frames", a->all_frames, "Every frame of every scene in turn (--scene/--frame ignored)");
  cmd->add_option("--boxes", a->boxes, "detector (stage 1 on the RGB image, as sand estimate), gt (ground-truth boxes) or a boxes JSON file; boxes are clipped to the image")->capture_default_str();
  cmd->add_option("--objects", a->objects, "Objects to fit, e.g. 8,14,21. Default: every object with boxes (with --boxes detector: every class reaching --min-peak)");
  cmd->add_option("--detector", a->detector_model, "With --boxes detector: the stage-1 model (NAME.onnx, NAME.json beside it)")->capture_default_str();
  cmd->add_option("--min-peak", a->min_peak, "With --boxes detector and no --objects: fit the classes whose best box confidence is at least this (0..1; default: sand estimate's, 0.2)")->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--boxes-per-object", a->params.boxes, "heatmap-*: the K most confident boxes per object are tried")->capture_default_str();
  cmd->add_option("--orientations", a->params.orientations, "ICP starts per box: 1 = the paper's fixed orientation (the model's axes along the camera's); N > 1: N rotations uniform over SO(3), the best by fitness (not heatmap-fpfh)")->capture_default_str();
  cmd->add_option("--voxel", a->params.voxel_m, "Voxel size of both point clouds, metres (normals over 3 voxels, FPFH over 5)")->capture_default_str();
  cmd->add_option("--icp-iterations", a->params.icp_iterations, "ICP iterations at each of the correspondence distances 4, 2 and 1 cm")->capture_default_str();
  cmd->add_option("--ransac-iterations", a->params.ransac_iterations, "heatmap-fpfh: RANSAC iteration cap (confidence 0.999)")->capture_default_str();
  cmd->add_option("--seed", a->params.seed, "Seed of the model point sampling and RANSAC")->capture_default_str();
  cmd->add_option("--out-csv", a->out_csv, "BOP results CSV (objects with a fit; t in mm; score = fitness; time = seconds of the frame, stage 1 included)");
  cmd->add_option("--out-json", a->out_json, "JSON with every object's pose, fitness (best_weight), RMS distance in m (mean_weight), reason");
  add_device_flags(*cmd, a->device);
  cmd->callback([a] {
    validate(a->params);
    run_baseline(*a);
  });
}

}  // namespace sand::app
