// `sand detect`: stage 1 alone. The FCN over an image pyramid of one RGB image (from a BOP frame
// or a file), every heatmap cell a box per class, written as the boxes JSON `sand estimate
// --boxes FILE` reads; optionally a PNG of the heatmap pyramid.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <set>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "common.hpp"
#include "sand/bop.hpp"
#include "sand/boxes.hpp"
#include "sand/detector/detector.hpp"
#include "sand/engine/error.hpp"

namespace sand::app {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct DetectArgs {
  std::string model = std::string(SAND_ASSETS_DIR) + "/detector/sand_fcn.onnx", config;
  std::string dataset, rgb;
  int scene = 0, frame = 1;
  std::string out, heatmaps;
  std::vector<double> scales;
  double min_box = 40, max_box = 0;
  size_t top_k = 0;
  std::vector<int> objects;
  double min_peak = 0;
  bool quiet = false;
};

double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

cv::Mat load_image(const DetectArgs& a, std::set<int>& dataset_ids) {
  if (!a.dataset.empty() && !a.rgb.empty()) throw Error("--dataset and --rgb exclude each other");
  if (a.dataset.empty() && a.rgb.empty()) throw Error("give --dataset DIR (with --scene, --frame) or --rgb FILE");
  if (!a.rgb.empty()) {
    if (!fs::exists(a.rgb)) throw Error(a.rgb + ": no such file");
    const cv::Mat m = cv::imread(a.rgb, cv::IMREAD_UNCHANGED);
    if (m.empty()) throw Error(a.rgb + ": cannot decode image");
    if (m.depth() != CV_8U || (m.channels() != 3 && m.channels() != 4))
      throw Error(a.rgb + ": expected an 8-bit colour image (3 channels, or 4 with alpha ignored), got " +
                  std::to_string(m.channels()) + " channel(s)" + (m.depth() != CV_8U ? " of more than 8 bits" : ""));
    return m;
  }
  const BopDataset ds(a.dataset);
  for (const auto& [id, info] : ds.models()) dataset_ids.insert(id);
  const Frame f = ds.load_frame(a.scene, a.frame);
  if (f.rgb.empty()) throw Error(a.dataset + " scene " + std::to_string(a.scene) + " frame " + std::to_string(a.frame) + ": no RGB image");
  return f.rgb;
}

void run_detect(const DetectArgs& a) {
  if (a.out.empty() && a.heatmaps.empty()) throw Error("nothing to write: give --out boxes.json and/or --heatmaps out.png");
  std::set<int> dataset_ids;
  const cv::Mat image = load_image(a, dataset_ids);
  detector::Detector det(a.model, a.config);
  const auto& cfg = det.config();
  std::vector<double> scales = a.scales;
  if (scales.empty()) {
    const double max_box = a.max_box > 0 ? a.max_box : image.rows;
    if (!(a.min_box > 0) || max_box < a.min_box) throw Error("need 0 < --min-box <= --max-box");
    scales = detector::default_scales(cfg.input_size, a.min_box, max_box);
  }
  const auto t0 = Clock::now();
  const detector::Pyramid pyr = det.run(image, scales);
  const double t_net = ms_since(t0);

  detector::DecodeOptions opt;
  opt.top_k = a.top_k;
  opt.obj_ids = a.objects;
  if (opt.obj_ids.empty() && !dataset_ids.empty()) {
    // Only the classes the dataset has models for: stage 2 needs a model per object.
    for (const auto& c : cfg.classes)
      if (dataset_ids.count(c.obj_id)) opt.obj_ids.push_back(c.obj_id);
    if (opt.obj_ids.empty()) throw Error(a.dataset + "/models has none of the detector's object ids");
  }
  const auto t1 = Clock::now();
  BoxMap boxes = detector::decode_boxes(pyr, cfg, opt);
  const double t_decode = ms_since(t1);
  if (a.min_peak > 0)
    for (auto it = boxes.begin(); it != boxes.end();)
      it = (it->second.empty() || it->second.front().c < a.min_peak) ? boxes.erase(it) : std::next(it);

  if (!a.quiet) {
    size_t cells = 0;
    for (const auto& lv : pyr.levels) cells += static_cast<size_t>(lv.geometry.rows) * lv.geometry.cols;
    std::printf("detector: %dx%d image, %zu levels (scales", pyr.image_width, pyr.image_height, pyr.levels.size());
    for (const auto& lv : pyr.levels) std::printf(" %.3g", lv.scale);
    std::printf("), %zu cells; network over the pyramid %.0f ms, decoding %.0f ms\n", cells, t_net, t_decode);
    std::printf("%8s  %-24s %8s %8s  best box\n", "obj_id", "name", "best c", "boxes");
    for (const auto& c : cfg.classes) {
      const auto it = boxes.find(c.obj_id);
      if (it == boxes.end() || it->second.empty()) continue;
      const Box& b = it->second.front();
      std::printf("%8d  %-24s %8.4f %8zu  [%.0f %.0f %.0f %.0f]\n", c.obj_id, c.name.c_str(), b.c, it->second.size(),
                  b.xmin, b.ymin, b.xmax, b.ymax);
    }
  }
  if (!a.out.empty()) {
    write_boxes_json(a.out, boxes);
    if (!a.quiet) std::printf("wrote %s\n", a.out.c_str());
  }
  if (!a.heatmaps.empty()) {
    std::vector<int> shown;
    for (const auto& [id, list] : boxes) shown.push_back(id);
    if (shown.size() > 6) {
      std::sort(shown.begin(), shown.end(), [&](int x, int y) { return boxes[x].front().c > boxes[y].front().c; });
      shown.resize(6);
    }
    write_image(a.heatmaps, detector::draw_heatmaps(image, pyr, cfg, shown));
    if (!a.quiet) std::printf("wrote %s\n", a.heatmaps.c_str());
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
  cmd->add_option("--dataset", a->dataset, "BOP dataset folder; only classes with a model in DIR/models are output");
  cmd->add_option("--scene", a->scene, "Scene id")->capture_default_str();
  cmd->add_option("--frame", a->frame, "Image id within the scene")->capture_default_str();
  cmd->add_option("--rgb", a->rgb, "Without --dataset: an 8-bit colour image file");
  cmd->add_option("--out", a->out, "Boxes JSON {\"<obj_id>\": [{xmin, ymin, xmax, ymax, c}, ...]}, best first, pixels");
  cmd->add_option("--heatmaps", a->heatmaps, "PNG of the heatmap pyramid (max over classes, then the best classes)");
  cmd->add_option("--scales", a->scales, "Pyramid scales (resized size / image size), e.g. 2,1,0.5. Default: from --min-box and --max-box")->delimiter(',');
  cmd->add_option("--min-box", a->min_box, "Default pyramid: smallest object box to cover, pixels (fills half of the finest window)")->capture_default_str();
  cmd->add_option("--max-box", a->max_box, "Default pyramid: largest object box to cover, pixels (fills 3/4 of the coarsest window). Default: the image height");
  cmd->add_option("--top-k", a->top_k, "Keep the K most confident boxes per class; 0 = every cell of every level")->capture_default_str();
  cmd->add_option("--objects", a->objects, "Object ids to output, e.g. 8,14,21 (default: every class)")->delimiter(',');
  cmd->add_option("--min-peak", a->min_peak, "Leave out classes whose best confidence is below this (0 = none left out)")->capture_default_str();
  cmd->add_flag("--quiet", a->quiet, "Print nothing but errors");
  cmd->callback([a] { run_detect(*a); });
}

}  // namespace sand::app
