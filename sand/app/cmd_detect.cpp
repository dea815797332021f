// `sand detect`: stage 1 alone. The FCN over an image pyramid of one RGB image (from a BOP frame
// or a file), every heatmap cell a box per class, written as the boxes JSON `sand estimate
// --boxes FILE` reads; optionally a PNG of the heatmap pyramid.
#include <cstdio>
#include <filesystem>
#include <optional>
#include <set>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "common.hpp"
#include "sand/core/json_file.hpp"
#include "sand/detector/class_binding.hpp"
#include "sand/detector/detector.hpp"
#include "sand/engine/error.hpp"
#include "sand/eval/eval_boxes.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/image.hpp"

namespace sand::app {

namespace {

namespace fs = std::filesystem;

struct DetectArgs {
  std::string model = std::string(SAND_ASSETS_DIR) + "/detector/sand_fcn.onnx", config;
  std::string dataset, rgb;
  int scene = 0, frame = 1;
  std::string out, heatmaps;
  std::vector<double> scales;
  double min_box = 40, max_box = 0;
  size_t top_k = 0;
  std::vector<int> objects;
  std::string class_map;         // --class-map CLASS=OBJ_ID[,...]
  double min_peak = 0;
  bool quiet = false;
  bool eval = false;             // --eval: every frame of --dataset against its ground truth
  double presence = 0.2;         // --eval: the stage-1 presence threshold
  size_t recall_k = 20;
  std::string eval_json;
};

cv::Mat load_image(const DetectArgs& a) {
  if (!a.dataset.empty() && !a.rgb.empty()) throw Error("--dataset and --rgb exclude each other");
  if (a.dataset.empty() && a.rgb.empty()) throw Error("give --dataset DIR (with --scene, --frame) or --rgb FILE");
  if (!a.rgb.empty()) {
    const cv::Mat m = read_image(a.rgb, cv::IMREAD_UNCHANGED);
    if (m.depth() != CV_8U || (m.channels() != 3 && m.channels() != 4))
      throw Error(a.rgb + ": expected an 8-bit colour image (3 channels, or 4 with alpha ignored), got " +
                  std::to_string(m.channels()) + " channel(s)" + (m.depth() != CV_8U ? " of more than 8 bits" : ""));
    return m;
  }
  const BopDataset ds(a.dataset);
  const Frame f = ds.load_frame(a.scene, a.frame);
  if (f.rgb.empty()) throw Error(a.dataset + " scene " + std::to_string(a.scene) + " frame " + std::to_string(a.frame) + ": no RGB image");
  return f.rgb;
}

// The detector's classes bound to the dataset's models (class_binding.hpp), with what did not
// bind told on stderr.
detector::ClassBinding bind_dataset(const DetectArgs& a, const BopDataset& ds, const detector::DetectorConfig& cfg) {
  std::set<int> ids;
  for (const auto& [id, info] : ds.models()) ids.insert(id);
  const fs::path folder = ds.root() / "models";
  detector::ClassBinding b = detector::bind_classes(cfg, folder, detector::model_files(folder, ids), detector::parse_class_map(a.class_map));
  for (const std::string& line : b.notes()) std::fprintf(stderr, "%s\n", line.c_str());
  return b;
}

void run_detect(const DetectArgs& a) {
  if (a.out.empty() && a.heatmaps.empty()) throw Error("nothing to write: give --out boxes.json and/or --heatmaps out.png");
  if (a.dataset.empty() && !a.class_map.empty()) throw Error("--class-map needs --dataset (the models to bind the classes to)");
  const cv::Mat image = load_image(a);
  detector::Detector det(a.model, a.config);
  const auto& cfg = det.config();
  std::optional<detector::ClassBinding> binding;
  if (!a.dataset.empty()) binding = bind_dataset(a, BopDataset(a.dataset), cfg);
  detector::DetectOptions opt;
  opt.scales = a.scales;
  opt.min_box = a.min_box;
  opt.max_box = a.max_box;
  opt.min_peak = a.min_peak;
  opt.decode.top_k = a.top_k;
  opt.decode.obj_ids = binding ? binding->classes_to_decode(a.objects) : a.objects;
  detector::Detection d = detector::detect(det, image, opt);
  const detector::Pyramid& pyr = d.pyramid;
  const BoxMap& by_class = d.boxes;  // keyed by the configuration's obj_id
  const BoxMap boxes = binding ? binding->to_dataset_ids(by_class) : by_class;
  const double t_net = d.network_ms, t_decode = d.decode_ms;

  if (!a.quiet) {
    size_t cells = 0;
    for (const auto& lv : pyr.levels) cells += static_cast<size_t>(lv.geometry.rows) * lv.geometry.cols;
    std::printf("detector: %dx%d image, %zu levels (scales", pyr.image_width, pyr.image_height, pyr.levels.size());
    for (const auto& lv : pyr.levels) std::printf(" %.3g", lv.scale);
    std::printf("), %zu cells; network over the pyramid %.0f ms, decoding %.0f ms\n", cells, t_net, t_decode);
    std::printf("%8s  %-24s %8s %8s  best box\n", "obj_id", "name", "best c", "boxes");
    for (const auto& c : cfg.classes) {
      const auto it = by_class.find(c.obj_id);
      if (it == by_class.end() || it->second.empty()) continue;
      const Box& b = it->second.front();
      const std::optional<int> id = binding ? binding->classes[static_cast<size_t>(c.index - 1)].obj_id : std::optional<int>(c.obj_id);
      std::printf("%8d  %-24s %8.4f %8zu  [%.0f %.0f %.0f %.0f]\n", id.value_or(c.obj_id), c.name.c_str(), b.c,
                  it->second.size(), b.xmin, b.ymin, b.xmax, b.ymax);
    }
  }
  if (!a.out.empty()) {
    write_boxes_json(a.out, boxes);
    if (!a.quiet) std::printf("wrote %s\n", a.out.c_str());
  }
  if (!a.heatmaps.empty()) {
    std::vector<int> shown;  // configuration ids, as draw_heatmaps() takes classes
    for (const auto& [id, list] : by_class) shown.push_back(id);
    if (shown.size() > 6) {
      std::sort(shown.begin(), shown.end(), [&](int x, int y) { return by_class.at(x).front().c > by_class.at(y).front().c; });
      shown.resize(6);
    }
    // Rows labelled with the ids the boxes are written under.
    write_image(a.heatmaps, detector::draw_heatmaps(image, pyr, cfg, shown, 160, binding ? binding->id_map() : std::map<int, int>{}));
    if (!a.quiet) std::printf("wrote %s\n", a.heatmaps.c_str());
  }
}

std::string opt_pct(const std::optional<double>& v) { return v ? cv::format("%.3f", *v) : std::string("n/a"); }

// --eval: stage 1 alone over every frame of a BOP dataset (sand/eval/eval_boxes.hpp), with the time
// per frame.
void run_detect_eval(const DetectArgs& a) {
  if (a.dataset.empty()) throw Error("--eval needs --dataset (ground truth)");
  if (!a.out.empty() || !a.heatmaps.empty()) throw Error("--eval scores every frame; it cannot be used with --out or --heatmaps");
  if (a.recall_k == 0) throw Error("--recall-k must be at least 1");
  const BopDataset ds(a.dataset);
  detector::Detector det(a.model, a.config);
  const detector::ClassBinding binding = bind_dataset(a, ds, det.config());
  detector::DetectOptions opt;
  opt.scales = a.scales;
  opt.min_box = a.min_box;
  opt.max_box = a.max_box;
  opt.decode.top_k = std::max(a.top_k, a.recall_k);
  opt.decode.obj_ids = binding.classes_to_decode(a.objects);
  BoxEvalOptions eo;
  eo.presence_threshold = a.presence;
  eo.recall_k = a.recall_k;
  BoxEvaluator ev(eo);
  std::vector<std::pair<int, int>> todo;
  for (int scene : ds.scenes())
    for (int im : ds.frames(scene)) todo.emplace_back(scene, im);
  if (todo.empty()) throw Error(a.dataset + ": no frames");
  double net_ms = 0;
  size_t levels = 0;
  for (size_t k = 0; k < todo.size(); ++k) {
    const Frame f = ds.load_frame(todo[k].first, todo[k].second);
    if (f.rgb.empty()) throw Error(a.dataset + " scene " + std::to_string(f.scene) + " frame " + std::to_string(f.im_id) + ": no RGB image");
    const auto info = read_gt_info_boxes(ds.scene_dir(f.scene) / "scene_gt_info.json", f.im_id);
    const detector::Detection d = detector::detect(det, f.rgb, opt);
    net_ms += d.network_ms + d.decode_ms;
    levels = d.pyramid.levels.size();
    ev.add(gt_boxes(f, info), binding.to_dataset_ids(d.boxes));
    if (!a.quiet) {
      std::fprintf(stderr, "\r  frame %zu/%zu  %.0f ms", k + 1, todo.size(), d.network_ms + d.decode_ms);
      std::fflush(stderr);
    }
  }
  if (!a.quiet) std::fprintf(stderr, "\n");
  const auto models = ds.models();
  std::printf("stage 1 alone on %s: %zu frames, %.0f ms per frame (pyramid of %zu levels); presence: best box c >= %.2f; "
              "IoU of the best box; recall: a box with IoU > %.2f among the %zu best of the class\n",
              a.dataset.c_str(), ev.frames(), net_ms / double(ev.frames()), levels,
              eo.presence_threshold, eo.iou_threshold, eo.recall_k);
  std::printf("%7s %-24s %5s %4s %4s %4s %9s %7s %7s %9s\n", "obj_id", "name", "inst", "TP", "FP", "FN", "precision",
              "recall", "IoU", "recall@K");
  const auto row = [&](const BoxEvalCounts& c, const std::string& name) {
    std::printf("%7s %-24s %5zu %4zu %4zu %4zu %9s %7s %7s %9s\n", c.obj_id ? std::to_string(c.obj_id).c_str() : "all",
                name.c_str(), c.instances, c.tp, c.fp, c.fn, opt_pct(c.precision()).c_str(), opt_pct(c.recall()).c_str(),
                opt_pct(c.mean_iou()).c_str(), opt_pct(c.recall_at_k()).c_str());
  };
  nlohmann::json j = nlohmann::json::object();
  const auto to_json = [](const BoxEvalCounts& c) {
    const auto o = [](const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); };
    return nlohmann::json{{"obj_id", c.obj_id}, {"instances", c.instances}, {"tp", c.tp}, {"fp", c.fp}, {"fn", c.fn},
                          {"precision", o(c.precision())}, {"recall", o(c.recall())}, {"mean_iou", o(c.mean_iou())},
                          {"recall_at_k", o(c.recall_at_k())}};
  };
  j["objects"] = nlohmann::json::array();
  for (const auto& [id, c] : ev.objects()) {
    row(c, models.count(id) ? models.at(id).name : "");
    j["objects"].push_back(to_json(c));
  }
  row(ev.overall(), "");
  j["overall"] = to_json(ev.overall());
  j["frames"] = ev.frames();
  j["ms_per_frame"] = net_ms / double(ev.frames());
  j["presence_threshold"] = eo.presence_threshold;
  j["recall_k"] = eo.recall_k;
  j["iou_threshold"] = eo.iou_threshold;
  j["model"] = a.model;
  if (!a.eval_json.empty()) {
    write_json_file(a.eval_json, j);
    std::printf("wrote %s\n", a.eval_json.c_str());
  }
}

}  // namespace

