// The CPU reference of one filter iteration (sand/stage2/filter_reference.hpp) on its own, no GPU:
// Philox against Random123's known answers, systematic resampling (unbiased by a chi-square test
// over many iterations, floor/ceil counts per iteration, edge cases), the perturbation noise's
// moments, the counting rules on edge cases, and the tiled weight against the full-resolution
// definition of SPEC section 3 on the real YCB-Video frame.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <philox.h>

#include "sand/engine/footprint.hpp"
#include "sand/io/bop.hpp"
#include "sand/stage2/filter_reference.hpp"
#include "test_support.hpp"

using namespace sand;

namespace {
glm::vec4 box_rect(const Box& b) {
  return {static_cast<float>(b.xmin), static_cast<float>(b.ymin), static_cast<float>(b.xmax), static_cast<float>(b.ymax)};
}
}  // namespace

namespace {


glm::mat4 pose_of(const gpu::Particle& p) {
  glm::mat4 T = glm::mat4_cast(glm::quat(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z));
  T[3] = glm::vec4(glm::vec3(p.translation), 1.0f);
  return T;
}

// Rotation vector of a unit quaternion (x, y, z, w), in double.
glm::dvec3 quat_log(glm::dvec4 q) {
  if (q.w < 0) q = -q;
  const glm::dvec3 v(q);
  const double s = glm::length(v);
  if (s < 1e-300) return glm::dvec3(0.0);
  return v * (2.0 * std::atan2(s, q.w) / s);
}

glm::dvec4 quat_mul(const glm::dvec4& a, const glm::dvec4& b) {
  const glm::dvec3 av(a), bv(b);
  return glm::dvec4(a.w * bv + b.w * av + glm::cross(av, bv), a.w * b.w - glm::dot(av, bv));
}

glm::dvec4 quat_conj(const glm::dvec4& q) { return glm::dvec4(-q.x, -q.y, -q.z, q.w); }

// Upper critical value of chi-square with `df` degrees of freedom at standard-normal quantile z
// (Wilson-Hilferty; z = 3.09 is p = 0.001).
double chi2_critical(double df, double z) {
  const double a = 2.0 / (9.0 * df);
  return df * std::pow(1.0 - a + z * std::sqrt(a), 3.0);
}

// A synthetic problem for resampling: objects with the given particle counts, every particle at
// the same pose with its own box, weights set directly as scores.
struct Synthetic {
  DepthImage depth{1, 1, {0.0f}};
  FilterParams params;
  std::vector<gpu::BoxData> boxes;
  std::vector<gpu::ObjectData> objects;
  std::vector<gpu::Particle> particles;

  explicit Synthetic(const std::vector<uint32_t>& counts) {
    params.seed = 0x1234'5678'9ABCull;
    params.sharpness = 1;  // the fixed-point expectations below are written for q = W * 2^24
    uint32_t first = 0;
    for (uint32_t o = 0; o < counts.size(); ++o) {
      objects.push_back(gpu::ObjectData{glm::vec4(0, 0, 0, 0.05f), glm::uvec4(first, counts[o], 1u, 0u), glm::vec4(0)});
      boxes.push_back(gpu::BoxData{glm::vec4(0, 0, 1, 1), glm::vec4(1.0f, static_cast<float>(o), 0, 0)});
      for (uint32_t j = 0; j < counts[o]; ++j) {
        gpu::Particle p{};
        p.rotation = glm::normalize(glm::vec4(0.1f, -0.2f, 0.3f, 0.9f));
        p.translation = glm::vec4(0.01f * static_cast<float>(j % 7), -0.02f, 0.8f, 0.0f);
        p.meta = glm::uvec4(o, o, 0u, 7u);
        particles.push_back(p);
      }
      first += counts[o];
    }
  }
  reference::FilterFrame frame() const {
    Intrinsics K{{500, 500, 0, 0}, 1, 1};
    return reference::FilterFrame{Observation{&depth, K}, params, boxes, objects, {}, 1};
  }
  std::vector<gpu::TileScore> with_weights(const std::vector<float>& w) const {
    std::vector<gpu::TileScore> s(w.size());
    for (size_t i = 0; i < w.size(); ++i) s[i].weight = glm::vec4(w[i], 0, 0, 0);
    return s;
  }
};

// Copies of each particle of one object among the children.
std::vector<uint64_t> ancestor_counts(const std::vector<uint32_t>& ancestors, uint32_t first, uint32_t count) {
  std::vector<uint64_t> n(count, 0);
  for (uint32_t j = 0; j < count; ++j) {
    const uint32_t a = ancestors[first + j];
    REQUIRE(a >= first);
    REQUIRE(a < first + count);
    ++n[a - first];
  }
  return n;
}

// Every particle's copies are floor or ceil of N q_i / S (exact integer arithmetic).
void check_systematic(const std::vector<uint64_t>& n, std::span<const uint64_t> cumsum) {
  const uint64_t N = n.size(), S = cumsum.back();
  for (size_t i = 0; i < n.size(); ++i) {
    const uint64_t q = cumsum[i] - (i ? cumsum[i - 1] : 0);
    const uint64_t lo = N * q / S, hi = lo + (N * q % S != 0);
    CHECK(n[i] >= lo);
    CHECK(n[i] <= hi);
  }
}

}  // namespace

