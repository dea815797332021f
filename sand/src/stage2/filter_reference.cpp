#include "sand/stage2/filter_reference.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <philox.h>

namespace sand::reference {

namespace {

// The same expression as filter_common.glsl quat_to_mat3 (glm::mat3 is column-major like GLSL).
glm::mat3 quat_to_mat3(const glm::vec4& q) {
  const float x = q.x, y = q.y, z = q.z, w = q.w;
  return glm::mat3(1.0f - 2.0f * (y * y + z * z), 2.0f * (x * y + z * w), 2.0f * (x * z - y * w),
                   2.0f * (x * y - z * w), 1.0f - 2.0f * (x * x + z * z), 2.0f * (y * z + x * w),
                   2.0f * (x * z + y * w), 2.0f * (y * z - x * w), 1.0f - 2.0f * (x * x + y * y));
}

glm::mat4 pose_matrix(const gpu::Particle& p) {
  const glm::mat3 R = quat_to_mat3(p.rotation);
  return glm::mat4(glm::vec4(R[0], 0.0f), glm::vec4(R[1], 0.0f), glm::vec4(R[2], 0.0f),
                   glm::vec4(glm::vec3(p.translation), 1.0f));
}

glm::vec4 quat_mul(const glm::vec4& a, const glm::vec4& b) {
  const glm::vec3 av(a), bv(b);
  return glm::vec4(a.w * bv + b.w * av + glm::cross(av, bv), a.w * b.w - glm::dot(av, bv));
}

glm::vec4 quat_exp(const glm::vec3& omega) {
  const float angle = glm::length(omega);
  if (angle < 1e-12f) return glm::vec4(0.5f * omega, 1.0f);
  return glm::vec4(std::sin(0.5f * angle) / angle * omega, std::cos(0.5f * angle));
}

float upper_ratio(float x, float z, float r) {
  const float n = x + r;
  return n / (n >= 0.0f ? z - r : z + r);
}
float lower_ratio(float x, float z, float r) {
  const float n = x - r;
  return n / (n <= 0.0f ? z - r : z + r);
}

glm::vec2 box_muller(float u0, float u1) {
  constexpr float two_pi = 6.28318530717958647692f;
  const float radius = std::sqrt(-2.0f * std::log(1.0f - u0));
  return radius * glm::vec2(std::cos(two_pi * u1), std::sin(two_pi * u1));
}

glm::uvec2 rng_key(const FilterParams& params) {
  return {static_cast<uint32_t>(params.seed), static_cast<uint32_t>(params.seed >> 32)};
}

// The push-constant view of the parameters: the shaders see them as floats.
struct FloatParams {
  float fx, fy, cx, cy, alpha, beta, gamma, epsilon, z_near;
  bool sand;                       // the sand weight (else the paper's)
  glm::vec4 sand_coefficients;     // lambda, rho, kappa, cos of the colour angle (FilterPush.sand)
  float cos_min;
  explicit FloatParams(const FilterFrame& f)
      : fx(static_cast<float>(f.obs.K.cam.fx)),
        fy(static_cast<float>(f.obs.K.cam.fy)),
        cx(static_cast<float>(f.obs.K.cam.cx)),
        cy(static_cast<float>(f.obs.K.cam.cy)),
        alpha(static_cast<float>(f.params.alpha)),
        beta(static_cast<float>(f.params.beta)),
        gamma(static_cast<float>(f.params.gamma)),
        epsilon(static_cast<float>(f.params.epsilon)),
        z_near(f.params.z_near),
        sand(f.params.weight == WeightKind::sand),
        sand_coefficients(sand_push(f.params)),
        cos_min(sand_coefficients.w) {}
};

void check_frame(const FilterFrame& f) {
  if (f.obs.depth == nullptr) throw std::invalid_argument("filter reference: no observed depth");
  const DepthImage& d = *f.obs.depth;
  if (d.width != f.obs.K.width || d.height != f.obs.K.height ||
      d.depth.size() != static_cast<size_t>(d.width) * static_cast<size_t>(d.height)) {
    throw std::invalid_argument("filter reference: depth image does not match the intrinsics");
  }
  if (!f.colour.empty() && f.colour.size() != d.depth.size())
    throw std::invalid_argument("filter reference: observed colour does not match the depth image");
  if (!f.claims.empty() && f.claims.size() != d.depth.size())
    throw std::invalid_argument("filter reference: claims do not match the depth image");
}

const gpu::ObjectData& object_of(const FilterFrame& f, const gpu::Particle& p) {
  if (p.meta.y >= f.objects.size()) {
    throw std::invalid_argument("filter reference: particle object " + std::to_string(p.meta.y) + " out of range");
  }
  return f.objects[p.meta.y];
}

const gpu::BoxData& box_of(const FilterFrame& f, const gpu::Particle& p) {
  if (p.meta.x >= f.boxes.size()) {
    throw std::invalid_argument("filter reference: particle box " + std::to_string(p.meta.x) + " out of range");
  }
  return f.boxes[p.meta.x];
}

const Mesh& lod_of(const FilterFrame& f, const gpu::Particle& p) {
  const uint32_t mesh = object_of(f, p).range.w;
  if (mesh >= f.lods.size()) {
    throw std::invalid_argument("filter reference: mesh " + std::to_string(mesh) + " out of range");
  }
  return f.lods[mesh];
}

// The LOD's per-triangle albedo of the particle's mesh, or none.
std::span<const glm::vec4> albedo_of(const FilterFrame& f, const gpu::Particle& p) {
  const uint32_t mesh = object_of(f, p).range.w;
  if (mesh >= f.albedo.size()) return {};
  return f.albedo[mesh];
}

// Whether pixel (px, py) is claimed by another object than the particle's (FilterFrame::claims):
// objects are grouped in runs of params.modes, one query's populations.
bool foreign_claim(const FilterFrame& f, const gpu::Particle& p, int px, int py) {
  const DepthImage& d = *f.obs.depth;
  if (f.claims.empty() || px < 0 || py < 0 || px >= d.width || py >= d.height) return false;
  const uint32_t c = f.claims[static_cast<size_t>(py) * static_cast<size_t>(d.width) + static_cast<size_t>(px)];
  const uint32_t M = std::max<uint32_t>(f.params.modes, 1);
  return c != 0 && (c - 1) / M != p.meta.y / M;
}

// The counting rules of score_tiles.comp for one sample mapped to image pixel (px, py).
struct Counts {
  uint32_t n_b = 0, n_r = 0, n_in_box = 0, n_in = 0, n_occ = 0, n_viol = 0, n_col = 0, n_agree = 0;

