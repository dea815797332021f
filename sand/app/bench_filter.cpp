// `sand bench` (the full filter iteration): GPU stage times from timestamps, hypotheses per
// second, the CPU reference doing the same iteration in the same run, and the wall time of the
// paper's configuration (625 particles x 200 iterations) per object.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>

#include "bench.hpp"
#include "sand/bop.hpp"
#include "sand/boxes.hpp"
#include "sand/engine/error.hpp"
#include "sand/filter_reference.hpp"
#include "sand/json_file.hpp"
#include "sand/observed_colour.hpp"

namespace sand::app {

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

double median_of(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

struct Scene {
  Frame frame;
  std::vector<Mesh> meshes;
  std::vector<ObjectQuery> queries;
};

Scene load_scene(const FilterBenchArgs& a) {
  const BopDataset ds(a.dataset);
  Scene s{ds.load_frame(a.scene, a.frame), {}, {}};
  const BoxMap boxes = gt_boxes(s.frame, read_gt_info_boxes(ds.scene_dir(a.scene) / "scene_gt_info.json", a.frame));
  for (const auto& [obj_id, list] : boxes) {
    s.queries.push_back({obj_id, static_cast<uint32_t>(s.meshes.size()), list});
    s.meshes.push_back(load_mesh(ds.model_path(obj_id)));
  }
  if (s.queries.empty()) throw Error("the benchmark frame has no ground-truth boxes");
  return s;
}

struct Row {
  uint32_t objects = 0, T = 0;
  WeightKind weight = WeightKind::paper;
  RasterBackend raster = RasterBackend::graphics;
  StageTimings gpu;
  double cpu_ms = 0;
};

// Median GPU stage times over `a.iterations` steps, and the CPU reference of one iteration.
// `weight`: the sand weight scores colour too (the frame's RGB), which renders the triangle ids.
Row bench_config(const Context& ctx, const Scene& s, uint32_t n_obj, uint32_t T, WeightKind weight, RasterBackend raster,
                 const FilterBenchArgs& a) {
  FilterParams p = a.params;
  p.tile_size = T;
  p.weight = weight;
  p.raster = raster == RasterBackend::compute ? RasterChoice::compute : RasterChoice::graphics;
  const std::span<const ObjectQuery> queries(s.queries.data(), n_obj);
  ParticleFilter pf(ctx, s.meshes, p);
  const std::vector<glm::vec4> colour =
      weight == WeightKind::sand ? observed_colour(s.frame.rgb, s.frame.depth) : std::vector<glm::vec4>{};
  const Observation obs{&s.frame.depth, s.frame.K, &colour};
  pf.load(obs, queries);
  pf.score();
  std::vector<StageTimings> runs;
  for (uint32_t k = 0; k < a.iterations; ++k) {
    pf.step(k);
    runs.push_back(pf.last_timings());
  }
  auto med = [&](double StageTimings::*f) {
    std::vector<double> v;
    for (const auto& r : runs) v.push_back(r.*f);
    return median_of(v);
  };
  Row row{n_obj, T, weight, raster, {}, 0};
  row.gpu = {med(&StageTimings::resample_ms), med(&StageTimings::instances_ms), med(&StageTimings::render_ms),
             med(&StageTimings::score_ms), med(&StageTimings::reduce_ms), med(&StageTimings::wall_ms)};
  if (a.cpu_iterations > 0) {
    std::vector<Mesh> lods;
    std::vector<std::vector<glm::vec4>> albedo;
    for (uint32_t i = 0; i < s.meshes.size(); ++i) {
      lods.push_back(pf.lod(i));
      albedo.push_back(pf.albedo(i));
    }
    const reference::FilterFrame f{obs, p, pf.boxes(), pf.objects(), lods, pf.atlas_columns(), colour, albedo};
    auto parts = pf.particles();
    std::vector<double> cpu;
    for (uint32_t k = 0; k < a.cpu_iterations; ++k) {
      const auto t0 = Clock::now();
      const auto win = reference::windows(f, parts);
      std::vector<std::vector<uint32_t>> ids;
      const auto tiles = reference::render_tiles(f, parts, win, &ids);
      const auto sc = reference::scores(f, parts, win, tiles, ids);
      const auto red = reference::reduce(f, sc);
      parts = reference::resample(f, parts, red, k).children;
      cpu.push_back(ms_since(t0));
    }
    row.cpu_ms = median_of(cpu);
  }
  return row;
}

void print_row(const Row& r, uint32_t particles) {
  const StageTimings& g = r.gpu;
  const double hyps = static_cast<double>(r.objects) * particles;
  std::printf("%8s %6s %7u %4u | %8.2f %8.2f %8.2f %8.2f %8.2f | %8.2f %10.0f |", to_string(r.raster),
              r.weight == WeightKind::sand ? "sand" : "paper", r.objects, r.T, g.resample_ms, g.instances_ms,
              g.render_ms, g.score_ms, g.reduce_ms, g.wall_ms, 1000.0 * hyps / g.wall_ms);
  if (r.cpu_ms > 0)
    std::printf(" %9.1f %10.0f %7.2f\n", r.cpu_ms, 1000.0 * hyps / r.cpu_ms, r.cpu_ms / g.wall_ms);
  else
    std::printf(" %9s %10s %7s\n", "-", "-", "-");
  std::fflush(stdout);
}

// The paper's configuration for one object: 625 particles, 200 iterations, no early stop. Returns
// the wall seconds per object (mean over the objects timed).
double paper_config(const Context& ctx, const Scene& s, RasterBackend raster, const FilterBenchArgs& a) {
  FilterParams p = a.params;
  p.raster = raster == RasterBackend::compute ? RasterChoice::compute : RasterChoice::graphics;
  p.particles = 625;
  p.max_iterations = 200;
  p.tau = 1e9;  // never converges early: all 200 iterations run
  const uint32_t n = static_cast<uint32_t>(std::min<size_t>(a.paper_objects, s.queries.size()));
  double total_s = 0;
  for (uint32_t i = 0; i < n; ++i) {
    ParticleFilter pf(ctx, s.meshes, p);
    const auto t0 = Clock::now();
    const auto est = pf.estimate({&s.frame.depth, s.frame.K}, std::span<const ObjectQuery>(&s.queries[i], 1));
    total_s += ms_since(t0) / 1000.0;
    std::printf("paper configuration (625 x 200), %s rasterizer, object %d, T=%u, %zu LOD triangles: %.2f s wall (%u iterations)\n",
                to_string(raster), s.queries[i].obj_id, p.tile_size, pf.lod(s.queries[i].mesh).triangle_count(), ms_since(t0) / 1000.0,
                est[0].iterations);
    std::fflush(stdout);
  }
  return n > 0 ? total_s / n : 0.0;
}

nlohmann::json row_json(const Row& r, uint32_t particles) {
  const double hyps = static_cast<double>(r.objects) * particles;
  nlohmann::json j{{"raster", to_string(r.raster)},
                   {"weight", r.weight == WeightKind::sand ? "sand" : "paper"},
                   {"objects", r.objects},
                   {"tile_size", r.T},
                   {"iteration_ms", r.gpu.wall_ms},
                   {"hypotheses_per_s", 1000.0 * hyps / r.gpu.wall_ms},
                   {"stage_ms", {{"resample", r.gpu.resample_ms}, {"instances", r.gpu.instances_ms}, {"render", r.gpu.render_ms},
                                 {"score", r.gpu.score_ms}, {"reduce", r.gpu.reduce_ms}}}};
  if (r.cpu_ms > 0) {
    j["cpu_iteration_ms"] = r.cpu_ms;
    j["cpu_over_device"] = r.cpu_ms / r.gpu.wall_ms;
  } else {
    j["cpu_iteration_ms"] = nullptr;
    j["cpu_over_device"] = nullptr;
  }
  return j;
}

}  // namespace

void run_filter_bench(const FilterBenchArgs& a) {
  const Context ctx(context_options(a.device));
  const Scene s = load_scene(a);
  std::printf("sand bench: full filter iteration (resample+perturb, instances, depth pass, scores, reduction) on %s\n"
              "frame %d of scene %d, %u particles per object, %zu LOD triangles budget, median of %u iterations; "
              "CPU reference: %u iteration(s)\n",
              a.dataset.c_str(), a.frame, a.scene, a.params.particles, a.params.lod_triangles, a.iterations, a.cpu_iterations);
  std::printf("device: %s (%s)\n", ctx.chosen().name.c_str(), ctx.chosen().driver_info.c_str());
  std::printf("%8s %6s %7s %4s | %8s %8s %8s %8s %8s | %8s %10s | %9s %10s %7s\n", "raster", "weight", "objects", "T", "resample", "instanc", "render",
              "score", "reduce", "wall ms", "hyp/s", "CPU ms", "CPU hyp/s", "CPU/GPU");
  std::vector<Row> rows;
  for (uint32_t n : a.object_counts) {
    if (n == 0 || n > s.queries.size()) throw Error("the frame has " + std::to_string(s.queries.size()) + " objects, asked for " + std::to_string(n));
    for (uint32_t T : a.tiles)
      for (const WeightKind w : {WeightKind::paper, WeightKind::sand})
        for (const RasterBackend r : a.rasters) {
          if (r == RasterBackend::compute && !TileRenderer::compute_unsupported(ctx, T, a.params.lod_triangles).empty()) {
            std::printf("%8s %6s %7u %4u | skipped: %s\n", to_string(r), w == WeightKind::sand ? "sand" : "paper", n, T,
                        TileRenderer::compute_unsupported(ctx, T, a.params.lod_triangles).c_str());
            continue;
          }
          rows.push_back(bench_config(ctx, s, n, T, w, r, a));
          print_row(rows.back(), a.params.particles);
        }
  }
  std::printf("raster: who renders the tiles (graphics: instanced draws into an atlas; compute: raster_tiles.comp,\n"
              "one workgroup per tile; its 'render' column is the raster dispatch).\n");
  std::printf("weight: paper (depth only) or sand (occlusion, violations and colour; renders triangle ids too).\n"
              "stage columns: GPU timestamps (ms); wall: record + submit + wait of one iteration; CPU: the scalar\n"
              "single-thread reference (sand/src/filter_reference.cpp) of the same iteration; CPU/GPU > 1: the device is faster.\n");
  std::map<RasterBackend, double> paper_s;
  if (a.paper_objects > 0)
    for (const RasterBackend r : a.rasters)
      if (r == RasterBackend::graphics || TileRenderer::compute_unsupported(ctx, a.params.tile_size, a.params.lod_triangles).empty())
        paper_s[r] = paper_config(ctx, s, r, a);
  if (a.json.empty()) return;
  const RasterBackend default_raster = resolve_raster(ctx, RasterChoice::automatic, a.params.tile_size, a.params.lod_triangles);
  nlohmann::json j{{"device", ctx.chosen().name},
                   {"driver", ctx.chosen().driver_info},
                   {"cpu_device", ctx.is_cpu_device()},
                   {"dataset", a.dataset},
                   {"scene", a.scene},
                   {"frame", a.frame},
                   {"particles", a.params.particles},
                   {"lod_triangles", a.params.lod_triangles},
                   {"default_tile_size", a.params.tile_size},
                   {"default_weight", a.params.weight == WeightKind::sand ? "sand" : "paper"},
                   {"default_raster", to_string(default_raster)},
                   {"timed_iterations", a.iterations},
                   {"cpu_iterations", a.cpu_iterations},
                   // Lavapipe runs a command buffer's dispatches on worker threads while the queue
                   // thread writes timestamps, so its stage times of compute work are not where the
                   // time went; iteration_ms (host wall of record + submit + wait) is.
                   {"stage_ms_reliable", !ctx.is_cpu_device()},
                   {"rows", nlohmann::json::array()},
                   {"backends", nlohmann::json::object()}};
  for (const Row& r : rows) j["rows"].push_back(row_json(r, a.params.particles));
  // Per back end: the one-object row at the default tile size and weight (the paper's
  // configuration's iteration), or the first row of that back end when that was not measured.
  for (const RasterBackend b : a.rasters) {
    const Row* pick = nullptr;
    for (const Row& r : rows)
      if (r.raster == b && r.objects == 1 && r.T == a.params.tile_size && r.weight == a.params.weight) pick = &r;
    for (const Row& r : rows)
      if (pick == nullptr && r.raster == b) pick = &r;
    nlohmann::json e = pick ? row_json(*pick, a.params.particles) : nlohmann::json::object();
    e["paper_config_s_per_object"] = paper_s.count(b) ? nlohmann::json(paper_s.at(b)) : nlohmann::json(nullptr);
    if (!pick && !paper_s.count(b)) e["skipped"] = TileRenderer::compute_unsupported(ctx, a.params.tile_size, a.params.lod_triangles);
    j["backends"][to_string(b)] = e;
  }
  write_json_file(a.json, j);
  std::printf("wrote %s\n", a.json.c_str());
}

}  // namespace sand::app
