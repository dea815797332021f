// GPU tiled instanced depth renderer against the CPU reference rasterizer, over the real models.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include <glm/gtc/quaternion.hpp>

#include "sand/engine/cpu_raster.hpp"
#include "sand/engine/error.hpp"
#include "sand/engine/footprint.hpp"
#include "sand/engine/tile_renderer.hpp"
#include "test_support.hpp"

using namespace sand;

namespace {

const Intrinsics k_ycbv{{1066.778, 1067.487, 312.9869, 241.3109}, 640, 480};

// Three real YCB-Video models at the default particle level of detail.
const std::vector<Mesh>& lod_meshes() {
  static const std::vector<Mesh> meshes = [] {
    std::vector<Mesh> out;
    for (const char* id : {"obj_000008", "obj_000014", "obj_000021"})
      out.push_back(simplify_mesh(load_mesh(test::assets() / "ycbv-real/models" / (std::string(id) + ".glb"))));
    return out;
  }();
  return meshes;
}

glm::mat4 random_pose(std::mt19937& rng, glm::dvec3 centre) {
  std::normal_distribution<float> g;
  glm::quat q(g(rng), g(rng), g(rng), g(rng));
  glm::mat4 T = glm::mat4_cast(glm::normalize(q));
  T[3] = glm::vec4(glm::vec3(centre), 1.0f);
  return T;
}

// A pose whose object centre projects at pixel (u, v) at depth z.
glm::mat4 pose_at(std::mt19937& rng, double u, double v, double z) {
  const auto& c = k_ycbv.cam;
  return random_pose(rng, {(u - c.cx) * z / c.fx, (v - c.cy) * z / c.fy, z});
}

Window window_for(const Mesh& mesh, const glm::mat4& T, std::mt19937& rng) {
  std::uniform_real_distribution<double> jitter(-0.1, 0.1);
  auto win = sphere_window(k_ycbv.cam, T, bounding_sphere(mesh), 0.05);
  if (!win) return Window{100, 100, 200, 200};
  Window w = square_window(*win);
  w.u0 += jitter(rng) * w.w;
  w.v0 += jitter(rng) * w.h;
  return w;
}

struct TileDiff {
  size_t both = 0, gpu_only = 0, cpu_only = 0, interior_mismatch = 0;
  size_t depth_edge = 0;       // both covered, > 1 mm apart, but within 1 mm of a CPU neighbour
  size_t depth_interior = 0;   // both covered, > 1 mm apart from the CPU sample and its neighbours
  double max_depth_error = 0;  // over both-covered samples that are not depth edges
};

// Rounding may move an edge by one sample: where the two renderers disagree, whether on
// coverage (outer silhouette) or on depth (an inner occlusion edge, where one hits the front
// surface and the other the one behind, or a sliver thinner than a sample that only one of them
// hits), the disagreement must be explained by a neighbouring sample of the other render.
// Anything else is an error.
TileDiff compare_tile(std::span<const float> gpu, std::span<const float> cpu, int T) {
  TileDiff d;
  auto at = [&](int x, int y) { return cpu[static_cast<size_t>(y * T + x)]; };
  auto covered = [&](int x, int y) { return at(x, y) > 0.0f; };
  for (int y = 0; y < T; ++y)
    for (int x = 0; x < T; ++x) {
      const size_t i = static_cast<size_t>(y * T + x);
      const bool g = gpu[i] > 0.0f, c = cpu[i] > 0.0f;
      if (g && c) {
        ++d.both;
        const double err = std::abs(gpu[i] - cpu[i]);
        if (err <= 1e-3) {
          d.max_depth_error = std::max(d.max_depth_error, err);
          continue;
        }
        // The GPU value must lie within the depth range of the CPU's 3x3 neighbourhood, widened
        // by half that range (an edge moved by up to half a sample) and at least 1 mm: the
        // surface on the other side of the edge. On a smooth surface the range is narrow, so a
        // wrong GPU depth is still caught.
        float lo = cpu[i], hi = cpu[i];
        for (int ny = std::max(0, y - 1); ny <= std::min(T - 1, y + 1); ++ny)
          for (int nx = std::max(0, x - 1); nx <= std::min(T - 1, x + 1); ++nx)
            if (covered(nx, ny)) { lo = std::min(lo, at(nx, ny)); hi = std::max(hi, at(nx, ny)); }
        const float slack = std::max(1e-3f, 0.5f * (hi - lo));
        if (gpu[i] >= lo - slack && gpu[i] <= hi + slack) {
          ++d.depth_edge;
        } else {
          ++d.depth_interior;
          d.max_depth_error = std::max(d.max_depth_error, err);
        }
      } else if (g != c) {
        (g ? d.gpu_only : d.cpu_only)++;
        bool edge = false;
        const int nx[] = {x - 1, x + 1, x, x}, ny[] = {y, y, y - 1, y + 1};
        for (int k = 0; k < 4; ++k)
          if (nx[k] >= 0 && ny[k] >= 0 && nx[k] < T && ny[k] < T && covered(nx[k], ny[k]) != c) edge = true;
        if (!edge) ++d.interior_mismatch;
      }
    }
  return d;
}

// Renders `hyps` on the GPU and on the CPU and checks every tile.
void check_against_cpu(const std::vector<Hypothesis>& hyps, uint32_t T,
                       Confinement confinement = Confinement::clip_distances, bool cull_closed = false) {
  const auto& meshes = lod_meshes();
  TileRendererOptions opt;
  opt.tile_size = T;
  opt.max_tiles = static_cast<uint32_t>(std::max<size_t>(hyps.size(), 1));
  opt.confinement = confinement;
  opt.cull_closed_meshes = cull_closed;
  TileRenderer renderer(test::gpu(), meshes, opt);
  renderer.render(k_ycbv.cam, hyps);
  REQUIRE(renderer.last_count() == hyps.size());
  TileDiff total;
  size_t cpu_covered = 0;
  for (uint32_t k = 0; k < hyps.size(); ++k) {
    const auto cpu = cpu_render_tile(meshes[hyps[k].mesh], hyps[k].T_cam_obj, k_ycbv, hyps[k].window,
                                     static_cast<int>(T), RasterOptions{opt.z_near, opt.z_far});
    const TileDiff d = compare_tile(renderer.tile(k), cpu, static_cast<int>(T));
    cpu_covered += d.both + d.cpu_only;
    total.both += d.both;
    total.gpu_only += d.gpu_only;
    total.cpu_only += d.cpu_only;
    total.interior_mismatch += d.interior_mismatch;
    total.depth_edge += d.depth_edge;
    total.depth_interior += d.depth_interior;
    total.max_depth_error = std::max(total.max_depth_error, d.max_depth_error);
  }
  const size_t mismatch = total.gpu_only + total.cpu_only;
  MESSAGE(hyps.size(), " tiles of ", T, ": ", total.both, " samples covered by both, ", mismatch,
          " silhouette coverage mismatches, ", total.depth_edge, " inner-edge depth shifts, max depth error ",
          total.max_depth_error * 1000, " mm elsewhere");
  CHECK(total.max_depth_error < 1e-3);
  CHECK(total.depth_interior == 0);
  CHECK(total.interior_mismatch == 0);
  // Edge disagreement from float rounding is rare: at most 1% of the covered samples.
  const double covered = static_cast<double>(std::max<size_t>(cpu_covered, 100));
  CHECK(static_cast<double>(mismatch) <= 0.01 * covered);
  CHECK(static_cast<double>(total.depth_edge) <= 0.01 * covered);
  CHECK(test::gpu().validation_errors() == 0);
}

std::vector<Hypothesis> random_hypotheses(size_t n, uint32_t seed, double spread = 1.0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(320 - 300 * spread, 320 + 300 * spread), v(240 - 220 * spread, 240 + 220 * spread);
  std::uniform_real_distribution<double> z(0.4, 1.2);
  std::vector<Hypothesis> hyps;
  for (size_t i = 0; i < n; ++i) {
    Hypothesis h;
    h.mesh = static_cast<uint32_t>((i * 7 + seed) % 3);
    h.T_cam_obj = pose_at(rng, u(rng), v(rng), z(rng));
    h.window = window_for(lod_meshes()[h.mesh], h.T_cam_obj, rng);
    hyps.push_back(h);
  }
  return hyps;
}

}  // namespace

