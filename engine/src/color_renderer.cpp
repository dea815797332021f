// GPU colour renderer: one render pass at full resolution, one indexed draw per scene object,
// writing linear radiance (RGBA32F), camera z (R32F) and the label (R16_UINT) with a D32 depth
// test; the host reads the three back and quantises the radiance with the reference's
// quantize_srgb, so quantisation is bit-identical to cpu_render_color and what differs is only
// rasterisation (fixed-point edges), float interpolation and the sampler's filtering.
#include "sand/engine/color_renderer.hpp"

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <string>

#include <color_interface.h>

#include "color_common.hpp"
#include "sand/engine/error.hpp"
#include "sand/engine/gpu_resources.hpp"

namespace sand {

static_assert(sizeof(gpu::ColorPush) == 128, "ColorPush must fit the guaranteed 128 push-constant bytes");
static_assert(offsetof(gpu::ColorPush, camera) == 64 && offsetof(gpu::ColorPush, fb) == 80);
static_assert(offsetof(gpu::ColorPush, base_color) == 96 && offsetof(gpu::ColorPush, object) == 112);
static_assert(sizeof(gpu::ColorLights) == 16 + 2 * 16 * SAND_COLOR_MAX_LIGHTS + 16);
static_assert(offsetof(gpu::ColorLights, color) == 16 + 16 * SAND_COLOR_MAX_LIGHTS);
static_assert(Lighting::kMaxLights == SAND_COLOR_MAX_LIGHTS);

namespace {

constexpr vk::Format k_radiance_format = vk::Format::eR32G32B32A32Sfloat;
constexpr vk::Format k_depth_out_format = vk::Format::eR32Sfloat;
constexpr vk::Format k_label_format = vk::Format::eR16Uint;
constexpr vk::Format k_zbuffer_format = vk::Format::eD32Sfloat;

// One interleaved vertex of the colour pass (see SAND_COLOR_ATTR_* in color_interface.h).
struct ColorVertex {
  glm::vec3 position;
  glm::vec3 normal;
  glm::vec4 color;
  glm::vec2 uv;
};
static_assert(sizeof(ColorVertex) == 48);

struct GpuMesh {
  Buffer vertices, indices;
  uint32_t index_count = 0;
  glm::vec4 base_color{1.0f};
  int texture = -1;  // index into Impl::textures, -1 = the white texture
  vk::raii::DescriptorSet set{nullptr};
};

// Vertices as the shader wants them: defaults where the mesh has no normals, colours or uvs.
// Without vertex normals the mesh is unshared (3 vertices per triangle) so each carries its
// triangle's face normal, which is what the reference uses.
std::vector<ColorVertex> make_vertices(const Mesh& mesh, std::vector<uint32_t>& indices) {
  const auto vertex = [&](uint32_t i) {
    return ColorVertex{mesh.positions[i], mesh.normals.empty() ? glm::vec3(0.0f) : mesh.normals[i],
                       mesh.colors.empty() ? glm::vec4(1.0f) : mesh.colors[i],
                       mesh.uvs.empty() ? glm::vec2(0.0f) : mesh.uvs[i]};
  };
  std::vector<ColorVertex> out;
  if (!mesh.normals.empty()) {
    for (uint32_t i = 0; i < mesh.positions.size(); ++i) out.push_back(vertex(i));
    indices = mesh.indices;
    return out;
  }
  indices.clear();
  for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
    const glm::vec3 n = face_normal(mesh, t / 3);
    for (size_t k = 0; k < 3; ++k) {
      ColorVertex v = vertex(mesh.indices[t + k]);
      v.normal = n;
      indices.push_back(static_cast<uint32_t>(out.size()));
      out.push_back(v);
    }
  }
  return out;
}

void check_mesh(const Mesh& mesh, size_t i) {
  const std::string what = "colour renderer: mesh " + std::to_string(i) + " ('" + mesh.name + "') ";
  if (mesh.triangle_count() == 0 || mesh.indices.size() % 3 != 0)
    throw Error(what + "has no triangles or an index count that is not a multiple of 3");
  for (const uint32_t k : mesh.indices)
    if (k >= mesh.positions.size()) throw Error(what + "has index " + std::to_string(k) + " out of range");
  const size_t n = mesh.positions.size();
  if ((!mesh.normals.empty() && mesh.normals.size() != n) || (!mesh.colors.empty() && mesh.colors.size() != n) ||
      (!mesh.uvs.empty() && mesh.uvs.size() != n))
    throw Error(what + "has normals, colours or uvs not parallel to its positions");
  if (const auto& t = mesh.base_color_texture;
      t && (t->width <= 0 || t->height <= 0 || t->rgba.size() != static_cast<size_t>(t->width) * t->height * 4))
    throw Error(what + "has a texture whose size does not match its pixels");
}

}  // namespace

