// `sand make-scenes`: the synthetic benchmark, cluttered tabletop scenes of the object set in the
// BOP layout (sand/synth/scene_writer.hpp), with a summary of how occluded the objects are.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <sstream>

#include "common.hpp"
#include "sand/engine/error.hpp"
#include "sand/synth/scene_writer.hpp"

namespace sand::app {

namespace {

using Clock = std::chrono::steady_clock;

struct MakeScenesArgs {
  DeviceFlags device;
  std::string out, objects, models, renderer = "auto", preset = "default";
  synth::GeneratorOptions gen;
  bool no_noise = false, quiet = false;
};


void progress(int done, int total, double elapsed_s, bool tty) {
  const double per = done > 0 ? elapsed_s / done : 0;
  if (tty) {
    const int width = 30, filled = total > 0 ? done * width / total : width;
    std::fprintf(stderr, "\r  [%s%s] %d/%d scenes  %.1f s/scene  ETA %.0f s   ", std::string(static_cast<size_t>(filled), '#').c_str(),
                 std::string(static_cast<size_t>(width - filled), '.').c_str(), done, total, per, per * (total - done));
    if (done == total) std::fprintf(stderr, "\n");
  } else {
    std::fprintf(stderr, "  scene %d/%d written (%.1f s/scene)\n", done, total, per);
  }
  std::fflush(stderr);
}

void print_summary(const std::vector<synth::SceneResult>& scenes, double seconds) {
  std::vector<double> vf;
  size_t views = 0;
  for (const auto& s : scenes)
    for (const auto& v : s.views) {
      ++views;
      for (const auto& g : v.gt) vf.push_back(g.visib_fract);
    }
  std::printf("%zu scene(s), %zu image(s), %zu object instances, %.2f s per scene (%.1f s in all)\n", scenes.size(), views,
              vf.size(), scenes.empty() ? 0.0 : seconds / static_cast<double>(scenes.size()), seconds);
  if (vf.empty()) return;
  std::sort(vf.begin(), vf.end());
  const auto q = [&](double p) { return vf[static_cast<size_t>(std::lround(p * static_cast<double>(vf.size() - 1)))]; };
  std::printf("visib_fract: min %.2f  q10 %.2f  q25 %.2f  median %.2f  q75 %.2f  max %.2f\n", vf.front(), q(0.1), q(0.25),
              q(0.5), q(0.75), vf.back());
  int bins[10] = {};
  for (double v : vf) ++bins[std::min(9, static_cast<int>(v * 10))];
  for (int b = 0; b < 10; ++b)
    std::printf("  [%.1f, %.1f%s %4d %s\n", b / 10.0, (b + 1) / 10.0, b == 9 ? "]" : ")", bins[b],
                std::string(static_cast<size_t>(bins[b] * 50 / static_cast<int>(vf.size()) + (bins[b] > 0)), '#').c_str());
}

void run_make_scenes(MakeScenesArgs& a) {
  if (a.no_noise) a.gen.sensor.noise = false;
  a.gen.preset = synth::parse_preset(a.preset);
  if (a.renderer != "auto" && a.renderer != "gpu" && a.renderer != "cpu")
    throw Error("--renderer must be auto, gpu or cpu, got " + a.renderer);
  // An unwritable output folder should fail before seconds of model loading.
  {
    std::error_code ec;
    std::filesystem::create_directories(a.out, ec);
    if (ec || !std::filesystem::is_directory(a.out))
      throw Error("cannot create folder " + a.out + (ec ? ": " + ec.message() : ""));
  }
  std::vector<synth::ObjectSpec> set =
      a.models.empty() ? synth::default_object_set(SAND_ASSETS_DIR) : synth::object_set_from_models(a.models);
  if (!a.objects.empty()) {
    const std::vector<int> ids = parse_id_list(a.objects, "--objects");
    if (ids.empty()) throw Error("--objects: no ids given");
    set = synth::select_objects(set, ids);
  }
  a.gen.max_objects = std::min<int>(a.gen.max_objects, static_cast<int>(set.size()));
  a.gen.min_objects = std::min(a.gen.min_objects, a.gen.max_objects);
  const auto t0 = Clock::now();
  synth::SceneGenerator gen(std::move(set), a.gen);
  gen.begin(a.out);

  std::optional<Context> ctx;
  std::unique_ptr<synth::SceneRenderer> renderer;
  std::string used = "cpu reference";
  if (a.renderer != "cpu") {
    ctx.emplace(context_options(a.device));
    // On a CPU Vulkan driver the plain CPU reference renders faster (lavapipe on 2 cores: 1.0 vs
    // 1.7 s per 640x480 scene, most of it uploading the scene's meshes); `gpu` forces the device.
    if (a.renderer == "gpu" || ctx->chosen().type != "Cpu") {
      renderer = synth::gpu_scene_renderer(*ctx, a.gen.width, a.gen.height);
      used = "Vulkan, " + ctx->chosen().name;
    }
  }
  if (!renderer) renderer = synth::cpu_scene_renderer();
  if (!a.quiet)
    std::fprintf(stderr, "sand make-scenes: %d scene(s) x %d view(s) into %s (preset: %s, renderer: %s)\n", a.gen.scenes,
                 a.gen.views, a.out.c_str(), a.preset.c_str(), used.c_str());
  const bool tty = isatty(fileno(stderr)) != 0;
  const auto t1 = Clock::now();
  std::vector<synth::SceneResult> results;
  for (int s = 0; s < a.gen.scenes; ++s) {
    results.push_back(gen.write_scene(s, a.out, *renderer));
    if (!a.quiet) progress(s + 1, a.gen.scenes, std::chrono::duration<double>(Clock::now() - t1).count(), tty);
  }
  gen.finish(a.out, results);
  if (ctx && ctx->validation_enabled() && ctx->validation_errors() > 0)
    throw Error(std::to_string(ctx->validation_errors()) + " Vulkan validation error(s)");
  const double total = std::chrono::duration<double>(Clock::now() - t1).count();
  print_summary(results, total);
  std::printf("setup (models, stable poses, symmetries%s): %.2f s\n", ctx ? ", device" : "",
              std::chrono::duration<double>(t1 - t0).count());
}

}  // namespace

// --help's description of the presets, with the hard preset's defaults (hard_layout.hpp).
std::string preset_help() {
  const synth::HardOptions h;
  char buf[2048];
  std::snprintf(buf, sizeof buf,
                "Scene arrangement. default: the objects rest on the table with footprints apart (the benchmark's "
                "scenes, byte-identical to before presets existed). hard: a cluttered capture: each object is "
                "stacked (probability %.2f) on a flat-topped object or a box (up to %d levels), leans against "
                "another object or a box (%.2f, an object first for a share %.2f of them; when its shape allows) "
                "or stands on the table; %d-%d textured distractor props (boxes, cylinders, small "
                "clutter) stand among them; %d-%d occluders (poles, boards, hanging bars; %.2f-%.2f m wide, "
                "%.2f-%.2f m in front of the clutter, their tops %.2f to %.2f m above the central line of sight) "
                "stand across the scene's view direction, and every view looks from within %.0f degrees azimuth "
                "and %.0f elevation of it. Props are rendered into rgb and depth and occlude in masks and "
                "visib_fract, but are not in scene_gt. Nothing interpenetrates; stacked objects rest in stable "
                "poses on flat supports, leaning ones are in equilibrium with foot friction %.1f. Each scene's "
                "props and rests: test/<scene>/scene_props.json; the preset and its parameters: generator.json",
                h.stack_probability, h.max_stack_level, h.lean_probability, h.lean_on_object_share, h.min_distractors, h.max_distractors, h.min_occluders,
                h.max_occluders, h.occluder_min_width, h.occluder_max_width, h.occluder_min_gap, h.occluder_max_gap,
                h.occluder_min_reach, h.occluder_max_reach, h.view_spread_deg, h.view_elevation_spread_deg, h.friction);
  return buf;
}

void register_make_scenes(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "make-scenes",
      "Synthetic benchmark: cluttered tabletop scenes of the object set written as a BOP dataset (rgb, depth with a "
      "structured-light sensor model, masks, scene_gt, scene_gt_info). Deterministic by --seed; scene k depends only "
      "on (seed, k). The default benchmark is --seed 1 --scenes 30. Units: metres, degrees; BOP files in mm");
  auto a = std::make_shared<MakeScenesArgs>();
  cmd->add_option("--out", a->out, "Output folder (created; existing files are overwritten)")->required();
  cmd->add_option("--preset", a->preset, preset_help())->capture_default_str();
  cmd->add_option("--seed", a->gen.seed, "Random seed")->capture_default_str();
  cmd->add_option("--scenes", a->gen.scenes, "Number of scenes (ids 0..N-1)")->capture_default_str()->check(CLI::NonNegativeNumber);
  cmd->add_option("--views", a->gen.views, "Images per scene, each from its own camera (ids 0..V-1)")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--objects", a->objects, "Object ids to draw from, e.g. 8,14,108. Default: the whole set, the 14 real models: YCB-V 5, 8, 9, 10, 14, 21 (ids kept) and LM-O 1, 5, 6, 8-12 (ids + 100, as make-train-data)");
  cmd->add_option("--models", a->models, "Use this BOP models folder (obj_XXXXXX.{ply,glb} + models_info.json, ids kept) as the object set");
  cmd->add_option("--min-objects", a->gen.min_objects, "Fewest objects per scene")->capture_default_str();
  cmd->add_option("--max-objects", a->gen.max_objects, "Most objects per scene (distinct objects; capped by the set)")->capture_default_str();
  const char* g = "Camera and images";
  cmd->add_option("--width", a->gen.width, "Image width (pixels); the Kinect intrinsics scale with it")->capture_default_str()->group(g);
  cmd->add_option("--height", a->gen.height, "Image height (pixels)")->capture_default_str()->group(g);
  cmd->add_option("--min-distance", a->gen.camera.min_distance, "Camera to target point, least (metres)")->capture_default_str()->group(g);
  cmd->add_option("--max-distance", a->gen.camera.max_distance, "Camera to target point, most (metres)")->capture_default_str()->group(g);
  cmd->add_option("--min-elevation", a->gen.camera.min_elevation_deg, "View ray below the horizontal, least (degrees)")->capture_default_str()->group(g);
  cmd->add_option("--max-elevation", a->gen.camera.max_elevation_deg, "View ray below the horizontal, most (degrees)")->capture_default_str()->group(g);
  cmd->add_option("--rgb-noise", a->gen.rgb_noise, "Additive Gaussian noise on the colour image (std-dev, 8-bit units)")->capture_default_str()->group(g);
  cmd->add_option("--rgb-blur", a->gen.rgb_blur_px, "Gaussian blur of the colour image (std-dev, pixels)")->capture_default_str()->group(g);
  cmd->add_flag("--no-depth-noise", a->no_noise, "Sensor model without lateral/axial noise and dropouts (holes and quantisation stay)")->group(g);
  const char* hg = "Hard preset (--preset hard only)";
  synth::HardOptions& h = a->gen.hard;
  cmd->add_option("--min-distractors", h.min_distractors, "Fewest free distractor props per scene")->capture_default_str()->group(hg);
  cmd->add_option("--max-distractors", h.max_distractors, "Most free distractor props per scene")->capture_default_str()->group(hg);
  cmd->add_option("--min-occluders", h.min_occluders, "Fewest occluders per scene")->capture_default_str()->group(hg);
  cmd->add_option("--max-occluders", h.max_occluders, "Most occluders per scene")->capture_default_str()->group(hg);
  cmd->add_option("--stack-probability", h.stack_probability, "Probability that an object is stacked on an object or a box")->capture_default_str()->group(hg);
  cmd->add_option("--lean-probability", h.lean_probability, "Probability that an object leans against an object or a box (when its shape allows)")->capture_default_str()->group(hg);
  cmd->add_option("--lean-on-object-share", h.lean_on_object_share, "Share of the leaning objects that try another object as the support first (then a box)")->capture_default_str()->group(hg);
  cmd->add_option("--max-stack-level", h.max_stack_level, "Highest stack level (1: the table, a box counts as a level; 3: an object on an object on an object or a box)")->capture_default_str()->group(hg);
  cmd->add_option("--occluder-min-reach", h.occluder_min_reach, "Occluder top (a bar's middle) above the central line of sight where it stands, least (metres; negative: below)")->capture_default_str()->group(hg);
  cmd->add_option("--occluder-max-reach", h.occluder_max_reach, "Occluder top above the central line of sight, most (metres)")->capture_default_str()->group(hg);
  cmd->add_option("--occluder-max-height", h.occluder_max_height, "Tallest occluder (metres; a bar's middle at most this high)")->capture_default_str()->group(hg);
  cmd->add_option("--occluder-max-width", h.occluder_max_width, "Widest occluder (metres: pole diameter or board width)")->capture_default_str()->group(hg);
  cmd->add_option("--occluder-min-width", h.occluder_min_width, "Narrowest occluder (metres)")->capture_default_str()->group(hg);
  cmd->add_option("--bar-probability", h.bar_probability, "Share of occluders that are horizontal bars hanging across the view")->capture_default_str()->group(hg);
  cmd->add_option("--view-spread", h.view_spread_deg, "Camera azimuth within this of the scene's view direction (degrees)")->capture_default_str()->group(hg);
  cmd->add_option("--hard-spread", h.spread, "Scatter disc area / the footprints' area sum of the hard preset's groups (smaller: tighter)")->capture_default_str()->group(hg);
  cmd->add_option("--renderer", a->renderer, "auto: the Vulkan colour renderer on a GPU, the CPU reference when the device is a CPU (faster there); gpu: the Vulkan renderer on --device whatever it is; cpu: the CPU reference (no Vulkan)")->capture_default_str();
  cmd->add_flag("--quiet", a->quiet, "No progress on stderr");
  add_device_flags(*cmd, a->device);
  cmd->callback([a] { run_make_scenes(*a); });
}

}  // namespace sand::app