TEST_CASE("tile renderer: GPU tiles equal the CPU reference") {
  SUBCASE("1 hypothesis") { check_against_cpu(random_hypotheses(1, 1), 64); }
  SUBCASE("37 hypotheses of 3 interleaved meshes (not a multiple of the workgroup size), T=32") {
    check_against_cpu(random_hypotheses(37, 2), 32);
  }
  SUBCASE("300 hypotheses, T=64") { check_against_cpu(random_hypotheses(300, 3), 64); }
  SUBCASE("20 hypotheses, T=128") { check_against_cpu(random_hypotheses(20, 4), 128); }
  SUBCASE("partly outside the image") { check_against_cpu(random_hypotheses(40, 5, 1.25), 64); }
  SUBCASE("fully outside the image") {
    std::mt19937 rng(6);
    std::vector<Hypothesis> hyps;
    for (uint32_t i = 0; i < 12; ++i) {
      const glm::mat4 T = pose_at(rng, i % 2 ? -300.0 : 950.0, i % 3 ? -200.0 : 700.0, 0.6);
      hyps.push_back({i % 3, T, window_for(lod_meshes()[i % 3], T, rng)});
    }
    check_against_cpu(hyps, 64);
  }
  SUBCASE("behind the camera and straddling the near plane") {
    std::mt19937 rng(7);
    std::vector<Hypothesis> hyps;
    for (uint32_t i = 0; i < 10; ++i) {
      const double z = i < 5 ? -0.5 : 0.02 + 0.02 * i;  // behind, then crossing z_near = 0.05
      hyps.push_back({i % 3, random_pose(rng, {0.01 * i, -0.01, z}), Window{120, 80, 400, 320}});
    }
    check_against_cpu(hyps, 64);
  }
  SUBCASE("windows smaller than the object: each instance stays in its tile") {
    std::mt19937 rng(8);
    std::vector<Hypothesis> hyps;
    for (uint32_t i = 0; i < 25; ++i) {
      const glm::mat4 T = pose_at(rng, 320, 240, 0.5);
      hyps.push_back({i % 3, T, Window{300.0 + i, 220.0, 40, 40}});
    }
    check_against_cpu(hyps, 32);
  }
  SUBCASE("culling the back faces of closed meshes gives the same tiles") {
    for (const Mesh& m : lod_meshes()) CHECK(is_closed(m));
    check_against_cpu(random_hypotheses(60, 15), 64, Confinement::clip_distances, true);
  }
  SUBCASE("scissor confinement gives the same tiles") {
    check_against_cpu(random_hypotheses(30, 9), 64, Confinement::scissor);
  }
}

