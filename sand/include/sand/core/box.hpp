#pragma once
// A box in an image, what stage 1 gives and stage 2 takes: the one type both stages share.
#include <map>
#include <vector>

namespace sand {

// Image coordinates (pixels): pixel (i, j) is inside when xmin <= i < xmax and ymin <= j < ymax;
// c = confidence in [0, 1].
struct Box {
  double xmin = 0, ymin = 0, xmax = 0, ymax = 0;
  double c = 1.0;
};

// Boxes per object id (the dataset's obj_id), best first where an order is known.
using BoxMap = std::map<int, std::vector<Box>>;

}  // namespace sand
