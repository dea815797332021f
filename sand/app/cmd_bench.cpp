// `sand bench --render-only`: throughput of the tiled depth renderer on this device against the
// CPU reference rasterizer doing the same work in the same run.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

#include <glm/gtc/quaternion.hpp>

#include "bench.hpp"
#include "sand/engine/cpu_raster.hpp"
#include "sand/engine/error.hpp"
#include "sand/engine/footprint.hpp"
#include "sand/engine/tile_renderer.hpp"

namespace sand::app {

namespace {

struct BenchArgs {
  DeviceFlags device;
  bool render_only = false;
  std::string model;
  uint32_t hypotheses = 625, passes = 10, cpu_passes = 3, seed = 1;
  std::vector<uint32_t> tiles{32, 64, 128};
  size_t lod_triangles = 1000;
  bool both_confinements = true;
};

const Intrinsics k_camera{{1066.778, 1067.487, 312.9869, 241.3109}, 640, 480};  // YCB-Video Xtion

// Hypotheses as a particle filter has them mid-run: poses scattered about one object (2 cm,
// 15 degrees) at 0.6 m, each tile's window its square footprint.
std::vector<Hypothesis> scattered(const Mesh& mesh, uint32_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  const BoundingSphere s = bounding_sphere(mesh);
  std::vector<Hypothesis> out;
  for (uint32_t i = 0; i < n; ++i) {
    const glm::vec3 axis = glm::normalize(glm::vec3(g(rng), g(rng), g(rng)));
    glm::mat4 T = glm::mat4_cast(glm::angleAxis(0.26f * g(rng), axis) * glm::angleAxis(0.7f, glm::vec3(1, 0, 0)));
    T[3] = glm::vec4(0.02f * g(rng), 0.02f * g(rng), 0.6f + 0.02f * g(rng), 1.0f);
    const auto win = sphere_window(k_camera.cam, T, s, 0.05);
    out.push_back({0, T, win ? square_window(*win) : full_window(k_camera)});
  }
  return out;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

struct Row {
  std::string mesh, confinement;
  size_t triangles = 0;
  uint32_t T = 0;
  double gpu_render = 0, gpu_linearize = 0, gpu_wall = 0, cpu = 0;
};

Row bench_one(const Context& ctx, const Mesh& mesh, const std::string& label, uint32_t T, Confinement conf,
              bool cull, const BenchArgs& a, bool with_cpu) {
  const auto hyps = scattered(mesh, a.hypotheses, a.seed);
  TileRendererOptions opt;
  opt.tile_size = T;
  opt.max_tiles = a.hypotheses;
  opt.confinement = conf;
  opt.cull_closed_meshes = cull;
  TileRenderer r(ctx, std::span<const Mesh>(&mesh, 1), opt);
  r.render(k_camera.cam, hyps);  // warm-up: pipeline caches, first-touch of the atlas
  std::vector<double> render, lin, wall;
  for (uint32_t p = 0; p < a.passes; ++p) {
    r.render(k_camera.cam, hyps);
    render.push_back(r.last_timings().render_ms);
    lin.push_back(r.last_timings().linearize_ms);
    wall.push_back(r.last_timings().wall_ms);
  }
  Row row{label, conf == Confinement::clip_distances ? "clip" : "scissor", mesh.triangle_count(), T,
          median(render), median(lin), median(wall), 0};
  if (with_cpu) {
    std::vector<double> cpu;
    std::vector<float> tile(static_cast<size_t>(T) * T);
    for (uint32_t p = 0; p < a.cpu_passes; ++p) {
      const auto t0 = std::chrono::steady_clock::now();
      for (const auto& h : hyps) {
        std::fill(tile.begin(), tile.end(), 0.0f);
        cpu_render_depth(mesh, h.T_cam_obj, crop_camera(k_camera.cam, h.window, static_cast<int>(T)),
                         static_cast<int>(T), static_cast<int>(T), tile);
      }
      cpu.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    row.cpu = median(cpu);
  }
  return row;
}

void run_bench(const BenchArgs& a) {
  const Context ctx(context_options(a.device));
  const Mesh full = load_mesh(a.model);
  const Mesh lod = simplify_mesh(full, LodOptions{a.lod_triangles});
  std::printf("sand bench --render-only: %u hypotheses of %s, %u timed passes (median), CPU reference %u passes\n",
              a.hypotheses, a.model.c_str(), a.passes, a.cpu_passes);
  std::printf("device: %s (%s)\n", ctx.chosen().name.c_str(), ctx.chosen().driver_info.c_str());
  std::printf("%-5s %-12s %9s %5s | %10s %10s %10s %12s | %10s %12s | %7s\n", "mesh", "confine", "triangles", "T",
              "render ms", "linear ms", "wall ms", "hyp/s (wall)", "CPU ms", "CPU hyp/s", "CPU/GPU");
  struct Variant {
    Confinement confinement;
    bool cull;
  };
  for (const auto* m : {&lod, &full}) {
    std::vector<Variant> variants{{Confinement::clip_distances, false}};
    if (a.both_confinements) variants.push_back({Confinement::scissor, false});
    if (is_closed(*m)) variants.push_back({Confinement::clip_distances, true});
    for (uint32_t T : a.tiles)
      for (const Variant& v : variants) {
        const bool cpu = v.confinement == Confinement::clip_distances && !v.cull;  // the CPU does one of them
        Row r = bench_one(ctx, *m, m == &lod ? "LOD" : "full", T, v.confinement, v.cull, a, cpu);
        if (v.cull) r.confinement += "+cull";
        const double hps = 1000.0 * a.hypotheses / r.gpu_wall;
        if (cpu)
          std::printf("%-5s %-12s %9zu %5u | %10.2f %10.2f %10.2f %12.0f | %10.2f %12.0f | %7.2f\n", r.mesh.c_str(),
                      r.confinement.c_str(), r.triangles, T, r.gpu_render, r.gpu_linearize, r.gpu_wall, hps, r.cpu,
                      1000.0 * a.hypotheses / r.cpu, r.cpu / r.gpu_wall);
        else
          std::printf("%-5s %-12s %9zu %5u | %10.2f %10.2f %10.2f %12.0f | %10s %12s | %7s\n", r.mesh.c_str(),
                      r.confinement.c_str(), r.triangles, T, r.gpu_render, r.gpu_linearize, r.gpu_wall, hps, "-", "-", "-");
        std::fflush(stdout);
      }
  }
  std::printf("render/linear ms: GPU timestamps; wall ms: record + submit + wait on the host; CPU: the scalar\n"
              "single-thread reference rasterizer (engine/src/cpu_raster.cpp) on the same tiles; CPU/GPU > 1 means\n"
              "the device is faster. +cull: back faces culled, done for meshes closed by index (is_closed), where\n"
              "the depth is the same.\n");
}

}  // namespace

void register_bench(CLI::App& app) {
  auto* cmd = app.add_subcommand("bench", "Measure throughput: the full filter iteration (default) or the depth renderer alone "
                                          "(--render-only); hypotheses per second and ms per stage from GPU timestamps, and the "
                                          "CPU reference on the same work in the same run, as a ratio");
  auto a = std::make_shared<BenchArgs>();
  auto f = std::make_shared<FilterBenchArgs>();
  a->model = std::string(SAND_ASSETS_DIR) + "/ycbv-real/models/obj_000014.glb";
  f->dataset = std::string(SAND_ASSETS_DIR) + "/ycbv-real";
  cmd->add_flag("--render-only", a->render_only, "Benchmark the tiled depth renderer alone");
  cmd->add_option("--model", a->model, "--render-only: model to render (.glb metres or .ply millimetres)")->capture_default_str();
  cmd->add_option("--hypotheses", a->hypotheses, "--render-only: hypotheses (tiles) per pass")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--passes", a->passes, "--render-only: timed GPU passes per configuration")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--cpu-passes", a->cpu_passes, "--render-only: timed CPU reference passes per configuration")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--tiles", f->tiles, "Tile sizes T to measure")->capture_default_str();
  cmd->add_option("--lod-triangles", f->params.lod_triangles, "Triangle budget of the LOD")->capture_default_str();
  cmd->add_option("--seed", f->params.seed, "Random seed")->capture_default_str();
  cmd->add_option("--dataset", f->dataset, "Filter: BOP dataset of the benchmark frame (boxes from its ground truth)")->capture_default_str();
  cmd->add_option("--scene", f->scene, "Filter: scene id")->capture_default_str();
  cmd->add_option("--frame", f->frame, "Filter: image id")->capture_default_str();
  cmd->add_option("--objects", f->object_counts, "Filter: object counts to measure (the frame's first N objects)")->capture_default_str();
  cmd->add_option("--particles", f->params.particles, "Filter: particles per object")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--iterations", f->iterations, "Filter: timed iterations per configuration (median)")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--cpu-iterations", f->cpu_iterations, "Filter: CPU reference iterations per configuration (0 = skip)")->capture_default_str();
  cmd->add_option("--paper-objects", f->paper_objects, "Filter: objects to time in the paper's configuration, 625 particles x 200 iterations (0 = skip)")->capture_default_str();
  cmd->add_option("--json", f->json, "Filter: also write the figures as JSON to FILE: iteration_ms (median wall), "
                                     "hypotheses_per_s, paper_config_s_per_object, the CPU reference's ms and the ratio, every row")
      ->type_name("FILE");
  cmd->add_option("--paper-tile", f->params.tile_size, "Filter: tile size T of the paper's-configuration timing (the filter's default)")->capture_default_str();
  add_device_flags(*cmd, a->device);
  cmd->callback([a, f] {
    a->tiles = f->tiles;
    a->lod_triangles = f->params.lod_triangles;
    a->seed = static_cast<uint32_t>(f->params.seed);
    if (a->render_only) {
      if (!f->json.empty()) throw CLI::ValidationError("--json", "the JSON is written by the filter bench, not by --render-only");
      run_bench(*a);
    } else {
      f->device = a->device;
      run_filter_bench(*f);
    }
  });
}

}  // namespace sand::app