TEST_CASE("tile renderer: the maximum tile count the framebuffer allows") {
  const uint32_t T = 32, dim = 256;  // an 8 x 8 atlas
  const uint32_t cap = TileRenderer::capacity(test::gpu(), T, dim);
  REQUIRE(cap == 64);
  TileRendererOptions opt;
  opt.tile_size = T;
  opt.max_tiles = cap;
  opt.max_framebuffer_dim = dim;
  TileRenderer renderer(test::gpu(), lod_meshes(), opt);
  CHECK(renderer.grid_columns() * T <= dim);
  CHECK(renderer.grid_rows() * T <= dim);
  const auto hyps = random_hypotheses(cap, 10);
  renderer.render(k_ycbv.cam, hyps);
  for (uint32_t k = 0; k < cap; k += 9) {
    const auto cpu = cpu_render_tile(lod_meshes()[hyps[k].mesh], hyps[k].T_cam_obj, k_ycbv, hyps[k].window, T);
    const TileDiff d = compare_tile(renderer.tile(k), cpu, T);
    CHECK(d.max_depth_error < 1e-3);
    CHECK(d.depth_interior == 0);
    CHECK(d.interior_mismatch == 0);
  }
  const auto more = random_hypotheses(cap + 1, 11);
  CHECK_THROWS_WITH_AS(renderer.render(k_ycbv.cam, more), doctest::Contains("capacity"), Error);
  opt.max_tiles = cap + 1;
  CHECK_THROWS_WITH_AS(TileRenderer(test::gpu(), lod_meshes(), opt), doctest::Contains("do not fit"), Error);
}

