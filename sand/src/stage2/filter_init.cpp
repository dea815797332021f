// Host side of the particle filter that is not Vulkan: noise schedule, pose conversions and the
// initial particles from the boxes (SPEC section 3, "Initialisation").
#include <algorithm>
#include <cmath>
#include <string>

#include <glm/gtc/quaternion.hpp>
#include <philox.h>

#include "sand/engine/error.hpp"
#include "sand/stage2/filter.hpp"

namespace sand {

double NoiseSchedule::sigma_t(uint32_t k) const {
  return std::max(sigma_t_min, sigma_t0 * std::pow(decay, static_cast<double>(k)));
}

double NoiseSchedule::sigma_r(uint32_t k) const {
  return std::max(sigma_r_min_deg, sigma_r0_deg * std::pow(decay, static_cast<double>(k))) * M_PI / 180.0;
}

uint32_t FilterParams::sharpness_at(uint32_t k) const {
  if (sharpness_ramp == 0 || k >= sharpness_ramp) return sharpness;
  const int64_t s0 = sharpness_start, s1 = sharpness;
  return static_cast<uint32_t>(s0 + (s1 - s0) * static_cast<int64_t>(k) / static_cast<int64_t>(sharpness_ramp));
}

glm::mat4 particle_pose(const gpu::Particle& p) {
  const glm::quat q(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z);
  glm::mat4 T = glm::mat4_cast(glm::normalize(q));
  T[3] = glm::vec4(glm::vec3(p.translation), 1.0f);
  return T;
}

gpu::Particle make_particle(const glm::mat4& T_cam_obj, uint32_t box, uint32_t object) {
  const glm::quat q = glm::normalize(glm::quat_cast(glm::mat3(T_cam_obj)));
  gpu::Particle p{};
  p.rotation = glm::vec4(q.x, q.y, q.z, q.w);
  p.translation = glm::vec4(glm::vec3(T_cam_obj[3]), 0.0f);
  p.meta = glm::uvec4(box, object, 0u, 0u);
  return p;
}

namespace {

constexpr uint32_t k_init_stream = 0xFFFFFFFFu;  // the "iteration" counter word of initial draws

glm::uvec2 rng_key(uint64_t seed) {
  return {static_cast<uint32_t>(seed & 0xFFFFFFFFu), static_cast<uint32_t>(seed >> 32)};
}

// The valid depths (metres) inside the box clipped to the image, sorted; empty if none.
std::vector<float> box_depths(const DepthImage& depth, const Box& b) {
  const int x0 = std::max(0, static_cast<int>(std::ceil(b.xmin))), y0 = std::max(0, static_cast<int>(std::ceil(b.ymin)));
  const int x1 = std::min(depth.width, static_cast<int>(std::ceil(b.xmax)));
  const int y1 = std::min(depth.height, static_cast<int>(std::ceil(b.ymax)));
  std::vector<float> valid;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x)
      if (const float d = depth.at(x, y); d > 0.0f && std::isfinite(d)) valid.push_back(d);
  std::sort(valid.begin(), valid.end());
  return valid;
}

double quantile_of(const std::vector<float>& sorted, double q) {
  const size_t k = std::min(sorted.size() - 1, static_cast<size_t>(q * static_cast<double>(sorted.size())));
  return sorted[k];
}

// Uniform rotation from three uniforms (Shoemake, Graphics Gems III), as (x, y, z, w).
glm::vec4 uniform_rotation(float u1, float u2, float u3) {
  const float a = std::sqrt(1.0f - u1), b = std::sqrt(u1);
  const float t2 = 2.0f * static_cast<float>(M_PI) * u2, t3 = 2.0f * static_cast<float>(M_PI) * u3;
  return {a * std::sin(t2), a * std::cos(t2), b * std::sin(t3), b * std::cos(t3)};
}

void check_box(const Box& b, int obj_id, size_t j) {
  const bool finite = std::isfinite(b.xmin) && std::isfinite(b.ymin) && std::isfinite(b.xmax) && std::isfinite(b.ymax) &&
                      std::isfinite(b.c);
  if (!finite || b.xmax <= b.xmin || b.ymax <= b.ymin || b.c < 0 || b.c > 1)
    throw Error("object " + std::to_string(obj_id) + ": box " + std::to_string(j) +
                " is not a box (need xmin < xmax, ymin < ymax, c in [0, 1], all finite)");
}

}  // namespace