struct ColorRenderer::Impl {
  const Context* ctx = nullptr;
  int max_width = 0, max_height = 0;
  vk::raii::DescriptorPool pool{nullptr};  // before the meshes: their sets are freed first
  std::vector<GpuMesh> meshes;
  std::vector<Image> textures;  // textures.back() is the 1x1 white texture
  vk::raii::Sampler sampler{nullptr};
  Buffer lights;
  Image radiance, depth_out, label, zbuffer;
  Buffer radiance_host, depth_host, label_host;
  vk::raii::RenderPass render_pass{nullptr};
  vk::raii::Framebuffer framebuffer{nullptr};
  vk::raii::DescriptorSetLayout set_layout{nullptr};
  vk::raii::PipelineLayout layout{nullptr};
  vk::raii::Pipeline pipeline{nullptr};
  vk::raii::CommandBuffer cb{nullptr};
  Timestamps timestamps;
  ColorTimings timings;

  void upload_texture(const Texture& tex, const std::string& name);
  void upload_mesh(const Mesh& mesh, size_t i);
  void make_targets();
  void make_render_pass();
  void make_pipeline();
  void make_descriptors();
  void record(const Intrinsics& K, std::span<const SceneObject> objects, const ColorRenderOptions& options);
  ColorImage read_back(const Intrinsics& K, const ColorRenderOptions& options) const;
};

void ColorRenderer::Impl::upload_texture(const Texture& tex, const std::string& name) {
  const vk::Extent2D extent{static_cast<uint32_t>(tex.width), static_cast<uint32_t>(tex.height)};
  Image image(*ctx, vk::Format::eR8G8B8A8Srgb, extent,
              vk::ImageUsageFlagBits::eSampled | vk::ImageUsageFlagBits::eTransferDst,
              vk::ImageAspectFlagBits::eColor, name);
  Buffer staging(*ctx, tex.rgba.size(), vk::BufferUsageFlagBits::eTransferSrc, name + ".staging");
  staging.write(tex.rgba.data(), tex.rgba.size());
  const vk::ImageSubresourceRange range{vk::ImageAspectFlagBits::eColor, 0, 1, 0, 1};
  ctx->run_once([&](const vk::raii::CommandBuffer& once) {
    const vk::ImageMemoryBarrier to_dst{{}, vk::AccessFlagBits::eTransferWrite, vk::ImageLayout::eUndefined,
                                        vk::ImageLayout::eTransferDstOptimal, VK_QUEUE_FAMILY_IGNORED,
                                        VK_QUEUE_FAMILY_IGNORED, image.handle(), range};
    once.pipelineBarrier(vk::PipelineStageFlagBits::eTopOfPipe, vk::PipelineStageFlagBits::eTransfer, {}, {}, {},
                       to_dst);
    const vk::BufferImageCopy copy{0, 0, 0, {vk::ImageAspectFlagBits::eColor, 0, 0, 1}, {0, 0, 0},
                                   vk::Extent3D{extent, 1}};
    once.copyBufferToImage(staging.handle(), image.handle(), vk::ImageLayout::eTransferDstOptimal, copy);
    const vk::ImageMemoryBarrier to_read{vk::AccessFlagBits::eTransferWrite, vk::AccessFlagBits::eShaderRead,
                                         vk::ImageLayout::eTransferDstOptimal,
                                         vk::ImageLayout::eShaderReadOnlyOptimal, VK_QUEUE_FAMILY_IGNORED,
                                         VK_QUEUE_FAMILY_IGNORED, image.handle(), range};
    once.pipelineBarrier(vk::PipelineStageFlagBits::eTransfer, vk::PipelineStageFlagBits::eFragmentShader, {}, {},
                       {}, to_read);
  });
  textures.push_back(std::move(image));
}

