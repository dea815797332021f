#pragma once
// What the filter's weight says about a pose and its turns about an axis: for a frame whose
// image cannot tell some poses apart (a mug whose handle is hidden behind its body), the range
// of turns that score within noise of the true pose. Used by `sand scan-turns`.
#include <span>
#include <vector>

#include <glm/glm.hpp>

#include "sand/stage2/filter.hpp"

namespace sand {

struct TurnAxis {
  glm::vec3 axis{0.0f, 0.0f, 1.0f};  // unit, model frame
  glm::vec3 point{0.0f};             // a point of the axis, model frame (metres)
};

// The axis of a rigid motion M (model frame -> model frame) that is a rotation by more than a
// few degrees: its rotation axis and the point of that axis nearest the origin. Throws
// sand::Error for a motion with (almost) no rotation.
TurnAxis motion_axis(const glm::mat4& M);

// T * turn(angle) for a turn by angle_deg about the axis (model frame).
glm::mat4 turned(const glm::mat4& T_cam_obj, const TurnAxis& a, double angle_deg);

struct TurnScore {
  double angle_deg = 0;
  gpu::TileScore score;  // the filter's counts and weight of the turned pose
};

// Scores `T_cam_obj` turned by each angle in `angles_deg` about `a` with the filter's weight
// (the query's first box), in batches of the filter's particle count. Loads `obs` and `q`
// into the filter (its current generation is replaced).
std::vector<TurnScore> scan_turns(ParticleFilter& filter, const Observation& obs, const ObjectQuery& q,
                                  const glm::mat4& T_cam_obj, const TurnAxis& a, std::span<const double> angles_deg);

}  // namespace sand
