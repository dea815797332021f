#pragma once
// The overlay of `sand estimate`: what stage 2 found, drawn on the RGB image.
#include <optional>
#include <span>

#include <opencv2/core.hpp>

#include "sand/engine/camera.hpp"
#include "sand/engine/mesh.hpp"
#include "sand/stage2/filter.hpp"

namespace sand::app {

struct OverlayItem {
  const Mesh* mesh = nullptr;  // the full model (metres); may be null for an object that never ran
  ObjectEstimate estimate;
  std::optional<Box> input_box;  // the object's highest-confidence input box, if it had one
};

// A copy of `image` (CV_8UC3 BGR, the size of K) with, per present object, the outline of its full
// model rendered at the estimated pose (CPU reference rasterizer, lightly filled), its refined box
// and its obj id, one colour per object; per absent object its top input box dashed grey with
// "<id> absent". Throws sand::Error if the image is not CV_8UC3 of K's size.
cv::Mat draw_overlay(const cv::Mat& image, const Intrinsics& K, std::span<const OverlayItem> items);

}  // namespace sand::app
