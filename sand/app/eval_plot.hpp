#pragma once
// The plot of `sand eval`: accuracy-threshold curves (the paper's Figures 5 and 6), one per
// results file, drawn with OpenCV so that a person can read it at 800 x 600.
#include <span>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace sand::app {

struct PlotCurve {
  std::string label;             // shown in the legend, with `note` after it
  std::string note;              // e.g. "AUC 0.912, 2 cm 0.83"
  std::vector<double> accuracy;  // in [0, 1], one per threshold
};

// x: threshold in cm over [thresholds.front(), thresholds.back()] (metres in), y: accuracy 0..1,
// with axes, ticks, grid, axis labels, title and a legend; up to 10 distinguishable colours,
// then they repeat with a dashed line. Throws sand::Error if a curve's length differs from the
// thresholds' or there are fewer than 2 thresholds.
// Where the legend goes for these curves (pixels of the image): the corner inside the plot that
// covers the fewest curve points (bottom right, top left, top right, in that order on ties).
cv::Rect plot_legend_box(std::span<const double> thresholds_m, std::span<const PlotCurve> curves, cv::Size size = {800, 600});

cv::Mat plot_accuracy_curves(std::span<const double> thresholds_m, std::span<const PlotCurve> curves,
                             const std::string& title, const std::string& y_label, cv::Size size = {800, 600});

}  // namespace sand::app
