#include "sand/detector/detector.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <set>

#include <opencv2/imgproc.hpp>

#include "sand/core/json_file.hpp"
#include "sand/engine/error.hpp"

namespace sand::detector {

namespace fs = std::filesystem;

namespace {

const nlohmann::json& need(const nlohmann::json& j, const char* key, const fs::path& file) {
  if (!j.is_object() || !j.contains(key)) throw Error(file.string() + ": no \"" + key + "\"");
  return j[key];
}

double need_number(const nlohmann::json& j, const char* key, const fs::path& file) {
  const auto& v = need(j, key, file);
  if (!v.is_number() || !std::isfinite(v.get<double>()))
    throw Error(file.string() + ": \"" + key + "\" must be a finite number, got " + v.dump());
  return v.get<double>();
}

// An id, index or size: a whole number an int holds (casting 1.5 or 1e20 would be wrong or undefined).
int need_whole(const nlohmann::json& j, const char* key, const fs::path& file) {
  const double v = need_number(j, key, file);
  if (v != std::floor(v) || v < 0 || v > std::numeric_limits<int>::max())
    throw Error(file.string() + ": \"" + key + "\" must be a whole number >= 0, got " + need(j, key, file).dump());
  return static_cast<int>(v);
}

}  // namespace

DetectorConfig read_detector_config(const fs::path& file) {
  const nlohmann::json j = read_json_file(file);
  DetectorConfig c;
  c.file = file;
  const int s = need_whole(j, "input_size", file);
  if (s < kStride || s % kStride != 0)
    throw Error(file.string() + ": \"input_size\" must be a positive multiple of 32, got " + std::to_string(s));
  c.input_size = s;
  if (j.contains("width")) c.width = need_number(j, "width", file);
  if (j.contains("stride") && need_number(j, "stride", file) != kStride)
    throw Error(file.string() + ": \"stride\" must be 32 (VGG-16's five poolings)");
  c.box_fill = need_number(j, "box_fill", file);
  if (!(c.box_fill > 0 && c.box_fill <= 1.5)) throw Error(file.string() + ": \"box_fill\" must be in (0, 1.5]");
  const auto& classes = need(j, "classes", file);
  if (!classes.is_array() || classes.empty()) throw Error(file.string() + ": \"classes\" must be a non-empty list");
  std::set<int> ids;
  for (size_t i = 0; i < classes.size(); ++i) {
    ClassInfo ci;
    ci.index = need_whole(classes[i], "index", file);
    ci.obj_id = need_whole(classes[i], "obj_id", file);
    if (classes[i].contains("name") && classes[i]["name"].is_string()) ci.name = classes[i]["name"].get<std::string>();
    const auto text = [&](const char* key) {
      if (!classes[i].contains(key)) return std::string();
      if (!classes[i][key].is_string())
        throw Error(file.string() + ": classes[" + std::to_string(i) + "] \"" + key + "\" must be a string, got " + classes[i][key].dump());
      return classes[i][key].get<std::string>();
    };
    ci.model = text("model");
    ci.sha256 = text("sha256");
    if (!ci.sha256.empty() && (ci.sha256.size() != 64 || ci.sha256.find_first_not_of("0123456789abcdef") != std::string::npos))
      throw Error(file.string() + ": classes[" + std::to_string(i) + "] \"sha256\" must be 64 lowercase hex digits, got \"" +
                  ci.sha256 + "\"");
    if (ci.index != static_cast<int>(i) + 1)
      throw Error(file.string() + ": classes[" + std::to_string(i) + "] has index " + std::to_string(ci.index) +
                  ", expected " + std::to_string(i + 1) + " (channel 0 is background)");
    if (!ids.insert(ci.obj_id).second) throw Error(file.string() + ": obj_id " + std::to_string(ci.obj_id) + " appears twice");
    c.classes.push_back(ci);
  }
  const auto& bins = need(j, "aspect_log2_centres", file);
  if (!bins.is_array() || bins.empty()) throw Error(file.string() + ": \"aspect_log2_centres\" must be a non-empty list");
  for (const auto& b : bins) {
    if (!b.is_number()) throw Error(file.string() + ": \"aspect_log2_centres\" must hold numbers");
    c.aspect_log2_centres.push_back(b.get<double>());
  }
  return c;
}

BoxMap decode_boxes(const Pyramid& pyramid, const DetectorConfig& config, const DecodeOptions& options) {
  std::vector<const ClassInfo*> wanted;
  if (options.obj_ids.empty()) {
    for (const auto& c : config.classes) wanted.push_back(&c);
  } else {
    for (int id : options.obj_ids) {
      const auto it = std::find_if(config.classes.begin(), config.classes.end(), [&](const ClassInfo& c) { return c.obj_id == id; });
      if (it == config.classes.end()) throw Error("object " + std::to_string(id) + " is not a class of the detector");
      wanted.push_back(&*it);
    }
  }
  const double W = pyramid.image_width, H = pyramid.image_height;
  BoxMap out;
  for (const ClassInfo* ci : wanted) {
    std::vector<Box>& list = out[ci->obj_id];
    for (const Level& lv : pyramid.levels) {
      const LevelGeometry& g = lv.geometry;
      for (int r = 0; r < g.rows; ++r)
        for (int c = 0; c < g.cols; ++c) {
          int best = 0;
          for (int a = 1; a < static_cast<int>(config.aspect_log2_centres.size()); ++a)
            if (lv.aspect_at(a, r, c) > lv.aspect_at(best, r, c)) best = a;
          Box b = cell_box(g, r, c, config.input_size, config.box_fill,
                           config.aspect_log2_centres[static_cast<size_t>(best)], lv.class_at(ci->index, r, c));
          b.xmin = std::max(b.xmin, 0.0);
          b.ymin = std::max(b.ymin, 0.0);
          b.xmax = std::min(b.xmax, W);
          b.ymax = std::min(b.ymax, H);
          if (b.xmin < b.xmax && b.ymin < b.ymax) list.push_back(b);
        }
    }
    // Stable: equal confidences keep level, row, column order.
    std::stable_sort(list.begin(), list.end(), [](const Box& a, const Box& b) { return a.c > b.c; });
    if (options.top_k > 0 && list.size() > options.top_k) list.resize(options.top_k);
  }
  return out;
}

Detector::Detector(const fs::path& onnx, fs::path config) : onnx_(onnx) {
  if (config.empty()) config = fs::path(onnx).replace_extension(".json");
  if (!fs::exists(onnx))
    throw Error(onnx.string() + ": no such detector model (train one with detector/train/train.py, see README)");
  if (!fs::exists(config)) throw Error(config.string() + ": no such detector configuration (the JSON train.py writes next to the ONNX)");
  config_ = read_detector_config(config);
  try {
    net_ = cv::dnn::readNetFromONNX(onnx.string());
  } catch (const cv::Exception& e) {
    throw Error(onnx.string() + ": cannot load as ONNX (" + std::string(e.err) + ")");
  }
  if (net_.empty()) throw Error(onnx.string() + ": cannot load as ONNX (empty network)");
  net_.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net_.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  // One S x S pass: the outputs must have K+1 class and A aspect channels and one cell.
  const int S = config_.input_size;
  const int shape[4] = {1, 3, S, S};
  cv::Mat probe(4, shape, CV_32F, cv::Scalar(127.0f));
  Level lv;
  lv.geometry.rows = lv.geometry.cols = 1;
  forward(probe, lv);
  (void)lv;
}

void Detector::forward(const cv::Mat& blob, Level& level) {
  std::vector<cv::Mat> outs;
  try {
    net_.setInput(blob, "rgb");
    net_.forward(outs, std::vector<cv::String>{"class_prob", "aspect_prob"});
  } catch (const cv::Exception& e) {
    throw Error(onnx_.string() + ": the network failed on a " + std::to_string(blob.size[3]) + "x" +
                std::to_string(blob.size[2]) + " input (" + std::string(e.err) + "); is it a sand detector " +
                "with input \"rgb\" and outputs \"class_prob\", \"aspect_prob\"?");
  }
  const size_t K1 = config_.classes.size() + 1, A = config_.aspect_log2_centres.size();
  const auto check = [&](const cv::Mat& m, size_t channels, const char* what) {
    if (m.dims != 4 || m.size[0] != 1 || static_cast<size_t>(m.size[1]) != channels ||
        m.size[2] != level.geometry.rows || m.size[3] != level.geometry.cols) {
      std::string got;
      for (int d = 0; d < m.dims; ++d) got += (d ? "x" : "") + std::to_string(m.size[d]);
      throw Error(onnx_.string() + ": output \"" + what + "\" is " + got + ", the configuration says 1x" +
                  std::to_string(channels) + "x" + std::to_string(level.geometry.rows) + "x" +
                  std::to_string(level.geometry.cols) + " (" + std::to_string(config_.classes.size()) +
                  " classes + background, " + std::to_string(A) + " aspect bins): model and configuration do not match");
    }
  };
  check(outs.at(0), K1, "class_prob");
  check(outs.at(1), A, "aspect_prob");
  level.class_prob.assign(outs[0].ptr<float>(), outs[0].ptr<float>() + outs[0].total());
  level.aspect_prob.assign(outs[1].ptr<float>(), outs[1].ptr<float>() + outs[1].total());
}

Pyramid Detector::run(const cv::Mat& image, const std::vector<double>& scales) {
  if (image.empty()) throw Error("detector: empty image");
  if (image.depth() != CV_8U || (image.channels() != 3 && image.channels() != 4))
    throw Error("detector: the image must be 8-bit colour (3 channels, or 4 with alpha ignored), got " +
                std::to_string(image.channels()) + " channel(s) of " + (image.depth() == CV_8U ? "8" : "16 or more") + " bits");
  cv::Mat rgb;
  cv::cvtColor(image, rgb, image.channels() == 4 ? cv::COLOR_BGRA2RGB : cv::COLOR_BGR2RGB);
  const int S = config_.input_size;
  Pyramid p;
  p.image_width = rgb.cols;
  p.image_height = rgb.rows;
  for (double s : scales) {
    if (!(s > 0) || !std::isfinite(s)) throw Error("detector: scale " + std::to_string(s) + " must be > 0");
    Level lv;
    lv.scale = s;
    lv.resized_width = std::max(1, static_cast<int>(std::lround(rgb.cols * s)));
    lv.resized_height = std::max(1, static_cast<int>(std::lround(rgb.rows * s)));
    if (static_cast<double>(lv.resized_width) * lv.resized_height > 64e6)
      throw Error("detector: scale " + std::to_string(s) + " makes a " + std::to_string(lv.resized_width) + "x" +
                  std::to_string(lv.resized_height) + " image, too large");
    cv::Mat resized;
    cv::resize(rgb, resized, cv::Size(lv.resized_width, lv.resized_height), 0, 0, s < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
    const int pw = std::max(S, lv.resized_width), ph = std::max(S, lv.resized_height);
    cv::Mat padded;
    cv::copyMakeBorder(resized, padded, 0, ph - lv.resized_height, 0, pw - lv.resized_width, cv::BORDER_CONSTANT,
                       cv::Scalar(124, 116, 104));
    lv.geometry.sx = static_cast<double>(lv.resized_width) / rgb.cols;
    lv.geometry.sy = static_cast<double>(lv.resized_height) / rgb.rows;
    lv.geometry.rows = cells_along(ph, S);
    lv.geometry.cols = cells_along(pw, S);
    forward(cv::dnn::blobFromImage(padded, 1.0, cv::Size(), cv::Scalar(), false, false, CV_32F), lv);
    p.levels.push_back(std::move(lv));
  }
  return p;
}

Detection detect(Detector& detector, const cv::Mat& image, const DetectOptions& o) {
  using Clock = std::chrono::steady_clock;
  const auto ms = [](Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); };
  Detection d;
  d.scales = o.scales;
  if (d.scales.empty()) {
    const double max_box = o.max_box > 0 ? o.max_box : image.rows;
    if (!(o.min_box > 0) || max_box < o.min_box)
      throw Error("detector: need 0 < min box (" + std::to_string(o.min_box) + ") <= max box (" + std::to_string(max_box) + ")");
    d.scales = default_scales(detector.config().input_size, o.min_box, max_box);
  }
  const auto t0 = Clock::now();
  d.pyramid = detector.run(image, d.scales);
  d.network_ms = ms(t0);
  const auto t1 = Clock::now();
  d.boxes = decode_boxes(d.pyramid, detector.config(), o.decode);
  d.decode_ms = ms(t1);
  if (o.min_peak > 0)
    for (auto it = d.boxes.begin(); it != d.boxes.end();)
      it = (it->second.empty() || it->second.front().c < o.min_peak) ? d.boxes.erase(it) : std::next(it);
  return d;
}

namespace {

// The classes draw_heatmaps() gives a row of: each listed obj_id's classes, in the listed order.
std::vector<const ClassInfo*> listed_classes(const DetectorConfig& config, const std::vector<int>& obj_ids) {
  std::vector<const ClassInfo*> out;
  for (int id : obj_ids)
    for (const auto& c : config.classes)
      if (c.obj_id == id) out.push_back(&c);
  return out;
}

std::string row_label(const ClassInfo& c, const std::map<int, int>& shown_ids) {
  const auto shown = shown_ids.find(c.obj_id);
  return std::to_string(shown == shown_ids.end() ? c.obj_id : shown->second) + " " + c.name;
}

constexpr const char* kAnyClassRow = "max over classes";

}  // namespace

std::vector<std::string> heatmap_row_labels(const DetectorConfig& config, const std::vector<int>& obj_ids,
                                            const std::map<int, int>& shown_ids) {
  std::vector<std::string> labels{kAnyClassRow};
  for (const ClassInfo* c : listed_classes(config, obj_ids)) labels.push_back(row_label(*c, shown_ids));
  return labels;
}

cv::Mat draw_heatmaps(const cv::Mat& image_bgr, const Pyramid& pyramid, const DetectorConfig& config,
                      const std::vector<int>& obj_ids, int tile_height, const std::map<int, int>& shown_ids) {
  // Rows: "any object" (max over classes), then each listed class. Columns: levels, finest first.
  std::vector<std::pair<std::string, std::vector<int>>> rows{{kAnyClassRow, {}}};
  for (const auto& c : config.classes) rows[0].second.push_back(c.index);
  for (const ClassInfo* c : listed_classes(config, obj_ids)) rows.push_back({row_label(*c, shown_ids), {c->index}});
  const int th = tile_height, tw = std::max(1, static_cast<int>(std::lround(th * double(image_bgr.cols) / image_bgr.rows)));
  cv::Mat base;
  cv::resize(image_bgr.channels() == 4 ? image_bgr(cv::Rect(0, 0, image_bgr.cols, image_bgr.rows)) : image_bgr, base, cv::Size(tw, th));
  if (base.channels() == 4) cv::cvtColor(base, base, cv::COLOR_BGRA2BGR);
  const int label_h = 18;
  cv::Mat canvas(static_cast<int>(rows.size()) * (th + label_h), static_cast<int>(pyramid.levels.size()) * (tw + 4),
                 CV_8UC3, cv::Scalar(32, 32, 32));
  for (size_t li = 0; li < pyramid.levels.size(); ++li) {
    const Level& lv = pyramid.levels[li];
    for (size_t ri = 0; ri < rows.size(); ++ri) {
      // Heat of each image pixel: the cell whose window centre is nearest (cells tile the image
      // with the stride; the window is larger than the stride).
      cv::Mat heat(th, tw, CV_8U);
      for (int y = 0; y < th; ++y)
        for (int x = 0; x < tw; ++x) {
          const double u = (x + 0.5) * image_bgr.cols / tw * lv.geometry.sx;
          const double v = (y + 0.5) * image_bgr.rows / th * lv.geometry.sy;
          const int c = std::clamp(static_cast<int>(std::floor((u - 0.5 * config.input_size) / kStride + 0.5)), 0, std::max(0, lv.geometry.cols - 1));
          const int r = std::clamp(static_cast<int>(std::floor((v - 0.5 * config.input_size) / kStride + 0.5)), 0, std::max(0, lv.geometry.rows - 1));
          float m = 0;
          if (lv.geometry.rows > 0 && lv.geometry.cols > 0)
            for (int k : rows[ri].second) m = std::max(m, lv.class_at(k, r, c));
          heat.at<uint8_t>(y, x) = static_cast<uint8_t>(std::lround(255.0 * std::clamp(m, 0.0f, 1.0f)));
        }
      cv::Mat colour;
      cv::applyColorMap(heat, colour, cv::COLORMAP_TURBO);
      cv::Mat tile;
      cv::addWeighted(base, 0.35, colour, 0.65, 0, tile);
      const int x0 = static_cast<int>(li) * (tw + 4), y0 = static_cast<int>(ri) * (th + label_h);
      tile.copyTo(canvas(cv::Rect(x0, y0 + label_h, tw, th)));
      const double window = config.input_size / lv.scale;
      const std::string text = (li == 0 ? rows[ri].first + "  " : std::string()) + "s=" +
                               cv::format("%.2f", lv.scale) + " win " + std::to_string(static_cast<int>(std::lround(window))) + "px";
      cv::putText(canvas, text, cv::Point(x0 + 2, y0 + 13), cv::FONT_HERSHEY_SIMPLEX, 0.38, cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
    }
  }
  return canvas;
}

}  // namespace sand::detector
