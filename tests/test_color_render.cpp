// The colour renderer: its CPU reference against analytic values (flat, lit, textured quads), the
// depth reference (cpu_raster), and the GPU path against the CPU reference on the real models.
#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <stdexcept>

#include <glm/gtc/quaternion.hpp>
#include <opencv2/imgcodecs.hpp>

#include "sand/engine/color_renderer.hpp"
#include "sand/engine/cpu_raster.hpp"
#include "sand/engine/error.hpp"
#include "sand/io/bop.hpp"
#include "test_support.hpp"

using namespace sand;

namespace {

// Independent of the implementation: the IEC 61966-2-1 encoding in double, rounded to nearest.
int expected_srgb8(double linear) {
  linear = std::clamp(linear, 0.0, 1.0);
  const double s = linear <= 0.0031308 ? 12.92 * linear : 1.055 * std::pow(linear, 1.0 / 2.4) - 0.055;
  return static_cast<int>(std::floor(s * 255.0 + 0.5));
}

// A square of side 2 * half at depth z facing the camera (normal -z), uv (0,0) at the top left
// corner (glTF: v = 0 at the top row; the camera's y points down).
Mesh quad(float half, float z, bool normals = true) {
  Mesh m;
  m.name = "quad";
  m.positions = {{-half, -half, z}, {half, -half, z}, {half, half, z}, {-half, half, z}};
  m.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  m.indices = {0, 1, 2, 0, 2, 3};
  if (normals) m.normals.assign(4, glm::vec3(0, 0, -1));
  return m;
}

// 100 x 100 pixels with the quad of half side 0.5 at z = 1 covering exactly pixels [0, 100):
// pixel i's centre sits at x = (i - 49.5) / 100, i.e. at u = (i + 0.5) / 100.
const Intrinsics k_square{{100, 100, 49.5, 49.5}, 100, 100};

const Intrinsics k_ycbv{{1066.778, 1067.487, 312.9869, 241.3109}, 640, 480};

size_t px(const ColorImage& img, int x, int y) { return static_cast<size_t>(y) * img.width + x; }

glm::mat4 translation(glm::vec3 t) {
  glm::mat4 T(1.0f);
  T[3] = glm::vec4(t, 1.0f);
  return T;
}

// A real YCB-V pose (frame 1 of assets/ycbv-real, gelatin box), metres.
glm::mat4 ycbv_pose(const double R[9], const double t_mm[3]) {
  glm::mat4 T(1.0f);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) T[c][r] = static_cast<float>(R[3 * r + c]);
  T[3] = glm::vec4(static_cast<float>(t_mm[0] / 1000), static_cast<float>(t_mm[1] / 1000),
                   static_cast<float>(t_mm[2] / 1000), 1.0f);
  return T;
}

const double k_R8[9] = {0.023388461238133155, -0.6309259097300829, 0.7754917946168369,
                        0.9331277258632086,   -0.2646079492419404, -0.24342225948802707,
                        0.35878191775210355,  0.7293255835844041,  0.5825453120678373};
const double k_t8[3] = {-30.632231140806272, -8.03169956929697, 592.6409962060181};

}  // namespace

TEST_CASE("sRGB transfer functions round-trip every 8-bit value") {
  for (int i = 0; i < 256; ++i) {
    const float lin = srgb_to_linear(static_cast<float>(i) / 255.0f);
    CHECK(quantize_srgb(lin) == i);
    CHECK(expected_srgb8(lin) == i);
  }
  CHECK(quantize_srgb(-1.0f) == 0);
  CHECK(quantize_srgb(2.0f) == 255);
  CHECK(quantize_srgb(std::nanf("")) == 0);
}

