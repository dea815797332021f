#pragma once
// The pose error metrics ADD and ADD-S (Hinterstoisser et al., ACCV 2012), in metres.
#include <functional>
#include <span>
#include <vector>

#include <glm/glm.hpp>

#include "sand/core/frame.hpp"
#include "sand/io/results.hpp"

namespace sand {

// ADD: mean over the points of |T_est p - T_gt p| (metres). ADD-S: mean over the points p of
// the distance from T_gt p to the nearest T_est q (brute force; ADD-S <= ADD always). Both throw
// sand::Error for no points.
double add_error(std::span<const glm::vec3> points, const glm::mat4& T_est, const glm::mat4& T_gt);
double adds_error(std::span<const glm::vec3> points, const glm::mat4& T_est, const glm::mat4& T_gt);

// Sets r's error_m, metric and adds_m against the ground truth `gt` of its frame: ADD (ADD-S where
// `symmetric`) and ADD-S of r.estimate's pose against each instance of its object, each the
// smallest over the instances (sand estimate's error_mm). Clears them where gt holds no
// instance; `points` (the model points, e.g. model_points) is called only where it does.
void score_against_gt(ObjectResult& r, std::span<const GtPose> gt, bool symmetric,
                      const std::function<const std::vector<glm::vec3>&()>& points);

}  // namespace sand