void ColorRenderer::Impl::upload_mesh(const Mesh& mesh, size_t i) {
  GpuMesh g;
  std::vector<uint32_t> idx;
  const std::vector<ColorVertex> verts = make_vertices(mesh, idx);
  const std::string name = "color.mesh" + std::to_string(i);
  g.vertices = Buffer(*ctx, verts.size() * sizeof(ColorVertex), vk::BufferUsageFlagBits::eVertexBuffer,
                      name + ".vertices");
  g.vertices.write(verts.data(), verts.size() * sizeof(ColorVertex));
  g.indices = Buffer(*ctx, idx.size() * sizeof(uint32_t), vk::BufferUsageFlagBits::eIndexBuffer, name + ".indices");
  g.indices.write(idx.data(), idx.size() * sizeof(uint32_t));
  g.index_count = static_cast<uint32_t>(idx.size());
  g.base_color = mesh.base_color_factor;
  // A texture without uvs cannot be sampled: the mesh counts as untextured, as in the reference.
  if (mesh.base_color_texture && !mesh.uvs.empty()) {
    g.texture = static_cast<int>(textures.size());
    upload_texture(*mesh.base_color_texture, name + ".texture");
  }
  meshes.push_back(std::move(g));
}

void ColorRenderer::Impl::make_targets() {
  const vk::Extent2D extent{static_cast<uint32_t>(max_width), static_cast<uint32_t>(max_height)};
  using IU = vk::ImageUsageFlagBits;
  const auto color_usage = IU::eColorAttachment | IU::eTransferSrc;
  radiance = Image(*ctx, k_radiance_format, extent, color_usage, vk::ImageAspectFlagBits::eColor, "color.radiance");
  depth_out = Image(*ctx, k_depth_out_format, extent, color_usage, vk::ImageAspectFlagBits::eColor, "color.depth");
  label = Image(*ctx, k_label_format, extent, color_usage, vk::ImageAspectFlagBits::eColor, "color.label");
  zbuffer = Image(*ctx, k_zbuffer_format, extent, IU::eDepthStencilAttachment, vk::ImageAspectFlagBits::eDepth,
                  "color.zbuffer");
  const vk::DeviceSize n = static_cast<vk::DeviceSize>(max_width) * static_cast<vk::DeviceSize>(max_height);
  radiance_host = Buffer(*ctx, n * 16, vk::BufferUsageFlagBits::eTransferDst, "color.radiance_host");
  depth_host = Buffer(*ctx, n * 4, vk::BufferUsageFlagBits::eTransferDst, "color.depth_host");
  label_host = Buffer(*ctx, n * 2, vk::BufferUsageFlagBits::eTransferDst, "color.label_host");
  lights = Buffer(*ctx, sizeof(gpu::ColorLights), vk::BufferUsageFlagBits::eUniformBuffer, "color.lights");
}