TEST_CASE("CPU colour: a flat quad under a directional light has the analytic colour") {
  Mesh m = quad(0.5f, 1.0f);
  m.base_color_factor = {0.5f, 0.25f, 1.0f, 1.0f};
  SUBCASE("vertex normals") {}
  SUBCASE("face normals, and the back face (two-sided)") {
    m.normals.clear();
    std::swap(m.indices[1], m.indices[2]);
    std::swap(m.indices[4], m.indices[5]);
  }
  SUBCASE("white vertex colours change nothing") { m.colors.assign(4, glm::vec4(1.0f)); }
  const std::vector<Mesh> meshes{m};
  const std::vector<SceneObject> objects{{0, glm::mat4(1.0f)}};
  Lighting lighting;
  lighting.ambient = glm::vec3(0.1f, 0.2f, 0.05f);
  const double theta = 0.6;  // light travels into the scene at 0.6 rad from the optical axis
  lighting.lights.push_back({Light::Type::directional,
                             {0.0f, static_cast<float>(std::sin(theta)), static_cast<float>(std::cos(theta))},
                             {0.8f, 0.6f, 0.4f}});
  const glm::dvec3 albedo(0.5, 0.25, 1.0), ambient(lighting.ambient), colour(lighting.lights[0].color);
  const glm::dvec3 radiance = albedo * (ambient + std::cos(theta) * colour);
  const ColorImage img = cpu_render_color(meshes, k_square, objects, lighting);
  REQUIRE(img.rgb.size() == 100u * 100u * 3u);
  size_t wrong = 0;
  for (int y = 0; y < 100; ++y)
    for (int x = 0; x < 100; ++x) {
      const size_t i = px(img, x, y);
      for (int c = 0; c < 3; ++c) wrong += img.rgb[i * 3 + c] != expected_srgb8(radiance[c]);
      wrong += img.label[i] != 1;
      wrong += std::abs(img.depth[i] - 1.0f) > 1e-6f;
    }
  CHECK(wrong == 0);
}

TEST_CASE("CPU colour: vertex colours are linear and interpolated") {
  Mesh m = quad(0.5f, 1.0f);
  m.colors = {{1, 0, 0, 1}, {1, 0, 0, 1}, {0, 0, 1, 1}, {0, 0, 1, 1}};  // red top, blue bottom
  const std::vector<Mesh> meshes{m};
  const std::vector<SceneObject> objects{{0, glm::mat4(1.0f)}};
  Lighting lighting;
  lighting.ambient = glm::vec3(1.0f);
  const ColorImage img = cpu_render_color(meshes, k_square, objects, lighting);
  for (int y : {0, 30, 49, 77, 99}) {
    const double t = (y + 0.5) / 100.0;  // v at the pixel centre: affine, the quad is fronto-parallel
    const size_t i = px(img, 40, y);
    CHECK(img.rgb[i * 3 + 0] == expected_srgb8(1.0 - t));
    CHECK(img.rgb[i * 3 + 1] == 0);
    CHECK(img.rgb[i * 3 + 2] == expected_srgb8(t));
  }
}

TEST_CASE("CPU colour: a point light has no fall-off and points from the surface to the light") {
  const std::vector<Mesh> meshes{quad(0.5f, 1.0f)};
  const std::vector<SceneObject> objects{{0, glm::mat4(1.0f)}};
  Lighting lighting;
  lighting.ambient = glm::vec3(0.0f);
  const glm::dvec3 L(0.3, -0.2, 0.4);  // in front of the quad, off axis
  lighting.lights.push_back({Light::Type::point, glm::vec3(L), glm::vec3(1.0f)});
  const ColorImage img = cpu_render_color(meshes, k_square, objects, lighting);
  for (auto [x, y] : {std::pair{0, 0}, {20, 70}, {80, 30}, {99, 99}}) {
    const glm::dvec3 p((x - 49.5) / 100.0, (y - 49.5) / 100.0, 1.0);
    const double ndotl = glm::dot(glm::dvec3(0, 0, -1), glm::normalize(L - p));
    CHECK(img.rgb[px(img, x, y) * 3] == expected_srgb8(ndotl));
  }
  // A light behind the surface (seen from the camera's side) adds nothing.
  lighting.lights[0].vector = glm::vec3(0.0f, 0.0f, 3.0f);
  const ColorImage dark = cpu_render_color(meshes, k_square, objects, lighting);
  CHECK(std::all_of(dark.rgb.begin(), dark.rgb.end(), [](uint8_t v) { return v == 0; }));
}