void register_detect(CLI::App& app) {
  auto* cmd = app.add_subcommand("detect",
      "Stage 1: the FCN detector over an image pyramid. Every heatmap cell at every level becomes a box per class "
      "{xmin, ymin, xmax, ymax, c} (window from the level's scale, aspect ratio from the shape branch's most likely "
      "bin, c = class probability); no NMS, no threshold. Writes the boxes JSON that `sand estimate --boxes FILE` reads");
  auto a = std::make_shared<DetectArgs>();
  cmd->add_option("--model", a->model, "Detector ONNX file (its configuration NAME.json beside it)")->capture_default_str();
  cmd->add_option("--config", a->config, "Detector configuration JSON. Default: the ONNX path with .json");
  cmd->add_option("--dataset", a->dataset, "BOP dataset folder; only classes bound to a model of DIR/models are output, under the dataset's ids (each class is bound to the model file with the SHA-256 its configuration records; --class-map for the rest)");
  cmd->add_option("--scene", a->scene, "Scene id")->capture_default_str();
  cmd->add_option("--frame", a->frame, "Image id within the scene")->capture_default_str();
  cmd->add_option("--rgb", a->rgb, "Without --dataset: an 8-bit colour image file, PNG/JPEG/TIFF/EXR up to 4096 x 4096 pixels");
  cmd->add_option("--out", a->out, "Boxes JSON {\"<obj_id>\": [{xmin, ymin, xmax, ymax, c}, ...]}, best first, pixels");
  cmd->add_option("--heatmaps", a->heatmaps, "PNG of the heatmap pyramid (max over classes, then the best classes)");
  cmd->add_option("--scales", a->scales, "Pyramid scales (resized size / image size), e.g. 2,1,0.5. Default: from --min-box and --max-box")->delimiter(',');
  cmd->add_option("--min-box", a->min_box, "Default pyramid: smallest object box to cover, pixels (fills half of the finest window)")->capture_default_str();
  cmd->add_option("--max-box", a->max_box, "Default pyramid: largest object box to cover, pixels (fills 3/4 of the coarsest window). Default: the image height");
  cmd->add_option("--top-k", a->top_k, "Keep the K most confident boxes per class; 0 = every cell of every level")->capture_default_str();
  cmd->add_option("--objects", a->objects, "Object ids to output, e.g. 8,14,21 (with --dataset its ids; default: every class, with --dataset every class bound to a model)")->delimiter(',');
  cmd->add_option("--class-map", a->class_map, "With --dataset: bind classes to dataset ids explicitly, over the hashes: CLASS=OBJ_ID[,...], CLASS a class's \"name\" or \"model\" file name in the detector configuration (e.g. 025_mug=3 or obj_000001.ply=1), OBJ_ID a model of the dataset or none (leave the class unbound)");
  cmd->add_option("--min-peak", a->min_peak, "Leave out classes whose best confidence is below this (0 = none left out)")->capture_default_str();
  cmd->add_flag("--quiet", a->quiet, "Print nothing but errors and the class-binding warnings (stderr)");
  const char* ev = "Evaluation (stage 1 alone)";
  cmd->add_flag("--eval", a->eval, "Run on every frame of --dataset and score the boxes against the ground truth: presence precision/recall, IoU of the best box, recall at K")->group(ev);
  cmd->add_option("--presence", a->presence, "--eval: the detector alone claims an object when its best box has at least this confidence")->capture_default_str()->group(ev);
  cmd->add_option("--recall-k", a->recall_k, "--eval: recall counts a box with IoU > 0.5 among the K best of the class")->capture_default_str()->group(ev);
  cmd->add_option("--eval-json", a->eval_json, "--eval: also write the figures as JSON")->group(ev);
  cmd->callback([a] {
    if (a->eval) run_detect_eval(*a);
    else run_detect(*a);
  });
}

}  // namespace sand::app
