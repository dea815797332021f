#pragma once
// Stage 2: the SAND particle filter (paper section IV-B, SPEC section 3) on the GPU.
//
// Every particle of every object is rendered in one instanced pass into one tiled atlas; compute
// shaders count per-tile inliers, compute weights, reduce per object, resample (systematic, on
// fixed-point weights) and perturb. Poses, boxes, weights and RNG state stay on the GPU; per
// iteration the host reads back only the per-object reductions.
//
// Units: metres, pixels, radians inside; parameters given in degrees say so.
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include <glm/glm.hpp>

#include "sand/core/box.hpp"
#include "sand/core/estimate.hpp"
#include "sand/engine/camera.hpp"
#include "sand/engine/context.hpp"
#include "sand/engine/cpu_raster.hpp"
#include "sand/engine/mesh.hpp"
#include "sand/stage2/support.hpp"

#include <filter_interface.h>

namespace sand {

// Annealed perturbation: sigma(k) = max(sigma_min, sigma_0 * decay^k) at iteration k.
struct NoiseSchedule {
  double sigma_t0 = 0.02;        // metres, translation std-dev per axis at iteration 0
  double sigma_t_min = 0.002;    // metres
  double sigma_r0_deg = 20.0;    // degrees, rotation std-dev per axis at iteration 0
  double sigma_r_min_deg = 1.5;  // degrees
  double decay = 0.97;           // per iteration
  double sigma_t(uint32_t k) const;
  double sigma_r(uint32_t k) const;  // radians
};

// Which weight scores a hypothesis: the paper's eq. 9 (SPEC 3a: depth inliers only) or the sand
// weight (SPEC 3b: occlusion, free-space violations and colour as well; gpu::sand_weight in
// filter_interface.h has its formula).
enum class WeightKind { paper, sand };
const char* to_string(WeightKind w);  // "paper" or "sand", as --weight and the JSON files spell it

struct FilterParams {
  uint32_t particles = 625;         // per object (paper: 625)
  WeightKind weight = WeightKind::paper;
  // The sand weight's coefficients (WeightKind::sand; see gpu::sand_weight):
  //   visible = n_in + violation_weight n_viol + occlusion_weight (n_occ + unseen samples)
  //   W = alpha n_in_box / max(n_b, n_in + n_viol) + beta n_in / visible
  //       + colour_weight colour / visible + gamma c   (at most alpha + beta + colour_weight + gamma)
  double violation_weight = 2.0;    // lambda: a free-space violation counts against as much as 2 inliers for
  double occlusion_weight = 0.25;   // rho: a sample not seen (occluded, no depth, off the image) counts a quarter
  double colour_weight = 1.0;       // kappa: inliers whose colour agrees (uncompared ones count half)
  double colour_angle_deg = 20.0;   // degrees: largest angle between observed and model RGB that agrees
  uint32_t max_iterations = 200;    // paper: 200
  uint32_t min_iterations = 5;      // convergence is not tested before this many iterations
  double alpha = 1.0;               // weight of N_in_box / N_b (how much of the box is explained)
  double beta = 1.0;                // weight of N_in / N_r (how much of the hypothesis is confirmed)
  // Weight of the box confidence c (the paper gives no value). With boxes of equal confidence
  // (ground truth) gamma c only adds a constant to every W, which weakens the selection of
  // W^sharpness; with a detector's graded confidences it must count as much as a fit term (see
  // k_graded_gamma). Measurements: docs/benchmarks.md.
  double gamma = 0.1;
  double epsilon = 0.01;            // metres: inlier distance (sensor resolution)
  // Resampling draws children in proportion to W^sharpness. 1 is the paper's rule read
  // literally; with the paper's W in [0, alpha + beta + gamma] its selection pressure is too weak
  // for 625 particles to concentrate in 200 iterations (docs/benchmarks.md). Integer, 1..16, so the GPU
  // and the CPU reference agree bit for bit.
  uint32_t sharpness = 8;
  // Tempering: the sharpness used for the generation scored in a submission of iteration k is
  // sharpness_at(k), rising linearly from sharpness_start to sharpness over sharpness_ramp
  // iterations (0 = no ramp: always `sharpness`). A low start keeps several depth and rotation
  // modes alive while the perturbation refines them, so that an early, roughly fitting mode
  // (e.g. a pose fitted to an occluder inside the box) does not take every particle.
  uint32_t sharpness_start = 1;
  uint32_t sharpness_ramp = 40;
  uint32_t sharpness_at(uint32_t k) const;
  double tau = 1.5;                 // convergence: mean weight of an object's particles above tau
  double presence_threshold = 0.6;  // best weight below this: the object is reported absent (see k_graded_presence)
  uint32_t tile_size = 64;          // T: tile side in samples
  size_t lod_triangles = 1000;      // triangle budget of the rendered level of detail
  float z_near = 0.05f, z_far = 20.0f;  // metres
  // Initial translation: a quantile of the box's valid depth, drawn per particle uniformly in
  // [min, max]. Default: the 0.25 quantile for all (a box holds more background behind the
  // object than object). A spread (e.g. 0.1-0.6) rescues objects behind an occluder that fills
  // the low quantiles, but in our synthetic test lets early resampling lock onto far poses.
  double init_depth_quantile_min = 0.25;
  double init_depth_quantile_max = 0.25;
  double init_depth_offset = 0.5;   // ... plus this x model radius (the visible surface is in front)
  NoiseSchedule noise;
  uint64_t seed = 1;
  // The search (SPEC 3b). Proposals: before the filter runs, each object's `proposals` candidates
  // (so3_grid rotations, split evenly over its proposal_boxes most confident boxes and
  // proposal_depths depths in each) are scored at the boxes' places (proposal_candidates), and its
  // population starts from the best `particles` of them instead of uniformly random rotations.
  // 0 = the paper's initialisation. The depths: proposal_depths quantiles of the box's valid
  // depth spread evenly over [init_depth_quantile_min, init_depth_quantile_max] (one: their
  // midpoint), so that an object behind an occluder inside its box gets candidates at its depth.
  uint32_t proposals = 0;
  uint32_t proposal_boxes = 8;
  uint32_t proposal_depths = 1;
  // Stopping: an object whose best weight has not risen by more than stall_tolerance over the
  // last stall_iterations iterations is done (0 = never: the paper's fixed iteration count); one
  // whose best weight is still under give_up_fraction x presence_threshold after give_up_iterations
  // is given up (absent; 0 = never).
  uint32_t stall_iterations = 0;
  double stall_tolerance = 0.01;
  uint32_t give_up_iterations = 0;
  double give_up_fraction = 0.7;
  // Explaining away: an object that stops with its best weight at or above the presence threshold
  // claims the pixels its estimate explains (ParticleFilter::claim); the objects still searching
  // then count those pixels as occluded, not as inliers, and restart from their best proposals re-scored (their
  // best so far may have used them). When all have stopped, the claims are made again by weight, not
  // by the order of stopping: every query that is present then is scored at its modes' best poses
  // with no object's claims, the queries claim in decreasing order of that weight, and all are scored
  // once more on those claims, which decide their presence. A wrong model that stopped first on a
  // found object's surface loses those pixels to the object that explains them better.
  bool explain_away = false;
  // ... but only when its best weight is also at least claim_threshold: a weak fit (a wrong model on
  // another object's surface) that stops first must not take that object's pixels from it.
  double claim_threshold = 0.0;
  // The support explains its pixels: at load() the frame's largest plane (find_support_plane with
  // the filter's epsilon as its distance) claims its pixels for the scene (k_support_claim), so that
  // every object counts samples there as occluded, not as inliers. A model sunk into the table,
  // one face in the table's plane and the rest hidden under it, is then confirmed nowhere. Nothing
  // stands under the support either: with proposals > 0, candidates whose bounding sphere lies
  // wholly on the plane's far side (below_support: the floor or a table leg seen past the table's
  // edge) are not scored, and a query left without candidates is absent.
  bool explain_support = false;
  // Modes: a query's particles run as `modes` populations of particles / modes each (rounded
  // down). The proposals' seeds are picked greedily by weight, each at least mode_separation_deg
  // of rotation from the seeds before it; every candidate joins its nearest seed, and each
  // population starts from its seed's best members. Each population stops on its own (stall,
  // give-up); one whose best weight is more than mode_margin under its query's best after
  // mode_prune_iterations is stopped. The query's estimate is its best population's, and it
  // claims pixels (explain_away) when all its populations have stopped. 1 = one population
  // (with proposals > 0 the best `particles` candidates, whatever their rotations).
  uint32_t modes = 1;
  double mode_separation_deg = 30.0;
  double mode_margin = 0.1;
  uint32_t mode_prune_iterations = 10;
  // Turned modes: when all of a query's populations have stopped with a best weight of at least
  // presence_threshold, its other modes - 1 populations start again from the best pose turned by
  // the model's near-symmetries (near_symmetries of the LOD, at most symmetry_turns of them, dealt
  // round-robin over those populations, each population's particles cycling its turns), while the
  // best population keeps its pose. They run and stop as modes do (stall, mode_margin), and the
  // query's estimate is again its best population: a pose whose half turn explains the depth about
  // as well is searched in both, and the weight decides. 0 = off (the paper's search).
  // Turned populations start from a stopped pose's turns, so they stall after turn_stall_iterations
  // instead of stall_iterations (0 = never). A turned mode that wins claims the pixels its pose
  // explains beyond the query's first claim, without restarting the other queries' searches.
  uint32_t symmetry_turns = 0;
  uint32_t turn_stall_iterations = 0;
};

// The two searches. The paper's (FilterParams{}): 625 particles from uniformly random
// rotations, tempering over 40 iterations, stopping only at tau or the iteration limit. Ours
// (SPEC 3b): 256 particles started from the best of 4096 proposals over the 8 most confident
// boxes at two depths each (the 0.25 and 0.5 quantiles of the box's depth), in modes
// (FilterParams::modes: three populations from seeds at least 90 degrees apart in rotation; the
// FPFH seeds scored in every proposal box) with a first perturbation of
// 8 degrees and 1 cm, no tempering; a mode stops after 20 iterations without its best weight
// rising by 0.01 (tau 3 is out of reach) and is given up after 30 under 0.7 x the presence
// threshold; an object whose best weight reaches 2 explains away what it found
// (FilterParams::explain_away, claim_threshold), and the support plane's pixels are the scene's,
// with nothing proposed under it (FilterParams::explain_support); a found object's other
// populations then search its pose's near-symmetric turns (symmetry_turns 12, stalling after 10
// iterations), and a turn with a higher weight replaces the pose.
// set_search sets
// exactly these fields (the values and their measurements: filter_init.cpp, docs/benchmarks.md).
enum class SearchKind { paper, sand };
void set_search(FilterParams& params, SearchKind kind);

// The presence threshold of the sand weight (sand_defaults), every box source: see docs/benchmarks.md.
inline constexpr double k_sand_presence = 1.6;

// What `sand estimate` runs unless told otherwise (SPEC 3b): the sand weight and search, and the
// parameters chosen for them on the validation scenes (docs/benchmarks.md). FilterParams{} is
// the paper's method (SPEC 3a): its weight, 625 particles, uniform initialisation, 200 iterations.
FilterParams sand_defaults();  // presence_threshold = k_sand_presence

// The indices of the k most confident boxes (ties: the earlier box), in list order; every index
// when k is 0 or at least the number of boxes (the proposals' boxes, FilterParams::proposal_boxes).
std::vector<uint32_t> top_boxes(std::span<const Box> boxes, uint32_t k);

// gamma and tau for boxes of graded confidence (a detector's; `sand estimate --boxes detector`
// uses them with --weight paper unless told otherwise); chosen on the validation scenes
// (docs/benchmarks.md).
inline constexpr double k_graded_gamma = 1.0;
inline constexpr double k_graded_tau = 2.3;
// The presence threshold for graded boxes: at gamma 1 a poor fit in a box of c near 1 already
// weighs about 1.5-2, so 0.6 never fires (docs/benchmarks.md).
inline constexpr double k_graded_presence = 2.0;

// The claim (ParticleFilter::claims) of a pixel that the support plane explains
// (FilterParams::explain_support): no object's, so it is foreign to every particle.
inline constexpr uint32_t k_support_claim = 0xFFFFFFFFu;

// A pose another method proposes for an object (e.g. a global registration of the model to one
// box's points, sand::Baseline::fit_each): with FilterParams::proposals > 0 it is scored beside
// the grid's candidates and competes with them for the starting particles on its weight alone,
// once in its own box and once in each of the proposal boxes (top_boxes of proposal_boxes): a
// particle keeps its box, and the box a pose was registered in is not always the one it explains
// best.
struct SeedPose {
  uint32_t box = 0;           // index into the query's boxes (where it was found; scored there too)
  glm::mat4 T_cam_obj{1.0f};  // model to camera, metres
};

// What to look for: one object with its model and its boxes.
struct ObjectQuery {
  int obj_id = 0;             // the dataset's id, carried through to results
  uint32_t mesh = 0;          // index into the meshes given to the filter
  std::vector<Box> boxes;     // at least one; confidences need not sum to 1
  std::vector<SeedPose> seeds{};  // extra proposal candidates (used only with proposals > 0)
};

struct Progress {
  uint32_t iteration = 0, max_iterations = 0, active_objects = 0;
  double best_mean_weight = 0;
};
using ProgressFn = std::function<void(const Progress&)>;

// Per-stage GPU time of the last iteration (timestamps), milliseconds.
struct StageTimings {
  double resample_ms = 0, instances_ms = 0, render_ms = 0, score_ms = 0, reduce_ms = 0, wall_ms = 0;
};

// The observed frame: depth in metres (0 = invalid) with its intrinsics, and optionally its
// colour as observed_colour() prepares it (one vec4 per pixel; null or empty: colour is not compared).
struct Observation {
  const DepthImage* depth = nullptr;
  Intrinsics K;
  const std::vector<glm::vec4>* colour = nullptr;
};

// FilterPush.sand of the parameters: violation_weight, occlusion_weight, colour_weight and the
// cosine of colour_angle_deg, as floats.
glm::vec4 sand_push(const FilterParams& params);

// The turns FilterParams::symmetry_turns tries for a LOD: the rigid motions M (model frame) of its
// near_symmetries (sand/symmetry/near_symmetry.hpp, at most `count`), so that T M is the pose
// confusable with T. Empty for count 0.
std::vector<glm::mat4> symmetry_turns(const Mesh& lod, uint32_t count);

// A model's symmetry_turns, found the first time a search asks for them (0.3-0.8 s a model) and
// kept for later asks with the same count (the reference stays valid until an ask with another
// count). Thread-safe.
class TurnCache {
 public:
  const std::vector<glm::mat4>& get(const Mesh& lod, uint32_t count);