  // `id`: 1 + the sample's triangle index in its LOD (0 = none); `albedo`: that LOD's per-triangle
  // albedo (empty: no colour); `colour`: the observed colour per pixel (empty: not compared).
  // `foreign`: another object's estimate explains the pixel (FilterFrame::claims).
  void add(const FloatParams& fp, const DepthImage& depth, const glm::vec4& rect, float r, int px, int py,
           uint32_t id = 0, std::span<const glm::vec4> albedo = {}, std::span<const glm::vec4> colour = {},
           bool foreign = false) {
    const bool inside_image = px >= 0 && py >= 0 && px < depth.width && py < depth.height;
    const float D = inside_image ? depth.at(px, py) : 0.0f;
    const float pu = static_cast<float>(px), pv = static_cast<float>(py);
    const bool in_box = pu >= rect.x && pu < rect.z && pv >= rect.y && pv < rect.w;
    const float x = (pu - fp.cx) / fp.fx;
    const float y = (pv - fp.cy) / fp.fy;
    const float diff = r - D;
    const float dist2 = diff * diff * (x * x + y * y + 1.0f);
    const bool compared = r > 0.0f && D > 0.0f;
    const bool near = compared && dist2 < fp.epsilon * fp.epsilon;
    const bool inlier = near && !foreign;
    n_b += in_box && D > 0.0f;
    n_r += r > 0.0f;
    n_in_box += inlier && in_box;
    n_in += inlier;
    n_occ += compared && ((!near && diff > 0.0f) || (near && foreign));
    n_viol += compared && !near && diff < 0.0f;
    if (inlier && id > 0 && !colour.empty() && id <= albedo.size()) {
      const glm::vec4 o = colour[static_cast<size_t>(py) * static_cast<size_t>(depth.width) + static_cast<size_t>(px)];
      const glm::vec4 m = albedo[id - 1];
      if (o.w > 0.0f && m.w > 0.0f) {
        ++n_col;
        const float dot_om = o.x * m.x + o.y * m.y + o.z * m.z;
        const float oo = o.x * o.x + o.y * o.y + o.z * o.z;
        const float mm = m.x * m.x + m.y * m.y + m.z * m.z;
        const float lhs = dot_om * std::abs(dot_om);
        const float rhs = fp.cos_min * std::abs(fp.cos_min) * oo * mm;
        n_agree += lhs >= rhs;
      }
    }
  }

