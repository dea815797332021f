#include "sand/detector/geometry.hpp"

#include <cmath>
#include <stdexcept>

namespace sand::detector {

int aspect_bin(double w, double h, const std::vector<double>& log2_centres) {
  if (!(w > 0) || !(h > 0)) throw std::invalid_argument("aspect_bin: box width and height must be > 0");
  if (log2_centres.empty()) throw std::invalid_argument("aspect_bin: no bins");
  const double r = std::log2(w / h);
  int best = 0;
  for (size_t k = 1; k < log2_centres.size(); ++k)
    if (std::abs(log2_centres[k] - r) < std::abs(log2_centres[static_cast<size_t>(best)] - r)) best = static_cast<int>(k);
  return best;
}

int cells_along(int n, int input_size) { return n / kStride - input_size / kStride + 1; }

Box cell_window(const LevelGeometry& level, int row, int col, int input_size) {
  Box b;
  b.xmin = kStride * col / level.sx;
  b.xmax = (kStride * col + input_size) / level.sx;
  b.ymin = kStride * row / level.sy;
  b.ymax = (kStride * row + input_size) / level.sy;
  return b;
}

Box cell_box(const LevelGeometry& level, int row, int col, int input_size, double box_fill,
             double aspect_log2, double c) {
  const double r = std::exp2(aspect_log2);
  // Long side box_fill x S in resized pixels; the other side from the ratio.
  const double long_side = box_fill * input_size;
  const double w = r >= 1 ? long_side : long_side * r;
  const double h = r >= 1 ? long_side / r : long_side;
  const double cx = kStride * col + 0.5 * input_size, cy = kStride * row + 0.5 * input_size;
  Box b;
  b.xmin = (cx - 0.5 * w) / level.sx;
  b.xmax = (cx + 0.5 * w) / level.sx;
  b.ymin = (cy - 0.5 * h) / level.sy;
  b.ymax = (cy + 0.5 * h) / level.sy;
  b.c = c;
  return b;
}

std::vector<double> default_scales(int input_size, double min_box, double max_box) {
  if (input_size <= 0 || !(min_box > 0) || !(max_box >= min_box))
    throw std::invalid_argument("default_scales: need input_size > 0 and 0 < min_box <= max_box");
  const double s0 = input_size / (2.0 * min_box);
  const double last_window = max_box / 0.75;
  std::vector<double> scales;
  for (int k = 0; k < 64; ++k) {
    const double s = s0 / std::pow(std::sqrt(2.0), k);
    scales.push_back(s);
    if (input_size / s >= last_window * (1 - 1e-9)) break;
  }
  return scales;
}

}  // namespace sand::detector