TEST_CASE("filter reference: Philox4x32-10 matches the Random123 known answers") {
  // Random123 tests/kat_vectors, the three "philox4x32 10" lines: counter (4 words), key (2 words)
  // -> output (4 words).
  CHECK(gpu::philox4x32_10(glm::uvec4(0u), glm::uvec2(0u)) ==
        glm::uvec4(0x6627e8d5u, 0xe169c58du, 0xbc57ac4cu, 0x9b00dbd8u));
  CHECK(gpu::philox4x32_10(glm::uvec4(0xffffffffu), glm::uvec2(0xffffffffu)) ==
        glm::uvec4(0x408f276du, 0x41c83b0eu, 0xa20bc7c6u, 0x6d5451fdu));
  CHECK(gpu::philox4x32_10(glm::uvec4(0x243f6a88u, 0x85a308d3u, 0x13198a2eu, 0x03707344u),
                           glm::uvec2(0xa4093822u, 0x299f31d0u)) ==
        glm::uvec4(0xd16cfe09u, 0x94fdccebu, 0x5001e420u, 0x24126ea1u));
  CHECK(gpu::philox_unit(0u) == 0.0f);
  CHECK(gpu::philox_unit(0xffffffffu) == 1.0f - 1.0f / 16777216.0f);
}