TEST_CASE("CPU colour: a textured quad shows its texels, bilinear on linear values with repeat") {
  Texture tex;
  tex.width = tex.height = 100;
  tex.rgba.resize(100 * 100 * 4);
  for (size_t i = 0; i < tex.rgba.size(); ++i) tex.rgba[i] = static_cast<uint8_t>((i * 7919 + i / 400 * 13) % 256);
  SUBCASE("texel centres give the texel") {
    for (auto [x, y] : {std::pair{0, 0}, {99, 0}, {17, 63}, {99, 99}}) {
      const glm::vec3 c = sample_texture_linear(tex, {(static_cast<float>(x) + 0.5f) / 100.0f, (static_cast<float>(y) + 0.5f) / 100.0f});
      const uint8_t* t = &tex.rgba[(static_cast<size_t>(y) * 100 + x) * 4];
      for (int k = 0; k < 3; ++k) CHECK(quantize_srgb(c[k]) == t[k]);
    }
  }
  SUBCASE("between texels: the mean of the linear values; u = 0 wraps to the last column") {
    const auto lin = [&](int x, int y, int k) {
      return srgb_to_linear(tex.rgba[(static_cast<size_t>(y) * 100 + x) * 4 + k] / 255.0f);
    };
    const glm::vec3 mid = sample_texture_linear(tex, {0.2f, 0.555f});  // between columns 19 and 20
    const glm::vec3 wrap = sample_texture_linear(tex, {0.0f, 0.555f});  // between columns 99 and 0
    for (int k = 0; k < 3; ++k) {
      CHECK(mid[k] == doctest::Approx(0.5 * (lin(19, 55, k) + lin(20, 55, k))).epsilon(1e-4));
      CHECK(wrap[k] == doctest::Approx(0.5 * (lin(99, 55, k) + lin(0, 55, k))).epsilon(1e-4));
    }
  }
  SUBCASE("a fronto-parallel quad maps texel (i, j) to pixel (i, j)") {
    Mesh m = quad(0.5f, 1.0f);
    m.base_color_texture = tex;
    const std::vector<Mesh> meshes{m};
    const std::vector<SceneObject> objects{{0, glm::mat4(1.0f)}};
    Lighting lighting;
    lighting.ambient = glm::vec3(1.0f);
    const ColorImage img = cpu_render_color(meshes, k_square, objects, lighting);
    size_t wrong = 0;
    for (size_t i = 0; i < 100 * 100; ++i)
      for (size_t k = 0; k < 3; ++k) wrong += img.rgb[i * 3 + k] != tex.rgba[i * 4 + k];
    CHECK(wrong == 0);
  }
}