 private:
  std::mutex mutex_;
  bool found_ = false;
  uint32_t count_ = 0;
  std::vector<glm::mat4> turns_;
};

// A model as the filter renders it: the mesh's level of detail (simplify_mesh with a budget of
// lod_triangles) and that LOD's per-triangle albedo (triangle_albedo). Throws sand::Error for a
// mesh without triangles. sand::Estimator keeps these per model file for the frames of a run.
struct FilterModel {
  Mesh lod;
  std::vector<glm::vec4> albedo;
  // Shared by copies of the model (sand::Estimator keeps a run's models), so a run finds each
  // model's turns once, and only for models whose search reaches its turned modes.
  std::shared_ptr<TurnCache> turns = std::make_shared<TurnCache>();
};
FilterModel make_filter_model(const Mesh& mesh, size_t lod_triangles);

class ParticleFilter {
 public:
  // `meshes`: the models to render (the filter makes their FilterModel with params.lod_triangles).
  // Throws sand::Error for empty meshes or impossible parameters (zero particles, tile too big).
  ParticleFilter(const Context& ctx, std::span<const Mesh> meshes, const FilterParams& params);
  // The same from models made already (make_filter_model with params.lod_triangles).
  ParticleFilter(const Context& ctx, std::span<const FilterModel> models, const FilterParams& params);
  ~ParticleFilter();
  ParticleFilter(const ParticleFilter&) = delete;
  ParticleFilter& operator=(const ParticleFilter&) = delete;

