#include "sand/engine/tile_renderer.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <numeric>
#include <string>

#include <render_interface.h>

#include "sand/engine/error.hpp"

namespace sand {

static_assert(sizeof(gpu::InstanceData) == 96, "InstanceData must match std430");
static_assert(offsetof(gpu::InstanceData, camera) == 64);
static_assert(offsetof(gpu::InstanceData, tile) == 80);
static_assert(sizeof(gpu::RenderPush) == 32 && offsetof(gpu::RenderPush, grid) == 16);

namespace {
constexpr vk::Format k_depth_format = vk::Format::eD32Sfloat;
constexpr vk::Format k_id_format = vk::Format::eR32Uint;
constexpr uint32_t k_linearize_group = 256;

struct MeshRange {
  uint32_t first_index = 0, index_count = 0;
  int32_t vertex_offset = 0;
};

// The meshes in one vertex and index buffer; with triangle ids also their provoking layout's ids.
struct Geometry {
  Buffer vertices, triangle_ids, indices;
  std::vector<MeshRange> ranges;
};
}  // namespace

struct TileRenderer::Impl {
  const Context* ctx = nullptr;
  Buffer instances, tiles;
  Geometry geometry;      // the meshes as given (the depth-only pass)
  Geometry id_geometry;   // with primitive_ids: their provoking layouts (the pass with triangle ids)
  Image atlas;
  Image ids;  // with primitive_ids: the triangle-id atlas (colour attachment 0)
  bool with_ids = false;
  vk::raii::Sampler sampler{nullptr};
  // passes[0] writes depth only; passes[1] (with primitive_ids) also the triangle ids.
  struct Pass {
    vk::raii::RenderPass render_pass{nullptr};
    vk::raii::Framebuffer framebuffer{nullptr};
    vk::raii::Pipeline pipeline{nullptr}, pipeline_culled{nullptr};
  } passes[2];
  vk::raii::DescriptorSetLayout render_set_layout{nullptr};
  vk::raii::PipelineLayout render_layout{nullptr};
  std::vector<bool> cull;  // per mesh: draw with back faces culled
  ComputePipeline linearize;
  vk::raii::DescriptorPool descriptor_pool{nullptr};
  vk::raii::DescriptorSet render_set{nullptr}, linearize_set{nullptr};
  vk::raii::CommandBuffer cb{nullptr};
  Timestamps timestamps;
  std::vector<uint32_t> order;  // hypothesis indices sorted by mesh (draw order)
};

uint32_t TileRenderer::capacity(const Context& ctx, uint32_t T, uint32_t max_dim) {
  const auto& d = ctx.chosen();
  uint32_t limit = std::min({d.max_image_dimension_2d, d.max_framebuffer_width, d.max_framebuffer_height});
  if (max_dim) limit = std::min(limit, max_dim);
  if (T == 0) return 0;
  const uint64_t side = limit / T;
  return static_cast<uint32_t>(std::min<uint64_t>(side * side, UINT32_MAX));
}

namespace {

void check_meshes(std::span<const Mesh> meshes) {
  if (meshes.empty()) throw Error("the tile renderer needs at least one mesh");
  for (size_t i = 0; i < meshes.size(); ++i)
    if (meshes[i].triangle_count() == 0)
      throw Error("mesh " + std::to_string(i) + " ('" + meshes[i].name + "') has no triangles");
}

// Packs the meshes' positions (and their triangle ids, with_ids) and indices into one buffer each.
Geometry upload_meshes(const Context& ctx, std::span<const ProvokingMesh> meshes, bool with_ids, const std::string& name) {
  Geometry g;
  size_t nv = 0, ni = 0;
  for (const ProvokingMesh& mesh : meshes) {
    nv += mesh.positions.size();
    ni += mesh.indices.size();
  }
  g.vertices = Buffer(ctx, nv * sizeof(glm::vec3), vk::BufferUsageFlagBits::eVertexBuffer, name + ".vertices");
  g.indices = Buffer(ctx, ni * sizeof(uint32_t), vk::BufferUsageFlagBits::eIndexBuffer, name + ".indices");
  if (with_ids) g.triangle_ids = Buffer(ctx, nv * sizeof(uint32_t), vk::BufferUsageFlagBits::eVertexBuffer, name + ".triangle_ids");
  size_t v = 0, k = 0;
  for (const ProvokingMesh& mesh : meshes) {
    g.ranges.push_back({static_cast<uint32_t>(k), static_cast<uint32_t>(mesh.indices.size()), static_cast<int32_t>(v)});
    g.vertices.write(mesh.positions.data(), mesh.positions.size() * sizeof(glm::vec3), v * sizeof(glm::vec3));
    g.indices.write(mesh.indices.data(), mesh.indices.size() * sizeof(uint32_t), k * sizeof(uint32_t));
    if (with_ids) g.triangle_ids.write(mesh.triangle_ids.data(), mesh.triangle_ids.size() * sizeof(uint32_t), v * sizeof(uint32_t));
    v += mesh.positions.size();
    k += mesh.indices.size();
  }
  return g;
}

// The meshes as given (the depth-only pass) and, with ids, their provoking layouts.
void upload_meshes(const Context& ctx, std::span<const Mesh> meshes, bool with_ids, TileRenderer::Impl& m) {
  check_meshes(meshes);
  std::vector<ProvokingMesh> given, laid;
  for (const Mesh& mesh : meshes) {
    given.push_back({mesh.positions, {}, mesh.indices});
    if (with_ids) laid.push_back(provoking_layout(mesh));
  }
  m.geometry = upload_meshes(ctx, given, false, "mesh");
  if (with_ids) m.id_geometry = upload_meshes(ctx, laid, true, "mesh_ids");
}

// The geometry a pass draws: the provoking layouts when it writes triangle ids.
const Geometry& pass_geometry(const TileRenderer::Impl& m, bool ids) { return ids ? m.id_geometry : m.geometry; }

}  // namespace

ProvokingMesh provoking_layout(const Mesh& mesh) {
  ProvokingMesh out;
  out.positions = mesh.positions;
  out.triangle_ids.assign(mesh.positions.size(), 0u);
  out.indices = mesh.indices;
  for (size_t t = 0; t < mesh.indices.size() / 3; ++t) {
    uint32_t& lead = out.indices[3 * t];
    if (out.triangle_ids.at(lead) != 0u) {  // the vertex leads an earlier triangle: a copy leads this one
      out.positions.push_back(mesh.positions[lead]);
      out.triangle_ids.push_back(0u);
      lead = static_cast<uint32_t>(out.positions.size() - 1);
    }
    out.triangle_ids[lead] = static_cast<uint32_t>(t) + 1u;
  }
  return out;
}

namespace {

// Depth only, or (with_ids) the triangle-id colour attachment 0 and depth attachment 1.
vk::raii::RenderPass make_render_pass(const Context& ctx, bool with_ids) {
  const vk::AttachmentDescription depth{{}, k_depth_format, vk::SampleCountFlagBits::e1,
                                        vk::AttachmentLoadOp::eClear, vk::AttachmentStoreOp::eStore,
                                        vk::AttachmentLoadOp::eDontCare, vk::AttachmentStoreOp::eDontCare,
                                        vk::ImageLayout::eUndefined, vk::ImageLayout::eShaderReadOnlyOptimal};
  const vk::AttachmentDescription ids{{}, k_id_format, vk::SampleCountFlagBits::e1,
                                      vk::AttachmentLoadOp::eClear, vk::AttachmentStoreOp::eStore,
                                      vk::AttachmentLoadOp::eDontCare, vk::AttachmentStoreOp::eDontCare,
                                      vk::ImageLayout::eUndefined, vk::ImageLayout::eShaderReadOnlyOptimal};
  const vk::AttachmentReference ref{with_ids ? 1u : 0u, vk::ImageLayout::eDepthStencilAttachmentOptimal};
  const vk::AttachmentReference id_ref{0, vk::ImageLayout::eColorAttachmentOptimal};
  // Setters, not the positional constructor: its 6th argument is pColorAttachments.
  vk::SubpassDescription subpass{};
  subpass.setPipelineBindPoint(vk::PipelineBindPoint::eGraphics).setPDepthStencilAttachment(&ref);
  if (with_ids) subpass.setColorAttachments(id_ref);
  using PS = vk::PipelineStageFlagBits;
  using AF = vk::AccessFlagBits;
  vk::PipelineStageFlags fragment_tests = PS::eEarlyFragmentTests | PS::eLateFragmentTests;
  vk::AccessFlags writes = AF::eDepthStencilAttachmentWrite;
  vk::AccessFlags access = AF::eDepthStencilAttachmentWrite | AF::eDepthStencilAttachmentRead;
  if (with_ids) {
    fragment_tests |= PS::eColorAttachmentOutput;
    writes |= AF::eColorAttachmentWrite;
    access |= AF::eColorAttachmentWrite;
  }
  const vk::SubpassDependency deps[] = {
      // The previous call's linearize / scoring pass read the atlas: finish it before clearing.
      {VK_SUBPASS_EXTERNAL, 0, PS::eComputeShader, fragment_tests, {}, access},
      // Depth (and id) writes become visible to the linearize / scoring compute pass.
      {0, VK_SUBPASS_EXTERNAL, fragment_tests, PS::eComputeShader, writes, AF::eShaderRead},
  };
  std::vector<vk::AttachmentDescription> attachments;
  if (with_ids) attachments.push_back(ids);
  attachments.push_back(depth);
  vk::raii::RenderPass rp(ctx.device(), vk::RenderPassCreateInfo{{}, attachments, subpass, deps});
  ctx.set_name(*rp, "tiles.render_pass");
  return rp;
}

vk::raii::Pipeline make_render_pipeline(const Context& ctx, TileRenderer::Impl& m, Confinement confinement, bool cull_back,
                                        bool with_ids) {
  const vk::DescriptorSetLayoutBinding binding{SAND_BINDING_INSTANCES, vk::DescriptorType::eStorageBuffer, 1,
                                               vk::ShaderStageFlagBits::eVertex};
  if (!*m.render_layout) {
    m.render_set_layout = vk::raii::DescriptorSetLayout(ctx.device(), vk::DescriptorSetLayoutCreateInfo{{}, binding});
    const vk::PushConstantRange push{vk::ShaderStageFlagBits::eVertex, 0, sizeof(gpu::RenderPush)};
    const vk::DescriptorSetLayout set = *m.render_set_layout;
    m.render_layout = vk::raii::PipelineLayout(ctx.device(), vk::PipelineLayoutCreateInfo{{}, set, push});
  }

  const auto vert = make_shader_module(ctx, with_ids ? "render_ids.vert" : "render_depth.vert");
  const uint32_t clip = confinement == Confinement::clip_distances ? 1u : 0u;
  const vk::SpecializationMapEntry entry{0, 0, 4};
  const vk::SpecializationInfo spec{1, &entry, 4, &clip};
  // Depth only: no fragment shader, no colour attachment; with ids a fragment shader writes them.
  const auto frag = with_ids ? make_shader_module(ctx, "render_ids.frag") : vk::raii::ShaderModule{nullptr};
  std::vector<vk::PipelineShaderStageCreateInfo> stage{{{}, vk::ShaderStageFlagBits::eVertex, *vert, "main", &spec}};
  if (with_ids) stage.push_back({{}, vk::ShaderStageFlagBits::eFragment, *frag, "main"});
  // Positions (binding 0); with ids also each vertex's triangle id (binding 1, provoking_layout).
  const vk::VertexInputBindingDescription vbind[] = {{0, sizeof(glm::vec3), vk::VertexInputRate::eVertex},
                                                     {1, sizeof(uint32_t), vk::VertexInputRate::eVertex}};
  const vk::VertexInputAttributeDescription vattr[] = {{0, 0, vk::Format::eR32G32B32Sfloat, 0},
                                                       {1, 1, vk::Format::eR32Uint, 0}};
  const uint32_t inputs = with_ids ? 2u : 1u;
  const vk::PipelineVertexInputStateCreateInfo input{{}, inputs, vbind, inputs, vattr};
  const vk::PipelineInputAssemblyStateCreateInfo assembly{{}, vk::PrimitiveTopology::eTriangleList};
  const vk::PipelineViewportStateCreateInfo viewport{{}, 1, nullptr, 1, nullptr};
  vk::PipelineRasterizationStateCreateInfo raster{};
  raster.polygonMode = vk::PolygonMode::eFill;
  // Both faces like the CPU reference, unless the caller knows its meshes are closed: then back
  // faces are hidden anyway and culling them halves the triangles set up (the pass is bound by
  // lavapipe's one-thread front end). Counter-clockwise (glTF/PLY outside) is front here: the
  // y-down framebuffer and the z-forward camera flip handedness twice.
  raster.cullMode = cull_back ? vk::CullModeFlagBits::eBack : vk::CullModeFlagBits::eNone;
  raster.frontFace = vk::FrontFace::eCounterClockwise;
  raster.lineWidth = 1.0f;
  const vk::PipelineMultisampleStateCreateInfo ms{{}, vk::SampleCountFlagBits::e1};
  const vk::PipelineDepthStencilStateCreateInfo ds{{}, VK_TRUE, VK_TRUE, vk::CompareOp::eLess};
  vk::PipelineColorBlendAttachmentState id_blend{};
  id_blend.colorWriteMask = vk::ColorComponentFlagBits::eR;
  vk::PipelineColorBlendStateCreateInfo blend{};
  if (with_ids) blend.setAttachments(id_blend);
  const vk::DynamicState dyn[] = {vk::DynamicState::eViewport, vk::DynamicState::eScissor};
  const vk::PipelineDynamicStateCreateInfo dynamic{{}, dyn};
  const vk::GraphicsPipelineCreateInfo info{{}, stage, &input, &assembly, nullptr, &viewport, &raster, &ms, &ds,
                                            &blend, &dynamic, *m.render_layout, *m.passes[with_ids ? 1 : 0].render_pass, 0};
  vk::raii::Pipeline p(ctx.device(), nullptr, info);
  ctx.set_name(*p, std::string(with_ids ? "render_ids" : "render_depth") + (cull_back ? ".cull" : ""));
  return p;
}

void make_descriptors(const Context& ctx, TileRenderer::Impl& m) {
  const vk::DescriptorPoolSize sizes[] = {{vk::DescriptorType::eStorageBuffer, 2},
                                          {vk::DescriptorType::eCombinedImageSampler, 1}};
  m.descriptor_pool = vk::raii::DescriptorPool(
      ctx.device(), vk::DescriptorPoolCreateInfo{vk::DescriptorPoolCreateFlagBits::eFreeDescriptorSet, 2, sizes});
  const vk::DescriptorSetLayout layouts[] = {*m.render_set_layout, *m.linearize.set_layout};
  vk::raii::DescriptorSets sets(ctx.device(), vk::DescriptorSetAllocateInfo{*m.descriptor_pool, layouts});
  m.render_set = std::move(sets[0]);
  m.linearize_set = std::move(sets[1]);
  const vk::DescriptorBufferInfo inst{m.instances.handle(), 0, VK_WHOLE_SIZE};
  const vk::DescriptorBufferInfo out{m.tiles.handle(), 0, VK_WHOLE_SIZE};
  const vk::DescriptorImageInfo img{*m.sampler, m.atlas.view(), vk::ImageLayout::eShaderReadOnlyOptimal};
  const vk::WriteDescriptorSet writes[] = {
      {*m.render_set, SAND_BINDING_INSTANCES, 0, vk::DescriptorType::eStorageBuffer, {}, inst},
      {*m.linearize_set, SAND_BINDING_DEPTH_IN, 0, vk::DescriptorType::eCombinedImageSampler, img},
      {*m.linearize_set, SAND_BINDING_TILES_OUT, 0, vk::DescriptorType::eStorageBuffer, {}, out},
  };
  ctx.device().updateDescriptorSets(writes, {});
}

}  // namespace

TileRenderer::TileRenderer(const Context& ctx, std::span<const Mesh> meshes, const TileRendererOptions& options)
    : options_(options), impl_(std::make_unique<Impl>()) {
  const uint32_t T = options.tile_size;
  if (T == 0 || T > 4096) throw Error("tile size must be between 1 and 4096, got " + std::to_string(T));
  if (options.max_tiles == 0) throw Error("the tile renderer needs room for at least one tile");
  if (!(options.z_near > 0.0f) || !(options.z_far > options.z_near))
    throw Error("need 0 < z_near < z_far (metres)");
  const uint32_t cap = capacity(ctx, T, options.max_framebuffer_dim);
  if (options.max_tiles > cap)
    throw Error(std::to_string(options.max_tiles) + " tiles of " + std::to_string(T) + "x" + std::to_string(T) +
                " do not fit the framebuffer: at most " + std::to_string(cap) + " on " + ctx.chosen().name);
  max_tiles_ = options.max_tiles;
  columns_ = static_cast<uint32_t>(std::ceil(std::sqrt(static_cast<double>(max_tiles_))));
  rows_ = (max_tiles_ + columns_ - 1) / columns_;
  const uint32_t side_limit = static_cast<uint32_t>(std::sqrt(static_cast<double>(cap)));
  if (columns_ > side_limit) { columns_ = side_limit; rows_ = (max_tiles_ + columns_ - 1) / columns_; }

  Impl& m = *impl_;
  m.ctx = &ctx;
  m.with_ids = options.primitive_ids;
  upload_meshes(ctx, meshes, m.with_ids, m);
  m.instances = Buffer(ctx, max_tiles_ * sizeof(gpu::InstanceData), vk::BufferUsageFlagBits::eStorageBuffer, "tiles.instances");
  m.tiles = Buffer(ctx, static_cast<vk::DeviceSize>(max_tiles_) * T * T * sizeof(float),
                   vk::BufferUsageFlagBits::eStorageBuffer, "tiles.depth_m");
  m.atlas = Image(ctx, k_depth_format, {columns_ * T, rows_ * T},
                  vk::ImageUsageFlagBits::eDepthStencilAttachment | vk::ImageUsageFlagBits::eSampled,
                  vk::ImageAspectFlagBits::eDepth, "tiles.atlas");
  vk::SamplerCreateInfo sampler{};
  sampler.magFilter = sampler.minFilter = vk::Filter::eNearest;
  sampler.addressModeU = sampler.addressModeV = sampler.addressModeW = vk::SamplerAddressMode::eClampToEdge;
  m.sampler = vk::raii::Sampler(ctx.device(), sampler);
  if (m.with_ids) {
    m.ids = Image(ctx, k_id_format, {columns_ * T, rows_ * T},
                  vk::ImageUsageFlagBits::eColorAttachment | vk::ImageUsageFlagBits::eSampled,
                  vk::ImageAspectFlagBits::eColor, "tiles.ids");
  }
  for (const Mesh& mesh : meshes) m.cull.push_back(options.cull_closed_meshes && is_closed(mesh));
  const bool any_cull = std::find(m.cull.begin(), m.cull.end(), true) != m.cull.end();
  for (int k = 0; k < (m.with_ids ? 2 : 1); ++k) {
    Impl::Pass& pass = m.passes[k];
    pass.render_pass = make_render_pass(ctx, k == 1);
    std::vector<vk::ImageView> views;
    if (k == 1) views.push_back(m.ids.view());
    views.push_back(m.atlas.view());
    pass.framebuffer = vk::raii::Framebuffer(ctx.device(), vk::FramebufferCreateInfo{{}, *pass.render_pass, views,
                                                                                  columns_ * T, rows_ * T, 1});
    pass.pipeline = make_render_pipeline(ctx, m, options.confinement, false, k == 1);
    if (any_cull) pass.pipeline_culled = make_render_pipeline(ctx, m, options.confinement, true, k == 1);
  }
  if (m.with_ids) {
    // The id atlas starts in shader-read layout, so that a compute pass may bind it after a
    // depth-only pass too (its contents are then stale and must not be used).
    const vk::raii::CommandBuffer init = ctx.allocate_command_buffer();
    init.begin(vk::CommandBufferBeginInfo{vk::CommandBufferUsageFlagBits::eOneTimeSubmit});
    const vk::ImageMemoryBarrier to_read{{}, vk::AccessFlagBits::eShaderRead, vk::ImageLayout::eUndefined,
                                         vk::ImageLayout::eShaderReadOnlyOptimal, VK_QUEUE_FAMILY_IGNORED, VK_QUEUE_FAMILY_IGNORED,
                                         m.ids.handle(), vk::ImageSubresourceRange{vk::ImageAspectFlagBits::eColor, 0, 1, 0, 1}};
    init.pipelineBarrier(vk::PipelineStageFlagBits::eTopOfPipe, vk::PipelineStageFlagBits::eComputeShader, {}, {}, {}, to_read);
    init.end();
    ctx.submit_and_wait(init);
  }
  const vk::DescriptorSetLayoutBinding lin_bindings[] = {
      {SAND_BINDING_DEPTH_IN, vk::DescriptorType::eCombinedImageSampler, 1, vk::ShaderStageFlagBits::eCompute},
      {SAND_BINDING_TILES_OUT, vk::DescriptorType::eStorageBuffer, 1, vk::ShaderStageFlagBits::eCompute}};
  const uint32_t spec[] = {k_linearize_group};
  m.linearize = make_compute_pipeline(ctx, "linearize_depth.comp", lin_bindings, sizeof(gpu::RenderPush), spec);
  make_descriptors(ctx, m);
  m.cb = ctx.allocate_command_buffer();
  m.timestamps = Timestamps(ctx, 3);
}

TileRenderer::~TileRenderer() = default;

size_t TileRenderer::mesh_triangles(uint32_t mesh) const { return impl_->geometry.ranges.at(mesh).index_count / 3; }
const Image& TileRenderer::depth_atlas() const { return impl_->atlas; }
const Image& TileRenderer::id_atlas() const {
  if (!impl_->with_ids) throw std::logic_error("id_atlas: the renderer was made without primitive_ids");
  return impl_->ids;
}
const Buffer& TileRenderer::tile_buffer() const { return impl_->tiles; }

std::span<const float> TileRenderer::tiles() const {
  const size_t n = static_cast<size_t>(last_count_) * options_.tile_size * options_.tile_size;
  return {static_cast<const float*>(impl_->tiles.mapped()), n};
}

std::span<const float> TileRenderer::tile(uint32_t k) const {
  if (k >= last_count_) throw std::out_of_range("tile index out of range");
  const size_t tt = static_cast<size_t>(options_.tile_size) * options_.tile_size;
  return tiles().subspan(k * tt, tt);
}

namespace {

void check_hypotheses(std::span<const Hypothesis> hyps, size_t mesh_count, uint32_t max_tiles) {
  if (hyps.size() > max_tiles)
    throw Error(std::to_string(hyps.size()) + " hypotheses exceed the renderer's capacity of " +
                std::to_string(max_tiles) + " tiles");
  for (size_t i = 0; i < hyps.size(); ++i) {
    if (hyps[i].mesh >= mesh_count)
      throw Error("hypothesis " + std::to_string(i) + " names mesh " + std::to_string(hyps[i].mesh) + ", but only " +
                  std::to_string(mesh_count) + " mesh(es) are loaded");
    if (!(hyps[i].window.w > 0) || !(hyps[i].window.h > 0))
      throw Error("hypothesis " + std::to_string(i) + " has an empty window");
  }
}

}  // namespace

const Buffer& TileRenderer::instance_buffer() const { return impl_->instances; }
vk::Extent2D TileRenderer::atlas_extent() const { return impl_->atlas.extent(); }

namespace {
void begin_pass(const TileRenderer::Impl& m, const vk::raii::CommandBuffer& cb, const gpu::RenderPush& push, bool ids) {
  const TileRenderer::Impl::Pass& pass = m.passes[ids ? 1 : 0];
  std::vector<vk::ClearValue> clear;
  if (ids) clear.push_back(vk::ClearColorValue{std::array<uint32_t, 4>{0u, 0u, 0u, 0u}});
  clear.push_back(vk::ClearDepthStencilValue{1.0f, 0});
  const vk::Extent2D ext = m.atlas.extent();
  const vk::Rect2D full{{0, 0}, ext};
  cb.beginRenderPass(vk::RenderPassBeginInfo{*pass.render_pass, *pass.framebuffer, full, clear}, vk::SubpassContents::eInline);
  cb.bindPipeline(vk::PipelineBindPoint::eGraphics, *pass.pipeline);
  cb.bindDescriptorSets(vk::PipelineBindPoint::eGraphics, *m.render_layout, 0, *m.render_set, {});
  cb.pushConstants<gpu::RenderPush>(*m.render_layout, vk::ShaderStageFlagBits::eVertex, 0, push);
  cb.setViewport(0, vk::Viewport{0, 0, static_cast<float>(ext.width), static_cast<float>(ext.height), 0, 1});
  cb.setScissor(0, full);
  const Geometry& g = pass_geometry(m, ids);
  if (ids) {
    const vk::Buffer buffers[] = {g.vertices.handle(), g.triangle_ids.handle()};
    const vk::DeviceSize offsets[] = {0, 0};
    cb.bindVertexBuffers(0, buffers, offsets);
  } else {
    cb.bindVertexBuffers(0, g.vertices.handle(), vk::DeviceSize{0});
  }
  cb.bindIndexBuffer(g.indices.handle(), 0, vk::IndexType::eUint32);
}
}  // namespace

gpu::RenderPush TileRenderer::push_constants(uint32_t count) const {
  gpu::RenderPush push{};
  const uint32_t T = options_.tile_size;
  push.fb = glm::vec4(static_cast<float>(columns_ * T), static_cast<float>(rows_ * T), options_.z_near, options_.z_far);
  push.grid = glm::uvec4(T, columns_, rows_, count);
  return push;
}

void TileRenderer::record_depth_pass(const vk::raii::CommandBuffer& cb, std::span<const DrawRange> draws, bool ids) const {
  if (options_.confinement != Confinement::clip_distances)
    throw std::logic_error("record_depth_pass needs clip-distance confinement");
  const Impl& m = *impl_;
  uint32_t count = 0;
  for (const auto& d : draws) {
    if (d.mesh >= m.geometry.ranges.size() || d.first_instance + d.count > max_tiles_)
      throw std::out_of_range("draw range outside the renderer's meshes or capacity");
    count = std::max(count, d.first_instance + d.count);
  }
  if (ids && !m.with_ids) throw std::logic_error("record_depth_pass: the renderer was made without primitive_ids");
  begin_pass(m, cb, push_constants(count), ids);
  const Impl::Pass& pass = m.passes[ids ? 1 : 0];
  bool culled = false;
  for (const auto& d : draws) {
    if (d.count == 0) continue;
    if (m.cull[d.mesh] != culled) {
      culled = m.cull[d.mesh];
      cb.bindPipeline(vk::PipelineBindPoint::eGraphics, culled ? *pass.pipeline_culled : *pass.pipeline);
    }
    const MeshRange& r = pass_geometry(m, ids).ranges[d.mesh];
    cb.drawIndexed(r.index_count, d.count, r.first_index, r.vertex_offset, d.first_instance);
  }
  cb.endRenderPass();
}

void TileRenderer::record_scissor_pass(const vk::raii::CommandBuffer& cb, std::span<const Hypothesis> hyps) const {
  const Impl& m = *impl_;
  const uint32_t T = options_.tile_size;
  begin_pass(m, cb, push_constants(static_cast<uint32_t>(hyps.size())), m.with_ids);
  for (uint32_t i = 0; i < hyps.size(); ++i) {
    const uint32_t k = m.order[i];
    const MeshRange& r = pass_geometry(m, m.with_ids).ranges[hyps[k].mesh];
    cb.setScissor(0, vk::Rect2D{{static_cast<int32_t>((k % columns_) * T), static_cast<int32_t>((k / columns_) * T)}, {T, T}});
    cb.drawIndexed(r.index_count, 1, r.first_index, r.vertex_offset, i);
  }
  cb.endRenderPass();
}

void TileRenderer::render(const PinholeCamera& cam, std::span<const Hypothesis> hyps) {
  Impl& m = *impl_;
  check_hypotheses(hyps, m.geometry.ranges.size(), max_tiles_);
  const auto t0 = std::chrono::steady_clock::now();
  const uint32_t T = options_.tile_size;
  const uint32_t n = static_cast<uint32_t>(hyps.size());

  // Draw order groups hypotheses by mesh (one instanced draw each); the tile stays hypothesis k's.
  m.order.resize(n);
  std::iota(m.order.begin(), m.order.end(), 0u);
  std::stable_sort(m.order.begin(), m.order.end(), [&](uint32_t a, uint32_t b) { return hyps[a].mesh < hyps[b].mesh; });
  auto* inst = static_cast<gpu::InstanceData*>(m.instances.mapped());
  for (uint32_t j = 0; j < n; ++j) {
    const uint32_t k = m.order[j];
    const PinholeCamera c = crop_camera(cam, hyps[k].window, static_cast<int>(T));
    inst[j].T_cam_obj = hyps[k].T_cam_obj;
    inst[j].camera = glm::vec4(static_cast<float>(c.fx), static_cast<float>(c.fy), static_cast<float>(c.cx),
                               static_cast<float>(c.cy));
    inst[j].tile = glm::uvec4(k % columns_, k / columns_, 0, 0);
  }

  const gpu::RenderPush push = push_constants(n);

  const auto& cb = m.cb;
  cb.reset();
  cb.begin(vk::CommandBufferBeginInfo{vk::CommandBufferUsageFlagBits::eOneTimeSubmit});
  m.timestamps.reset(cb);
  // The previous call's linearize wrote the tile buffer and the host read it; order this call's
  // writes after them.
  const vk::MemoryBarrier prior{vk::AccessFlagBits::eShaderWrite | vk::AccessFlagBits::eHostRead,
                                vk::AccessFlagBits::eShaderWrite};
  cb.pipelineBarrier(vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eHost,
                     vk::PipelineStageFlagBits::eComputeShader, {}, prior, {}, {});
  m.timestamps.write(cb, 0, vk::PipelineStageFlagBits::eTopOfPipe);
  if (options_.confinement == Confinement::clip_distances) {
    std::vector<DrawRange> draws;
    for (uint32_t j = 0; j < n;) {
      const uint32_t mesh = hyps[m.order[j]].mesh;
      uint32_t end = j;
      while (end < n && hyps[m.order[end]].mesh == mesh) ++end;
      draws.push_back({mesh, j, end - j});
      j = end;
    }
    record_depth_pass(cb, draws, m.with_ids);
  } else {
    record_scissor_pass(cb, hyps);
  }
  m.timestamps.write(cb, 1, vk::PipelineStageFlagBits::eBottomOfPipe);
  if (n > 0) {
    cb.bindPipeline(vk::PipelineBindPoint::eCompute, *m.linearize.pipeline);
    cb.bindDescriptorSets(vk::PipelineBindPoint::eCompute, *m.linearize.layout, 0, *m.linearize_set, {});
    cb.pushConstants<gpu::RenderPush>(*m.linearize.layout, vk::ShaderStageFlagBits::eCompute, 0, push);
    cb.dispatch((T * T + k_linearize_group - 1) / k_linearize_group, n, 1);
  }
  const vk::MemoryBarrier to_host{vk::AccessFlagBits::eShaderWrite, vk::AccessFlagBits::eHostRead};
  cb.pipelineBarrier(vk::PipelineStageFlagBits::eComputeShader, vk::PipelineStageFlagBits::eHost, {}, to_host, {}, {});
  m.timestamps.write(cb, 2, vk::PipelineStageFlagBits::eBottomOfPipe);
  cb.end();
  m.ctx->submit_and_wait(cb);

  last_count_ = n;
  const auto ts = m.timestamps.read_ns();
  timings_.render_ms = (ts[1] - ts[0]) * 1e-6;
  timings_.linearize_ms = (ts[2] - ts[1]) * 1e-6;
  timings_.wall_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace sand
