#pragma once
// Flip disambiguation after stage 2: is the estimate, or one of its 180-degree flips about the
// model's principal axes, the pose the frame shows?
//
// Why: the filter's weight counts depth inliers within epsilon (about 1 cm). Many objects are
// nearly symmetric under a half turn about a principal axis (boxes, cans, bottles, the mug's body
// without its handle): the flipped pose renders a depth within epsilon of the true one almost
// everywhere, so the filter cannot tell the two apart and keeps whichever mode its particles
// found. On the synthetic benchmark with ground-truth boxes, 13 of the 24 estimates with an error
// over 2 cm (scenes 0-9) were the true pose turned by 174-180 degrees about a model axis. The
// colours can tell them apart where the model has a texture or vertex colours; the depth can
// where the shape is not quite symmetric.
//
// Candidates: the estimate T and T * M_a for the half turns about the three principal axes a of
// the model's surface (area-weighted second moments) through its surface centroid c,
// M_a = translate(c) * rot_a(180 deg) * translate(-c), so that the flipped model occupies about
// the same space. Each candidate is measured with measure_pose (sand/evidence.hpp) and scored
//   score = inliers x support x colour agreement x (texture_floor + max(0, texture correlation)),
// with support = inliers / (inliers + violations), the colour agreement used only when it was
// measured for every candidate (else 1 for all), and the texture factor used when the texture
// correlation (PoseEvidence::texture_r: the albedo's ln-luminance pattern against the image's,
// shading removed by local means, best over shifts of +-texture_shift px) was measured for at
// least one candidate (a candidate without a pattern counts as 0; else 1 for all). The hue
// fraction alone barely separates a printed can from its half turn: the same colours are on every
// side, and at the filter's estimates (5-10 mm off) the right candidate's agreement can be lower
// than the estimate's; the pattern correlates by 0.6-0.9 at the true pose and by under 0.25 at its
// half turns (synthetic benchmark, ground-truth poses: the right candidate has the best
// correlation for 13 of 14 potted-meat cans, 11 of 11 bananas, 12 of 12 mugs, 12 of 13 drillers).
// The estimate is replaced by the best flip only if
// that flip's score exceeds the estimate's by more than min_gain (relative): the estimate is the
// filter's refined mode, a flip is not refined, and a tie must keep the filter's answer. (Refining
// each flip first by a few rounds of random perturbations on the same score was tried: on the
// benchmark below it changed no decision for the better and cost 10 times as much.)
//
// Measured (2 cores, lavapipe; scenes of `sand make-scenes --seed 1`): with ground-truth boxes on
// scenes 0-9, ADD(-S) < 2 cm rose from 0.593 to 0.610 (59 instances); with the previous detector
// (no scene crops) on all 30 scenes, with the presence verification after it, from 0.090 to 0.102
// (166 instances). The texture factor (window 9, shift 3, floor 0.1, min std 0.05; chosen on
// those benchmark results with `sand verify`, so partly selected on them): ground-truth boxes,
// scenes 0-9, filtered at gamma 1, 34 -> 37 of 59 instances under 2 cm (a fresh run at the
// gt-box defaults, gamma 0.1, gave 36 of 59 counting every estimate, as without the texture); the
// detector pipeline, 30 scenes, 73 -> 77 of 166 (a fresh run at the defaults: the same 77); the 8 validation scenes (`make-scenes --seed 3`) 13 -> 13 of 40 (two wrong potted-meat
// estimates turned into other wrong ones); the real frames' estimates unchanged. No estimate
// under 2 cm was turned away in any of these.
// It cannot help where the model has no texture and a box-like shape (the YCB gelatin box and
// mustard bottle here: the four candidates score within 1% of each other), nor where the model's
// colour is uniform (most LM-O vertex colours): there the frame does not tell the flips apart.
//
// Turns (FlipParams::turns): the candidates also include T * M for the model's near-symmetries M
// (sand/near_symmetry.hpp: motions that map its surface almost onto itself, e.g. the mug's turns
// about its body axis by any angle, which no half turn about a principal axis reaches, and the
// half turns of a can whose pivot is not its surface centroid), scored the same way and chosen
// under the same rule (the best of all candidates, if by more than min_gain). Measured: see
// near_symmetry.hpp.
#include <array>
#include <vector>

#include <glm/glm.hpp>

#include "sand/evidence.hpp"
#include "sand/filter.hpp"
#include "sand/near_symmetry.hpp"

namespace sand {

struct FlipParams {
  bool enabled = true;
  double min_gain = 0.1;          // a flip must score more than (1 + min_gain) x the estimate
  unsigned min_colour_pixels = 100;  // colour compared on fewer pixels: not measured
  bool texture = true;            // score also by the texture correlation (see above)
  double min_texture_std = 0.05;  // the albedo's pattern (local-mean-removed ln-luminance) must vary by this
  double texture_floor = 0.1;     // texture factor = texture_floor + max(0, correlation)
  // The measurements; the texture correlation's window (9 px) and shift (3 px) are its own
  // (texture false measures none).
  EvidenceParams evidence{.texture_window = 9, .texture_shift = 3};
  bool turns = true;              // also try the model's near-symmetries (see above)
  NearSymmetryParams symmetry;    // how they are found
};

// Surface centroid (metres, model frame) and principal axes (unit columns, by decreasing
// variance) of a mesh, from the area-weighted second moments of its triangles.
struct PrincipalAxes {
  glm::vec3 centroid{0.0f};
  glm::mat3 axes{1.0f};
  glm::vec3 variance{0.0f};  // along each axis, m^2
};
PrincipalAxes principal_axes(const Mesh& mesh);

// What the flips need of one model, found once and reused for all of its estimates: its
// principal axes (the half turns) and, where params.turns, its near-symmetries (the turns,
// near_symmetries(mesh, params.symmetry); else none).
struct ModelFlips {
  PrincipalAxes axes;
  std::vector<NearSymmetry> turns;
};
ModelFlips model_flips(const Mesh& mesh, const FlipParams& params);

// The estimate and its three flips: [0] = T, [1 + a] = T * M_a (see above).
std::array<glm::mat4, 4> flip_candidates(const PrincipalAxes& axes, const glm::mat4& T_cam_obj);

// Candidates: [0] the estimate, [1 + a] its half turn about principal axis a, [4 + k] the estimate
// turned by near-symmetry k (T * turns[k].M).
struct FlipDecision {
  int chosen = 0;                      // index into candidates (0: the estimate kept)
  std::vector<glm::mat4> candidates;
  std::vector<PoseEvidence> evidence;
  std::vector<double> score;
  std::vector<double> colour_agreement;     // per candidate, -1 = not measured
  std::vector<double> texture_correlation;  // per candidate, -2 = not measured
  bool colour_used = false;            // colour measured on every candidate
  bool texture_used = false;           // texture asked for and measured on at least one candidate
  size_t turns = 0;                    // candidates from near-symmetries (the last ones)
};

// `turns`: the model's near-symmetries (near_symmetries(mesh, params.symmetry)), tried when
// params.turns; empty: only the half turns.
FlipDecision disambiguate_flips(const ObservedFrame& frame, const Mesh& mesh, const PrincipalAxes& axes,
                                const glm::mat4& T_cam_obj, const FlipParams& params = {},
                                const std::vector<NearSymmetry>& turns = {});

// Applies the decision to the estimate: the chosen candidate's pose and, as its refined box, that
// pose's full-model footprint (c kept). Returns whether the estimate changed (chosen > 0).
bool apply_flip(const FlipDecision& d, ObjectEstimate& e);

}  // namespace sand