void ColorRenderer::Impl::make_render_pass() {
  const auto color = [](vk::Format f) {
    return vk::AttachmentDescription{{}, f, vk::SampleCountFlagBits::e1, vk::AttachmentLoadOp::eClear,
                                     vk::AttachmentStoreOp::eStore, vk::AttachmentLoadOp::eDontCare,
                                     vk::AttachmentStoreOp::eDontCare, vk::ImageLayout::eUndefined,
                                     vk::ImageLayout::eTransferSrcOptimal};
  };
  const vk::AttachmentDescription attachments[] = {
      color(k_radiance_format), color(k_depth_out_format), color(k_label_format),
      {{}, k_zbuffer_format, vk::SampleCountFlagBits::e1, vk::AttachmentLoadOp::eClear,
       vk::AttachmentStoreOp::eDontCare, vk::AttachmentLoadOp::eDontCare, vk::AttachmentStoreOp::eDontCare,
       vk::ImageLayout::eUndefined, vk::ImageLayout::eDepthStencilAttachmentOptimal}};
  const vk::AttachmentReference color_refs[] = {{SAND_COLOR_OUT_RADIANCE, vk::ImageLayout::eColorAttachmentOptimal},
                                                {SAND_COLOR_OUT_DEPTH, vk::ImageLayout::eColorAttachmentOptimal},
                                                {SAND_COLOR_OUT_LABEL, vk::ImageLayout::eColorAttachmentOptimal}};
  const vk::AttachmentReference depth_ref{3, vk::ImageLayout::eDepthStencilAttachmentOptimal};
  vk::SubpassDescription subpass{};
  subpass.setPipelineBindPoint(vk::PipelineBindPoint::eGraphics)
      .setColorAttachments(color_refs)
      .setPDepthStencilAttachment(&depth_ref);
  using PS = vk::PipelineStageFlagBits;
  using AF = vk::AccessFlagBits;
  const vk::PipelineStageFlags fragment_tests = PS::eEarlyFragmentTests | PS::eLateFragmentTests;
  const vk::SubpassDependency deps[] = {
      // The previous render's copies read the attachments: finish them before clearing.
      {VK_SUBPASS_EXTERNAL, 0, PS::eTransfer, PS::eColorAttachmentOutput | fragment_tests, AF::eTransferRead,
       AF::eColorAttachmentWrite | AF::eDepthStencilAttachmentWrite | AF::eDepthStencilAttachmentRead},
      // Attachment writes become visible to the copies to the host buffers.
      {0, VK_SUBPASS_EXTERNAL, PS::eColorAttachmentOutput, PS::eTransfer, AF::eColorAttachmentWrite,
       AF::eTransferRead},
  };
  render_pass = vk::raii::RenderPass(ctx->device(), vk::RenderPassCreateInfo{{}, attachments, subpass, deps});
  ctx->set_name(*render_pass, "color.render_pass");
  const vk::ImageView views[] = {radiance.view(), depth_out.view(), label.view(), zbuffer.view()};
  framebuffer = vk::raii::Framebuffer(
      ctx->device(), vk::FramebufferCreateInfo{{}, *render_pass, views, static_cast<uint32_t>(max_width),
                                               static_cast<uint32_t>(max_height), 1});
}

