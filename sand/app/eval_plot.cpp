#include "eval_plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iterator>

#include <opencv2/imgproc.hpp>

#include "sand/engine/error.hpp"

namespace sand::app {

namespace {

// Tableau 10 (BGR): distinguishable, also in grey-scale print order.
const cv::Scalar kColours[] = {{180, 119, 31}, {14, 127, 255}, {44, 160, 44}, {40, 39, 214}, {189, 103, 148},
                               {75, 86, 140},  {194, 119, 227}, {127, 127, 127}, {34, 189, 188}, {207, 190, 23}};
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
const cv::Scalar kInk{30, 30, 30}, kGrid{225, 225, 225};

void text(cv::Mat& img, const std::string& s, cv::Point at, double scale, const cv::Scalar& colour, int align_x = 0,
          int align_y = 0) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, scale, 1, &base);
  at.x -= align_x == 0 ? 0 : (align_x == 1 ? sz.width / 2 : sz.width);
  at.y += align_y == 0 ? 0 : (align_y == 1 ? sz.height / 2 : sz.height);
  cv::putText(img, s, at, kFont, scale, colour, 1, cv::LINE_AA);
}

// Text turned 90 degrees counter-clockwise, centred on `centre`.
void vertical_text(cv::Mat& img, const std::string& s, cv::Point centre, double scale) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, scale, 1, &base);
  cv::Mat patch(sz.height + base + 4, sz.width + 4, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(patch, s, {2, sz.height + 1}, kFont, scale, kInk, 1, cv::LINE_AA);
  cv::Mat turned;
  cv::rotate(patch, turned, cv::ROTATE_90_COUNTERCLOCKWISE);
  const cv::Rect r(centre.x - turned.cols / 2, centre.y - turned.rows / 2, turned.cols, turned.rows);
  const cv::Rect clipped = r & cv::Rect(0, 0, img.cols, img.rows);
  turned(cv::Rect(clipped.x - r.x, clipped.y - r.y, clipped.width, clipped.height)).copyTo(img(clipped));
}

