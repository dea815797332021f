#pragma once
// Scoring stage 1 alone: box lists per object (a detector's output, best first) against the
// ground-truth visible boxes of the same frames. The stage-1 side of the paper's comparison
// (section V); `sand eval` scores the poses and refined boxes of the full pipeline.
//
// Per frame and object (an object counts when it has a ground-truth box or predicted boxes):
// - presence: claimed when the object's best box has c >= presence_threshold (the detector alone
//   says "here"); present when the frame has a ground-truth instance of it. TP, FP, FN;
//   precision = TP / (TP + FP), recall = TP / (TP + FN), n/a when a denominator is 0.
// - IoU: for each TP, the IoU of the best box with the nearest (highest-IoU) instance's box: the
//   box of "the top box per class after NMS" (NMS never removes the best box).
// - recall at K: per ground-truth instance, whether one of the object's K best boxes has IoU >
//   iou_threshold with it, whatever the confidences (what stage 2 gets to start from).
#include <cstddef>
#include <map>
#include <optional>
#include <vector>

#include "sand/io/boxes.hpp"

namespace sand {

struct BoxEvalOptions {
  double presence_threshold = 0.2;
  size_t recall_k = 20;
  double iou_threshold = 0.5;
};

struct BoxEvalCounts {
  int obj_id = 0;  // 0 = all objects pooled
  size_t instances = 0, recall_hits = 0;
  size_t tp = 0, fp = 0, fn = 0;
  size_t iou_count = 0;
  double iou_sum = 0;
  std::optional<double> precision() const { return tp + fp ? std::optional<double>(double(tp) / double(tp + fp)) : std::nullopt; }
  std::optional<double> recall() const { return tp + fn ? std::optional<double>(double(tp) / double(tp + fn)) : std::nullopt; }
  std::optional<double> recall_at_k() const { return instances ? std::optional<double>(double(recall_hits) / double(instances)) : std::nullopt; }
  std::optional<double> mean_iou() const { return iou_count ? std::optional<double>(iou_sum / double(iou_count)) : std::nullopt; }
};

class BoxEvaluator {
 public:
  explicit BoxEvaluator(BoxEvalOptions options = {}) : options_(options) {}
  // One frame: ground-truth boxes (gt_boxes(): one per instance) and predictions, best first.
  void add(const BoxMap& ground_truth, const BoxMap& predicted);
  const std::map<int, BoxEvalCounts>& objects() const { return objects_; }
  BoxEvalCounts overall() const;
  size_t frames() const { return frames_; }
  const BoxEvalOptions& options() const { return options_; }

 private:
  BoxEvalOptions options_;
  std::map<int, BoxEvalCounts> objects_;
  size_t frames_ = 0;
};

}  // namespace sand
