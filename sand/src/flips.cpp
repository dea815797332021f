#include "sand/flips.hpp"

#include <algorithm>
#include <cmath>

#include <glm/gtc/matrix_transform.hpp>
#include <opencv2/core.hpp>

#include "sand/engine/error.hpp"

namespace sand {

PrincipalAxes principal_axes(const Mesh& mesh) {
  if (mesh.triangle_count() == 0) throw Error("principal_axes: mesh " + mesh.name + " has no triangles");
  // Uniform density on the surface: a triangle of area A with vertices v0, v1, v2 contributes
  // A (v0 + v1 + v2) / 3 to the first moment and A / 12 (sum v_i v_i^T + s s^T), s = sum v_i,
  // to the second.
  double area = 0;
  glm::dvec3 first(0.0);
  glm::dmat3 second(0.0);
  for (size_t t = 0; t < mesh.triangle_count(); ++t) {
    const glm::dvec3 v0 = mesh.positions[mesh.indices[3 * t]], v1 = mesh.positions[mesh.indices[3 * t + 1]],
                     v2 = mesh.positions[mesh.indices[3 * t + 2]];
    const double a = 0.5 * glm::length(glm::cross(v1 - v0, v2 - v0));
    const glm::dvec3 s = v0 + v1 + v2;
    area += a;
    first += a * s / 3.0;
    second += a / 12.0 * (glm::outerProduct(v0, v0) + glm::outerProduct(v1, v1) + glm::outerProduct(v2, v2) +
                          glm::outerProduct(s, s));
  }
  if (!(area > 0)) throw Error("principal_axes: mesh " + mesh.name + " has zero area");
  const glm::dvec3 c = first / area;
  const glm::dmat3 cov = second / area - glm::outerProduct(c, c);
  cv::Matx33d m;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) m(r, k) = cov[k][r];
  cv::Matx31d values;
  cv::Matx33d vectors;  // rows: eigenvectors, by decreasing eigenvalue
  cv::eigen(m, values, vectors);
  PrincipalAxes out;
  out.centroid = glm::vec3(c);
  for (int a = 0; a < 3; ++a) {
    out.axes[a] = glm::normalize(glm::vec3(vectors(a, 0), vectors(a, 1), vectors(a, 2)));
    out.variance[a] = static_cast<float>(std::max(0.0, values(a)));
  }
  return out;
}

ModelFlips model_flips(const Mesh& mesh, const FlipParams& params) {
  return {principal_axes(mesh), params.turns ? near_symmetries(mesh, params.symmetry) : std::vector<NearSymmetry>{}};
}

std::array<glm::mat4, 4> flip_candidates(const PrincipalAxes& axes, const glm::mat4& T_cam_obj) {
  std::array<glm::mat4, 4> out;
  out[0] = T_cam_obj;
  for (int a = 0; a < 3; ++a) {
    // A half turn about the unit axis u: R = 2 u u^T - I.
    const glm::vec3 u = axes.axes[a];
    glm::mat4 F(1.0f);
    const glm::mat3 R = 2.0f * glm::outerProduct(u, u) - glm::mat3(1.0f);
    for (int c = 0; c < 3; ++c) F[c] = glm::vec4(R[c], 0.0f);
    const glm::mat4 M = glm::translate(glm::mat4(1.0f), axes.centroid) * F * glm::translate(glm::mat4(1.0f), -axes.centroid);
    out[1 + a] = T_cam_obj * M;
  }
  return out;
}

FlipDecision disambiguate_flips(const ObservedFrame& frame, const Mesh& mesh, const PrincipalAxes& axes,
                                const glm::mat4& T_cam_obj, const FlipParams& params,
                                const std::vector<NearSymmetry>& turns) {
  FlipDecision d;
  const std::array<glm::mat4, 4> flipped = flip_candidates(axes, T_cam_obj);
  d.candidates.assign(flipped.begin(), flipped.end());
  if (params.turns)
    for (const NearSymmetry& s : turns) d.candidates.push_back(T_cam_obj * s.M);
  d.turns = d.candidates.size() - flipped.size();
  const size_t n = d.candidates.size();
  d.evidence.resize(n);
  d.score.assign(n, 0.0);
  d.colour_agreement.assign(n, -1.0);
  d.texture_correlation.assign(n, -2.0);
  EvidenceParams evidence = params.evidence;
  if (!params.texture) evidence.texture_window = 0;
  d.colour_used = true;
  for (size_t k = 0; k < n; ++k) {
    d.evidence[k] = measure_pose(frame, mesh, d.candidates[k], evidence);
    d.colour_agreement[k] = d.evidence[k].colour_agreement(params.min_colour_pixels);
    d.texture_correlation[k] = d.evidence[k].texture_correlation(params.min_colour_pixels, params.min_texture_std);
    d.colour_used = d.colour_used && d.colour_agreement[k] >= 0;
    d.texture_used = d.texture_used || d.texture_correlation[k] >= -1;
  }
  for (size_t k = 0; k < n; ++k) {
    const PoseEvidence& e = d.evidence[k];
    // A candidate whose compared pixels show no pattern (-2) counts as uncorrelated (0).
    const double r = std::max(0.0, d.texture_correlation[k]);
    d.score[k] = e.inliers * e.support() * (d.colour_used ? d.colour_agreement[k] : 1.0) *
                 (d.texture_used ? params.texture_floor + r : 1.0);
  }
  if (!params.enabled) return d;
  size_t best = 1;
  for (size_t k = 2; k < n; ++k)
    if (d.score[k] > d.score[best]) best = k;
  if (d.score[best] > (1.0 + params.min_gain) * d.score[0]) d.chosen = static_cast<int>(best);
  return d;
}

bool apply_flip(const FlipDecision& d, ObjectEstimate& e) {
  if (d.chosen <= 0) return false;
  e.T_cam_obj = d.candidates[static_cast<size_t>(d.chosen)];
  const glm::ivec4 b = d.evidence[static_cast<size_t>(d.chosen)].bbox;
  e.refined_box = Box{double(b.x), double(b.y), double(b.z), double(b.w), e.refined_box.c};
  return true;
}

}  // namespace sand
