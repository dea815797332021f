#include "sand/stage2/pose_scan.hpp"

#include <cmath>

#include <glm/gtc/matrix_transform.hpp>

#include "sand/engine/error.hpp"

namespace sand {

TurnAxis motion_axis(const glm::mat4& M) {
  const glm::dmat3 R = glm::dmat3(glm::mat3(M));
  const glm::dvec3 t(M[3]);
  // Axis from the skew part: R - R^T = 2 sin(theta) [a]x.
  const glm::dvec3 w(R[1][2] - R[2][1], R[2][0] - R[0][2], R[0][1] - R[1][0]);
  const double s = glm::length(w);
  const double c = 0.5 * (R[0][0] + R[1][1] + R[2][2] - 1.0);
  glm::dvec3 axis;
  if (s > 1e-6) {
    axis = w / s;
  } else if (c < 0) {  // a half turn: R = 2 a a^T - I, the axis is R + I's largest column
    const glm::dmat3 P = R + glm::dmat3(1.0);
    int k = 0;
    for (int i = 1; i < 3; ++i)
      if (glm::length(P[i]) > glm::length(P[k])) k = i;
    axis = glm::normalize(P[k]);
  } else {
    throw Error("motion_axis: the motion does not rotate");
  }
  // The axis point p with (I - R) p = t, perpendicular to the axis: (I - R + a a^T) is invertible.
  const glm::dmat3 A = glm::dmat3(1.0) - R + glm::outerProduct(axis, axis);
  const glm::dvec3 p = glm::inverse(A) * (t - glm::dot(t, axis) * axis);
  return {glm::vec3(axis), glm::vec3(p)};
}

glm::mat4 turned(const glm::mat4& T_cam_obj, const TurnAxis& a, double angle_deg) {
  const glm::mat4 turn = glm::translate(glm::mat4(1.0f), a.point) *
                         glm::rotate(glm::mat4(1.0f), static_cast<float>(angle_deg * M_PI / 180.0), a.axis) *
                         glm::translate(glm::mat4(1.0f), -a.point);
  return T_cam_obj * turn;
}

std::vector<TurnScore> scan_turns(ParticleFilter& filter, const Observation& obs, const ObjectQuery& q,
                                  const glm::mat4& T_cam_obj, const TurnAxis& a, std::span<const double> angles_deg) {
  filter.load(obs, std::span(&q, 1));
  const uint32_t n = filter.params().particles;
  std::vector<gpu::Particle> start = filter.particles();
  if (filter.objects().empty() || !filter.objects()[0].range.z)
    throw Error("scan_turns: the object's box holds no valid depth");
  const uint32_t box = start.front().meta.x;
  std::vector<TurnScore> out;
  for (size_t lo = 0; lo < angles_deg.size(); lo += n) {
    std::vector<gpu::Particle> ps = start;
    for (uint32_t i = 0; i < n; ++i) {
      const size_t k = std::min(lo + i, angles_deg.size() - 1);
      ps[i] = make_particle(turned(T_cam_obj, a, angles_deg[k]), box, 0);
      ps[i].meta.z = i;
    }
    filter.set_particles(ps);
    filter.score();
    const std::vector<gpu::TileScore> sc = filter.scores();
    for (uint32_t i = 0; i < n && lo + i < angles_deg.size(); ++i) out.push_back({angles_deg[lo + i], sc[i]});
  }
  return out;
}

}  // namespace sand
