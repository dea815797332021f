#pragma once
// Near-symmetries of a model: rigid motions that map its surface almost onto itself while moving
// its points far (what ADD counts), found once per model from the mesh alone.
//
// Used by `sand scan-turns` (sand/stage2/pose_scan.hpp: the turns a frame cannot decide) and by the
// generator (sand/synth/rendered_symmetry: the candidates for symmetries_discrete). A mug has
// them about its body axis by any angle, boxes and cans by half turns.
//
// Search: the motion M(p) = R (p - c) + c + t about the surface centroid c, for R over axes u
// (`directions` over a half sphere, a Fibonacci lattice) and angles k * step_deg (k != 0, over
// -180..180 degrees), and t the translation that best aligns the turned surface with the original
// (`icp_rounds` of t += mean(nearest surface point - turned point) over the query points within the
// truncation). Each motion's surface distance is the mean over `queries` area-weighted surface
// samples of the truncated distance from the moved sample to the nearest of `samples` surface
// samples, read from a grid (`cell` m, trilinear); its excess is that minus the identity's (the
// grid's own error). A motion is a near-symmetry when its excess is under `max_excess` and its
// mean point displacement (ADD between M and the identity) is over `min_add`. They are kept by
// increasing excess, each one more than step_deg from every one kept (rotation angle of R_a^T
// R_b), `max_count` at most. Deterministic: the samples come from a fixed seed. The axes tried are
// the model frame's x, y and z and the surface's principal axes (where models put their symmetry
// axes: on a lattice alone the mug's body axis is missed by 4.6 degrees, which moves its side out
// of the bound), then the lattice.
//
// What it finds on the shipped and generated models, and its cost: docs/benchmarks.md
// ("Near-symmetries of the models").

#include <cstdint>
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/mesh.hpp"

namespace sand {

struct NearSymmetryParams {
  int directions = 150;        // rotation axes over a half sphere
  double step_deg = 10;        // angle step (degrees) and the least angle between two kept
  unsigned samples = 20000;    // surface samples the distance grid is made of
  unsigned queries = 500;      // surface samples moved and measured per motion
  double cell = 0.002;         // metres: distance grid spacing
  double truncation = 0.01;    // metres: distances are capped here
  int icp_rounds = 3;          // translation alignments per motion
  double max_excess = 0.0015;  // metres: surface distance over the identity's
  double min_add = 0.02;       // metres: mean displacement (the benchmark's 2 cm)
  unsigned max_count = 48;
};

struct NearSymmetry {
  glm::mat4 M{1.0f};        // model frame -> model frame: T_cam_obj * M is the confusable pose
  glm::vec3 axis{0.0f};     // rotation axis (unit, model frame) and angle of R
  double angle_deg = 0;
  double excess_m = 0;      // surface distance over the identity's
  double add_m = 0;         // mean displacement of the model's samples
};

// Throws sand::Error for a mesh without area.
std::vector<NearSymmetry> near_symmetries(const Mesh& mesh, const NearSymmetryParams& params = {});

// Angle (degrees) of the rotation between the rotation parts of two transforms.
double rotation_angle_deg(const glm::mat4& a, const glm::mat4& b);

// n points on the mesh's surface, area-weighted (metres, model frame), from a fixed 64-bit LCG
// seeded by `seed`: the same points on every platform. Throws sand::Error for a mesh of zero area.
std::vector<glm::dvec3> surface_samples(const Mesh& mesh, unsigned n, uint64_t seed);

}  // namespace sand