void ColorRenderer::Impl::make_pipeline() {
  const vk::DescriptorSetLayoutBinding bindings[] = {
      {SAND_COLOR_BINDING_LIGHTS, vk::DescriptorType::eUniformBuffer, 1, vk::ShaderStageFlagBits::eFragment},
      {SAND_COLOR_BINDING_TEXTURE, vk::DescriptorType::eCombinedImageSampler, 1,
       vk::ShaderStageFlagBits::eFragment}};
  set_layout = vk::raii::DescriptorSetLayout(ctx->device(), vk::DescriptorSetLayoutCreateInfo{{}, bindings});
  const vk::PushConstantRange push{vk::ShaderStageFlagBits::eVertex | vk::ShaderStageFlagBits::eFragment, 0,
                                   sizeof(gpu::ColorPush)};
  const vk::DescriptorSetLayout set = *set_layout;
  layout = vk::raii::PipelineLayout(ctx->device(), vk::PipelineLayoutCreateInfo{{}, set, push});

  const auto vert = make_shader_module(*ctx, "render_color.vert");
  const auto frag = make_shader_module(*ctx, "render_color.frag");
  const vk::PipelineShaderStageCreateInfo stages[] = {{{}, vk::ShaderStageFlagBits::eVertex, *vert, "main"},
                                                      {{}, vk::ShaderStageFlagBits::eFragment, *frag, "main"}};
  const vk::VertexInputBindingDescription vbind{0, sizeof(ColorVertex), vk::VertexInputRate::eVertex};
  const vk::VertexInputAttributeDescription vattrs[] = {
      {SAND_COLOR_ATTR_POSITION, 0, vk::Format::eR32G32B32Sfloat, offsetof(ColorVertex, position)},
      {SAND_COLOR_ATTR_NORMAL, 0, vk::Format::eR32G32B32Sfloat, offsetof(ColorVertex, normal)},
      {SAND_COLOR_ATTR_COLOR, 0, vk::Format::eR32G32B32A32Sfloat, offsetof(ColorVertex, color)},
      {SAND_COLOR_ATTR_UV, 0, vk::Format::eR32G32Sfloat, offsetof(ColorVertex, uv)}};
  const vk::PipelineVertexInputStateCreateInfo input{{}, vbind, vattrs};
  const vk::PipelineInputAssemblyStateCreateInfo assembly{{}, vk::PrimitiveTopology::eTriangleList};
  const vk::PipelineViewportStateCreateInfo viewport{{}, 1, nullptr, 1, nullptr};
  vk::PipelineRasterizationStateCreateInfo raster{};
  raster.polygonMode = vk::PolygonMode::eFill;
  raster.cullMode = vk::CullModeFlagBits::eNone;  // both faces, like the reference
  raster.frontFace = vk::FrontFace::eCounterClockwise;
  raster.lineWidth = 1.0f;
  const vk::PipelineMultisampleStateCreateInfo ms{{}, vk::SampleCountFlagBits::e1};
  // Less, not less-or-equal: on a tie the object drawn first (the lower index) keeps the pixel,
  // as in the reference.
  const vk::PipelineDepthStencilStateCreateInfo ds{{}, VK_TRUE, VK_TRUE, vk::CompareOp::eLess};
  using CC = vk::ColorComponentFlagBits;
  vk::PipelineColorBlendAttachmentState no_blend{};
  no_blend.colorWriteMask = CC::eR | CC::eG | CC::eB | CC::eA;
  const vk::PipelineColorBlendAttachmentState blends[] = {no_blend, no_blend, no_blend};
  const vk::PipelineColorBlendStateCreateInfo blend{{}, VK_FALSE, vk::LogicOp::eCopy, blends};
  const vk::DynamicState dyn[] = {vk::DynamicState::eViewport, vk::DynamicState::eScissor};
  const vk::PipelineDynamicStateCreateInfo dynamic{{}, dyn};
  const vk::GraphicsPipelineCreateInfo info{{}, stages, &input, &assembly, nullptr, &viewport, &raster, &ms, &ds,
                                            &blend, &dynamic, *layout, *render_pass, 0};
  pipeline = vk::raii::Pipeline(ctx->device(), nullptr, info);
  ctx->set_name(*pipeline, "render_color");
}

void ColorRenderer::Impl::make_descriptors() {
  const auto n = static_cast<uint32_t>(meshes.size());
  const vk::DescriptorPoolSize sizes[] = {{vk::DescriptorType::eUniformBuffer, n},
                                          {vk::DescriptorType::eCombinedImageSampler, n}};
  pool = vk::raii::DescriptorPool(
      ctx->device(), vk::DescriptorPoolCreateInfo{vk::DescriptorPoolCreateFlagBits::eFreeDescriptorSet, n, sizes});
  const std::vector<vk::DescriptorSetLayout> layouts(n, *set_layout);
  vk::raii::DescriptorSets sets(ctx->device(), vk::DescriptorSetAllocateInfo{*pool, layouts});
  const vk::DescriptorBufferInfo ubo{lights.handle(), 0, VK_WHOLE_SIZE};
  for (uint32_t i = 0; i < n; ++i) {
    GpuMesh& g = meshes[i];
    g.set = std::move(sets[i]);
    const Image& tex = g.texture >= 0 ? textures[static_cast<size_t>(g.texture)] : textures.back();
    const vk::DescriptorImageInfo img{*sampler, tex.view(), vk::ImageLayout::eShaderReadOnlyOptimal};
    const vk::WriteDescriptorSet writes[] = {
        {*g.set, SAND_COLOR_BINDING_LIGHTS, 0, vk::DescriptorType::eUniformBuffer, {}, ubo},
        {*g.set, SAND_COLOR_BINDING_TEXTURE, 0, vk::DescriptorType::eCombinedImageSampler, img}};
    ctx->device().updateDescriptorSets(writes, {});
  }
}

