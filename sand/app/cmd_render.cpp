// `sand render`: the ground-truth poses of a BOP frame (and perturbed copies) rendered by the
// tiled renderer into an atlas PNG, plus how well each ground-truth render agrees with the real
// depth.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

#include <glm/gtc/quaternion.hpp>
#include <opencv2/imgproc.hpp>

#include "common.hpp"
#include "sand/engine/color_renderer.hpp"
#include "sand/engine/error.hpp"
#include "sand/engine/footprint.hpp"
#include "sand/engine/tile_renderer.hpp"
#include "sand/io/bop.hpp"

namespace sand::app {

namespace {

struct RenderArgs {
  DeviceFlags device;
  std::string dataset, out;
  int scene = 0, frame = 1;
  int perturb = 0;
  double sigma_t = 0.01, sigma_r_deg = 5.0;
  uint32_t tile = 128, seed = 1;
  size_t lod_triangles = 1000;
  bool full_mesh = false;
  std::string color_out;  // --color: colour render of the ground-truth poses
  int color_runs = 1;
};

glm::mat4 perturbed(const glm::mat4& T, std::mt19937& rng, double sigma_t, double sigma_r) {
  std::normal_distribution<double> g;
  const glm::dvec3 axis_angle(g(rng) * sigma_r, g(rng) * sigma_r, g(rng) * sigma_r);
  const double angle = glm::length(axis_angle);
  glm::mat4 R(1.0f);
  if (angle > 0) R = glm::mat4_cast(glm::angleAxis(static_cast<float>(angle), glm::vec3(axis_angle / angle)));
  glm::mat4 out = T * R;  // rotate about the object's own origin
  out[3] += glm::vec4(static_cast<float>(g(rng) * sigma_t), static_cast<float>(g(rng) * sigma_t),
                      static_cast<float>(g(rng) * sigma_t), 0.0f);
  return out;
}

// Fraction of pixels of the ground-truth render (full resolution) whose depth is within 1 cm of
// the real depth, over rendered pixels with valid real depth (`all`) and over those also in the
// object's visible mask (`visible`, -1 without a mask).
struct Agreement {
  double all = 0, visible = -1;
  size_t pixels = 0;
};

Agreement agreement(std::span<const float> tile, const Window& win, uint32_t S, const Frame& f, const cv::Mat& mask) {
  size_t n = 0, good = 0, nv = 0, goodv = 0;
  const int u0 = static_cast<int>(std::lround(win.u0 + 0.5)), v0 = static_cast<int>(std::lround(win.v0 + 0.5));
  for (uint32_t b = 0; b < S; ++b)
    for (uint32_t a = 0; a < S; ++a) {
      const int u = u0 + static_cast<int>(a), v = v0 + static_cast<int>(b);
      if (u < 0 || v < 0 || u >= f.K.width || v >= f.K.height) continue;
      const float r = tile[b * S + a], o = f.depth.at(u, v);
      if (r <= 0 || o <= 0) continue;
      const bool ok = std::abs(r - o) < 0.01f;
      ++n;
      good += ok;
      if (!mask.empty() && mask.at<uint8_t>(v, u)) {
        ++nv;
        goodv += ok;
      }
    }
  Agreement a;
  a.pixels = n;
  a.all = n ? static_cast<double>(good) / static_cast<double>(n) : 0.0;
  if (!mask.empty()) a.visible = nv ? static_cast<double>(goodv) / static_cast<double>(nv) : 0.0;
  return a;
}

cv::Mat atlas_image(const TileRenderer& r, uint32_t count) {
  const uint32_t T = r.tile_size();
  const uint32_t cols = static_cast<uint32_t>(std::ceil(std::sqrt(static_cast<double>(count))));
  const uint32_t rows = (count + cols - 1) / cols;
  cv::Mat depth(static_cast<int>(rows * (T + 2)), static_cast<int>(cols * (T + 2)), CV_32F, cv::Scalar(0));
  float z_min = 1e9f, z_max = 0;
  for (uint32_t k = 0; k < count; ++k) {
    const auto t = r.tile(k);
    cv::Mat tile(static_cast<int>(T), static_cast<int>(T), CV_32F, const_cast<float*>(t.data()));
    tile.copyTo(depth(cv::Rect(static_cast<int>((k % cols) * (T + 2) + 1), static_cast<int>((k / cols) * (T + 2) + 1),
                               static_cast<int>(T), static_cast<int>(T))));
    for (float z : t)
      if (z > 0) { z_min = std::min(z_min, z); z_max = std::max(z_max, z); }
  }
  if (z_max <= 0) z_min = z_max = 1;
  return colorize_depth(depth, z_min, z_max);
}

// The frame's ground-truth poses drawn by the colour renderer (full meshes, textures or vertex
// colours, an ambient term and two lights), written as a PNG next to the real image for a look.
void render_color(const RenderArgs& a, const Context& ctx, const Frame& f, const std::vector<Mesh>& full) {
  std::vector<SceneObject> objects;
  for (uint32_t i = 0; i < f.gt.size(); ++i) objects.push_back({i, f.gt[i].T_cam_obj});
  Lighting lighting;
  lighting.ambient = glm::vec3(0.35f);
  lighting.lights.push_back({Light::Type::directional, glm::normalize(glm::vec3(0.3f, 0.6f, 1.0f)), glm::vec3(0.75f)});
  lighting.lights.push_back({Light::Type::point, {-0.5f, -0.5f, 0.0f}, glm::vec3(0.25f)});
  ColorRenderer renderer(ctx, full, f.K.width, f.K.height);
  ColorImage img;
  double best = 1e30, total = 0;
  for (int r = 0; r < a.color_runs; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    img = renderer.render(f.K, objects, lighting);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    best = std::min(best, ms);
    total += ms;
  }
  cv::Mat rgb(img.height, img.width, CV_8UC3, img.rgb.data()), bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  write_image(a.color_out, bgr);
  size_t triangles = 0;
  for (const Mesh& m : full) triangles += m.triangle_count();
  const ColorTimings& t = renderer.last_timings();
  std::printf("wrote %s: %dx%d colour render of %zu objects (%zu triangles), render() wall %.1f ms (best of %d, "
              "mean %.1f ms; last: render pass %.1f ms, copies %.1f ms, host read-back %.1f ms)\n",
              a.color_out.c_str(), img.width, img.height, objects.size(), triangles, best, a.color_runs,
              total / a.color_runs, t.render_ms, t.copy_ms, t.host_ms);
}

void run_render(const RenderArgs& a) {
  const BopDataset ds(a.dataset);
  const Frame f = ds.load_frame(a.scene, a.frame);
  if (f.gt.empty()) throw Error("scene " + std::to_string(a.scene) + " frame " + std::to_string(a.frame) + " has no ground truth");
  std::vector<Mesh> full, lod;
  for (const auto& gt : f.gt) {
    full.push_back(load_mesh(ds.model_path(gt.obj_id)));
    lod.push_back(simplify_mesh(full.back(), LodOptions{a.lod_triangles}));
  }
  const std::vector<Mesh>& meshes = a.full_mesh ? full : lod;
  const Context ctx(context_options(a.device));

  // The atlas: each ground-truth pose followed by its perturbed copies.
  std::mt19937 rng(a.seed);
  std::vector<Hypothesis> hyps;
  for (uint32_t i = 0; i < f.gt.size(); ++i)
    for (int p = 0; p <= a.perturb; ++p) {
      const glm::mat4 T = p == 0 ? f.gt[i].T_cam_obj : perturbed(f.gt[i].T_cam_obj, rng, a.sigma_t, a.sigma_r_deg * M_PI / 180);
      const auto win = sphere_window(f.K.cam, T, bounding_sphere(meshes[i]), 0.05);
      hyps.push_back({i, T, win ? square_window(*win) : full_window(f.K)});
    }
  TileRendererOptions opt;
  opt.tile_size = a.tile;
  opt.max_tiles = static_cast<uint32_t>(hyps.size());
  TileRenderer atlas(ctx, meshes, opt);
  atlas.render(f.K.cam, hyps);
  write_image(a.out, atlas_image(atlas, atlas.last_count()));
  std::printf("wrote %s: %zu tiles of %ux%u (%zu objects x %d poses, %s), depth pass %.2f ms, linearize %.2f ms\n",
              a.out.c_str(), hyps.size(), a.tile, a.tile, f.gt.size(), a.perturb + 1,
              a.full_mesh ? "full meshes" : "LOD meshes", atlas.last_timings().render_ms, atlas.last_timings().linearize_ms);

  // Agreement with the real depth at full resolution: pixel-aligned square windows of S pixels
  // rendered at T = S, so tile sample (a, b) is image pixel (u0 + 0.5 + a, v0 + 0.5 + b).
  std::vector<Hypothesis> gt_hyps;
  uint32_t S = 0;
  for (uint32_t i = 0; i < f.gt.size(); ++i) {
    const auto win = sphere_window(f.K.cam, f.gt[i].T_cam_obj, bounding_sphere(full[i]), 0.02);
    const Window w = win ? square_window(*win) : full_window(f.K);
    S = std::max(S, static_cast<uint32_t>(std::ceil(std::min(w.w, 2.0 * f.K.width))));
    gt_hyps.push_back({i, f.gt[i].T_cam_obj, w});
  }
  for (auto& h : gt_hyps)
    h.window = Window{std::floor(h.window.u0 + h.window.w / 2) - S / 2 - 0.5,
                      std::floor(h.window.v0 + h.window.h / 2) - S / 2 - 0.5, static_cast<double>(S), static_cast<double>(S)};
  TileRendererOptions full_opt;
  full_opt.tile_size = S;
  full_opt.max_tiles = static_cast<uint32_t>(gt_hyps.size());
  TileRenderer exact(ctx, full, full_opt);
  exact.render(f.K.cam, gt_hyps);
  std::printf("ground-truth poses vs real depth (full meshes, full resolution):\n");
  std::printf("  %-8s %-22s %10s %14s %14s\n", "obj_id", "name", "pixels", "within 1 cm", "visible only");
  for (uint32_t i = 0; i < f.gt.size(); ++i) {
    const cv::Mat mask = i < f.mask_visib.size() ? f.mask_visib[i] : cv::Mat();
    const Agreement ag = agreement(exact.tile(i), gt_hyps[i].window, S, f, mask);
    const auto& info = ds.model_info(f.gt[i].obj_id);
    char vis[32] = "n/a";
    if (ag.visible >= 0) std::snprintf(vis, sizeof vis, "%.1f%%", 100 * ag.visible);
    std::printf("  %-8d %-22s %10zu %13.1f%% %14s\n", f.gt[i].obj_id, info.name.c_str(), ag.pixels, 100 * ag.all, vis);
  }
  if (!a.color_out.empty()) render_color(a, ctx, f, full);
  if (ctx.validation_enabled() && ctx.validation_errors() > 0)
    throw Error(std::to_string(ctx.validation_errors()) + " Vulkan validation error(s)");
}

}  // namespace

void register_render(CLI::App& app) {
  auto* cmd = app.add_subcommand("render",
      "Render a BOP frame's ground-truth poses (and N perturbed copies) with the tiled depth renderer into "
      "an atlas PNG (turbo colour map of depth, black = empty), and print per object the fraction of "
      "ground-truth-pose pixels whose rendered depth is within 1 cm of the real depth");
  auto a = std::make_shared<RenderArgs>();
  cmd->add_option("--dataset", a->dataset, "BOP dataset folder (models/, test/<scene>/...)")->required();
  cmd->add_option("--scene", a->scene, "Scene id (folder test/%06d)")->capture_default_str();
  cmd->add_option("--frame", a->frame, "Image id within the scene")->capture_default_str();
  cmd->add_option("--out", a->out, "Atlas PNG to write")->required();
  cmd->add_option("--perturb", a->perturb, "Perturbed copies per ground-truth pose")->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--sigma-t", a->sigma_t, "Perturbation: translation std-dev per axis (metres)")->capture_default_str();
  cmd->add_option("--sigma-r", a->sigma_r_deg, "Perturbation: rotation std-dev per axis (degrees)")->capture_default_str();
  cmd->add_option("--tile", a->tile, "Tile size T (samples per side)")->capture_default_str()->check(CLI::Range(1, 4096));
  cmd->add_option("--seed", a->seed, "Random seed of the perturbations")->capture_default_str();
  cmd->add_option("--lod-triangles", a->lod_triangles, "Triangle budget of the particle level of detail")->capture_default_str();
  cmd->add_flag("--full-mesh", a->full_mesh, "Render the full meshes in the atlas instead of the LOD");
  cmd->add_option("--color", a->color_out,
                  "Also write this PNG: the ground-truth poses drawn by the colour renderer (full meshes with "
                  "their textures or vertex colours, ambient 0.35 + a directional and a point light, black "
                  "background), at the frame's size; prints the render time");
  cmd->add_option("--color-runs", a->color_runs, "Colour renders to time (reports the best and the mean)")
      ->capture_default_str()->check(CLI::PositiveNumber);
  add_device_flags(*cmd, a->device);
  cmd->callback([a] { run_render(*a); });
}

}  // namespace sand::app
