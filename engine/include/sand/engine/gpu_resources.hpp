#pragma once
// Move-only owners of the Vulkan objects the renderer and the filter use: buffers (host-visible,
// persistently mapped where the device allows; lavapipe's only memory type is device-local,
// host-visible and coherent, so these are zero-copy there), images with a view, shader modules,
// compute pipelines with specialization constants, and timestamp queries.
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <vector>

#include <vulkan/vulkan_raii.hpp>

#include "sand/engine/context.hpp"

namespace sand {

class Buffer {
 public:
  Buffer() = default;
  // A buffer of `size` bytes; `host_visible` asks for mapped memory (falls back to staging-free
  // device-local memory being impossible: then it throws).
  Buffer(const Context& ctx, vk::DeviceSize size, vk::BufferUsageFlags usage,
         const std::string& name, bool host_visible = true);
  Buffer(Buffer&&) noexcept = default;
  Buffer& operator=(Buffer&&) noexcept = default;

  vk::Buffer handle() const { return *buffer_; }
  vk::DeviceSize size() const { return size_; }
  void* mapped() const { return mapped_; }
  template <typename T>
  std::span<T> as() const {
    return {static_cast<T*>(mapped_), static_cast<size_t>(size_ / sizeof(T))};
  }
  // Copies to/from the mapped memory (flushes/invalidates when not coherent).
  void write(const void* data, vk::DeviceSize bytes, vk::DeviceSize offset = 0);
  void read(void* data, vk::DeviceSize bytes, vk::DeviceSize offset = 0) const;

 private:
  vk::raii::DeviceMemory memory_{nullptr};  // declared first: destroyed after the buffer
  vk::raii::Buffer buffer_{nullptr};
  vk::DeviceSize size_ = 0;
  void* mapped_ = nullptr;
  bool coherent_ = true;
  const vk::raii::Device* device_ = nullptr;
};

class Image {
 public:
  Image() = default;
  Image(const Context& ctx, vk::Format format, vk::Extent2D extent, vk::ImageUsageFlags usage,
        vk::ImageAspectFlags aspect, const std::string& name);
  Image(Image&&) noexcept = default;
  Image& operator=(Image&&) noexcept = default;

  vk::Image handle() const { return *image_; }
  vk::ImageView view() const { return *view_; }
  vk::Format format() const { return format_; }
  vk::Extent2D extent() const { return extent_; }

 private:
  vk::raii::DeviceMemory memory_{nullptr};
  vk::raii::Image image_{nullptr};
  vk::raii::ImageView view_{nullptr};
  vk::Format format_ = vk::Format::eUndefined;
  vk::Extent2D extent_{};
};

vk::raii::ShaderModule make_shader_module(const Context& ctx, std::string_view shader_name);

// A compute pipeline from an embedded shader, its layout and descriptor-set layout (one set of
// storage buffers/images as described by `bindings`), push constants of `push_bytes`, and
// specialization constants 0..n-1 set to `spec` (uint32 each).
struct ComputePipeline {
  vk::raii::DescriptorSetLayout set_layout{nullptr};
  vk::raii::PipelineLayout layout{nullptr};
  vk::raii::Pipeline pipeline{nullptr};
};
ComputePipeline make_compute_pipeline(const Context& ctx, std::string_view shader_name,
                                      std::span<const vk::DescriptorSetLayoutBinding> bindings,
                                      uint32_t push_bytes, std::span<const uint32_t> spec = {});

// A pool of `count` timestamp queries; results in milliseconds between pairs.
class Timestamps {
 public:
  Timestamps() = default;
  Timestamps(const Context& ctx, uint32_t count);
  void reset(const vk::raii::CommandBuffer& cb) const;
  void write(const vk::raii::CommandBuffer& cb, uint32_t index,
             vk::PipelineStageFlagBits stage = vk::PipelineStageFlagBits::eBottomOfPipe) const;
  // Reads all queries (waits); returns nanosecond-scaled ticks per query.
  std::vector<double> read_ns() const;
  bool supported() const { return supported_; }

 private:
  vk::raii::QueryPool pool_{nullptr};
  uint32_t count_ = 0;
  double period_ns_ = 1.0;
  uint64_t mask_ = ~0ull;
  bool supported_ = false;
};

}  // namespace sand