ColorRenderer::ColorRenderer(const Context& ctx, std::span<const Mesh> meshes, int max_width, int max_height)
    : impl_(std::make_unique<Impl>()) {
  if (meshes.empty()) throw Error("the colour renderer needs at least one mesh");
  const auto& d = ctx.chosen();
  const auto limit = static_cast<int>(std::min({d.max_image_dimension_2d, d.max_framebuffer_width,
                                                d.max_framebuffer_height}));
  if (max_width <= 0 || max_height <= 0 || max_width > limit || max_height > limit)
    throw Error("colour renderer: image size " + std::to_string(max_width) + "x" + std::to_string(max_height) +
                " outside 1.." + std::to_string(limit) + " on " + d.name);
  Impl& m = *impl_;
  m.ctx = &ctx;
  m.max_width = max_width;
  m.max_height = max_height;
  for (size_t i = 0; i < meshes.size(); ++i) check_mesh(meshes[i], i);
  for (size_t i = 0; i < meshes.size(); ++i) m.upload_mesh(meshes[i], i);
  m.upload_texture(Texture{1, 1, {255, 255, 255, 255}}, "color.white");
  vk::SamplerCreateInfo sampler{};
  sampler.magFilter = sampler.minFilter = vk::Filter::eLinear;
  sampler.mipmapMode = vk::SamplerMipmapMode::eNearest;
  sampler.addressModeU = sampler.addressModeV = sampler.addressModeW = vk::SamplerAddressMode::eRepeat;
  sampler.maxLod = 0.0f;  // one level: bilinear on the full-resolution texture, as the reference
  m.sampler = vk::raii::Sampler(ctx.device(), sampler);
  m.make_targets();
  m.make_render_pass();
  m.make_pipeline();
  m.make_descriptors();
  m.cb = ctx.allocate_command_buffer();
  m.timestamps = Timestamps(ctx, 3);
}

ColorRenderer::~ColorRenderer() = default;

const ColorTimings& ColorRenderer::last_timings() const { return impl_->timings; }

void ColorRenderer::Impl::record(const Intrinsics& K, std::span<const SceneObject> objects,
                                 const ColorRenderOptions& options) {
  const vk::Extent2D extent{static_cast<uint32_t>(K.width), static_cast<uint32_t>(K.height)};
  const vk::Rect2D area{{0, 0}, extent};
  timestamps.reset(cb);
  timestamps.write(cb, 0, vk::PipelineStageFlagBits::eTopOfPipe);
  const vk::ClearValue clears[] = {vk::ClearColorValue{0.0f, 0.0f, 0.0f, 0.0f},
                                   vk::ClearColorValue{0.0f, 0.0f, 0.0f, 0.0f},
                                   vk::ClearColorValue{0u, 0u, 0u, 0u}, vk::ClearDepthStencilValue{1.0f, 0}};
  cb.beginRenderPass(vk::RenderPassBeginInfo{*render_pass, *framebuffer, area, clears}, vk::SubpassContents::eInline);
  cb.bindPipeline(vk::PipelineBindPoint::eGraphics, *pipeline);
  cb.setViewport(0, vk::Viewport{0, 0, static_cast<float>(K.width), static_cast<float>(K.height), 0, 1});
  cb.setScissor(0, area);
  gpu::ColorPush push{};
  push.camera = glm::vec4(static_cast<float>(K.cam.fx), static_cast<float>(K.cam.fy), static_cast<float>(K.cam.cx),
                          static_cast<float>(K.cam.cy));
  push.fb = glm::vec4(static_cast<float>(K.width), static_cast<float>(K.height), options.z_near, options.z_far);
  for (uint32_t i = 0; i < objects.size(); ++i) {
    const GpuMesh& g = meshes[objects[i].mesh];
    push.T_cam_obj = objects[i].T_cam_obj;
    push.base_color = g.base_color;
    push.object = glm::uvec4(i + 1, 0, 0, 0);
    cb.bindDescriptorSets(vk::PipelineBindPoint::eGraphics, *layout, 0, *g.set, {});
    cb.pushConstants<gpu::ColorPush>(*layout, vk::ShaderStageFlagBits::eVertex | vk::ShaderStageFlagBits::eFragment,
                                     0, push);
    cb.bindVertexBuffers(0, g.vertices.handle(), vk::DeviceSize{0});
    cb.bindIndexBuffer(g.indices.handle(), 0, vk::IndexType::eUint32);
    cb.drawIndexed(g.index_count, 1, 0, 0, 0);
  }
  cb.endRenderPass();
  timestamps.write(cb, 1, vk::PipelineStageFlagBits::eBottomOfPipe);
  const vk::ImageSubresourceLayers layers{vk::ImageAspectFlagBits::eColor, 0, 0, 1};
  const auto copy = [&](const Image& image, const Buffer& buffer) {
    // Tightly packed rows of the rendered width (bufferRowLength 0).
    const vk::BufferImageCopy region{0, 0, 0, layers, {0, 0, 0}, vk::Extent3D{extent, 1}};
    cb.copyImageToBuffer(image.handle(), vk::ImageLayout::eTransferSrcOptimal, buffer.handle(), region);
  };
  copy(radiance, radiance_host);
  copy(depth_out, depth_host);
  copy(label, label_host);
  const vk::MemoryBarrier to_host{vk::AccessFlagBits::eTransferWrite, vk::AccessFlagBits::eHostRead};
  cb.pipelineBarrier(vk::PipelineStageFlagBits::eTransfer, vk::PipelineStageFlagBits::eHost, {}, to_host, {}, {});
  timestamps.write(cb, 2, vk::PipelineStageFlagBits::eBottomOfPipe);
}