InitialState initialize_particles(const Observation& obs, std::span<const ObjectQuery> objects,
                                  std::span<const Mesh> lods, const FilterParams& params) {
  InitialState s;
  const uint32_t N = params.particles;
  const glm::uvec2 key = rng_key(params.seed);
  const auto& K = obs.K.cam;
  for (uint32_t o = 0; o < objects.size(); ++o) {
    const ObjectQuery& q = objects[o];
    if (q.mesh >= lods.size()) throw Error("object " + std::to_string(q.obj_id) + " names mesh " + std::to_string(q.mesh) + ", which is not loaded");
    if (q.boxes.empty()) throw Error("object " + std::to_string(q.obj_id) + " has no boxes");
    const BoundingSphere sphere = bounding_sphere(lods[q.mesh]);
    // Boxes that can seed particles: valid depth inside, weight c.
    const uint32_t first_box = static_cast<uint32_t>(s.boxes.size());
    std::vector<std::vector<float>> depths(q.boxes.size());
    std::vector<double> depth(q.boxes.size()), weight(q.boxes.size());
    double total = 0;
    for (size_t j = 0; j < q.boxes.size(); ++j) {
      const Box& b = q.boxes[j];
      check_box(b, q.obj_id, j);
      depths[j] = box_depths(*obs.depth, b);
      depth[j] = depths[j].empty() ? 0.0 : 1.0;  // > 0: the box has valid depth
      weight[j] = depth[j] > 0 ? b.c : 0.0;
      total += weight[j];
      gpu::BoxData bd{};
      bd.rect = glm::vec4(static_cast<float>(b.xmin), static_cast<float>(b.ymin), static_cast<float>(b.xmax), static_cast<float>(b.ymax));
      bd.info = glm::vec4(static_cast<float>(b.c), static_cast<float>(o), 0.0f, 0.0f);
      s.boxes.push_back(bd);
    }
    bool usable = std::any_of(depth.begin(), depth.end(), [](double d) { return d > 0; });
    if (usable && total <= 0)  // boxes with depth but zero confidence: sample them uniformly
      for (size_t j = 0; j < q.boxes.size(); ++j) total += weight[j] = depth[j] > 0 ? 1.0 : 0.0;
    std::string reason;
    if (!usable) reason = "no valid depth inside any of its " + std::to_string(q.boxes.size()) + " box(es)";
    s.absent_reason.push_back(reason);

    gpu::ObjectData od{};
    od.sphere = glm::vec4(sphere.centre, sphere.radius);
    od.range = glm::uvec4(o * N, N, usable ? 1u : 0u, q.mesh);
    s.objects.push_back(od);

    // Systematic sampling of boxes over the confidences, then a pose per particle.
    const float u0 = gpu::philox_unit(gpu::philox4x32_10({o, k_init_stream, 0u, 5u}, key).x);
    size_t j = 0;
    double cum = usable ? weight[0] : 0;
    for (uint32_t i = 0; i < N; ++i) {
      const double t = (i + static_cast<double>(u0)) / N * total;
      while (usable && cum <= t && j + 1 < q.boxes.size()) cum += weight[++j];
      while (usable && weight[j] <= 0 && j + 1 < q.boxes.size()) cum += weight[++j];
      const Box& b = q.boxes[j];
      const glm::uvec4 r = gpu::philox4x32_10({o, k_init_stream, i, 6u}, key);
      gpu::Particle p{};
      p.rotation = uniform_rotation(gpu::philox_unit(r.x), gpu::philox_unit(r.y), gpu::philox_unit(r.z));
      // Depth: a quantile of the box's valid depth drawn per particle from [min, max]. A box holds
      // the object, the background behind it and occluders in front of it; no one quantile is
      // the object's in every scene, a spread of them puts some particles on it.
      const double qd = params.init_depth_quantile_min +
                        (params.init_depth_quantile_max - params.init_depth_quantile_min) * gpu::philox_unit(r.w);
      const double z = (usable ? quantile_of(depths[j], qd) : 1.0) + params.init_depth_offset * sphere.radius;
      const double uc = 0.5 * (b.xmin + b.xmax - 1.0), vc = 0.5 * (b.ymin + b.ymax - 1.0);
      const glm::vec3 centre(static_cast<float>((uc - K.cx) / K.fx * z), static_cast<float>((vc - K.cy) / K.fy * z),
                             static_cast<float>(z));
      const glm::mat3 R = glm::mat3(particle_pose(p));
      p.translation = glm::vec4(centre - R * sphere.centre, 0.0f);
      p.meta = glm::uvec4(first_box + static_cast<uint32_t>(j), o, o * N + i, 0u);
      s.particles.push_back(p);
    }
  }
  return s;
}