TEST_CASE("filter reference: reduction per object") {
  Synthetic s({5, 3});
  const auto f = s.frame();
  const std::vector<float> w = {0.5f, 2.0f, 0.25f, 2.0f, 1.0f, 0.0f, 0.0f, 0.0f};
  const auto red = reference::reduce(f, s.with_weights(w));
  REQUIRE(red.objects.size() == 2);
  CHECK(red.objects[0].stats.x == 5.75f);
  CHECK(red.objects[0].stats.y == 2.0f);
  CHECK(red.objects[0].stats.z == 5.75f / 5.0f);
  CHECK(red.objects[0].best.x == 1);  // the smallest index among equal maxima
  const std::vector<uint64_t> cumsum = {2ull << 22, 10ull << 22, 11ull << 22, 19ull << 22, 23ull << 22, 0, 0, 0};
  CHECK(red.cumsum == cumsum);
  CHECK(red.objects[0].best.y == static_cast<uint32_t>(23ull << 22));
  CHECK(red.objects[0].best.z == 0);
  CHECK(red.objects[1].stats == glm::vec4(0.0f));
  CHECK(red.objects[1].best.x == 5);

  SUBCASE("sharpness s resamples in proportion to W^s") {
    Synthetic sharp({4});
    sharp.params.sharpness = 3;
    sharp.params.sharpness_ramp = 0;  // no tempering: s = 3 from iteration 0
    const std::vector<float> w3{0.5f, 2.0f, 0.0f, 1.25f};
    const auto red3 = reference::reduce(sharp.frame(), sharp.with_weights(w3));
    uint64_t running = 0;
    for (size_t i = 0; i < w3.size(); ++i) {
      running += static_cast<uint64_t>(w3[i] * w3[i] * w3[i] * 16777216.0);
      CHECK(red3.cumsum[i] == running);
    }
    CHECK(red3.objects[0].stats.y == 2.0f);  // max and mean stay those of W itself
    CHECK(red3.objects[0].stats.z == doctest::Approx(3.75 / 4));
  }
  SUBCASE("tempering: the sharpness ramps from sharpness_start to sharpness, reduce() uses that of its iteration") {
    FilterParams p;
    p.sharpness_start = 2;
    p.sharpness = 8;
    p.sharpness_ramp = 12;
    CHECK(p.sharpness_at(0) == 2);
    CHECK(p.sharpness_at(6) == 5);
    CHECK(p.sharpness_at(11) == 7);
    CHECK(p.sharpness_at(12) == 8);
    CHECK(p.sharpness_at(1000) == 8);
    p.sharpness_ramp = 0;
    CHECK(p.sharpness_at(0) == 8);
    Synthetic t({3});
    t.params.sharpness_start = 1;
    t.params.sharpness = 4;
    t.params.sharpness_ramp = 6;  // iteration 4: s = 1 + 3 * 4 / 6 = 3
    const std::vector<float> wt{0.5f, 1.5f, 1.0f};
    const auto at4 = reference::reduce(t.frame(), t.with_weights(wt), 4);
    const auto at0 = reference::reduce(t.frame(), t.with_weights(wt), 0);
    uint64_t cubes = 0, plain = 0;
    for (size_t i = 0; i < wt.size(); ++i) {
      cubes += static_cast<uint64_t>(wt[i] * wt[i] * wt[i] * 16777216.0);
      plain += static_cast<uint64_t>(wt[i] * 16777216.0);
      CHECK(at4.cumsum[i] == cubes);
      CHECK(at0.cumsum[i] == plain);
    }
  }
  SUBCASE("fixed point truncates and the total spans both words") {
    Synthetic big({625});
    const auto red2 = reference::reduce(big.frame(), big.with_weights(std::vector<float>(625, 2.1f)));
    const uint64_t q = static_cast<uint64_t>(2.1f * 16777216.0);
    CHECK(red2.cumsum[0] == q);
    CHECK(red2.cumsum[624] == 625 * q);
    CHECK((uint64_t{red2.objects[0].best.z} << 32 | red2.objects[0].best.y) == 625 * q);
    CHECK(red2.objects[0].best.z > 0);
  }
}

