#pragma once
// Near-symmetries of a model: rigid motions that map its surface almost onto itself while moving
// its points far (what ADD counts), found once per model from the mesh alone.
//
// Why: the filter's weight counts depth inliers within epsilon (about 1 cm), so a pose turned by
// such a motion renders almost the same depth and the particles keep whichever of them they found.
// The half turns about the principal axes (sand/flips.hpp) catch boxes, cans and bottles; they
// miss the turns of a body of revolution with a handle about its axis, by any angle (the mug:
// on the 30-scene benchmark, 7 of its 12 estimates with a wrong handle were turned by 44-138
// degrees about the body axis, at an ADD-S of 3 mm), and the half turns whose pivot is not the
// surface centroid.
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
// On the 14 models of the default set (2 cores, lavapipe; 0.3-0.8 s per model, found once per
// model file per run): the mug 29 (its turns about the body axis by 40-180 degrees either way),
// the foam brick 17, the gelatin box and the potted-meat can 6 each, the mustard bottle 3 (its
// half turn about its long axis is exact to 0.09 mm: the untextured model cannot be told from
// it), the glue 3, the LM-O can 2, the banana and the egg box 1, the ape, cat, driller, duck and
// hole puncher none.
//
// Measured as turns of the flip disambiguation (sand/flips.hpp; `sand verify` over the stored
// estimates of the 30-scene benchmark's default run, `sand make-scenes --seed 1 --scenes 30`,
// whose filter is unchanged): 94 -> 97 of 166 instances under 2 cm (AUC 0.610 -> 0.620), all
// three gains mugs (1 -> 4 of 12), no estimate under 2 cm lost; scenes 0-9 35 -> 37 of 59,
// scenes 10-29 59 -> 60 of 107. On the 8 validation scenes (`--seed 3`, run with --flip-turns
// false, then verified) 18 -> 19 of 40 (a potted-meat can). Tried and not kept, on the validation
// scenes first: choosing the turns by depth alone with a 3% gain (the handle's share; 18 of 40,
// and on the benchmark it lost a potted-meat can to a wrong turn), and a 5-degree step (19 of 40;
// on the benchmark 98 of 166). Where the image's texture correlation is noise (the bundled real
// frames: 0.01-0.07 at every turn, the true pose too) the texture factor can prefer a wrong turn:
// the real mug on frame 1 goes from ADD 75 to 65 mm, not to its true pose.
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

}  // namespace sand
