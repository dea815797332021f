// `sand bench` (the full filter iteration): GPU stage times from timestamps, hypotheses per
// second, the CPU reference doing the same iteration in the same run, and the wall time of the
// paper's configuration (625 particles x 200 iterations) per object.
#include <algorithm>
#include <chrono>
#include <cstdio>

#include "bench.hpp"
#include "sand/core/json_file.hpp"
#include "sand/engine/error.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "sand/stage2/filter_reference.hpp"
#include "sand/stage2/observed_colour.hpp"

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
  const BoxMap boxes = gt_boxes(ds, s.frame);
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
  StageTimings gpu;
  double cpu_ms = 0;
};

// Median GPU stage times over `a.iterations` steps, and the CPU reference of one iteration.
// `weight`: the sand weight scores colour too (the frame's RGB), which renders the triangle ids.
Row bench_config(const Context& ctx, const Scene& s, uint32_t n_obj, uint32_t T, WeightKind weight, const FilterBenchArgs& a) {
  FilterParams p = a.params;
  p.tile_size = T;
  p.weight = weight;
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
  Row row{n_obj, T, weight, {}, 0};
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
  std::printf("%6s %7u %4u | %8.2f %8.2f %8.2f %8.2f %8.2f | %8.2f %10.0f |",
              to_string(r.weight), r.objects, r.T, g.resample_ms, g.instances_ms,
              g.render_ms, g.score_ms, g.reduce_ms, g.wall_ms, 1000.0 * hyps / g.wall_ms);
  if (r.cpu_ms > 0)
    std::printf(" %9.1f %10.0f %7.2f\n", r.cpu_ms, 1000.0 * hyps / r.cpu_ms, r.cpu_ms / g.wall_ms);
  else
    std::printf(" %9s %10s %7s\n", "-", "-", "-");
  std::fflush(stdout);
}

// The paper's configuration for one object: 625 particles, 200 iterations, no early stop. Returns
// the wall seconds per object, the mean over the objects timed.
double paper_config(const Context& ctx, const Scene& s, const FilterBenchArgs& a) {
  FilterParams p = a.params;
  p.particles = 625;
  p.max_iterations = 200;
  p.tau = 1e9;  // never converges early: all 200 iterations run
  const uint32_t n = static_cast<uint32_t>(std::min<size_t>(a.paper_objects, s.queries.size()));
  double total_s = 0;
  for (uint32_t i = 0; i < n; ++i) {
    ParticleFilter pf(ctx, s.meshes, p);
    const auto t0 = Clock::now();
    const auto est = pf.estimate({&s.frame.depth, s.frame.K}, std::span<const ObjectQuery>(&s.queries[i], 1));
    const double wall_s = ms_since(t0) / 1000.0;
    total_s += wall_s;
    std::printf("paper configuration (625 x 200), object %d, T=%u, %zu LOD triangles: %.2f s wall (%u iterations)\n",
                s.queries[i].obj_id, p.tile_size, pf.lod(s.queries[i].mesh).triangle_count(), wall_s, est[0].iterations);
    std::fflush(stdout);
  }
  return n > 0 ? total_s / n : 0.0;
}

nlohmann::json row_json(const Row& r, uint32_t particles) {
  const double hyps = static_cast<double>(r.objects) * particles;
  const auto opt = [](bool has, double v) { return has ? nlohmann::json(v) : nlohmann::json(nullptr); };
  return {{"weight", to_string(r.weight)},
          {"objects", r.objects},
          {"tile_size", r.T},
          {"iteration_ms", r.gpu.wall_ms},
          {"hypotheses_per_s", 1000.0 * hyps / r.gpu.wall_ms},
          {"stage_ms", {{"resample", r.gpu.resample_ms}, {"instances", r.gpu.instances_ms}, {"render", r.gpu.render_ms},
                        {"score", r.gpu.score_ms}, {"reduce", r.gpu.reduce_ms}}},
          {"cpu_iteration_ms", opt(r.cpu_ms > 0, r.cpu_ms)},
          {"cpu_over_device", opt(r.cpu_ms > 0, r.cpu_ms / r.gpu.wall_ms)}};
}

// --json: the run's rows, and per back end (the graphics pipeline is the only one) the
// one-object row at the default tile size and weight with the paper configuration's time.
void write_bench_json(const Context& ctx, const FilterBenchArgs& a, const std::vector<Row>& rows, double paper_s) {
  nlohmann::json j{{"device", ctx.chosen().name},
                   {"driver", ctx.chosen().driver_info},
                   {"cpu_device", ctx.is_cpu_device()},
                   {"dataset", a.dataset},
                   {"scene", a.scene},
                   {"frame", a.frame},
                   {"particles", a.params.particles},
                   {"lod_triangles", a.params.lod_triangles},
                   {"default_tile_size", a.params.tile_size},
                   {"default_weight", to_string(a.params.weight)},
                   {"timed_iterations", a.iterations},
                   {"cpu_iterations", a.cpu_iterations},
                   // Lavapipe runs a command buffer's dispatches on worker threads while its queue
                   // thread writes the timestamps: there the stage times are not where the time
                   // went (scoring 2.5 M samples 'in 0.5 ms'); iteration_ms, the host's wall, is.
                   {"stage_ms_reliable", !ctx.is_cpu_device()},
                   {"rows", nlohmann::json::array()}};
  const Row* pick = nullptr;
  for (const Row& r : rows) {
    j["rows"].push_back(row_json(r, a.params.particles));
    if (r.objects == 1 && r.T == a.params.tile_size && r.weight == a.params.weight) pick = &r;
  }
  nlohmann::json g = pick ? row_json(*pick, a.params.particles) : nlohmann::json::object();
  g["paper_config_s_per_object"] = a.paper_objects > 0 ? nlohmann::json(paper_s) : nlohmann::json(nullptr);
  j["backends"] = {{"graphics", g}};
  write_json_file(a.json, j);
  std::printf("wrote %s\n", a.json.c_str());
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
  std::printf("%6s %7s %4s | %8s %8s %8s %8s %8s | %8s %10s | %9s %10s %7s\n", "weight", "objects", "T", "resample", "instanc", "render",
              "score", "reduce", "wall ms", "hyp/s", "CPU ms", "CPU hyp/s", "CPU/GPU");
  std::vector<Row> rows;
  for (uint32_t n : a.object_counts) {
    if (n == 0 || n > s.queries.size()) throw Error("the frame has " + std::to_string(s.queries.size()) + " objects, asked for " + std::to_string(n));
    for (uint32_t T : a.tiles)
      for (const WeightKind w : {WeightKind::paper, WeightKind::sand}) {
        rows.push_back(bench_config(ctx, s, n, T, w, a));
        print_row(rows.back(), a.params.particles);
      }
  }
  std::printf("weight: paper (depth only) or sand (occlusion, violations and colour; renders triangle ids too).\n"
              "stage columns: GPU timestamps (ms); wall: record + submit + wait of one iteration; CPU: the scalar\n"
              "single-thread reference (sand/src/stage2/filter_reference.cpp) of the same iteration; CPU/GPU > 1: the device is faster.\n");
  if (ctx.is_cpu_device())
    std::printf("On this CPU device the stage columns are not where the time went: its worker threads run the compute\n"
                "dispatches while the queue thread writes the timestamps. Only wall ms is a measurement here.\n");
  const double paper_s = a.paper_objects > 0 ? paper_config(ctx, s, a) : 0.0;
  if (!a.json.empty()) write_bench_json(ctx, a, rows, paper_s);
}

}  // namespace sand::app
