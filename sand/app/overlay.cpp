#include "overlay.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "sand/engine/cpu_raster.hpp"
#include "sand/engine/error.hpp"

namespace sand::app {

namespace {

// Well-separated BGR colours (Tableau 10), picked by obj_id so a given object keeps its colour
// across frames.
cv::Scalar object_colour(int obj_id) {
  static const cv::Scalar palette[] = {{180, 119, 31}, {14, 127, 255}, {44, 160, 44},   {40, 39, 214},
                                       {189, 103, 148}, {75, 86, 140}, {194, 119, 227}, {34, 189, 188},
                                       {207, 190, 23},  {127, 127, 127}};
  return palette[static_cast<size_t>(std::abs(obj_id)) % std::size(palette)];
}

cv::Rect box_rect(const Box& b) {
  const int x0 = static_cast<int>(std::floor(b.xmin)), y0 = static_cast<int>(std::floor(b.ymin));
  const int x1 = static_cast<int>(std::ceil(b.xmax)), y1 = static_cast<int>(std::ceil(b.ymax));
  return {x0, y0, std::max(x1 - x0, 1), std::max(y1 - y0, 1)};
}

void draw_dashed_rect(cv::Mat& img, const cv::Rect& r, const cv::Scalar& colour) {
  constexpr int dash = 8;
  const cv::Point corners[] = {r.tl(), {r.x + r.width, r.y}, r.br(), {r.x, r.y + r.height}, r.tl()};
  for (int s = 0; s < 4; ++s) {
    const cv::Point a = corners[s], b = corners[s + 1];
    const double len = std::hypot(b.x - a.x, b.y - a.y);
    for (double t = 0; t < len; t += 2 * dash) {
      const double t1 = std::min(t + dash, len);
      const cv::Point p(a + (b - a) * (t / len)), q(a + (b - a) * (t1 / len));
      cv::line(img, p, q, colour, 1, cv::LINE_AA);
    }
  }
}

// The label in a filled tag above the box's top-left corner (inside the image).
void draw_label(cv::Mat& img, const std::string& text, cv::Point at, const cv::Scalar& colour) {
  int baseline = 0;
  const cv::Size s = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, 0.5, 1, &baseline);
  at.x = std::clamp(at.x, 0, std::max(img.cols - s.width - 4, 0));
  at.y = std::clamp(at.y, s.height + 4, img.rows);
  cv::rectangle(img, {at.x, at.y - s.height - 4}, {at.x + s.width + 4, at.y}, colour, cv::FILLED);
  cv::putText(img, text, {at.x + 2, at.y - 3}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {255, 255, 255}, 1, cv::LINE_AA);
}

cv::Mat footprint_mask(const Mesh& mesh, const glm::mat4& T_cam_obj, const Intrinsics& K) {
  const DepthImage d = cpu_render_image(mesh, T_cam_obj, K);
  cv::Mat mask(K.height, K.width, CV_8U);
  for (int y = 0; y < K.height; ++y)
    for (int x = 0; x < K.width; ++x) mask.at<uint8_t>(y, x) = d.at(x, y) > 0 ? 255 : 0;
  return mask;
}

void draw_present(cv::Mat& img, const OverlayItem& item, const Intrinsics& K) {
  const cv::Scalar colour = object_colour(item.estimate.obj_id);
  if (item.mesh) {
    const cv::Mat mask = footprint_mask(*item.mesh, item.estimate.T_cam_obj, K);
    cv::Mat tinted;
    cv::addWeighted(img, 0.7, cv::Mat(img.size(), img.type(), colour), 0.3, 0.0, tinted);
    tinted.copyTo(img, mask);
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
    cv::drawContours(img, contours, -1, colour, 2, cv::LINE_AA);
  }
  const cv::Rect r = box_rect(item.estimate.refined_box);
  cv::rectangle(img, r, colour, 1, cv::LINE_AA);
  draw_label(img, std::to_string(item.estimate.obj_id), r.tl(), colour);
}

void draw_absent(cv::Mat& img, const OverlayItem& item) {
  if (!item.input_box) return;
  const cv::Scalar grey(160, 160, 160);
  const cv::Rect r = box_rect(*item.input_box);
  draw_dashed_rect(img, r, grey);
  draw_label(img, std::to_string(item.estimate.obj_id) + " absent", r.tl(), grey);
}

}  // namespace

cv::Mat draw_overlay(const cv::Mat& image, const Intrinsics& K, std::span<const OverlayItem> items) {
  if (image.type() != CV_8UC3 || image.cols != K.width || image.rows != K.height)
    throw Error("overlay: the image must be 8-bit BGR of " + std::to_string(K.width) + "x" +
                std::to_string(K.height) + ", got " + std::to_string(image.cols) + "x" + std::to_string(image.rows));
  cv::Mat out = image.clone();
  for (const OverlayItem& item : items)
    if (!item.estimate.present) draw_absent(out, item);
  for (const OverlayItem& item : items)
    if (item.estimate.present) draw_present(out, item, K);
  return out;
}

}  // namespace sand::app
