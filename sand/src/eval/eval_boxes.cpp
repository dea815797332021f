#include "sand/eval/eval_boxes.hpp"

#include <algorithm>
#include <set>

#include "sand/eval/eval.hpp"

namespace sand {

void BoxEvaluator::add(const BoxMap& gt, const BoxMap& pred) {
  ++frames_;
  std::set<int> ids;
  for (const auto& [id, list] : gt)
    if (!list.empty()) ids.insert(id);
  for (const auto& [id, list] : pred)
    if (!list.empty()) ids.insert(id);
  static const std::vector<Box> none;
  for (int id : ids) {
    BoxEvalCounts& c = objects_[id];
    c.obj_id = id;
    const auto g = gt.find(id);
    const auto p = pred.find(id);
    const std::vector<Box>& inst = g == gt.end() ? none : g->second;
    const std::vector<Box>& boxes = p == pred.end() ? none : p->second;
    const bool present = !inst.empty();
    const bool claimed = !boxes.empty() && boxes.front().c >= options_.presence_threshold;
    if (present && claimed) {
      ++c.tp;
      double best = 0;
      for (const Box& b : inst) best = std::max(best, box_iou(boxes.front(), b));
      c.iou_sum += best;
      ++c.iou_count;
    } else if (claimed) {
      ++c.fp;
    } else if (present) {
      ++c.fn;
    }
    const size_t k = std::min(boxes.size(), options_.recall_k);
    for (const Box& b : inst) {
      ++c.instances;
      for (size_t i = 0; i < k; ++i)
        if (box_iou(boxes[i], b) > options_.iou_threshold) {
          ++c.recall_hits;
          break;
        }
    }
  }
}

BoxEvalCounts BoxEvaluator::overall() const {
  BoxEvalCounts all;
  for (const auto& [id, c] : objects_) {
    all.instances += c.instances;
    all.recall_hits += c.recall_hits;
    all.tp += c.tp;
    all.fp += c.fp;
    all.fn += c.fn;
    all.iou_count += c.iou_count;
    all.iou_sum += c.iou_sum;
  }
  return all;
}

}  // namespace sand
