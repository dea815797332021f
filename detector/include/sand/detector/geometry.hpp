#pragma once
// The geometry that ties training crops, network cells and image boxes together (stage 1, SPEC
// section 2). Written once here; the training tool (detector/train/) reads the same numbers from
// the dataset and model configs that the C++ writes.
//
// - Training crop: S x S pixels (S = input size, default 224) with one object whose visible box
//   has its long side f x S, f in [fill_min, fill_max] (default [0.4, 1.0]), centred on the crop
//   centre within +- centre_jitter x S. Background crops hold no object so placed.
// - Network cell (r, c) of a level (the image resized by sx = W'/W, sy = H'/H) sees the resized
//   pixels [stride c, stride c + S) x [stride r, stride r + S): its WINDOW in image pixels is
//   [stride c / sx, (stride c + S) / sx) x [stride r / sy, (stride r + S) / sy) (box convention of
//   sand/stage2/filter.hpp: pixel i is inside when xmin <= i < xmax).
// - Its BOX: centred on the window, long side box_fill x window (box_fill = the mean training
//   fill, (fill_min + fill_max) / 2), width / height = the aspect ratio of the ARGMAX bin of the
//   aspect branch at that cell, clipped to the image. c = the class probability at that cell.
// - Aspect-ratio bins: ratio r = w / h of the visible box, bin = nearest centre in log2 r.
#include <array>
#include <vector>

#include "sand/core/box.hpp"

namespace sand::detector {

// log2 of the bins' width / height ratios: 0.354, 0.5, 0.707, 1, 1.414, 2, 2.828.
inline constexpr std::array<double, 7> kAspectLog2Centres{-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5};
inline constexpr int kStride = 32;

// The bin of a w x h box among `log2_centres` (nearest in log2(w / h); ties to the lower bin).
// Throws std::invalid_argument unless w > 0 and h > 0.
int aspect_bin(double w, double h, const std::vector<double>& log2_centres);

// Cells along a side of n resized pixels for input size S: floor(n / 32) - S / 32 + 1 (<= 0: none).
int cells_along(int n, int input_size);

struct LevelGeometry {
  double sx = 1, sy = 1;  // resized size / image size, per axis
  int rows = 0, cols = 0; // network grid
};

// The window of cell (row, col) in image pixels (see above).
Box cell_window(const LevelGeometry& level, int row, int col, int input_size);

// The box of cell (row, col) for aspect bin `bin` with confidence c, before clipping.
Box cell_box(const LevelGeometry& level, int row, int col, int input_size, double box_fill,
             double aspect_log2, double c);

// Default pyramid: scales s_k = s_0 / sqrt(2)^k, where the finest window S / s_0 is 2 x min_box
// (a min_box-pixel object fills half of it, inside the trained fill range), down to the first
// level whose window is at least max_box / 0.75 (a max_box-pixel object fills 3/4 of it). Each
// object size between gets a level at a fill in [0.4, 1], and two levels away from the ends
// (45 to 453 px in the example that follows). For S = 224, 40 px and a
// 480-px image height: windows 80, 113, ..., 640 px, scales 2.8 ... 0.35 (7 levels). Throws
// std::invalid_argument unless 0 < min_box <= max_box and input_size > 0.
std::vector<double> default_scales(int input_size, double min_box, double max_box);

}  // namespace sand::detector