TEST_CASE("CPU colour: depth is cpu_raster's, labels pick the nearer object, background fills") {
  const Mesh box = load_mesh(test::assets() / "ycbv-real/models/obj_000008.glb");
  const glm::mat4 T = ycbv_pose(k_R8, k_t8);
  const glm::mat4 T_near = translation({0.03f, 0.01f, -0.05f}) * T;  // overlaps the first, nearer
  const std::vector<Mesh> meshes{box};
  Lighting lighting;
  lighting.lights.push_back({Light::Type::directional, {0.2f, 0.3f, 1.0f}, glm::vec3(0.7f)});
  ColorRenderOptions options;
  options.background = {10, 20, 30};
  const DepthImage far_depth = cpu_render_image(box, T, k_ycbv);
  const DepthImage near_depth = cpu_render_image(box, T_near, k_ycbv);

  SUBCASE("one object: bit-identical depth") {
    const std::vector<SceneObject> objects{{0, T}};
    const ColorImage img = cpu_render_color(meshes, k_ycbv, objects, lighting, options);
    size_t covered = 0, wrong = 0;
    for (size_t i = 0; i < img.depth.size(); ++i) {
      covered += img.depth[i] > 0;
      wrong += img.depth[i] != far_depth.depth[i];
      wrong += img.label[i] != (far_depth.depth[i] > 0 ? 1 : 0);
      if (img.label[i] == 0)
        wrong += img.rgb[i * 3] != 10 || img.rgb[i * 3 + 1] != 20 || img.rgb[i * 3 + 2] != 30;
    }
    CHECK(covered > 5000);
    CHECK(wrong == 0);
  }
  SUBCASE("two overlapping objects, in either order") {
    for (const bool near_first : {false, true}) {
      CAPTURE(near_first);
      const std::vector<SceneObject> objects = near_first ? std::vector<SceneObject>{{0, T_near}, {0, T}}
                                                          : std::vector<SceneObject>{{0, T}, {0, T_near}};
      const uint16_t near_label = near_first ? 1 : 2, far_label = near_first ? 2 : 1;
      const ColorImage img = cpu_render_color(meshes, k_ycbv, objects, lighting, options);
      size_t overlap = 0, wrong = 0;
      for (size_t i = 0; i < img.depth.size(); ++i) {
        const float a = far_depth.depth[i], b = near_depth.depth[i];
        const float nearest = a == 0 ? b : b == 0 ? a : std::min(a, b);
        wrong += img.depth[i] != nearest;
        if (a > 0 && b > 0) {
          ++overlap;
          if (a != b) wrong += img.label[i] != (b < a ? near_label : far_label);
        } else {
          wrong += img.label[i] != (b > 0 ? near_label : a > 0 ? far_label : 0);
        }
      }
      CHECK(overlap > 1000);
      CHECK(wrong == 0);
    }
  }
}

TEST_CASE("CPU colour: bad arguments throw") {
  const std::vector<Mesh> meshes{quad(0.5f, 1.0f)};
  Lighting lighting;
  CHECK_THROWS_AS(cpu_render_color(meshes, k_square, std::vector<SceneObject>{{1, glm::mat4(1.0f)}}, lighting),
                  std::invalid_argument);
  const Intrinsics empty{{100, 100, 0, 0}, 0, 10};
  CHECK_THROWS_AS(cpu_render_color(meshes, empty, {}, lighting), std::invalid_argument);
  lighting.lights.resize(Lighting::kMaxLights + 1);
  CHECK_THROWS_AS(cpu_render_color(meshes, k_square, {}, lighting), std::invalid_argument);
  lighting.lights.resize(Lighting::kMaxLights);
  CHECK_NOTHROW(cpu_render_color(meshes, k_square, {}, lighting));
}

// ---- GPU path against the CPU reference -----------------------------------------------------