TEST_CASE("tile renderer: repeated renders reuse the atlas without stale tiles") {
  TileRendererOptions opt;
  opt.tile_size = 32;
  opt.max_tiles = 16;
  TileRenderer renderer(test::gpu(), lod_meshes(), opt);
  renderer.render(k_ycbv.cam, random_hypotheses(16, 12));
  auto second = random_hypotheses(5, 13);
  renderer.render(k_ycbv.cam, second);
  CHECK(renderer.last_count() == 5);
  for (uint32_t k = 0; k < 5; ++k) {
    const auto cpu = cpu_render_tile(lod_meshes()[second[k].mesh], second[k].T_cam_obj, k_ycbv, second[k].window, 32);
    CHECK(compare_tile(renderer.tile(k), cpu, 32).interior_mismatch == 0);
  }
  renderer.render(k_ycbv.cam, {});
  CHECK(renderer.last_count() == 0);
  CHECK(renderer.last_timings().wall_ms >= 0);
}

TEST_CASE("tile renderer: bad input") {
  TileRendererOptions opt;
  opt.tile_size = 32;
  opt.max_tiles = 4;
  SUBCASE("a mesh without triangles") {
    std::vector<Mesh> meshes(1);
    meshes[0].name = "empty";
    CHECK_THROWS_WITH_AS(TileRenderer(test::gpu(), meshes, opt), doctest::Contains("no triangles"), Error);
  }
  SUBCASE("unknown mesh index") {
    TileRenderer renderer(test::gpu(), lod_meshes(), opt);
    std::vector<Hypothesis> hyps{{7, glm::mat4(1.0f), Window{0, 0, 10, 10}}};
    CHECK_THROWS_WITH_AS(renderer.render(k_ycbv.cam, hyps), doctest::Contains("names mesh 7"), Error);
  }
  SUBCASE("empty window") {
    TileRenderer renderer(test::gpu(), lod_meshes(), opt);
    std::vector<Hypothesis> hyps{{0, glm::mat4(1.0f), Window{0, 0, 0, 10}}};
    CHECK_THROWS_WITH_AS(renderer.render(k_ycbv.cam, hyps), doctest::Contains("empty window"), Error);
  }
  SUBCASE("tile size zero") {
    opt.tile_size = 0;
    CHECK_THROWS_AS(TileRenderer(test::gpu(), lod_meshes(), opt), Error);
  }
}

TEST_CASE("tile renderer: the comparison itself catches wrong depth and coverage") {
  // The edge allowances of compare_tile must not hide real errors: corrupt a correct tile.
  const auto hyps = random_hypotheses(1, 14);
  const auto cpu = cpu_render_tile(lod_meshes()[hyps[0].mesh], hyps[0].T_cam_obj, k_ycbv, hyps[0].window, 64);
  std::vector<float> bad = cpu;
  size_t centre = 0;
  for (size_t i = 0; i < bad.size(); ++i)
    if (cpu[i] > 0 && (i / 64) > 16 && (i % 64) > 16) { centre = i; break; }
  REQUIRE(cpu[centre] > 0);
  CHECK(compare_tile(bad, cpu, 64).depth_interior == 0);
  bad[centre + 64 * 8 + 8] += 0.005f;  // 5 mm off inside the object
  CHECK(compare_tile(bad, cpu, 64).depth_interior == 1);
  bad = cpu;
  bad[centre + 64 * 8 + 8] = 0.0f;  // a hole inside the object
  CHECK(compare_tile(bad, cpu, 64).interior_mismatch == 1);
}

