#include "sand/engine/compute_tile_renderer.hpp"

#include <algorithm>
#include <chrono>
#include <string>

#include <render_interface.h>

#include "sand/engine/error.hpp"

namespace sand {

namespace {
// Triangles set up per pass of raster_tiles.comp: 3 fan slots of 64 bytes of shared memory each,
// at most 128 (24 KiB), fewer where the device has less shared memory (Vulkan guarantees 16 KiB).
uint32_t chunk_for(const Context& ctx) {
  const uint32_t shared = ctx.physical_device().getProperties().limits.maxComputeSharedMemorySize;
  return std::clamp<uint32_t>((shared - 64) / (3 * 64), 1, 128);
}
}  // namespace

struct ComputeTileRenderer::Impl {
  const Context* ctx = nullptr;
  Buffer vertices, indices, meshes, instances, tiles, ids;
  uint32_t mesh_count = 0;
  ComputePipeline raster;
  vk::raii::DescriptorPool pool{nullptr};
  vk::raii::DescriptorSet set{nullptr};
  vk::raii::CommandBuffer cb{nullptr};
  Timestamps timestamps;
};

ComputeTileRenderer::ComputeTileRenderer(const Context& ctx, std::span<const Mesh> meshes,
                                         const TileRendererOptions& options)
    : options_(options), impl_(std::make_unique<Impl>()) {
  const uint32_t T = options.tile_size;
  if (T == 0 || T > 128) throw Error("the compute renderer's tile size must be between 1 and 128, got " + std::to_string(T));
  if (options.max_tiles == 0) throw Error("the tile renderer needs room for at least one tile");
  if (!(options.z_near > 0.0f) || !(options.z_far > options.z_near)) throw Error("need 0 < z_near < z_far (metres)");
  if (meshes.empty()) throw Error("the tile renderer needs at least one mesh");
  Impl& m = *impl_;
  m.ctx = &ctx;
  size_t nv = 0, ni = 0;
  for (size_t i = 0; i < meshes.size(); ++i) {
    if (meshes[i].triangle_count() == 0)
      throw Error("mesh " + std::to_string(i) + " ('" + meshes[i].name + "') has no triangles");
    nv += meshes[i].positions.size();
    ni += meshes[i].indices.size();
  }
  const auto storage = vk::BufferUsageFlagBits::eStorageBuffer;
  m.vertices = Buffer(ctx, nv * sizeof(glm::vec3), storage, "compute_tiles.vertices");
  m.indices = Buffer(ctx, ni * sizeof(uint32_t), storage, "compute_tiles.indices");
  m.meshes = Buffer(ctx, meshes.size() * sizeof(glm::uvec4), storage, "compute_tiles.meshes");
  size_t v = 0, k = 0;
  std::vector<glm::uvec4> table;
  for (const Mesh& mesh : meshes) {
    const bool cull = options.cull_closed_meshes && is_closed(mesh);
    table.emplace_back(static_cast<uint32_t>(k), static_cast<uint32_t>(mesh.indices.size()), static_cast<uint32_t>(v),
                       cull ? 1u : 0u);
    m.vertices.write(mesh.positions.data(), mesh.positions.size() * sizeof(glm::vec3), v * sizeof(glm::vec3));
    m.indices.write(mesh.indices.data(), mesh.indices.size() * sizeof(uint32_t), k * sizeof(uint32_t));
    v += mesh.positions.size();
    k += mesh.indices.size();
  }
  m.meshes.write(table.data(), table.size() * sizeof(glm::uvec4));
  m.mesh_count = static_cast<uint32_t>(meshes.size());
  const vk::DeviceSize samples = static_cast<vk::DeviceSize>(options.max_tiles) * T * T;
  m.instances = Buffer(ctx, options.max_tiles * sizeof(gpu::InstanceData), storage, "compute_tiles.instances");
  m.tiles = Buffer(ctx, samples * sizeof(float), storage, "compute_tiles.depth_m");
  m.ids = Buffer(ctx, options.primitive_ids ? samples * sizeof(uint32_t) : sizeof(uint32_t), storage, "compute_tiles.ids");

  const auto cs = vk::ShaderStageFlagBits::eCompute;
  const auto sb = vk::DescriptorType::eStorageBuffer;
  const vk::DescriptorSetLayoutBinding bindings[] = {
      {SAND_BINDING_INSTANCES, sb, 1, cs},        {SAND_BINDING_TILES_OUT, sb, 1, cs},
      {SAND_BINDING_RASTER_VERTICES, sb, 1, cs},  {SAND_BINDING_RASTER_INDICES, sb, 1, cs},
      {SAND_BINDING_RASTER_MESHES, sb, 1, cs},    {SAND_BINDING_RASTER_IDS, sb, 1, cs}};
  const uint32_t spec[] = {T, chunk_for(ctx), options.primitive_ids ? 1u : 0u};
  m.raster = make_compute_pipeline(ctx, "raster_tiles.comp", bindings, sizeof(gpu::RenderPush), spec);
  const vk::DescriptorPoolSize size{sb, 6};
  m.pool = vk::raii::DescriptorPool(ctx.device(),
                                    vk::DescriptorPoolCreateInfo{vk::DescriptorPoolCreateFlagBits::eFreeDescriptorSet, 1, size});
  vk::raii::DescriptorSets sets(ctx.device(), vk::DescriptorSetAllocateInfo{*m.pool, *m.raster.set_layout});
  m.set = std::move(sets[0]);
  const vk::DescriptorBufferInfo infos[] = {{m.instances.handle(), 0, VK_WHOLE_SIZE}, {m.tiles.handle(), 0, VK_WHOLE_SIZE},
                                            {m.vertices.handle(), 0, VK_WHOLE_SIZE},  {m.indices.handle(), 0, VK_WHOLE_SIZE},
                                            {m.meshes.handle(), 0, VK_WHOLE_SIZE},    {m.ids.handle(), 0, VK_WHOLE_SIZE}};
  const uint32_t binding_of[] = {SAND_BINDING_INSTANCES,       SAND_BINDING_TILES_OUT,     SAND_BINDING_RASTER_VERTICES,
                                 SAND_BINDING_RASTER_INDICES,  SAND_BINDING_RASTER_MESHES, SAND_BINDING_RASTER_IDS};
  std::vector<vk::WriteDescriptorSet> writes;
  for (size_t i = 0; i < 6; ++i) writes.push_back({*m.set, binding_of[i], 0, 1, sb, nullptr, &infos[i]});
  ctx.device().updateDescriptorSets(writes, {});
  m.cb = ctx.allocate_command_buffer();
  m.timestamps = Timestamps(ctx, 2);
}

ComputeTileRenderer::~ComputeTileRenderer() = default;

std::span<const float> ComputeTileRenderer::tiles() const {
  const size_t n = static_cast<size_t>(last_count_) * options_.tile_size * options_.tile_size;
  return {static_cast<const float*>(impl_->tiles.mapped()), n};
}

std::span<const float> ComputeTileRenderer::tile(uint32_t k) const {
  if (k >= last_count_) throw std::out_of_range("tile index out of range");
  const size_t tt = static_cast<size_t>(options_.tile_size) * options_.tile_size;
  return tiles().subspan(k * tt, tt);
}

std::span<const uint32_t> ComputeTileRenderer::tile_ids(uint32_t k) const {
  if (!options_.primitive_ids) throw std::logic_error("tile_ids: the renderer was made without primitive_ids");
  if (k >= last_count_) throw std::out_of_range("tile index out of range");
  const size_t tt = static_cast<size_t>(options_.tile_size) * options_.tile_size;
  return {static_cast<const uint32_t*>(impl_->ids.mapped()) + k * tt, tt};
}

void ComputeTileRenderer::render(const PinholeCamera& cam, std::span<const Hypothesis> hyps) {
  Impl& m = *impl_;
  if (hyps.size() > options_.max_tiles)
    throw Error(std::to_string(hyps.size()) + " hypotheses exceed the renderer's capacity of " +
                std::to_string(options_.max_tiles) + " tiles");
  const auto t0 = std::chrono::steady_clock::now();
  const uint32_t T = options_.tile_size;
  const auto n = static_cast<uint32_t>(hyps.size());
  auto* inst = static_cast<gpu::InstanceData*>(m.instances.mapped());
  for (uint32_t i = 0; i < n; ++i) {
    if (hyps[i].mesh >= m.mesh_count)
      throw Error("hypothesis " + std::to_string(i) + " names mesh " + std::to_string(hyps[i].mesh) + ", but only " +
                  std::to_string(m.mesh_count) + " mesh(es) are loaded");
    if (!(hyps[i].window.w > 0) || !(hyps[i].window.h > 0))
      throw Error("hypothesis " + std::to_string(i) + " has an empty window");
    const PinholeCamera c = crop_camera(cam, hyps[i].window, static_cast<int>(T));
    inst[i].T_cam_obj = hyps[i].T_cam_obj;
    inst[i].camera = glm::vec4(static_cast<float>(c.fx), static_cast<float>(c.fy), static_cast<float>(c.cx),
                               static_cast<float>(c.cy));
    inst[i].tile = glm::uvec4(0, 0, hyps[i].mesh, 0);
  }
  gpu::RenderPush push{};
  push.fb = glm::vec4(0.0f, 0.0f, options_.z_near, options_.z_far);
  push.grid = glm::uvec4(T, 0, 0, n);
  const auto& cb = m.cb;
  cb.reset();
  cb.begin(vk::CommandBufferBeginInfo{vk::CommandBufferUsageFlagBits::eOneTimeSubmit});
  m.timestamps.reset(cb);
  const vk::MemoryBarrier from_host{vk::AccessFlagBits::eHostWrite, vk::AccessFlagBits::eShaderRead};
  cb.pipelineBarrier(vk::PipelineStageFlagBits::eHost, vk::PipelineStageFlagBits::eComputeShader, {}, from_host, {}, {});
  m.timestamps.write(cb, 0, vk::PipelineStageFlagBits::eTopOfPipe);
  if (n > 0) {
    cb.bindPipeline(vk::PipelineBindPoint::eCompute, *m.raster.pipeline);
    cb.bindDescriptorSets(vk::PipelineBindPoint::eCompute, *m.raster.layout, 0, *m.set, {});
    cb.pushConstants<gpu::RenderPush>(*m.raster.layout, vk::ShaderStageFlagBits::eCompute, 0, push);
    cb.dispatch(n, 1, 1);
  }
  m.timestamps.write(cb, 1, vk::PipelineStageFlagBits::eBottomOfPipe);
  const vk::MemoryBarrier to_host{vk::AccessFlagBits::eShaderWrite, vk::AccessFlagBits::eHostRead};
  cb.pipelineBarrier(vk::PipelineStageFlagBits::eComputeShader, vk::PipelineStageFlagBits::eHost, {}, to_host, {}, {});
  cb.end();
  m.ctx->submit_and_wait(cb);
  last_count_ = n;
  const auto ts = m.timestamps.read_ns();
  timings_.render_ms = (ts[1] - ts[0]) * 1e-6;
  timings_.linearize_ms = 0;
  timings_.wall_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace sand