std::string fmt(double v, const char* f) {
  char buf[32];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

struct PlotArea {
  cv::Rect area;  // the plot area in pixels
  double x0, x1;  // data range of x (cm)
  cv::Point at(double x_cm, double y) const {
    const double fx = (x_cm - x0) / (x1 - x0);
    return {area.x + static_cast<int>(std::lround(fx * area.width)),
            area.y + area.height - static_cast<int>(std::lround(std::clamp(y, 0.0, 1.0) * area.height))};
  }
};

PlotArea plot_area(cv::Size size, const std::vector<double>& x_cm) {
  return {cv::Rect(75, 45, size.width - 75 - 25, size.height - 45 - 65), x_cm.front(), x_cm.back()};
}

void draw_axes(cv::Mat& img, const PlotArea& f, const std::string& y_label) {
  const double span = f.x1 - f.x0;
  const double step = span > 20 ? 5 : (span > 5 ? 1 : (span > 2 ? 0.5 : 0.1));
  for (double x = std::ceil(f.x0 / step) * step; x <= f.x1 + 1e-9; x += step) {
    const cv::Point p = f.at(x, 0);
    cv::line(img, {p.x, f.area.y}, p, kGrid, 1);
    cv::line(img, p, {p.x, p.y + 5}, kInk, 1);
    text(img, fmt(x, step < 1 ? "%.1f" : "%.0f"), {p.x, p.y + 9}, 0.5, kInk, 1, 2);
  }
  for (int k = 0; k <= 10; ++k) {
    const cv::Point p = f.at(f.x0, k / 10.0);
    cv::line(img, p, {f.area.x + f.area.width, p.y}, kGrid, 1);
    cv::line(img, {p.x - 5, p.y}, p, kInk, 1);
    text(img, fmt(k / 10.0, "%.1f"), {p.x - 9, p.y}, 0.5, kInk, 2, 1);
  }
  cv::rectangle(img, f.area, kInk, 1);
  text(img, "threshold (cm)", {f.area.x + f.area.width / 2, f.area.y + f.area.height + 32}, 0.6, kInk, 1, 2);
  vertical_text(img, y_label, {22, f.area.y + f.area.height / 2}, 0.55);
}

void draw_curve(cv::Mat& img, const PlotArea& f, std::span<const double> x_cm, const PlotCurve& c, size_t index) {
  const cv::Scalar colour = kColours[index % 10];
  const bool dashed = index >= 10;
  for (size_t i = 1; i < x_cm.size(); ++i) {
    if (dashed && (i / 3) % 2) continue;
    cv::line(img, f.at(x_cm[i - 1], c.accuracy[i - 1]), f.at(x_cm[i], c.accuracy[i]), colour, 2, cv::LINE_AA);
  }
}

// The legend's size for these curves.
cv::Size legend_size(std::span<const PlotCurve> curves) {
  int width = 0, base = 0;
  for (const PlotCurve& c : curves) {
    const std::string s = c.note.empty() ? c.label : c.label + "  (" + c.note + ")";
    width = std::max(width, cv::getTextSize(s, kFont, 0.5, 1, &base).width);
  }
  return {width + 50, 22 * static_cast<int>(curves.size()) + 10};
}

// Inside the plot, in the corner (bottom right, top left, then top right) that the fewest curve
// points fall in: accuracy curves rise to the right, so good results leave the bottom right free
// and poor ones (low everywhere) the top left.
cv::Rect place_legend(const PlotArea& f, std::span<const double> x_cm, std::span<const PlotCurve> curves) {
  const cv::Size sz = legend_size(curves);
  const int x_right = f.area.x + f.area.width - sz.width - 10, y_bottom = f.area.y + f.area.height - sz.height - 10;
  const cv::Rect corners[] = {{x_right, y_bottom, sz.width, sz.height},
                              {f.area.x + 10, f.area.y + 10, sz.width, sz.height},
                              {x_right, f.area.y + 10, sz.width, sz.height}};
  size_t best = 0, best_hits = SIZE_MAX;
  for (size_t k = 0; k < std::size(corners); ++k) {
    size_t hits = 0;
    for (const PlotCurve& c : curves)
      for (size_t i = 1; i < x_cm.size(); ++i)
        for (int s = 0; s <= 8; ++s) {  // points along each segment, so a steep one is not missed
          const double t = s / 8.0;
          const cv::Point p = f.at(x_cm[i - 1] + t * (x_cm[i] - x_cm[i - 1]),
                                   c.accuracy[i - 1] + t * (c.accuracy[i] - c.accuracy[i - 1]));
          hits += corners[k].contains(p);
        }
    if (hits < best_hits) {
      best_hits = hits;
      best = k;
    }
  }
  return corners[best];
}

void draw_legend(cv::Mat& img, const cv::Rect& box, std::span<const PlotCurve> curves) {
  const double scale = 0.5;
  const int line_h = 22;
  cv::rectangle(img, box, cv::Scalar(255, 255, 255), cv::FILLED);
  cv::rectangle(img, box, cv::Scalar(160, 160, 160), 1);
  for (size_t i = 0; i < curves.size(); ++i) {
    const int y = box.y + 5 + line_h * static_cast<int>(i) + line_h / 2;
    const cv::Scalar colour = kColours[i % 10];
    if (i >= 10) {
      cv::line(img, {box.x + 8, y}, {box.x + 16, y}, colour, 2, cv::LINE_AA);
      cv::line(img, {box.x + 24, y}, {box.x + 32, y}, colour, 2, cv::LINE_AA);
    } else {
      cv::line(img, {box.x + 8, y}, {box.x + 32, y}, colour, 2, cv::LINE_AA);
    }
    const PlotCurve& c = curves[i];
    text(img, c.note.empty() ? c.label : c.label + "  (" + c.note + ")", {box.x + 40, y}, scale, kInk, 0, 1);
  }
}

// The thresholds in cm, after checking that there are at least 2 and every curve has one
// accuracy per threshold (sand::Error otherwise).
std::vector<double> checked_x_cm(std::span<const double> thresholds_m, std::span<const PlotCurve> curves) {
  if (thresholds_m.size() < 2) throw Error("plot: need at least 2 thresholds");
  for (const PlotCurve& c : curves)
    if (c.accuracy.size() != thresholds_m.size())
      throw Error("plot: curve \"" + c.label + "\" has " + std::to_string(c.accuracy.size()) + " points, the thresholds " +
                  std::to_string(thresholds_m.size()));
  std::vector<double> x_cm;
  for (const double t : thresholds_m) x_cm.push_back(t * 100.0);
  return x_cm;
}

}  // namespace

cv::Rect plot_legend_box(std::span<const double> thresholds_m, std::span<const PlotCurve> curves, cv::Size size) {
  const std::vector<double> x_cm = checked_x_cm(thresholds_m, curves);
  return place_legend(plot_area(size, x_cm), x_cm, curves);
}

cv::Mat plot_accuracy_curves(std::span<const double> thresholds_m, std::span<const PlotCurve> curves,
                             const std::string& title, const std::string& y_label, cv::Size size) {
  const std::vector<double> x_cm = checked_x_cm(thresholds_m, curves);
  cv::Mat img(size, CV_8UC3, cv::Scalar(255, 255, 255));
  const PlotArea f = plot_area(size, x_cm);
  draw_axes(img, f, y_label);
  text(img, title, {size.width / 2, 14}, 0.6, kInk, 1, 2);
  for (size_t i = 0; i < curves.size(); ++i) draw_curve(img, f, x_cm, curves[i], i);
  if (!curves.empty()) draw_legend(img, place_legend(f, x_cm, curves), curves);
  return img;
}

}  // namespace sand::app
