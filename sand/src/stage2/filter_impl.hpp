#pragma once
// Private to the filter's sources: the state behind ParticleFilter (buffers, pipelines, the
// loaded frame). particle_filter.cpp owns the GPU side, filter_search.cpp the host's search.
#include "sand/engine/gpu_resources.hpp"
#include "sand/engine/tile_renderer.hpp"
#include "sand/stage2/filter.hpp"

namespace sand {

struct ParticleFilter::Impl {
  const Context* ctx = nullptr;
  FilterParams params;
  std::vector<Mesh> lods;
  std::vector<std::shared_ptr<TurnCache>> turns;  // per LOD: its FilterModel's
  std::vector<std::vector<glm::vec4>> albedo;  // per LOD: per-triangle albedo (triangle_albedo)
  std::unique_ptr<TileRenderer> renderer;
  uint32_t capacity = 0;  // particles the buffers hold

  // Frame state.
  Intrinsics K;
  std::vector<gpu::BoxData> boxes;
  std::vector<gpu::ObjectData> objects;
  std::vector<std::string> absent_reason;
  uint32_t total = 0;
  uint32_t current = 0;  // which particle buffer holds the current generation
  Buffer particles[2], box_buf, object_buf, windows, scores, reductions, cumsum, depth, ancestors;
  Buffer tile_ids, colour, albedo_buf, mesh_buf, claim_buf;
  std::vector<uint32_t> claims;  // per pixel: 0, 1 + the object whose estimate explains it, or k_support_claim
  SupportPlane support;          // the loaded frame's (FilterParams::explain_support)
  std::vector<std::vector<gpu::Particle>> proposal_pool;  // per object: the best proposals, for re-proposals
  DepthImage observed;           // the cleaned observed depth of the loaded frame
  bool has_colour = false;  // the current frame's colour is compared
  Buffer dummy;  // bound where a buffer is not allocated yet

  vk::raii::Sampler sampler{nullptr};
  vk::raii::DescriptorSetLayout set_layout{nullptr};
  vk::raii::PipelineLayout layout{nullptr};
  vk::raii::Pipeline make_instances{nullptr}, score_tiles{nullptr}, reduce_weights{nullptr}, resample_perturb{nullptr};
  vk::raii::Pipeline score_tiles_kept{nullptr};  // score_tiles that also writes the tiles (made by keep_tiles(true))
  bool keep_tiles = false;
  vk::raii::DescriptorPool pool{nullptr};
  vk::raii::DescriptorSet sets[2]{vk::raii::DescriptorSet{nullptr}, vk::raii::DescriptorSet{nullptr}};
  vk::raii::CommandBuffer cb{nullptr};
  Timestamps stamps;
  StageTimings timings;

  void create_pipelines();
  vk::raii::Pipeline make_pipeline(const char* name, uint32_t group, uint32_t keep) const;
  uint32_t score_group() const;  // score_tiles' invocations per tile on this device
  void allocate(uint32_t particles, uint32_t box_count, uint32_t object_count);
  void write_sets();
  gpu::FilterPush push(uint32_t iteration) const;
  void record_and_run(bool resample, uint32_t iteration, bool score);
  void set_noise(uint32_t iteration);
  // The colour is compared (and the triangle ids rendered) only for the sand weight on a frame with colour.
  bool colour_pass() const { return has_colour && params.weight == WeightKind::sand; }
};

}  // namespace sand