TEST_CASE("filter reference: systematic resampling") {
  SUBCASE("unbiased: chi-square of ancestor counts over many iterations, floor/ceil per iteration") {
    // 625 particles with weights in [0, 2.1] (the range of W at alpha = beta = 1, gamma = 0.1)
    // and some zeros: the total S is about 2^33, so a 64-bit U * S would wrap.
    const uint32_t N = 625, iterations = 400;
    Synthetic s({N});
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> uniform(0.0f, 2.1f);
    std::vector<float> w(N);
    for (uint32_t i = 0; i < N; ++i) w[i] = i % 11 == 3 ? 0.0f : uniform(rng);
    const auto f = s.frame();
    const auto red = reference::reduce(f, s.with_weights(w));
    const uint64_t S = red.cumsum.back();
    REQUIRE(S > (1ull << 32));
    std::vector<double> total(N, 0.0);
    for (uint32_t k = 0; k < iterations; ++k) {
      const auto out = reference::resample(f, s.particles, red, k);
      const auto n = ancestor_counts(out.ancestors, 0, N);
      check_systematic(n, red.cumsum);
      for (uint32_t i = 0; i < N; ++i) total[i] += static_cast<double>(n[i]);
    }
    double chi2 = 0;
    int df = -1;
    for (uint32_t i = 0; i < N; ++i) {
      const uint64_t q = red.cumsum[i] - (i ? red.cumsum[i - 1] : 0);
      const double expected = iterations * static_cast<double>(N) * static_cast<double>(q) / static_cast<double>(S);
      if (q == 0) {
        CHECK(total[i] == 0.0);
        continue;
      }
      chi2 += (total[i] - expected) * (total[i] - expected) / expected;
      ++df;
    }
    // Systematic resampling is less dispersed than multinomial, so a correct one lands far below
    // the p = 0.001 critical value; a biased offset (e.g. a wrapped U * S) lands far above it.
    MESSAGE("chi-square ", chi2, " with ", df, " degrees of freedom, p = 0.001 critical value ",
            chi2_critical(df, 3.09));
    CHECK(chi2 < chi2_critical(df, 3.09));
  }

  SUBCASE("one particle") {
    Synthetic s({1});
    const auto f = s.frame();
    const auto out = reference::resample(f, s.particles, reference::reduce(f, s.with_weights({0.7f})), 3);
    CHECK(out.ancestors == std::vector<uint32_t>{0});
    CHECK(out.children[0].meta.z == 0);
    CHECK(out.children[0].translation != s.particles[0].translation);  // perturbed
  }

  SUBCASE("all weights zero: identity ancestors, still perturbed") {
    Synthetic s({100});
    const auto f = s.frame();
    const auto out = reference::resample(f, s.particles, reference::reduce(f, s.with_weights(std::vector<float>(100, 0.0f))), 0);
    for (uint32_t j = 0; j < 100; ++j) {
      CHECK(out.ancestors[j] == j);
      CHECK(out.children[j].meta.z == j);
      CHECK(out.children[j].translation != s.particles[j].translation);
    }
  }

  SUBCASE("a single non-zero weight: every child from it") {
    Synthetic s({50, 80});
    std::vector<float> w(130, 0.0f);
    w[50 + 17] = 0.3f;
    w[3] = 5e-8f;  // below one fixed-point unit (2^-24): q = 0
    const auto f = s.frame();
    const auto out = reference::resample(f, s.particles, reference::reduce(f, s.with_weights(w)), 5);
    for (uint32_t j = 0; j < 50; ++j) CHECK(out.ancestors[j] == j);
    for (uint32_t j = 50; j < 130; ++j) {
      CHECK(out.ancestors[j] == 67);
      CHECK(out.children[j].meta.z == 67);
    }
  }

  SUBCASE("counts that are not a multiple of 64, several objects") {
    const std::vector<uint32_t> counts = {37, 64, 1, 101};
    Synthetic s(counts);
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
    std::vector<float> w(s.particles.size());
    for (auto& x : w) x = uniform(rng);
    const auto f = s.frame();
    const auto red = reference::reduce(f, s.with_weights(w));
    for (uint32_t k = 0; k < 20; ++k) {
      const auto out = reference::resample(f, s.particles, red, k);
      for (uint32_t o = 0; o < counts.size(); ++o) {
        const uint32_t first = s.objects[o].range.x;
        const auto n = ancestor_counts(out.ancestors, first, counts[o]);
        check_systematic(n, std::span(red.cumsum).subspan(first, counts[o]));
        for (uint32_t j = 0; j < counts[o]; ++j) {
          CHECK(out.children[first + j].meta.x == o);
          CHECK(out.children[first + j].meta.y == o);
          CHECK(out.children[first + j].meta.w == 7);  // copied from the parent
        }
      }
    }
  }

  SUBCASE("a frozen object is copied unchanged") {
    Synthetic s({40, 30});
    s.objects[1].range.z = 0;
    for (auto& p : s.particles) p.meta.z = 12345;
    std::vector<float> w(70, 0.0f);
    w[45] = 1.0f;
    w[2] = 1.0f;
    const auto f = s.frame();
    const auto out = reference::resample(f, s.particles, reference::reduce(f, s.with_weights(w)), 9);
    for (uint32_t j = 40; j < 70; ++j) {
      CHECK(out.ancestors[j] == j);
      CHECK(std::memcmp(&out.children[j], &s.particles[j], sizeof(gpu::Particle)) == 0);
    }
    for (uint32_t j = 0; j < 40; ++j) CHECK(out.ancestors[j] == 2);
  }

  SUBCASE("deterministic from the seed and the iteration") {
    Synthetic s({64});
    std::vector<float> w(64);
    for (uint32_t i = 0; i < 64; ++i) w[i] = 0.1f + 0.01f * static_cast<float>(i);
    auto f = s.frame();
    const auto red = reference::reduce(f, s.with_weights(w));
    const auto a = reference::resample(f, s.particles, red, 4);
    const auto b = reference::resample(f, s.particles, red, 4);
    CHECK(std::memcmp(a.children.data(), b.children.data(), a.children.size() * sizeof(gpu::Particle)) == 0);
    const auto c = reference::resample(f, s.particles, red, 5);
    CHECK(c.children[0].translation != a.children[0].translation);
    f.params.seed += 1;
    const auto d = reference::resample(f, s.particles, red, 4);
    CHECK(d.children[0].translation != a.children[0].translation);
  }
}