namespace {

// Where the GPU and the CPU reference disagree. Rasterisation differs at edges (fixed-point
// vertex positions against double edge functions), so a disagreement in label or depth counts as
// an edge when a neighbouring sample of the other render explains it (same label / depth within
// 1 mm); anything else is an error. Colour is compared on interior pixels only (same label in
// both renders at the pixel and its 8 neighbours).
struct ColorDiff {
  size_t pixels = 0, both = 0, label_edge = 0, label_error = 0, depth_edge = 0, depth_error = 0;
  double max_depth_error = 0;  // over both-covered, same-label pixels that are not depth edges
  size_t interior = 0, within_1 = 0, within_2 = 0;
  size_t colour_edge = 0;   // > 2 LSB off, but within 2 LSB of a neighbouring CPU pixel
  size_t colour_error = 0;  // > 2 LSB off every CPU pixel of the 3x3 neighbourhood
  int max_colour_diff = 0;  // largest channel difference on interior pixels
  double fraction(size_t n) const { return interior ? static_cast<double>(n) / static_cast<double>(interior) : 0.0; }
};

// The tolerance. Geometry: no unexplained label or depth disagreement, depth within 1 mm where
// both renders see the same object, at most 2% of the covered pixels on a label edge. Colour:
// the two renderers quantise the same way (quantize_srgb), so two near-equal radiances can round
// one LSB apart; the GPU's float interpolation and its fixed-point texture filter weights add
// at most about one more: at least 99.5% of the interior pixels within 1 LSB, every one within
// 2 LSB unless a neighbouring CPU pixel is (a pixel taken by the adjacent triangle across a
// crease of face normals or a texture seam), and those at most 0.5%.
bool within_tolerance(const ColorDiff& d) {
  return d.label_error == 0 && d.depth_error == 0 && d.max_depth_error <= 1e-3 && d.label_edge <= d.both / 50 &&
         d.fraction(d.within_1) >= 0.995 && d.colour_error == 0 && d.fraction(d.colour_edge) <= 0.005;
}

ColorDiff compare(const ColorImage& gpu, const ColorImage& cpu) {
  REQUIRE(gpu.width == cpu.width);
  REQUIRE(gpu.height == cpu.height);
  ColorDiff d;
  const int W = cpu.width, H = cpu.height;
  const auto idx = [&](int x, int y) { return static_cast<size_t>(y) * W + x; };
  // Does a pixel of `img` in the 3x3 neighbourhood of (x, y) satisfy `pred`?
  const auto any_neighbour = [&](const ColorImage& img, int x, int y, auto pred) {
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int u = x + dx, v = y + dy;
        if (u >= 0 && v >= 0 && u < W && v < H && pred(img, idx(u, v))) return true;
      }
    return false;
  };
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const size_t i = idx(x, y);
      ++d.pixels;
      const uint16_t lg = gpu.label[i], lc = cpu.label[i];
      if (lg != lc) {
        const bool explained = any_neighbour(cpu, x, y, [&](const ColorImage& c, size_t j) { return c.label[j] == lg; }) ||
                               any_neighbour(gpu, x, y, [&](const ColorImage& g, size_t j) { return g.label[j] == lc; });
        ++(explained ? d.label_edge : d.label_error);
        continue;
      }
      if (lc == 0) continue;
      ++d.both;
      const float zg = gpu.depth[i];
      const double err = std::abs(zg - cpu.depth[i]);
      if (err > 1e-3) {
        const bool explained = any_neighbour(cpu, x, y, [&](const ColorImage& c, size_t j) {
          return c.label[j] != 0 && std::abs(c.depth[j] - zg) <= 1e-3;
        });
        ++(explained ? d.depth_edge : d.depth_error);
        continue;
      }
      d.max_depth_error = std::max(d.max_depth_error, err);
      const bool interior = !any_neighbour(cpu, x, y, [&](const ColorImage& c, size_t j) { return c.label[j] != lc; }) &&
                            !any_neighbour(gpu, x, y, [&](const ColorImage& g, size_t j) { return g.label[j] != lc; });
      if (!interior) continue;
      const auto colour_diff = [&](size_t j) {
        int diff = 0;
        for (size_t c = 0; c < 3; ++c) diff = std::max(diff, std::abs(int(gpu.rgb[i * 3 + c]) - int(cpu.rgb[j * 3 + c])));
        return diff;
      };
      const int diff = colour_diff(i);
      ++d.interior;
      d.within_1 += diff <= 1;
      d.within_2 += diff <= 2;
      d.max_colour_diff = std::max(d.max_colour_diff, diff);
      if (diff > 2) {
        const bool explained = any_neighbour(cpu, x, y, [&](const ColorImage&, size_t j) { return colour_diff(j) <= 2; });
        ++(explained ? d.colour_edge : d.colour_error);
      }
    }
  return d;
}

void report(const std::string& what, const ColorDiff& d) {
  MESSAGE(what << ": " << d.both << " px covered by both, label edges " << d.label_edge << " errors "
                << d.label_error << ", depth edges " << d.depth_edge << " errors " << d.depth_error
                << " max " << d.max_depth_error * 1e3 << " mm; colour on " << d.interior << " interior px: <= 1 LSB "
                << 100.0 * d.fraction(d.within_1) << "%, <= 2 LSB " << 100.0 * d.fraction(d.within_2)
                << "%, > 2 LSB explained by a neighbour " << d.colour_edge << ", unexplained " << d.colour_error
                << ", max " << d.max_colour_diff << " LSB");
}

