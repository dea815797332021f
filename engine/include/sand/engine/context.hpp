#pragma once
// The Vulkan instance, the chosen physical device, one logical device with one queue that does
// graphics and compute, and the validation-layer messages.
//
// Device choice: "auto" prefers a discrete GPU, then an integrated one, then a virtual one, then
// a CPU device (lavapipe); "cpu" and "gpu" take the first device of that kind; a number takes
// that index of `list_devices()`. When nothing fits, sand::Error says why each device was
// rejected. The environment variable SAND_DEVICE is read by `resolve_device_request`,
// SAND_VALIDATION by `resolve_validation_request`.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <vulkan/vulkan_raii.hpp>

namespace sand {

struct ContextOptions {
  std::string device = "auto";  // auto | cpu | gpu | N
  bool validation = false;      // enable VK_LAYER_KHRONOS_validation and route its messages
  bool verbose = false;         // log device selection to stderr
};

// Returns `cli_value` if the user gave one, else $SAND_DEVICE if set, else "auto".
std::string resolve_device_request(const std::string& cli_value);
// True when the user asked for the validation layer (`cli_flag`) or $SAND_VALIDATION is 1 (the
// test suite sets it for every process it starts). Throws sand::Error for another value than
// empty, 0 or 1.
bool resolve_validation_request(bool cli_flag);

struct DeviceReport {
  uint32_t index = 0;
  std::string name, type, driver_name, driver_info, api_version;
  bool suitable = false;
  std::string reason;  // why it was rejected, empty if suitable
  // Limits that matter to the tiled renderer and the filter.
  uint32_t max_image_dimension_2d = 0, max_framebuffer_width = 0, max_framebuffer_height = 0;
  uint32_t max_clip_distances = 0, max_viewports = 0, max_framebuffer_layers = 0;
  uint32_t max_push_constants = 0, max_compute_shared_memory = 0, subgroup_size = 0;
  uint64_t max_storage_buffer_range = 0;
  double timestamp_period_ns = 0;
  uint32_t timestamp_valid_bits = 0;
};

class Context {
 public:
  explicit Context(const ContextOptions& options = {});
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  // Every device the loader shows, with the reason each unsuitable one was rejected.
  std::vector<DeviceReport> list_devices() const;
  const DeviceReport& chosen() const { return chosen_; }

  const vk::raii::Instance& instance() const { return instance_; }
  const vk::raii::PhysicalDevice& physical_device() const { return physical_; }
  const vk::raii::Device& device() const { return *device_; }
  const vk::raii::Queue& queue() const { return *queue_; }
  uint32_t queue_family() const { return queue_family_; }

  // Memory type index with all of `required` among those allowed by `type_bits`; prefers also
  // having `preferred`. Throws if none.
  uint32_t memory_type(uint32_t type_bits, vk::MemoryPropertyFlags required,
                       vk::MemoryPropertyFlags preferred = {}) const;

  // Records with `record`, submits, and waits for completion.
  template <typename F>
  void run_once(F&& record) const {
    vk::raii::CommandBuffer cb = allocate_command_buffer();
    cb.begin(vk::CommandBufferBeginInfo{vk::CommandBufferUsageFlagBits::eOneTimeSubmit});
    record(cb);
    cb.end();
    submit_and_wait(cb);
  }
  vk::raii::CommandBuffer allocate_command_buffer() const;
  void submit_and_wait(const vk::raii::CommandBuffer& cb) const;

  // Gives a Vulkan object a debug name (no-op without VK_EXT_debug_utils).
  template <typename Handle>
  void set_name(const Handle& handle, const std::string& name) const {
    set_name_raw(Handle::objectType, reinterpret_cast<uint64_t>(static_cast<typename Handle::CType>(handle)), name);
  }

  // Validation messages seen so far (errors and warnings), counted since construction.
  uint32_t validation_errors() const;
  uint32_t validation_warnings() const;
  bool validation_enabled() const { return validation_; }
  // The chosen device is a CPU implementation (lavapipe, SwiftShader): VK_PHYSICAL_DEVICE_TYPE_CPU.
  bool is_cpu_device() const { return chosen_.type == "Cpu"; }

  struct Counters;  // message counts, shared with the debug callback

 private:
  void set_name_raw(vk::ObjectType type, uint64_t handle, const std::string& name) const;

  // Destruction runs bottom-up: command pool, queue, device, messenger, instance, loader; the
  // counters outlive the messenger that writes to them.
  ContextOptions options_;
  std::unique_ptr<Counters> counters_;
  vk::raii::Context loader_;
  vk::raii::Instance instance_{nullptr};
  vk::raii::DebugUtilsMessengerEXT messenger_{nullptr};
  vk::raii::PhysicalDevice physical_{nullptr};
  DeviceReport chosen_;
  uint32_t queue_family_ = 0;
  std::unique_ptr<vk::raii::Device> device_;
  std::unique_ptr<vk::raii::Queue> queue_;
  std::unique_ptr<vk::raii::CommandPool> pool_;
  bool validation_ = false;
  bool debug_utils_ = false;
};

}  // namespace sand