TEST_CASE("filter reference: perturbation noise is N(0, sigma^2 I) in translation and rotation vector") {
  // One parent (the only non-zero weight) and n children at a fixed sigma. With n = 20000:
  // mean per axis within 5 sigma / sqrt(n); variance within 5 sqrt(2 / n) relative (the std-dev
  // of a sample variance); covariances (also translation x rotation) within 5 sigma^2 / sqrt(n);
  // the fraction of |n| < 1 and < 2 (pooled over 3n draws) within 5 binomial std-devs of the
  // normal's 0.6827 and 0.9545.
  const uint32_t n = 20000;
  Synthetic s({n});
  s.params.noise.sigma_t0 = s.params.noise.sigma_t_min = 0.01;
  s.params.noise.sigma_r0_deg = s.params.noise.sigma_r_min_deg = 5.0;
  s.params.noise.decay = 1.0;
  std::vector<float> w(n, 0.0f);
  w[123] = 1.0f;
  const auto f = s.frame();
  const uint32_t k = 17;
  const double sigma_t = s.params.noise.sigma_t(k), sigma_r = s.params.noise.sigma_r(k);
  REQUIRE(sigma_t == doctest::Approx(0.01));
  REQUIRE(sigma_r == doctest::Approx(5.0 * M_PI / 180.0));
  const auto out = reference::resample(f, s.particles, reference::reduce(f, s.with_weights(w)), k);
  const gpu::Particle& parent = s.particles[123];
  const glm::dvec4 q_inv = quat_conj(glm::dvec4(parent.rotation));

  std::vector<std::array<double, 6>> x(n);  // normalised noise: translation / sigma_t, omega / sigma_r
  for (uint32_t j = 0; j < n; ++j) {
    const gpu::Particle& c = out.children[j];
    REQUIRE(out.ancestors[j] == 123);
    CHECK(std::abs(glm::length(glm::dvec4(c.rotation)) - 1.0) < 1e-6);
    const glm::dvec3 dt = (glm::dvec3(glm::vec3(c.translation)) - glm::dvec3(glm::vec3(parent.translation))) / sigma_t;
    const glm::dvec3 om = quat_log(quat_mul(glm::dvec4(c.rotation), q_inv)) / sigma_r;
    x[j] = {dt.x, dt.y, dt.z, om.x, om.y, om.z};
  }
  std::array<double, 6> mean{};
  for (const auto& v : x)
    for (int a = 0; a < 6; ++a) mean[a] += v[a] / n;
  double cov[6][6] = {};
  for (const auto& v : x)
    for (int a = 0; a < 6; ++a)
      for (int b = 0; b < 6; ++b) cov[a][b] += (v[a] - mean[a]) * (v[b] - mean[b]) / (n - 1);
  const double tol_mean = 5.0 / std::sqrt(n), tol_var = 5.0 * std::sqrt(2.0 / n), tol_cov = 5.0 / std::sqrt(n);
  for (int a = 0; a < 6; ++a) {
    CHECK(std::abs(mean[a]) < tol_mean);
    CHECK(std::abs(cov[a][a] - 1.0) < tol_var);
    for (int b = 0; b < a; ++b) CHECK(std::abs(cov[a][b]) < tol_cov);
  }
  for (int group = 0; group < 2; ++group) {
    double within1 = 0, within2 = 0;
    for (const auto& v : x)
      for (int a = 3 * group; a < 3 * group + 3; ++a) {
        within1 += std::abs(v[a]) < 1.0;
        within2 += std::abs(v[a]) < 2.0;
      }
    const double m = 3.0 * n;
    CHECK(std::abs(within1 / m - 0.682689) < 5 * std::sqrt(0.682689 * 0.317311 / m));
    CHECK(std::abs(within2 / m - 0.954500) < 5 * std::sqrt(0.954500 * 0.045500 / m));
  }
  MESSAGE("translation mean/sigma (", mean[0], ", ", mean[1], ", ", mean[2], "), variance/sigma^2 (", cov[0][0],
          ", ", cov[1][1], ", ", cov[2][2], "); rotation mean (", mean[3], ", ", mean[4], ", ", mean[5],
          "), variance (", cov[3][3], ", ", cov[4][4], ", ", cov[5][5], ")");
}

