#pragma once
// One object's pose estimate, what stage 2 gives and the results files, the evaluation and the
// Python module take. Units: metres; T_cam_obj maps model coordinates to camera coordinates.
#include <cstdint>
#include <string>

#include <glm/glm.hpp>

#include "sand/core/box.hpp"

namespace sand {

struct ObjectEstimate {
  int obj_id = 0;
  glm::mat4 T_cam_obj{1.0f};  // the best-weight particle of any generation since the object's last (re)start
  double best_weight = 0, mean_weight = 0;
  uint32_t iterations = 0;    // iterations run (scored generations)
  bool converged = false;     // stopped before the iteration limit: mean weight above tau, or best weight stalled (not given up)
  bool present = false;       // best weight >= presence_threshold
  std::string reason;         // why absent (or why it could not run), empty otherwise
  Box refined_box;            // projected footprint of the estimate (c = best weight)
  // The box the estimate's particle carries (a child keeps its parent's box): its index in the
  // query's box list, and the box. Meaningful when iterations > 0.
  uint32_t box_index = 0;
  Box box;
};

}  // namespace sand