const char* to_string(WeightKind w) { return w == WeightKind::sand ? "sand" : "paper"; }

void set_search(FilterParams& p, SearchKind kind) {
  const bool sand = kind == SearchKind::sand;
  const FilterParams paper;
  p.particles = sand ? 256 : paper.particles;
  p.proposals = sand ? 4096 : 0;
  p.proposal_boxes = 8;
  // Two depths per box, its 0.25 and 0.5 quantiles: an occluder inside the box (the foam brick in
  // front of the real mug) fills the low quantiles (docs/benchmarks.md).
  p.proposal_depths = sand ? 2 : 1;
  p.init_depth_quantile_max = sand ? 0.5 : paper.init_depth_quantile_max;
  p.stall_iterations = sand ? 20 : 0;
  p.stall_tolerance = 0.01;
  p.give_up_iterations = sand ? 30 : 0;
  p.give_up_fraction = 0.7;
  p.explain_away = sand;
  // Only a confident fit explains away: with the support claimed, absent classes settle on real
  // objects at W 1.3-1.8, and one that stopped first took a present object's pixels. The table's
  // pixels are the scene's, not any object's (docs/benchmarks.md, "The support explains its pixels").
  p.claim_threshold = sand ? 2.0 : 0.0;
  p.explain_support = sand;
  // Three populations of 85 from seeds 90 degrees apart: a half turn of an elongated object (the
  // hole puncher, the banana end for end) or of a box-like one (the potted-meat can, about any of
  // its three axes) explains the depth about as well as the truth, and one population commits to
  // whichever proposal scored first. At 30 degrees both of two seeds often fell in the same half
  // turn's basin; a third population costs no renders (docs/benchmarks.md, "Seeds scored in
  // every box").
  p.modes = sand ? 3 : 1;
  p.mode_separation_deg = sand ? 90.0 : paper.mode_separation_deg;
  p.mode_margin = 0.1;
  p.mode_prune_iterations = 10;
  // A stopped query's other modes search its best pose's near-symmetric turns: the potted-meat
  // can, the LM-O can and the banana often stopped in a half turn whose truth scores higher, because
  // no proposal near the truth outscored the turn's (docs/benchmarks.md, "Turned modes").
  p.symmetry_turns = sand ? 12 : 0;
  // Turned populations start refined, so half the stall window settles them; with the winner's
  // claim restarting no other search, the demo frame 25.3 -> 19.5 s. (A margin a turn had to win
  // by, 0.02, measured level on 395 validation instances and was deleted: docs/benchmarks.md.)
  p.turn_stall_iterations = sand ? 10 : 0;
  // The first perturbation at the proposals' grid spacing: each population refines its seed
  // instead of jumping off it. With one box (2048 rotations at each of 2 depths) the grid's nearest
  // rotation to a pose is a median 9.8 degrees away; with 8 detector boxes (256 rotations at each
  // of 16 places) 19.5 degrees (docs/benchmarks.md, "Probe: proposals scored at a wider inlier
  // distance").
  p.noise.sigma_r0_deg = sand ? 8.0 : paper.noise.sigma_r0_deg;
  p.noise.sigma_t0 = sand ? 0.01 : paper.noise.sigma_t0;
  // Tempering keeps the modes of a uniformly random population alive; proposals start at the modes.
  p.sharpness_ramp = sand ? 0 : paper.sharpness_ramp;
  // The sand search stops by stalling; the mean weight's tau would stop a concentrated population
  // before it has refined (the sand weight's maximum is alpha + beta + colour_weight + gamma = 3.1).
  p.tau = sand ? 3.0 : paper.tau;
}