TEST_CASE("tile renderer: closedness decides culling per mesh") {
  Mesh tetra;
  tetra.positions = {{0, 0, 0}, {0.05f, 0, 0}, {0, 0.05f, 0}, {0, 0, 0.05f}};
  tetra.indices = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};  // outward, counter-clockwise
  CHECK(is_closed(tetra));
  Mesh open = tetra;
  open.indices.resize(9);  // one face missing
  CHECK_FALSE(is_closed(open));
  Mesh flipped = tetra;
  std::swap(flipped.indices[10], flipped.indices[11]);  // one face turned inside out
  CHECK_FALSE(is_closed(flipped));

  // An open mesh (the mug with a hole cut in it) next to a closed one: the open one must be
  // drawn with both faces (seen through the hole, its inside shows), the closed one culled.
  std::vector<Mesh> meshes{lod_meshes()[0], lod_meshes()[1]};
  meshes[1].indices.erase(meshes[1].indices.begin(), meshes[1].indices.begin() + 3 * 60);
  REQUIRE_FALSE(is_closed(meshes[1]));
  TileRendererOptions opt;
  opt.tile_size = 64;
  opt.max_tiles = 40;
  opt.cull_closed_meshes = true;
  TileRenderer renderer(test::gpu(), meshes, opt);
  auto hyps = random_hypotheses(40, 16);
  for (auto& h : hyps) h.mesh %= 2;
  renderer.render(k_ycbv.cam, hyps);
  for (uint32_t k = 0; k < hyps.size(); ++k) {
    const auto cpu = cpu_render_tile(meshes[hyps[k].mesh], hyps[k].T_cam_obj, k_ycbv, hyps[k].window, 64);
    const TileDiff d = compare_tile(renderer.tile(k), cpu, 64);
    CHECK(d.depth_interior == 0);
    CHECK(d.interior_mismatch == 0);
  }
  CHECK(test::gpu().validation_errors() == 0);
}

TEST_CASE("tile renderer: every triangle leads with a vertex of its own (provoking_layout)") {
  // The real LODs, and four triangles on three vertices (a double-sided sheet twice over), where
  // the triangles that start with an earlier one's first vertex need a copy of it.
  Mesh sheet;
  sheet.positions = {{0, 0, 0}, {0.05f, 0, 0}, {0, 0.05f, 0}};
  sheet.indices = {0, 1, 2, 0, 2, 1, 1, 2, 0, 2, 1, 0};
  std::vector<Mesh> meshes = lod_meshes();
  meshes.push_back(sheet);
  for (const Mesh& mesh : meshes) {
    CAPTURE(mesh.name);
    const ProvokingMesh p = provoking_layout(mesh);
    REQUIRE(p.indices.size() == mesh.indices.size());
    REQUIRE(p.triangle_ids.size() == p.positions.size());
    REQUIRE(p.positions.size() >= mesh.positions.size());
    std::vector<int> leads(p.positions.size(), 0);
    for (size_t t = 0; t < mesh.triangle_count(); ++t) {
      const uint32_t* a = &mesh.indices[3 * t];
      const uint32_t* b = &p.indices[3 * t];
      for (int r = 0; r < 3; ++r) CHECK(p.positions[b[r]] == mesh.positions[a[r]]);  // the same corners, in order
      CHECK(b[1] == a[1]);
      CHECK(b[2] == a[2]);
      CHECK(p.triangle_ids[b[0]] == t + 1);  // the first vertex names this triangle ...
      ++leads[b[0]];
    }
    for (int n : leads) CHECK(n <= 1);  // ... and leads no other
    MESSAGE(mesh.name, ": ", mesh.triangle_count(), " triangles, ", mesh.positions.size(), " vertices -> ",
            p.positions.size());
  }
  const ProvokingMesh f = provoking_layout(sheet);
  CHECK(f.positions.size() == 4);  // 0, 1, 2 lead triangles 0, 2, 3; triangle 1 starts with 0 too: a copy
}
