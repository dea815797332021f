#include "sand/engine/gpu_resources.hpp"

#include <sand_shaders.hpp>

#include "sand/engine/error.hpp"

namespace sand {

Buffer::Buffer(const Context& ctx, vk::DeviceSize size, vk::BufferUsageFlags usage,
               const std::string& name, bool host_visible)
    : size_(size), device_(&ctx.device()) {
  if (size == 0) throw std::invalid_argument("Buffer '" + name + "' of zero bytes");
  buffer_ = vk::raii::Buffer(ctx.device(), vk::BufferCreateInfo{{}, size, usage, vk::SharingMode::eExclusive});
  const auto req = buffer_.getMemoryRequirements();
  using MP = vk::MemoryPropertyFlagBits;
  const vk::MemoryPropertyFlags required = host_visible ? MP::eHostVisible : MP::eDeviceLocal;
  const vk::MemoryPropertyFlags preferred = host_visible ? (MP::eHostCoherent | MP::eDeviceLocal) : MP{};
  const uint32_t type = ctx.memory_type(req.memoryTypeBits, required, preferred);
  memory_ = vk::raii::DeviceMemory(ctx.device(), vk::MemoryAllocateInfo{req.size, type});
  buffer_.bindMemory(*memory_, 0);
  if (host_visible) {
    mapped_ = memory_.mapMemory(0, VK_WHOLE_SIZE);
    const auto flags = ctx.physical_device().getMemoryProperties().memoryTypes[type].propertyFlags;
    coherent_ = static_cast<bool>(flags & MP::eHostCoherent);
  }
  ctx.set_name(*buffer_, name);
}

void Buffer::write(const void* data, vk::DeviceSize bytes, vk::DeviceSize offset) {
  if (!mapped_ || offset + bytes > size_) throw std::out_of_range("Buffer::write out of range");
  std::memcpy(static_cast<char*>(mapped_) + offset, data, bytes);
  if (!coherent_) device_->flushMappedMemoryRanges(vk::MappedMemoryRange{*memory_, 0, VK_WHOLE_SIZE});
}

void Buffer::read(void* data, vk::DeviceSize bytes, vk::DeviceSize offset) const {
  if (!mapped_ || offset + bytes > size_) throw std::out_of_range("Buffer::read out of range");
  if (!coherent_) device_->invalidateMappedMemoryRanges(vk::MappedMemoryRange{*memory_, 0, VK_WHOLE_SIZE});
  std::memcpy(data, static_cast<const char*>(mapped_) + offset, bytes);
}

Image::Image(const Context& ctx, vk::Format format, vk::Extent2D extent, vk::ImageUsageFlags usage,
             vk::ImageAspectFlags aspect, const std::string& name)
    : format_(format), extent_(extent) {
  vk::ImageCreateInfo info{{}, vk::ImageType::e2D, format, vk::Extent3D{extent, 1}, 1, 1,
                           vk::SampleCountFlagBits::e1, vk::ImageTiling::eOptimal, usage,
                           vk::SharingMode::eExclusive};
  image_ = vk::raii::Image(ctx.device(), info);
  const auto req = image_.getMemoryRequirements();
  const uint32_t type = ctx.memory_type(req.memoryTypeBits, vk::MemoryPropertyFlagBits::eDeviceLocal);
  memory_ = vk::raii::DeviceMemory(ctx.device(), vk::MemoryAllocateInfo{req.size, type});
  image_.bindMemory(*memory_, 0);
  view_ = vk::raii::ImageView(ctx.device(), vk::ImageViewCreateInfo{{}, *image_, vk::ImageViewType::e2D, format,
                                                                   {}, {aspect, 0, 1, 0, 1}});
  ctx.set_name(*image_, name);
  ctx.set_name(*view_, name + ".view");
}

vk::raii::ShaderModule make_shader_module(const Context& ctx, std::string_view shader_name) {
  const auto words = shader_spirv(shader_name);
  return vk::raii::ShaderModule(ctx.device(), vk::ShaderModuleCreateInfo{{}, words.size() * 4, words.data()});
}

ComputePipeline make_compute_pipeline(const Context& ctx, std::string_view shader_name,
                                      std::span<const vk::DescriptorSetLayoutBinding> bindings,
                                      uint32_t push_bytes, std::span<const uint32_t> spec) {
  ComputePipeline p;
  p.set_layout = vk::raii::DescriptorSetLayout(ctx.device(), vk::DescriptorSetLayoutCreateInfo{{}, bindings});
  const vk::PushConstantRange range{vk::ShaderStageFlagBits::eCompute, 0, push_bytes};
  const vk::DescriptorSetLayout set = *p.set_layout;
  vk::PipelineLayoutCreateInfo layout_info{{}, set};
  if (push_bytes) layout_info.setPushConstantRanges(range);
  p.layout = vk::raii::PipelineLayout(ctx.device(), layout_info);
  const auto module = make_shader_module(ctx, shader_name);
  std::vector<vk::SpecializationMapEntry> entries;
  for (uint32_t i = 0; i < spec.size(); ++i) entries.push_back({i, i * 4u, 4});
  const vk::SpecializationInfo spec_info{entries, vk::ArrayProxyNoTemporaries<const uint32_t>(static_cast<uint32_t>(spec.size()), spec.data())};
  const vk::PipelineShaderStageCreateInfo stage{{}, vk::ShaderStageFlagBits::eCompute, *module, "main",
                                                spec.empty() ? nullptr : &spec_info};
  p.pipeline = vk::raii::Pipeline(ctx.device(), nullptr, vk::ComputePipelineCreateInfo{{}, stage, *p.layout});
  ctx.set_name(*p.pipeline, std::string(shader_name));
  return p;
}

Timestamps::Timestamps(const Context& ctx, uint32_t count) : count_(count) {
  const auto& dev = ctx.chosen();
  supported_ = dev.timestamp_valid_bits > 0;
  if (!supported_) return;
  period_ns_ = dev.timestamp_period_ns;
  mask_ = dev.timestamp_valid_bits >= 64 ? ~0ull : ((1ull << dev.timestamp_valid_bits) - 1);
  pool_ = vk::raii::QueryPool(ctx.device(), vk::QueryPoolCreateInfo{{}, vk::QueryType::eTimestamp, count});
}

void Timestamps::reset(const vk::raii::CommandBuffer& cb) const {
  if (supported_) cb.resetQueryPool(*pool_, 0, count_);
}

void Timestamps::write(const vk::raii::CommandBuffer& cb, uint32_t index, vk::PipelineStageFlagBits stage) const {
  if (supported_) cb.writeTimestamp(stage, *pool_, index);
}

std::vector<double> Timestamps::read_ns() const {
  std::vector<double> out(count_, 0.0);
  if (!supported_) return out;
  std::vector<uint64_t> raw(count_);
  const auto result = pool_.getResults<uint64_t>(0, count_, count_ * sizeof(uint64_t), sizeof(uint64_t),
                                                 vk::QueryResultFlagBits::e64 | vk::QueryResultFlagBits::eWait);
  for (uint32_t i = 0; i < count_; ++i) out[i] = static_cast<double>(result.second[i] & mask_) * period_ns_;
  return out;
}

}  // namespace sand