Lighting two_lights() {
  Lighting l;
  l.ambient = glm::vec3(0.25f, 0.25f, 0.3f);
  l.lights.push_back({Light::Type::directional, glm::normalize(glm::vec3(0.3f, 0.5f, 1.0f)), {0.8f, 0.75f, 0.7f}});
  l.lights.push_back({Light::Type::point, {-0.4f, -0.3f, 0.1f}, {0.3f, 0.35f, 0.45f}});
  return l;
}

}  // namespace

TEST_CASE("GPU colour renderer matches the CPU reference on the real textured YCB-V frame") {
  const BopDataset ds(test::ycbv());
  const Frame f = ds.load_frame(0, 1);
  std::vector<Mesh> meshes;
  std::vector<SceneObject> objects;
  for (uint32_t i = 0; i < f.gt.size(); ++i) {
    meshes.push_back(load_mesh(ds.model_path(f.gt[i].obj_id)));
    objects.push_back({i, f.gt[i].T_cam_obj});
  }
  REQUIRE(std::any_of(meshes.begin(), meshes.end(), [](const Mesh& m) { return m.base_color_texture.has_value(); }));
  ColorRenderer renderer(test::gpu(), meshes, f.K.width, f.K.height);
  const Lighting lighting = two_lights();
  ColorRenderOptions options;
  options.background = {40, 50, 60};
  const ColorImage cpu = cpu_render_color(meshes, f.K, objects, lighting, options);
  const ColorImage gpu = renderer.render(f.K, objects, lighting, options);
  const ColorDiff d = compare(gpu, cpu);
  report("ycbv frame 1", d);
  CHECK(d.both > 50000);
  CHECK(within_tolerance(d));
  size_t background_wrong = 0;
  for (size_t i = 0; i < gpu.label.size(); ++i)
    if (gpu.label[i] == 0)
      background_wrong += gpu.rgb[i * 3] != 40 || gpu.rgb[i * 3 + 1] != 50 || gpu.rgb[i * 3 + 2] != 60 || gpu.depth[i] != 0;
  CHECK(background_wrong == 0);

  SUBCASE("the comparison catches a wrong light colour") {
    Lighting wrong = lighting;
    wrong.lights[0].color.g *= 0.9f;
    const ColorDiff dw = compare(renderer.render(f.K, objects, wrong, options), cpu);
    report("ycbv frame 1, wrong light", dw);
    CHECK(dw.label_error == 0);  // the geometry still agrees: the colour test must catch it
    CHECK(dw.depth_error == 0);
    CHECK_FALSE(within_tolerance(dw));
  }
  SUBCASE("a smaller image than the maximum, objects in reverse order") {
    Intrinsics half = f.K;
    half.width = 320;
    half.height = 240;
    half.cam = {f.K.cam.fx / 2, f.K.cam.fy / 2, (f.K.cam.cx + 0.5) / 2 - 0.5, (f.K.cam.cy + 0.5) / 2 - 0.5};
    const std::vector<SceneObject> reversed(objects.rbegin(), objects.rend());
    const ColorDiff dh = compare(renderer.render(half, reversed, lighting, options),
                                 cpu_render_color(meshes, half, reversed, lighting, options));
    report("ycbv frame 1, 320x240", dh);
    CHECK(dh.both > 12000);
    CHECK(within_tolerance(dh));
  }
}

