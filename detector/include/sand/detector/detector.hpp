#pragma once
// Stage 1 inference: the trained FCN (ONNX, cv::dnn) over a pyramid of scales of an RGB image,
// every heatmap cell of every level turned into one box per class (geometry.hpp). No NMS, no
// confidence threshold: stage 2 consumes the density (top-K per class is allowed for memory).
//
// A model is two files: NAME.onnx (input "rgb": 1 x 3 x H x W float RGB 0..255; outputs
// "class_prob" 1 x (K+1) x rows x cols with channel 0 = background, and "aspect_prob"
// 1 x A x rows x cols, softmax inside the graph) and NAME.json, its configuration as written by
// detector/train/train.py: {"input_size", "width", "stride", "classes": [{"index", "obj_id",
// "name", "model", "sha256"}], "aspect_log2_centres": [A], "box_fill", ...}; "model" and "sha256"
// name the model file each class was trained from and its content hash, by which
// class_binding.hpp finds the class among a dataset's models (older files have neither). Every failure (missing or corrupt file,
// outputs that do not match the configuration, an image that is not 8-bit colour) throws
// sand::Error naming the file or value.
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>

#include "sand/core/box.hpp"
#include "sand/detector/geometry.hpp"

namespace sand::detector {

struct ClassInfo {
  int index = 0;      // output channel (1..K; 0 is background)
  int obj_id = 0;     // the object id boxes are written under (class_binding.hpp: until bound to a dataset)
  std::string name;
  std::string model;   // the model file's name, e.g. "obj_000001.ply"; "" when the file has none
  std::string sha256;  // SHA-256 of that file's bytes, 64 lowercase hex digits; "" when none
};

struct DetectorConfig {
  std::filesystem::path file;       // where it was read from (for messages)
  int input_size = 224;
  double width = 0;                 // width multiplier the model was trained with (informative)
  std::vector<ClassInfo> classes;   // K entries, index 1..K in order
  std::vector<double> aspect_log2_centres;
  double box_fill = 0.7;            // long side of a cell's box / window
};

// Reads and checks a model configuration. Throws sand::Error naming the file and key.
DetectorConfig read_detector_config(const std::filesystem::path& file);

// One level of the pyramid: the network outputs at one scale, row-major per channel.
struct Level {
  double scale = 1;                // requested scale
  LevelGeometry geometry;          // actual sx, sy (from the rounded resized size) and the grid
  int resized_width = 0, resized_height = 0;  // before padding to at least S x S
  std::vector<float> class_prob;   // (K+1) x rows x cols
  std::vector<float> aspect_prob;  // A x rows x cols
  float class_at(int k, int r, int c) const {
    return class_prob[(static_cast<size_t>(k) * geometry.rows + r) * geometry.cols + c];
  }
  float aspect_at(int a, int r, int c) const {
    return aspect_prob[(static_cast<size_t>(a) * geometry.rows + r) * geometry.cols + c];
  }
};

struct Pyramid {
  int image_width = 0, image_height = 0;
  std::vector<Level> levels;
};

struct DecodeOptions {
  size_t top_k = 0;             // per class, best first; 0 = every cell of every level
  std::vector<int> obj_ids;     // classes to output; empty = all
};

// Boxes per obj_id from a pyramid: every cell of every level (geometry.hpp: window from the
// level's scale and the cell, aspect ratio of the argmax bin, c = class probability), clipped to
// the image (a box with no pixel inside is dropped), sorted by c descending (ties: level, row,
// column order), then cut to top_k. Throws sand::Error for an obj_id not in the configuration.
BoxMap decode_boxes(const Pyramid& pyramid, const DetectorConfig& config, const DecodeOptions& options = {});

class Detector {
 public:
  // Loads NAME.onnx and its configuration (`config`, default NAME.json beside it), and runs the
  // network once on an S x S input to check that its outputs have K+1 and A channels.
  explicit Detector(const std::filesystem::path& onnx, std::filesystem::path config = {});

  const DetectorConfig& config() const { return config_; }

  // The network over the given scales of an image (CV_8UC3 BGR, OpenCV's order, or CV_8UC4 whose
  // alpha is ignored). Each level is the image resized (area interpolation when shrinking,
  // linear when enlarging) to round(W s) x round(H s), padded right and bottom with mean grey
  // to at least S x S. Throws sand::Error for an empty image, another type, or a scale <= 0.
  Pyramid run(const cv::Mat& image_bgr, const std::vector<double>& scales);

 private:
  cv::dnn::Net net_;
  DetectorConfig config_;
  std::filesystem::path onnx_;
  void forward(const cv::Mat& rgb_float_nchw, Level& level);
};

// Stage 1 end to end on one image, as `sand detect` and `sand estimate --boxes detector` run it.
struct DetectOptions {
  std::vector<double> scales;  // pyramid scales; empty = default_scales(S, min_box, max_box)
  double min_box = 40;         // default pyramid: smallest object box to cover (pixels)
  double max_box = 0;          // default pyramid: largest (pixels); 0 = the image height
  DecodeOptions decode;        // top-K per class and the classes to output
  double min_peak = 0;         // leave out classes whose best confidence is below this
};

struct Detection {
  Pyramid pyramid;
  BoxMap boxes;                // per obj_id, best first (decode_boxes), after min_peak
  std::vector<double> scales;  // the scales run
  double network_ms = 0, decode_ms = 0;  // wall time of the network over the pyramid, of decoding
};

// Throws sand::Error for 0 >= min_box or max_box < min_box, and what run() and decode_boxes() throw.
Detection detect(Detector& detector, const cv::Mat& image_bgr, const DetectOptions& options = {});

// A picture of the pyramid for people: per level, the image at that scale with the heatmap of
// max over object classes (turbo colour map, probability 0..1) blended in, and a row per listed
// class (configuration obj_ids), all levels side by side scaled to `tile_height` pixels. A row is
// labelled "ID name", ID from `shown_ids` (configuration obj_id -> the id to print, e.g. a
// dataset's after class_binding.hpp) where it has the class, else the configuration's obj_id.
cv::Mat draw_heatmaps(const cv::Mat& image_bgr, const Pyramid& pyramid, const DetectorConfig& config,
                      const std::vector<int>& obj_ids, int tile_height = 160, const std::map<int, int>& shown_ids = {});
// draw_heatmaps' row labels: "max over classes", then "ID name" per listed class it finds.
std::vector<std::string> heatmap_row_labels(const DetectorConfig& config, const std::vector<int>& obj_ids,
                                            const std::map<int, int>& shown_ids = {});

}  // namespace sand::detector
