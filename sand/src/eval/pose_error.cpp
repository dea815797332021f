#include "sand/eval/pose_error.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "sand/engine/error.hpp"

namespace sand {

double add_error(std::span<const glm::vec3> points, const glm::mat4& T_est, const glm::mat4& T_gt) {
  if (points.empty()) throw Error("ADD: the model has no points");
  double sum = 0;
  for (const glm::vec3& p : points) {
    const glm::dvec3 a(T_est * glm::vec4(p, 1.0f)), b(T_gt * glm::vec4(p, 1.0f));
    sum += std::sqrt(glm::dot(a - b, a - b));
  }
  return sum / static_cast<double>(points.size());
}

double adds_error(std::span<const glm::vec3> points, const glm::mat4& T_est, const glm::mat4& T_gt) {
  if (points.empty()) throw Error("ADD-S: the model has no points");
  // In double, as add_error, so that the corresponding point's term is bit-identical to ADD's and
  // ADD-S <= ADD holds exactly.
  std::vector<glm::dvec3> est;
  est.reserve(points.size());
  for (const glm::vec3& p : points) est.emplace_back(T_est * glm::vec4(p, 1.0f));
  double sum = 0;
  for (const glm::vec3& p : points) {
    const glm::dvec3 g(T_gt * glm::vec4(p, 1.0f));
    double best = std::numeric_limits<double>::infinity();
    for (const glm::dvec3& q : est) best = std::min(best, glm::dot(q - g, q - g));
    sum += std::sqrt(best);
  }
  return sum / static_cast<double>(points.size());
}

void score_against_gt(ObjectResult& r, std::span<const GtPose> gt, bool symmetric,
                      const std::function<const std::vector<glm::vec3>&()>& points) {
  r.error_m.reset();
  r.adds_m.reset();
  r.metric.clear();
  for (const GtPose& g : gt) {
    if (g.obj_id != r.estimate.obj_id) continue;
    const std::vector<glm::vec3>& pts = points();
    const double s = adds_error(pts, r.estimate.T_cam_obj, g.T_cam_obj);
    const double e = symmetric ? s : add_error(pts, r.estimate.T_cam_obj, g.T_cam_obj);
    if (!r.error_m || e < *r.error_m) r.error_m = e;
    if (!r.adds_m || s < *r.adds_m) r.adds_m = s;
    r.metric = symmetric ? "ADD-S" : "ADD";
  }
}

}  // namespace sand
