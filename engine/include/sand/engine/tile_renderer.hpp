#pragma once
// The tiled instanced depth renderer: every hypothesis (object, pose, image window) of every
// object is drawn in ONE render pass into ONE framebuffer (the atlas) holding a T x T tile per
// hypothesis; each tile shows the object's depth over its window (metres, 0 = empty), sampled as
// described in camera.hpp. Same semantics as cpu_raster.hpp (near/far clipping, both faces,
// nearest surface), which is its reference.
//
// Confinement: `clip_distances` (default) issues one instanced draw per distinct mesh, the vertex
// shader reading the pose from a storage buffer by instance index and clipping against the 4
// edges of its tile; `scissor` issues one draw per hypothesis with a scissor rectangle on its
// tile. Both give identical tiles; `sand bench --render-only` measures both.
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/camera.hpp"
#include "sand/engine/context.hpp"
#include "sand/engine/gpu_resources.hpp"
#include "sand/engine/mesh.hpp"

#include <render_interface.h>

namespace sand {

enum class Confinement { clip_distances, scissor };

struct TileRendererOptions {
  uint32_t tile_size = 64;            // T: samples per tile side
  uint32_t max_tiles = 1024;          // capacity of the atlas (hypotheses per render call)
  uint32_t max_framebuffer_dim = 0;   // atlas side limit in pixels; 0 = the device's limit
  float z_near = 0.05f;               // metres
  float z_far = 20.0f;                // metres
  Confinement confinement = Confinement::clip_distances;
  bool cull_closed_meshes = false;    // cull back faces of the meshes that are closed (is_closed):
                                      // the same depth with about half the triangles set up
  bool primitive_ids = false;         // also render each sample's triangle id (1 + index in its mesh,
                                      // 0 = empty) into an R32_UINT atlas beside the depth (id_atlas()),
                                      // flat from each triangle's provoking vertex (provoking_layout)
};

// A mesh laid out so that every triangle's first vertex (Vulkan's provoking vertex of a triangle
// list) is its own: where a triangle's first vertex already leads an earlier triangle, a copy of it
// is appended and leads this one. triangle_ids[v] is 1 + the index of the triangle v leads (0: it
// leads none), so a flat vertex output gives each fragment its triangle's id. Triangles keep their
// order, their vertices' order and positions, so the rasterizer sees the same triangles.
struct ProvokingMesh {
  std::vector<glm::vec3> positions;
  std::vector<uint32_t> triangle_ids;
  std::vector<uint32_t> indices;
};
ProvokingMesh provoking_layout(const Mesh& mesh);

struct Hypothesis {
  uint32_t mesh = 0;          // index into the meshes given to the renderer
  glm::mat4 T_cam_obj{1.0f};  // object -> camera, metres
  Window window;              // image window the tile covers (pixels)
};

struct RenderTimings {
  double render_ms = 0;     // depth pass (GPU timestamps)
  double linearize_ms = 0;  // depth -> metres per tile (GPU timestamps)
  double wall_ms = 0;       // host wall time of record + submit + wait
};

class TileRenderer {
 public:
  // Uploads `meshes` (positions and indices; throws sand::Error for a mesh without triangles)
  // and allocates the atlas for `options.max_tiles` tiles (throws sand::Error if the device or
  // max_framebuffer_dim cannot hold that many).
  TileRenderer(const Context& ctx, std::span<const Mesh> meshes, const TileRendererOptions& options);
  ~TileRenderer();
  TileRenderer(const TileRenderer&) = delete;
  TileRenderer& operator=(const TileRenderer&) = delete;

  // Renders all hypotheses with camera `cam` (the full image's intrinsics) in one render pass
  // and waits. Throws sand::Error for an unknown mesh index, an empty window, or more
  // hypotheses than max_tiles().
  void render(const PinholeCamera& cam, std::span<const Hypothesis> hypotheses);

  // For GPU-driven callers (the particle filter): records the depth pass (clear, then one
  // instanced draw per range, clip-distance confinement) into `cb`, reading the instances the
  // caller has written into instance_buffer() (InstanceData of render_interface.h, one per
  // instance index; its `tile` field picks the atlas cell). Needs Confinement::clip_distances.
  // The atlas ends in shader-read layout, visible to compute shaders; the caller must make its
  // instance writes visible to the vertex shader before the pass.
  struct DrawRange {
    uint32_t mesh = 0, first_instance = 0, count = 0;
  };
  // `ids`: also write the triangle ids (needs primitive_ids); without, id_atlas() keeps stale contents.
  void record_depth_pass(const vk::raii::CommandBuffer& cb, std::span<const DrawRange> draws, bool ids = false) const;
  const Buffer& instance_buffer() const;
  vk::Extent2D atlas_extent() const;

  // Tiles of the last render(): count * T * T floats, tile k = hypothesis k, row-major inside.
  std::span<const float> tiles() const;
  std::span<const float> tile(uint32_t k) const;

  uint32_t tile_size() const { return options_.tile_size; }
  uint32_t max_tiles() const { return max_tiles_; }
  uint32_t grid_columns() const { return columns_; }
  uint32_t grid_rows() const { return rows_; }
  uint32_t last_count() const { return last_count_; }
  const RenderTimings& last_timings() const { return timings_; }
  size_t mesh_triangles(uint32_t mesh) const;

  // The atlas (D32, shader-read layout after render()) and the linear-depth tile buffer, for
  // compute passes that score tiles.
  const Image& depth_atlas() const;
  const Image& id_atlas() const;  // R32_UINT, shader-read layout after a pass; needs primitive_ids
  const Buffer& tile_buffer() const;

  // Largest tile count an atlas of tile size T can hold on this device (or within `max_dim`).
  static uint32_t capacity(const Context& ctx, uint32_t T, uint32_t max_dim = 0);

  struct Impl;  // Vulkan objects, defined in tile_renderer.cpp

 private:
  gpu::RenderPush push_constants(uint32_t count) const;
  void record_scissor_pass(const vk::raii::CommandBuffer& cb, std::span<const Hypothesis> hyps) const;

  TileRendererOptions options_;
  uint32_t max_tiles_ = 0, columns_ = 0, rows_ = 0, last_count_ = 0;
  RenderTimings timings_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sand