  // The whole filter: initialise from the boxes, iterate to convergence or the limit, estimate.
  // Objects whose boxes hold no valid depth come back absent with the reason, without running.
  // Throws sand::Error for a depth image of the wrong size, an unknown mesh, or no boxes.
  std::vector<ObjectEstimate> estimate(const Observation& obs, std::span<const ObjectQuery> objects,
                                       const ProgressFn& progress = {});

  // Step-wise access for tests and benchmarks. load() uploads the depth, the boxes and the
  // initial particles; score() builds windows and instances, renders, scores and reduces the
  // current generation of the active objects; resample() draws the next generation from the
  // scores (systematic resampling) and perturbs it with the noise of `iteration`.
  void load(const Observation& obs, std::span<const ObjectQuery> objects);
  void set_particles(std::span<const gpu::Particle> particles);  // replaces the current generation
  void set_active(uint32_t object, bool active);
  void score();
  void resample(uint32_t iteration);
  // resample(iteration) then score() in one submission, as estimate() iterates.
  void step(uint32_t iteration);
  std::vector<gpu::Particle> particles() const;
  std::vector<gpu::TileScore> scores() const;
  std::vector<glm::vec4> windows() const;       // per particle: u0, v0, w, h (pixels)
  std::vector<gpu::ObjectReduction> reductions() const;
  std::vector<uint32_t> ancestors() const;      // per child of the last resample(): its parent
  // The rendered tiles of the last score(), for tests and tools: depth (metres) and triangle ids
  // per sample. Written only after keep_tiles(true) (off by default: nothing else reads them, and
  // writing them costs 5-9 % of an iteration on lavapipe); without it both throw std::logic_error.
  void keep_tiles(bool keep);
  std::span<const float> tile(uint32_t particle) const;
  std::span<const uint32_t> tile_ids(uint32_t particle) const;
  // Explaining away: per pixel of the loaded frame, 0, 1 + the object whose estimate explains
  // it, or k_support_claim (the support plane's, FilterParams::explain_support). claim(o, T)
  // gives object o every unclaimed pixel where its LOD at pose T is within epsilon of the
  // observed depth (returns how many); other objects' samples there count as occluded. Objects
  // are grouped in runs of params.modes (estimate()'s layout: one query's populations), and a
  // claim is not foreign to the objects of its own group.
  const std::vector<uint32_t>& claims() const;
  const SupportPlane& support() const;  // the loaded frame's (found = false without explain_support)
  uint32_t claim(uint32_t object, const glm::mat4& T_cam_obj);
  // Gives back every object's claim (the support plane's stay): the frame as load() left it.
  void unclaim();
  const std::vector<glm::vec4>& albedo(uint32_t mesh) const;   // the LOD's per-triangle albedo (triangle_albedo)
  const std::vector<gpu::BoxData>& boxes() const;
  const std::vector<gpu::ObjectData>& objects() const;
  const StageTimings& last_timings() const;
  const FilterParams& params() const;
  const Mesh& lod(uint32_t mesh) const;
  uint32_t atlas_columns() const;  // tile k sits at atlas cell (k % columns, k / columns)