TEST_CASE("GPU colour renderer matches the CPU reference on LM-O vertex-coloured models") {
  std::vector<Mesh> meshes;
  for (const char* id : {"obj_000001", "obj_000005", "obj_000006"})
    meshes.push_back(load_mesh(test::assets() / "lmo-models/models" / (std::string(id) + ".ply")));
  REQUIRE(!meshes[0].colors.empty());
  // The face-normal path (the GPU unshares the vertices) on a mesh of 2000 facets: the full mesh's
  // facets are smaller than a pixel, so which one a sample lands on (and its normal) would differ
  // between the renderers without a neighbouring pixel showing the same facet.
  meshes[2] = simplify_mesh(meshes[2], LodOptions{2000});
  REQUIRE(meshes[2].normals.empty());
  meshes[2].base_color_factor = {0.6f, 0.8f, 0.4f, 1.0f};
  const Intrinsics K{{572.4114, 573.57043, 325.2611, 242.04899}, 640, 480};
  std::mt19937 rng(7);
  std::normal_distribution<float> g;
  std::vector<SceneObject> objects;
  const glm::vec3 centres[] = {{-0.08f, 0.02f, 0.7f}, {0.05f, -0.04f, 0.75f}, {0.06f, 0.07f, 0.65f},
                               {-0.02f, -0.06f, 0.6f}};
  for (uint32_t i = 0; i < 4; ++i) {
    glm::mat4 T = glm::mat4_cast(glm::normalize(glm::quat(g(rng), g(rng), g(rng), g(rng))));
    T[3] = glm::vec4(centres[i], 1.0f);
    objects.push_back({i % 3, T});
  }
  ColorRenderer renderer(test::gpu(), meshes, K.width, K.height);
  const Lighting lighting = two_lights();
  const ColorImage cpu = cpu_render_color(meshes, K, objects, lighting);
  const ColorDiff d = compare(renderer.render(K, objects, lighting), cpu);
  report("lmo", d);
  CHECK(d.both > 15000);
  CHECK(within_tolerance(d));
}

TEST_CASE("GPU colour renderer: bad arguments throw") {
  const std::vector<Mesh> meshes{quad(0.5f, 1.0f)};
  ColorRenderer renderer(test::gpu(), meshes, 100, 100);
  Lighting lighting;
  const std::vector<SceneObject> bad{{1, glm::mat4(1.0f)}};
  CHECK_THROWS_AS(renderer.render(k_square, bad, lighting), std::invalid_argument);
  Intrinsics big = k_square;
  big.width = 101;
  CHECK_THROWS_AS(renderer.render(big, {}, lighting), std::invalid_argument);
  lighting.lights.resize(Lighting::kMaxLights + 1);
  CHECK_THROWS_AS(renderer.render(k_square, {}, lighting), std::invalid_argument);
  CHECK_THROWS_AS(ColorRenderer(test::gpu(), meshes, 0, 10), Error);
  const std::vector<Mesh> none;
  CHECK_THROWS_AS(ColorRenderer(test::gpu(), none, 10, 10), Error);
}

TEST_CASE("cli: sand render --color draws the ground-truth poses where the BOP masks are") {
  const auto dir = test::temp_dir("render_color");
  const auto png = dir / "color.png";
  std::string out;
  const int rc = test::run_sand("render --validation --dataset " + test::ycbv() + " --scene 0 --frame 1 --out " +
                                    (dir / "atlas.png").string() + " --color " + png.string(),
                                out);
  INFO(out);
  REQUIRE(rc == 0);
  CHECK(out.find("[vulkan]") == std::string::npos);
  CHECK(out.find("colour render of 3 objects") != std::string::npos);
  const cv::Mat img = cv::imread(png.string(), cv::IMREAD_COLOR);
  REQUIRE(img.cols == 640);
  REQUIRE(img.rows == 480);
  // The rendered silhouettes against the union of the objects' full masks (BOP rendered them from
  // the same models at the same poses); the background is black and no object is black all over.
  size_t both = 0, either = 0;
  cv::Mat masks = cv::Mat::zeros(480, 640, CV_8U);
  for (const char* m : {"000001_000000.png", "000001_000001.png", "000001_000002.png"})
    masks |= cv::imread(test::ycbv() + "/test/000000/mask/" + m, cv::IMREAD_GRAYSCALE);
  for (int y = 0; y < 480; ++y)
    for (int x = 0; x < 640; ++x) {
      const cv::Vec3b c = img.at<cv::Vec3b>(y, x);
      const bool drawn = c[0] || c[1] || c[2], masked = masks.at<uint8_t>(y, x) > 0;
      both += drawn && masked;
      either += drawn || masked;
    }
  REQUIRE(either > 0);
  CHECK(static_cast<double>(both) / static_cast<double>(either) > 0.97);
}
