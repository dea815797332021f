#pragma once
// The compute back end of the tiled depth renderer (shaders/raster_tiles.comp): the same tiles as
// TileRenderer (one T x T tile of depth in metres per hypothesis, 0 = empty, optionally the
// triangle ids), rasterized by a compute kernel, one workgroup per hypothesis and one invocation
// per tile row, instead of the graphics pipeline. On lavapipe the graphics pipeline runs vertex
// work, clipping, setup and binning on one thread per instance; the kernel spreads all of it over
// every core. Same semantics as cpu_raster.hpp (its reference), evaluated in float: the tiles
// agree with the reference within the tolerances test_tile_renderer checks for TileRenderer.
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "sand/engine/camera.hpp"
#include "sand/engine/context.hpp"
#include "sand/engine/gpu_resources.hpp"
#include "sand/engine/mesh.hpp"
#include "sand/engine/tile_renderer.hpp"

namespace sand {

class ComputeTileRenderer {
 public:
  // Uploads `meshes` (throws sand::Error for a mesh without triangles) and allocates room for
  // options.max_tiles tiles. Uses tile_size (1..128: one invocation per row), max_tiles, z_near,
  // z_far, cull_closed_meshes and primitive_ids of `options`; confinement and
  // max_framebuffer_dim have no meaning here (there is no framebuffer).
  ComputeTileRenderer(const Context& ctx, std::span<const Mesh> meshes, const TileRendererOptions& options);
  ~ComputeTileRenderer();
  ComputeTileRenderer(const ComputeTileRenderer&) = delete;
  ComputeTileRenderer& operator=(const ComputeTileRenderer&) = delete;

  // As TileRenderer::render: every hypothesis with camera `cam` (the full image's intrinsics), in
  // one dispatch, and waits. Throws sand::Error for an unknown mesh, an empty window, or more
  // hypotheses than max_tiles().
  void render(const PinholeCamera& cam, std::span<const Hypothesis> hypotheses);

  // Tiles of the last render(): count * T * T floats, tile k = hypothesis k, row-major inside.
  std::span<const float> tiles() const;
  std::span<const float> tile(uint32_t k) const;
  // Triangle ids of tile k (1 + index in its mesh, 0 = empty); needs primitive_ids.
  std::span<const uint32_t> tile_ids(uint32_t k) const;

  uint32_t tile_size() const { return options_.tile_size; }
  uint32_t max_tiles() const { return options_.max_tiles; }
  uint32_t last_count() const { return last_count_; }
  // render_ms: the dispatch (GPU timestamps); linearize_ms is 0 (the kernel writes metres).
  const RenderTimings& last_timings() const { return timings_; }

  struct Impl;

 private:
  TileRendererOptions options_;
  uint32_t last_count_ = 0;
  RenderTimings timings_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sand