FilterParams sand_defaults() {
  FilterParams p;
  p.weight = WeightKind::sand;
  p.presence_threshold = k_sand_presence;
  set_search(p, SearchKind::sand);
  return p;
}

std::vector<glm::vec4> so3_grid(uint32_t n) {
  // Super-Fibonacci spirals (Alexa, CVPR 2022): n unit quaternions spread uniformly over SO(3).
  const double phi = std::sqrt(2.0), psi = 1.533751168755204288118041;
  std::vector<glm::vec4> out;
  out.reserve(n);
  for (uint32_t i = 0; i < n; ++i) {
    const double s = i + 0.5;
    const double r = std::sqrt(s / n), R = std::sqrt(1.0 - s / n);
    const double a = 2.0 * M_PI * s / phi, b = 2.0 * M_PI * s / psi;
    out.emplace_back(static_cast<float>(r * std::sin(a)), static_cast<float>(r * std::cos(a)), static_cast<float>(R * std::sin(b)),
                     static_cast<float>(R * std::cos(b)));
  }
  return out;
}

std::vector<gpu::Particle> proposal_candidates(const Observation& obs, const ObjectQuery& q, const Mesh& lod, uint32_t object,
                                               uint32_t first_box, std::span<const glm::vec4> rotations,
                                               const FilterParams& params) {
  const BoundingSphere sphere = bounding_sphere(lod);
  const auto& K = obs.K.cam;
  const double q0 = params.init_depth_quantile_min, q1 = params.init_depth_quantile_max;
  const uint32_t n_depths = std::max<uint32_t>(1, params.proposal_depths);
  std::vector<gpu::Particle> out;
  for (const uint32_t j : top_boxes(q.boxes, params.proposal_boxes)) {
    const Box& b = q.boxes[j];
    const std::vector<float> depths = box_depths(*obs.depth, b);
    if (depths.empty()) continue;
    const double uc = 0.5 * (b.xmin + b.xmax - 1.0), vc = 0.5 * (b.ymin + b.ymax - 1.0);
    for (uint32_t d = 0; d < n_depths; ++d) {
      const double qd = n_depths == 1 ? 0.5 * (q0 + q1) : q0 + (q1 - q0) * d / (n_depths - 1);
      const double z = quantile_of(depths, qd) + params.init_depth_offset * sphere.radius;
      const glm::vec3 centre(static_cast<float>((uc - K.cx) / K.fx * z), static_cast<float>((vc - K.cy) / K.fy * z),
                             static_cast<float>(z));
      for (const glm::vec4& r : rotations) {
        gpu::Particle p{};
        p.rotation = r;
        const glm::mat3 R = glm::mat3(particle_pose(p));
        p.translation = glm::vec4(centre - R * sphere.centre, 0.0f);
        p.meta = glm::uvec4(first_box + j, object, 0u, 0u);
        out.push_back(p);
      }
    }
  }
  return out;
}

}  // namespace sand