namespace {

// The real frame with its three objects: LOD meshes, gt poses, boxes from mask_visib.
struct RealFrame {
  Frame frame;
  FilterParams params;
  std::vector<Mesh> lods;
  std::vector<gpu::BoxData> boxes;
  std::vector<gpu::ObjectData> objects;

  RealFrame() : frame(BopDataset(test::assets() / "ycbv-real").load_frame(0, 1)) {
    const BopDataset ds(test::assets() / "ycbv-real");
    REQUIRE(frame.gt.size() == 3);
    for (uint32_t i = 0; i < frame.gt.size(); ++i) {
      lods.push_back(simplify_mesh(load_mesh(ds.model_path(frame.gt[i].obj_id)), {params.lod_triangles}));
      const BoundingSphere bs = bounding_sphere(lods.back());
      objects.push_back(gpu::ObjectData{glm::vec4(bs.centre, bs.radius), glm::uvec4(i, 1u, 1u, i), glm::vec4(0)});
      boxes.push_back(gpu::BoxData{box_rect(test::mask_box(frame.mask_visib.at(i))), glm::vec4(0.9f, static_cast<float>(i), 0, 0)});
    }
  }
  reference::FilterFrame view() const {
    return reference::FilterFrame{Observation{&frame.depth, frame.K}, params, boxes, objects, lods, 1};
  }
};

// A pose moved by dt (metres, camera frame) and rotated by omega (radians, about the object origin).
glm::mat4 moved(const glm::mat4& T, const glm::vec3& dt, const glm::vec3& omega) {
  glm::mat4 out = T;
  const float angle = glm::length(omega);
  if (angle > 0) out = glm::mat4(glm::mat3(glm::rotate(glm::mat4(1.0f), angle, omega / angle)) * glm::mat3(T));
  out[3] = glm::vec4(glm::vec3(T[3]) + dt, 1.0f);
  return out;
}

}  // namespace

TEST_CASE("filter reference: windows contain the box and the footprint, square") {
  RealFrame rf;
  const auto f = rf.view();
  std::vector<gpu::Particle> ps;
  for (uint32_t i = 0; i < 3; ++i) ps.push_back(make_particle(rf.frame.gt[i].T_cam_obj, i, i));
  const auto wins = reference::windows(f, ps);
  for (uint32_t i = 0; i < 3; ++i) {
    const glm::vec4 r = rf.boxes[i].rect;
    const Window box{r.x - 0.5, r.y - 0.5, r.z - r.x, r.w - r.y};
    const BoundingSphere bs{glm::vec3(rf.objects[i].sphere), rf.objects[i].sphere.w};
    const auto fp = sphere_window(rf.frame.K.cam, rf.frame.gt[i].T_cam_obj, bs, 0.0, rf.params.z_near);
    REQUIRE(fp.has_value());
    const double u0 = std::min(box.u0, fp->u0), v0 = std::min(box.v0, fp->v0);
    const double u1 = std::max(box.u0 + box.w, fp->u0 + fp->w), v1 = std::max(box.v0 + box.h, fp->v0 + fp->h);
    const Window expected = square_window(Window{u0, v0, u1 - u0, v1 - v0});
    CHECK(wins[i].z == wins[i].w);
    CHECK(std::abs(wins[i].x - expected.u0) < 1e-3);
    CHECK(std::abs(wins[i].y - expected.v0) < 1e-3);
    CHECK(std::abs(wins[i].z - expected.w) < 1e-3);
  }
}