ColorImage ColorRenderer::Impl::read_back(const Intrinsics& K, const ColorRenderOptions& options) const {
  const size_t n = static_cast<size_t>(K.width) * static_cast<size_t>(K.height);
  ColorImage img;
  img.width = K.width;
  img.height = K.height;
  img.depth.resize(n);
  img.label.resize(n);
  img.rgb.resize(n * 3);
  std::vector<float> radiance_px(n * 4);
  radiance_host.read(radiance_px.data(), n * 16);
  depth_host.read(img.depth.data(), n * 4);
  label_host.read(img.label.data(), n * 2);
  for (size_t i = 0; i < n; ++i) {
    uint8_t* rgb = &img.rgb[i * 3];
    if (img.label[i] == 0) {
      rgb[0] = options.background.r, rgb[1] = options.background.g, rgb[2] = options.background.b;
      img.depth[i] = 0.0f;
      continue;
    }
    for (size_t c = 0; c < 3; ++c) rgb[c] = quantize_srgb(radiance_px[i * 4 + c]);
  }
  return img;
}

ColorImage ColorRenderer::render(const Intrinsics& K, std::span<const SceneObject> objects, const Lighting& lighting,
                                 const ColorRenderOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  Impl& m = *impl_;
  check_color_frame(K, lighting, options);
  check_color_objects(m.meshes.size(), objects);
  if (K.width > m.max_width || K.height > m.max_height)
    throw std::invalid_argument("colour render: " + std::to_string(K.width) + "x" + std::to_string(K.height) +
                                " exceeds the renderer's " + std::to_string(m.max_width) + "x" +
                                std::to_string(m.max_height));
  gpu::ColorLights l{};
  l.ambient = glm::vec4(lighting.ambient, 0.0f);
  for (size_t i = 0; i < lighting.lights.size(); ++i) {
    const Light& light = lighting.lights[i];
    l.vector[i] = glm::vec4(light.vector, light.type == Light::Type::point ? 1.0f : 0.0f);
    l.color[i] = glm::vec4(light.color, 0.0f);
  }
  l.count = glm::uvec4(static_cast<uint32_t>(lighting.lights.size()), 0, 0, 0);
  m.lights.write(&l, sizeof(l));

  m.cb.reset();
  m.cb.begin(vk::CommandBufferBeginInfo{vk::CommandBufferUsageFlagBits::eOneTimeSubmit});
  m.record(K, objects, options);
  m.cb.end();
  m.ctx->submit_and_wait(m.cb);
  const auto t1 = std::chrono::steady_clock::now();
  ColorImage img = m.read_back(K, options);
  const auto ts = m.timestamps.read_ns();
  const auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
  m.timings.render_ms = (ts[1] - ts[0]) * 1e-6;
  m.timings.copy_ms = (ts[2] - ts[1]) * 1e-6;
  m.timings.host_ms = ms(t1, std::chrono::steady_clock::now());
  m.timings.wall_ms = ms(t0, std::chrono::steady_clock::now());
  return img;
}

}  // namespace sand