  gpu::TileScore score(const FloatParams& fp, float c) const {
    float weight = 0;
    if (fp.sand) {
      weight = gpu::sand_weight(n_b, n_r, n_in_box, n_in, n_occ, n_viol, n_col, n_agree,
                                glm::vec4(fp.alpha, fp.beta, fp.gamma, fp.epsilon), fp.sand_coefficients, c);
    } else {
      const float w_box = n_b > 0 ? static_cast<float>(n_in_box) / static_cast<float>(n_b) : 0.0f;
      const float w_hyp = n_r > 0 ? static_cast<float>(n_in) / static_cast<float>(n_r) : 0.0f;
      weight = fp.alpha * w_box + fp.beta * w_hyp + fp.gamma * c;
    }
    return gpu::TileScore{n_b, n_r, n_in_box, n_in, n_occ, n_viol, n_col, n_agree, glm::vec4(weight, 0.0f, 0.0f, 0.0f)};
  }
};

// floor(U * S / 2^32), exact for any S < 2^64 (a plain 64-bit U * S would wrap for S >= 2^32).
uint64_t scale_offset(uint32_t U, uint64_t S) {
  return uint64_t{U} * (S >> 32) + ((uint64_t{U} * (S & 0xFFFFFFFFull)) >> 32);
}

// Systematic resampling of one object: local ancestor of each child j.
std::vector<uint32_t> systematic_ancestors(std::span<const uint64_t> cumsum, uint32_t object,
                                           uint32_t iteration, glm::uvec2 key) {
  const uint32_t count = static_cast<uint32_t>(cumsum.size());
  std::vector<uint32_t> ancestor(count);
  const uint64_t S = count > 0 ? cumsum.back() : 0;
  for (uint32_t j = 0; j < count; ++j) ancestor[j] = j;
  if (S == 0) return ancestor;
  const uint32_t U = gpu::philox4x32_10(glm::uvec4(object, iteration, 0u, 1u), key).x;
  const uint64_t r = scale_offset(U, S);
  for (uint32_t j = 0; j < count; ++j) {
    const uint64_t t = (uint64_t{j} * S + r) / count;
    // Smallest i with cumsum[i] > t; one exists because t < S = cumsum.back().
    ancestor[j] = static_cast<uint32_t>(std::upper_bound(cumsum.begin(), cumsum.end(), t) - cumsum.begin());
  }
  return ancestor;
}

gpu::Particle perturb(gpu::Particle p, uint32_t object, uint32_t iteration, uint32_t j, glm::uvec2 key,
                      float sigma_t, float sigma_r) {
  const glm::uvec4 r1 = gpu::philox4x32_10(glm::uvec4(object, iteration, j, 0u), key);
  const glm::uvec4 r2 = gpu::philox4x32_10(glm::uvec4(object, iteration, j, 2u), key);
  const glm::vec2 n01 = box_muller(gpu::philox_unit(r1.x), gpu::philox_unit(r1.y));
  const glm::vec2 n23 = box_muller(gpu::philox_unit(r1.z), gpu::philox_unit(r1.w));
  const glm::vec2 n45 = box_muller(gpu::philox_unit(r2.x), gpu::philox_unit(r2.y));
  const glm::vec3 t = glm::vec3(p.translation) + sigma_t * glm::vec3(n01, n23.x);
  p.translation = glm::vec4(t, p.translation.w);
  p.rotation = glm::normalize(quat_mul(quat_exp(sigma_r * glm::vec3(n23.y, n45)), p.rotation));
  return p;
}

}  // namespace

std::vector<glm::vec4> windows(const FilterFrame& f, std::span<const gpu::Particle> particles) {
  const FloatParams fp(f);
  std::vector<glm::vec4> out;
  out.reserve(particles.size());
  for (const gpu::Particle& p : particles) {
    const gpu::ObjectData& obj = object_of(f, p);
    const glm::vec4 rect = box_of(f, p).rect;
    float lo_u = rect.x - 0.5f, lo_v = rect.y - 0.5f, hi_u = rect.z - 0.5f, hi_v = rect.w - 0.5f;
    const glm::vec3 c = quat_to_mat3(p.rotation) * glm::vec3(obj.sphere) + glm::vec3(p.translation);
    const float r = obj.sphere.w;
    if (c.z - r >= fp.z_near) {
      lo_u = std::min(lo_u, fp.fx * lower_ratio(c.x, c.z, r) + fp.cx);
      hi_u = std::max(hi_u, fp.fx * upper_ratio(c.x, c.z, r) + fp.cx);
      lo_v = std::min(lo_v, fp.fy * lower_ratio(c.y, c.z, r) + fp.cy);
      hi_v = std::max(hi_v, fp.fy * upper_ratio(c.y, c.z, r) + fp.cy);
    }
    const float w = hi_u - lo_u, h = hi_v - lo_v;
    const float side = std::max(w, h);
    out.emplace_back(lo_u + 0.5f * (w - side), lo_v + 0.5f * (h - side), side, side);
  }
  return out;
}

std::vector<std::vector<float>> render_tiles(const FilterFrame& f, std::span<const gpu::Particle> particles,
                                             std::span<const glm::vec4> windows,
                                             std::vector<std::vector<uint32_t>>* tile_ids) {
  if (windows.size() != particles.size()) throw std::invalid_argument("render_tiles: one window per particle");
  const int T = static_cast<int>(f.params.tile_size);
  const RasterOptions opt{f.params.z_near, f.params.z_far};
  std::vector<std::vector<float>> tiles;
  tiles.reserve(particles.size());
  for (size_t k = 0; k < particles.size(); ++k) {
    const glm::vec4& win = windows[k];
    if (!(win.z > 0.0f) || !(win.w > 0.0f)) {
      // An empty window (an empty box and no footprint in front of the camera) shows nothing.
      tiles.emplace_back(static_cast<size_t>(T) * static_cast<size_t>(T), 0.0f);
      if (tile_ids) tile_ids->emplace_back(static_cast<size_t>(T) * static_cast<size_t>(T), 0u);
      continue;
    }
    std::vector<uint32_t> ids;
    tiles.push_back(cpu_render_tile(lod_of(f, particles[k]), pose_matrix(particles[k]), f.obs.K,
                                    Window{win.x, win.y, win.z, win.w}, T, opt, tile_ids ? &ids : nullptr));
    if (tile_ids) tile_ids->push_back(std::move(ids));
  }
  return tiles;
}

std::vector<gpu::TileScore> scores(const FilterFrame& f, std::span<const gpu::Particle> particles,
                                   std::span<const glm::vec4> windows,
                                   const std::vector<std::vector<float>>& tile_depth,
                                   const std::vector<std::vector<uint32_t>>& tile_ids) {
  check_frame(f);
  const uint32_t T = f.params.tile_size;
  if (windows.size() != particles.size() || tile_depth.size() != particles.size()) {
    throw std::invalid_argument("scores: one window and one tile per particle");
  }
  if (!tile_ids.empty() && tile_ids.size() != particles.size())
    throw std::invalid_argument("scores: one id tile per particle (or none)");
  const FloatParams fp(f);
  const DepthImage& depth = *f.obs.depth;
  std::vector<gpu::TileScore> out;
  out.reserve(particles.size());
  for (size_t k = 0; k < particles.size(); ++k) {
    if (tile_depth[k].size() != size_t{T} * T) throw std::invalid_argument("scores: a tile is not T x T");
    const gpu::BoxData& box = box_of(f, particles[k]);
    const glm::vec4& win = windows[k];
    const std::vector<uint32_t>* ids = tile_ids.empty() ? nullptr : &tile_ids[k];
    if (ids && ids->size() != size_t{T} * T) throw std::invalid_argument("scores: an id tile is not T x T");
    const std::span<const glm::vec4> albedo = albedo_of(f, particles[k]);
    Counts counts;
    for (uint32_t i = 0; i < T * T; ++i) {
      const uint32_t a = i % T, b = i / T;
      const float u = win.x + (static_cast<float>(a) + 0.5f) * win.z / static_cast<float>(T);
      const float v = win.y + (static_cast<float>(b) + 0.5f) * win.w / static_cast<float>(T);
      const float r = tile_depth[k][i];
      const int px = static_cast<int>(std::floor(u + 0.5f)), py = static_cast<int>(std::floor(v + 0.5f));
      counts.add(fp, depth, box.rect, r, px, py, ids && r > 0.0f ? (*ids)[i] : 0u, albedo, f.colour,
                 foreign_claim(f, particles[k], px, py));
    }
    out.push_back(counts.score(fp, box.info.x));
  }
  return out;
}

Reduction reduce(const FilterFrame& f, std::span<const gpu::TileScore> scores, uint32_t iteration) {
  const uint32_t sharpness = f.params.sharpness_at(iteration);
  Reduction red;
  red.objects.resize(f.objects.size());
  red.cumsum.assign(scores.size(), 0);
  for (size_t o = 0; o < f.objects.size(); ++o) {
    const uint32_t first = f.objects[o].range.x, count = f.objects[o].range.y;
    if (size_t{first} + count > scores.size()) throw std::invalid_argument("reduce: object range out of range");
    float sum = 0.0f, best = -1.0f;
    uint32_t arg = 0xFFFFFFFFu;
    uint64_t running = 0;
    for (uint32_t i = first; i < first + count; ++i) {
      const float w = scores[i].weight.x;
      sum += w;
      if (w > best) {
        best = w;
        arg = i;
      }
      running += static_cast<uint64_t>(gpu::sharpened_weight(w, sharpness) * SAND_WEIGHT_ONE);
      red.cumsum[i] = running;
    }
    const float mean = count > 0 ? sum / static_cast<float>(count) : 0.0f;
    red.objects[o].stats = glm::vec4(sum, best, mean, 0.0f);
    red.objects[o].best = glm::uvec4(arg, static_cast<uint32_t>(running & 0xFFFFFFFFull),
                                     static_cast<uint32_t>(running >> 32), 0u);
  }
  return red;
}

Resampled resample(const FilterFrame& f, std::span<const gpu::Particle> particles, const Reduction& red,
                   uint32_t iteration) {
  if (red.cumsum.size() != particles.size()) throw std::invalid_argument("resample: one cumsum per particle");
  const glm::uvec2 key = rng_key(f.params);
  const float sigma_t = static_cast<float>(f.params.noise.sigma_t(iteration));
  const float sigma_r = static_cast<float>(f.params.noise.sigma_r(iteration));
  Resampled out;
  out.children.assign(particles.begin(), particles.end());
  out.ancestors.resize(particles.size());
  for (uint32_t g = 0; g < particles.size(); ++g) out.ancestors[g] = g;
  for (uint32_t o = 0; o < f.objects.size(); ++o) {
    const gpu::ObjectData& obj = f.objects[o];
    const uint32_t first = obj.range.x, count = obj.range.y;
    if (size_t{first} + count > particles.size()) throw std::invalid_argument("resample: object range out of range");
    if (obj.range.z == 0u) continue;  // frozen: copied unchanged, identity ancestors
    const std::vector<uint32_t> ancestor =
        systematic_ancestors(std::span(red.cumsum).subspan(first, count), o, iteration, key);
    for (uint32_t j = 0; j < count; ++j) {
      gpu::Particle child = perturb(particles[first + ancestor[j]], o, iteration, j, key, sigma_t, sigma_r);
      child.meta.z = first + ancestor[j];
      out.children[first + j] = child;
      out.ancestors[first + j] = first + ancestor[j];
    }
  }
  return out;
}

gpu::TileScore full_resolution_score(const FilterFrame& f, const gpu::Particle& particle) {
  check_frame(f);
  const FloatParams fp(f);
  const DepthImage& depth = *f.obs.depth;
  const gpu::BoxData& box = box_of(f, particle);
  std::vector<uint32_t> ids;
  const DepthImage rendered = cpu_render_image(lod_of(f, particle), pose_matrix(particle), f.obs.K,
                                               RasterOptions{f.params.z_near, f.params.z_far}, &ids);
  const std::span<const glm::vec4> albedo = albedo_of(f, particle);
  Counts counts;
  for (int y = 0; y < depth.height; ++y)
    for (int x = 0; x < depth.width; ++x) {
      const size_t i = static_cast<size_t>(y) * static_cast<size_t>(depth.width) + static_cast<size_t>(x);
      counts.add(fp, depth, box.rect, rendered.at(x, y), x, y, ids[i], albedo, f.colour, foreign_claim(f, particle, x, y));
    }
  return counts.score(fp, box.info.x);
}

}  // namespace sand::reference