TEST_CASE("filter reference: tiled weights agree with the full-resolution definition") {
  RealFrame rf;
  // Per object: the ground truth, 6 near it (5 mm, 3 degrees), 4 far off (3-8 cm, 20-90 degrees).
  std::vector<gpu::Particle> ps;
  std::mt19937 rng(11);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  auto random_dir = [&] { return glm::normalize(glm::vec3(normal(rng), normal(rng), normal(rng))); };
  for (uint32_t i = 0; i < 3; ++i) {
    const glm::mat4& gt = rf.frame.gt[i].T_cam_obj;
    ps.push_back(make_particle(gt, i, i));
    for (int n = 0; n < 6; ++n) ps.push_back(make_particle(moved(gt, 0.005f * random_dir(), glm::radians(3.0f) * random_dir()), i, i));
    ps.push_back(make_particle(moved(gt, {0.03f, 0.0f, 0.0f}, glm::radians(20.0f) * random_dir()), i, i));
    ps.push_back(make_particle(moved(gt, {0.0f, -0.02f, 0.05f}, glm::radians(45.0f) * random_dir()), i, i));
    ps.push_back(make_particle(moved(gt, {0.0f, 0.0f, -0.03f}, glm::radians(90.0f) * random_dir()), i, i));
    ps.push_back(make_particle(moved(gt, {-0.08f, 0.04f, 0.0f}, glm::vec3(0.0f)), i, i));
  }
  const auto f0 = rf.view();
  std::vector<gpu::TileScore> full;
  std::vector<bool> inside;
  for (const auto& p : ps) {
    full.push_back(reference::full_resolution_score(f0, p));
    // The comparison holds where the footprint is inside the image (see full_resolution_score):
    // nothing rendered on the image border.
    const DepthImage img = cpu_render_image(rf.lods[p.meta.y], pose_of(p), rf.frame.K);
    bool border = false;
    for (int x = 0; x < img.width; ++x) border = border || img.at(x, 0) > 0 || img.at(x, img.height - 1) > 0;
    for (int y = 0; y < img.height; ++y) border = border || img.at(0, y) > 0 || img.at(img.width - 1, y) > 0;
    inside.push_back(!border);
  }
  // Tolerance: the tile estimates each fraction of W from its samples (n_b about 1700-2000 of the
  // box's pixels at T = 64 here, n_r about 1000-1700), so sampling error dominates. With
  // independent samples its standard error is sqrt(p (1 - p) / n) per term, at most about 0.024
  // for both terms together at T = 64; a regular grid does no worse on these regions. Per
  // particle |dW| <= 4 se + 0.005 (the 0.005: depth is read at the nearest pixel centre, up to
  // half a pixel from where the tile was rendered, which the binomial model does not cover); over
  // all particles max |dW| <= 0.05 (about 2 worst-case se) at T = 64, scaled as se by 64 / T.
  uint32_t left_image = 0;
  for (bool in : inside) left_image += !in;
  MESSAGE(left_image, " of ", ps.size(), " particles leave the image and are not compared");
  for (uint32_t T : {32u, 64u, 128u}) {
    auto f = rf.view();
    f.params.tile_size = T;
    const auto wins = reference::windows(f, ps);
    const auto tiles = reference::render_tiles(f, ps, wins);
    const auto tiled = reference::scores(f, ps, wins, tiles);
    double max_dw = 0, max_box = 0, max_hyp = 0, max_ratio = 0;
    for (size_t k = 0; k < ps.size(); ++k) {
      if (!inside[k]) continue;
      const auto& a = tiled[k];
      const auto& b = full[k];
      REQUIRE(a.n_b > 0);
      REQUIRE(b.n_b > 0);
      REQUIRE(a.n_r > 0);
      const double box_t = double(a.n_in_box) / a.n_b, box_f = double(b.n_in_box) / b.n_b;
      const double hyp_t = double(a.n_in) / a.n_r, hyp_f = double(b.n_in) / b.n_r;
      const double dw = std::abs(double(a.weight.x) - double(b.weight.x));
      const double se = std::sqrt(box_f * (1 - box_f) / a.n_b) + std::sqrt(hyp_f * (1 - hyp_f) / a.n_r);
      INFO("T = ", T, ", particle ", k, ": W tiled ", a.weight.x, ", full ", b.weight.x, ", se ", se, ", n_b ",
           a.n_b, " / ", b.n_b, ", n_r ", a.n_r, " / ", b.n_r);
      CHECK(dw <= 4 * se + 0.005);
      max_dw = std::max(max_dw, dw);
      max_box = std::max(max_box, std::abs(box_t - box_f));
      max_hyp = std::max(max_hyp, std::abs(hyp_t - hyp_f));
      max_ratio = std::max(max_ratio, dw / std::max(se, 1e-9));
    }
    MESSAGE("T = ", T, ": max |W_tiled - W_full| = ", max_dw, " (box term ", max_box, ", hypothesis term ",
            max_hyp, "), max |dW| / binomial se = ", max_ratio);
    CHECK(max_dw <= 0.05 * 64.0 / T);
  }
}

