#pragma once
// Box lists: the input of stage 2 per object id, from ground truth (optionally made imperfect, to
// stand in for a detector) or from a JSON file that the detector writes.
//
// Box convention (sand/core/box.hpp): image pixels, pixel (i, j) inside when xmin <= i < xmax and
// ymin <= j < ymax; c = confidence in [0, 1]. BOP's bbox_visib [x, y, w, h] is the box
// (x, y, x + w, y + h). Malformed input throws sand::Error naming the file and the entry.
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "sand/core/box.hpp"
#include "sand/io/bop.hpp"

namespace sand {

// Per ground-truth entry of frame `im_id`, its bbox_visib from scene_gt_info.json; nullopt where
// the object is not visible (w or h <= 0, BOP writes [-1, -1, -1, -1]). Returns nullopt when the
// file does not exist (the caller falls back to the masks); throws if it exists but is malformed
// or lacks the frame.
std::optional<std::vector<std::optional<Box>>> read_gt_info_boxes(
    const std::filesystem::path& scene_gt_info, int im_id);

// The ground-truth boxes of a frame, confidence 1: per gt entry i, gt_info[i] when given, else
// the bounding rectangle of mask_visib[i]; entries with neither (or an empty mask) get no box.
// Several instances of one object give that object several boxes.
BoxMap gt_boxes(const Frame& frame, const std::optional<std::vector<std::optional<Box>>>& gt_info);
// The same for a frame of `dataset` (frame.scene, frame.im_id), with its scene_gt_info.json.
BoxMap gt_boxes(const BopDataset& dataset, const Frame& frame);

// An imperfect detector made from good boxes. Deterministic from `seed` (portable: mt19937_64
// with our own uniform and Gaussian draws), and per object independent of the other objects.
struct BoxNoise {
  double jitter = 0.0;          // each side moves by N(0, jitter x box width or height)
  int distractors = 0;          // extra boxes per object, anywhere in the image
  double distractor_c_min = 0.1, distractor_c_max = 0.5;  // their confidence, uniform
  double distractor_scale = 0.3;  // their size: the object's top box x exp(U(-s, s))
  uint64_t seed = 1;
};

// Jitters every box (kept inside the image and at least 2 px wide and high; confidence kept) and
// appends `distractors` boxes per object, sized like the object's first box, placed uniformly
// in the image. Throws sand::Error for a negative jitter or distractor count.
BoxMap perturb_boxes(const BoxMap& boxes, const BoxNoise& noise, int width, int height);

// Boxes clipped to the image [0, width) x [0, height); boxes with no pixel inside are dropped
// (a box entirely outside the image says nothing about the image).
std::vector<Box> clip_boxes(const std::vector<Box>& boxes, int width, int height);

// The area two boxes share (continuous; xmax, ymax exclusive; 0 when they do not overlap).
double box_intersection(const Box& a, const Box& b);

// Box files: {"<obj_id>": [{"xmin": .., "ymin": .., "xmax": .., "ymax": .., "c": ..}, ...], ...}.
// "c" may be omitted (1). Checks: finite numbers, xmin < xmax, ymin < ymax, 0 <= c <= 1, keys
// decimal ids, and when `known_ids` is not empty every id in it. An empty list is allowed (the
// object is looked for and reported absent: no box).
BoxMap read_boxes_json(const std::filesystem::path& file, const std::set<int>& known_ids = {});
std::string boxes_to_json(const BoxMap& boxes);  // the same format, pretty-printed
void write_boxes_json(const std::filesystem::path& file, const BoxMap& boxes);

}  // namespace sand