  struct Impl;

 private:
  // The proposal search (FilterParams::proposals) on the loaded frame, whose objects are the
  // queries' slots (FilterParams::modes per query): replaces the generation of each query with an
  // active slot by its best candidates, split into modes (split_modes). from_pool: re-scores only
  // the best eighth of the query's first proposals and its current generations (after a claim
  // changed what the frame shows).
  void propose(const Observation& obs, std::span<const ObjectQuery> queries, std::span<const uint32_t> first_box,
               bool from_pool = false);
  std::unique_ptr<Impl> impl_;
};

// Initial particles (host side, deterministic from params.seed via Philox): per object,
// params.particles particles; particle i takes box j with probability c_j / sum(c) (systematic
// sampling over the confidences), translation = the box centre back-projected at a quantile of
// the valid depth inside the box, drawn per particle in [init_depth_quantile_min, _max], plus
// init_depth_offset x the model radius, rotation uniform on SO(3).
// Boxes with no valid depth get no particles. Every object gets params.particles slots, objects
// contiguous in query order; an object none of whose boxes has valid depth is frozen from the
// start (ObjectData range.z = 0) with its reason. Also returns the flattened boxes and objects.
struct InitialState {
  std::vector<gpu::Particle> particles;
  std::vector<gpu::BoxData> boxes;
  std::vector<gpu::ObjectData> objects;
  std::vector<std::string> absent_reason;  // per object, empty when it has particles
};
InitialState initialize_particles(const Observation& obs, std::span<const ObjectQuery> objects,
                                  std::span<const Mesh> lods, const FilterParams& params);

// n rotations (unit quaternions x, y, z, w) spread uniformly over SO(3): a super-Fibonacci
// spiral (Alexa 2022), deterministic.
std::vector<glm::vec4> so3_grid(uint32_t n);

// The proposal search's candidates for one object (FilterParams::proposals): at each of its
// params.proposal_boxes most confident boxes with valid depth (top_boxes), every rotation of
// `rotations` at each of params.proposal_depths depths (FilterParams::proposals: the box centre
// back-projected at a depth quantile plus init_depth_offset x radius), box by box, depth by depth.
// Boxes are global indices from first_box (the object's first box in the flattened list); meta.z is 0.
std::vector<gpu::Particle> proposal_candidates(const Observation& obs, const ObjectQuery& q, const Mesh& lod, uint32_t object,
                                               uint32_t first_box, std::span<const glm::vec4> rotations,
                                               const FilterParams& params);

// The modes of one query's scored candidates (FilterParams::modes): `order` lists candidates best
// first. Seeds are taken greedily in that order, each at least separation_rad of rotation from
// every seed before it, at most `modes`; then each candidate in order joins its nearest seed (by
// rotation; ties: the earlier seed) until every seed has per_mode members. Returns the members
// (candidate indices, best first) per mode; a mode without a seed is empty. With one mode: the
// first per_mode of `order`.
std::vector<std::vector<uint32_t>> split_modes(std::span<const gpu::Particle> candidates, std::span<const uint32_t> order,
                                               uint32_t modes, uint32_t per_mode, double separation_rad);
// The angle (radians, 0..pi) of the rotation between two unit quaternions; q and -q are the same.
double rotation_angle(const glm::vec4& a, const glm::vec4& b);

// Pose conversions used by both sides.
glm::mat4 particle_pose(const gpu::Particle& p);
gpu::Particle make_particle(const glm::mat4& T_cam_obj, uint32_t box, uint32_t object);

}  // namespace sand