TEST_CASE("filter reference: score edge cases") {
  RealFrame rf;
  const glm::mat4& gt = rf.frame.gt[0].T_cam_obj;
  const float b = static_cast<float>(rf.params.beta), g = static_cast<float>(rf.params.gamma);
  auto score_one = [&](const gpu::Particle& p, const glm::vec4& rect) {
    rf.boxes[0].rect = rect;
    const auto f = rf.view();
    const std::vector<gpu::Particle> ps = {p};
    const auto wins = reference::windows(f, ps);
    const auto tiles = reference::render_tiles(f, ps, wins);
    return std::pair(reference::scores(f, ps, wins, tiles)[0], reference::full_resolution_score(f, p));
  };
  const glm::vec4 gt_box = rf.boxes[0].rect;

  SUBCASE("an empty box: n_b = 0, the first term is 0") {
    const auto [t, fr] = score_one(make_particle(gt, 0, 0), glm::vec4(300, 200, 300, 200));
    for (const auto& s : {t, fr}) {
      CHECK(s.n_b == 0);
      CHECK(s.n_in_box == 0);
      REQUIRE(s.n_r > 0);
      CHECK(s.n_in > 0);
      CHECK(s.weight.x == b * (static_cast<float>(s.n_in) / static_cast<float>(s.n_r)) + g * 0.9f);
    }
  }
  SUBCASE("a box outside the image") {
    const auto [t, fr] = score_one(make_particle(gt, 0, 0), glm::vec4(700, 500, 760, 560));
    for (const auto& s : {t, fr}) {
      CHECK(s.n_b == 0);
      CHECK(s.n_in_box == 0);
      CHECK(s.n_in > 0);
    }
    CHECK(t.weight.x == b * (static_cast<float>(t.n_in) / static_cast<float>(t.n_r)) + g * 0.9f);
  }
  SUBCASE("a particle behind the camera: n_r = 0, the window is the box") {
    const glm::mat4 behind = moved(gt, {0.0f, 0.0f, -2.0f * gt[3].z}, glm::vec3(0.0f));
    const gpu::Particle p = make_particle(behind, 0, 0);
    rf.boxes[0].rect = gt_box;
    const auto win = reference::windows(rf.view(), std::vector<gpu::Particle>{p})[0];
    const float side = std::max(gt_box.z - gt_box.x, gt_box.w - gt_box.y);
    CHECK(win.z == side);
    const auto [t, fr] = score_one(p, gt_box);
    for (const auto& s : {t, fr}) {
      CHECK(s.n_r == 0);
      CHECK(s.n_in == 0);
      CHECK(s.n_b > 0);
      CHECK(s.weight.x == g * 0.9f);
    }
  }
  SUBCASE("an empty box and a particle behind the camera: an empty window renders nothing") {
    const gpu::Particle p = make_particle(moved(gt, {0.0f, 0.0f, -2.0f * gt[3].z}, glm::vec3(0.0f)), 0, 0);
    const auto [t, fr] = score_one(p, glm::vec4(300, 200, 300, 200));
    CHECK(t.n_r == 0);
    CHECK(t.n_b == 0);
    CHECK(t.weight.x == g * 0.9f);
    CHECK(fr.weight.x == g * 0.9f);
  }
}
