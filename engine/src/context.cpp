#include "sand/engine/context.hpp"

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <sstream>

#include "sand/engine/error.hpp"

namespace sand {

struct Context::Counters {
  std::atomic<uint32_t> errors{0};
  std::atomic<uint32_t> warnings{0};
};

namespace {

const char* k_validation_layer = "VK_LAYER_KHRONOS_validation";

VKAPI_ATTR VkBool32 VKAPI_CALL on_validation_message(
    VkDebugUtilsMessageSeverityFlagBitsEXT severity, VkDebugUtilsMessageTypeFlagsEXT,
    const VkDebugUtilsMessengerCallbackDataEXT* data, void* user) {
  auto* counters = static_cast<Context::Counters*>(user);
  const char* what = data && data->pMessage ? data->pMessage : "(no message)";
  if (severity & VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT) {
    counters->errors.fetch_add(1);
    std::fprintf(stderr, "[vulkan] error: %s\n", what);
  } else if (severity & VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT) {
    counters->warnings.fetch_add(1);
    std::fprintf(stderr, "[vulkan] warning: %s\n", what);
  }
  return VK_FALSE;
}

std::string version_string(uint32_t v) {
  std::ostringstream s;
  s << VK_API_VERSION_MAJOR(v) << "." << VK_API_VERSION_MINOR(v) << "." << VK_API_VERSION_PATCH(v);
  return s.str();
}

bool has_layer(const vk::raii::Context& loader, const char* name) {
  for (const auto& l : loader.enumerateInstanceLayerProperties())
    if (std::string_view(l.layerName) == name) return true;
  return false;
}

bool has_instance_extension(const vk::raii::Context& loader, const char* name) {
  for (const auto& e : loader.enumerateInstanceExtensionProperties())
    if (std::string_view(e.extensionName) == name) return true;
  return false;
}

// Rank for "auto": discrete GPU first, then integrated, virtual, other, CPU last.
int type_rank(vk::PhysicalDeviceType t) {
  switch (t) {
    case vk::PhysicalDeviceType::eDiscreteGpu: return 0;
    case vk::PhysicalDeviceType::eIntegratedGpu: return 1;
    case vk::PhysicalDeviceType::eVirtualGpu: return 2;
    case vk::PhysicalDeviceType::eOther: return 3;
    case vk::PhysicalDeviceType::eCpu: return 4;
  }
  return 5;
}

bool is_gpu(vk::PhysicalDeviceType t) {
  return t == vk::PhysicalDeviceType::eDiscreteGpu || t == vk::PhysicalDeviceType::eIntegratedGpu ||
         t == vk::PhysicalDeviceType::eVirtualGpu;
}

std::optional<uint32_t> find_queue_family(const vk::raii::PhysicalDevice& pd) {
  const auto families = pd.getQueueFamilyProperties();
  for (uint32_t i = 0; i < families.size(); ++i) {
    const auto f = families[i].queueFlags;
    if ((f & vk::QueueFlagBits::eGraphics) && (f & vk::QueueFlagBits::eCompute)) return i;
  }
  return std::nullopt;
}

// Fills a report and decides whether the device can run sand; `reason` says why not.
DeviceReport describe(const vk::raii::PhysicalDevice& pd, uint32_t index) {
  DeviceReport r;
  r.index = index;
  const auto chain = pd.getProperties2<vk::PhysicalDeviceProperties2,
                                       vk::PhysicalDeviceDriverProperties,
                                       vk::PhysicalDeviceSubgroupProperties>();
  const auto& p = chain.get<vk::PhysicalDeviceProperties2>().properties;
  const auto& drv = chain.get<vk::PhysicalDeviceDriverProperties>();
  r.name = p.deviceName.data();
  r.type = vk::to_string(p.deviceType);
  r.driver_name = drv.driverName.data();
  r.driver_info = drv.driverInfo.data();
  r.api_version = version_string(p.apiVersion);
  const auto& l = p.limits;
  r.max_image_dimension_2d = l.maxImageDimension2D;
  r.max_framebuffer_width = l.maxFramebufferWidth;
  r.max_framebuffer_height = l.maxFramebufferHeight;
  r.max_clip_distances = l.maxClipDistances;
  r.max_viewports = l.maxViewports;
  r.max_framebuffer_layers = l.maxFramebufferLayers;
  r.max_push_constants = l.maxPushConstantsSize;
  r.max_compute_shared_memory = l.maxComputeSharedMemorySize;
  r.max_storage_buffer_range = l.maxStorageBufferRange;
  r.timestamp_period_ns = l.timestampPeriod;
  r.subgroup_size = chain.get<vk::PhysicalDeviceSubgroupProperties>().subgroupSize;

  std::vector<std::string> why;
  if (p.apiVersion < VK_API_VERSION_1_2) why.push_back("Vulkan " + r.api_version + " < 1.2");
  const auto family = find_queue_family(pd);
  if (!family) why.push_back("no queue family with graphics and compute");
  else r.timestamp_valid_bits = pd.getQueueFamilyProperties()[*family].timestampValidBits;
  if (!pd.getFeatures().shaderClipDistance) why.push_back("no shaderClipDistance");
  if (l.maxClipDistances < 4) why.push_back("fewer than 4 clip distances");
  const auto d32 = pd.getFormatProperties(vk::Format::eD32Sfloat).optimalTilingFeatures;
  if (!(d32 & vk::FormatFeatureFlagBits::eDepthStencilAttachment) ||
      !(d32 & vk::FormatFeatureFlagBits::eSampledImage))
    why.push_back("D32_SFLOAT not usable as a sampled depth attachment");
  for (size_t i = 0; i < why.size(); ++i) r.reason += (i ? "; " : "") + why[i];
  r.suitable = why.empty();
  return r;
}

std::string rejection_summary(const std::vector<DeviceReport>& reports, const std::string& request) {
  std::ostringstream s;
  s << "no Vulkan device matches --device " << request << ":";
  for (const auto& r : reports)
    s << " [" << r.index << "] " << r.name << " (" << r.type << ")"
      << (r.suitable ? " is not of the requested kind" : ": " + r.reason) << ";";
  return s.str();
}

}  // namespace

std::string resolve_device_request(const std::string& cli_value) {
  if (!cli_value.empty()) return cli_value;
  if (const char* env = std::getenv("SAND_DEVICE"); env && *env) return env;
  return "auto";
}

bool resolve_validation_request(bool cli_flag) {
  const char* env = std::getenv("SAND_VALIDATION");
  const std::string v = env ? env : "";
  if (!v.empty() && v != "0" && v != "1") throw Error("SAND_VALIDATION must be 0 or 1, not '" + v + "'");
  return cli_flag || v == "1";
}

Context::Context(const ContextOptions& options) : options_(options), counters_(std::make_unique<Counters>()) {
  vk::ApplicationInfo app{"sand", VK_MAKE_API_VERSION(0, 0, 1, 0), "sand", 1, VK_API_VERSION_1_2};
  std::vector<const char*> layers, extensions;
  if (options.validation) {
    if (!has_layer(loader_, k_validation_layer))
      throw Error("the Vulkan validation layer was requested but is not installed "
                  "(Debian package vulkan-validationlayers)");
    layers.push_back(k_validation_layer);
    validation_ = true;
  }
  debug_utils_ = has_instance_extension(loader_, VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  if (debug_utils_) extensions.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);

  vk::DebugUtilsMessengerCreateInfoEXT messenger_info{
      {},
      vk::DebugUtilsMessageSeverityFlagBitsEXT::eWarning | vk::DebugUtilsMessageSeverityFlagBitsEXT::eError,
      vk::DebugUtilsMessageTypeFlagBitsEXT::eGeneral | vk::DebugUtilsMessageTypeFlagBitsEXT::eValidation |
          vk::DebugUtilsMessageTypeFlagBitsEXT::ePerformance,
      &on_validation_message, counters_.get()};
  // Synchronization validation on top of the core checks: our passes hand images and buffers
  // between graphics and compute, which is where hazards hide.
  const vk::ValidationFeatureEnableEXT enables[] = {vk::ValidationFeatureEnableEXT::eSynchronizationValidation};
  vk::ValidationFeaturesEXT features{enables, {}};
  vk::InstanceCreateInfo info{{}, &app, layers, extensions};
  if (validation_ && debug_utils_) {
    features.pNext = &messenger_info;
    info.pNext = &features;
  }
  try {
    instance_ = vk::raii::Instance(loader_, info);
  } catch (const vk::SystemError& e) {
    throw Error(std::string("cannot create a Vulkan instance (") + e.what() +
                "): is a Vulkan driver installed? (Debian package mesa-vulkan-drivers provides lavapipe)");
  }
  if (validation_ && debug_utils_) messenger_ = vk::raii::DebugUtilsMessengerEXT(instance_, messenger_info);

  const std::vector<DeviceReport> reports = list_devices();
  if (reports.empty())
    throw Error("no Vulkan device found: the loader sees no driver (install mesa-vulkan-drivers for "
                "lavapipe, or check VK_ICD_FILENAMES / VK_DRIVER_FILES)");
  vk::raii::PhysicalDevices devices(instance_);
  const std::string& req = options.device;
  std::optional<uint32_t> pick;
  if (req == "auto" || req == "cpu" || req == "gpu") {
    for (const auto& r : reports) {
      if (!r.suitable) continue;
      const auto t = devices[r.index].getProperties().deviceType;
      if (req == "cpu" && t != vk::PhysicalDeviceType::eCpu) continue;
      if (req == "gpu" && !is_gpu(t)) continue;
      if (!pick || type_rank(t) < type_rank(devices[*pick].getProperties().deviceType)) pick = r.index;
    }
    if (!pick) throw Error(rejection_summary(reports, req));
  } else {
    char* end = nullptr;
    const long n = std::strtol(req.c_str(), &end, 10);
    if (req.empty() || *end != '\0' || n < 0)
      throw Error("device must be auto, cpu, gpu or a device index, got '" + req + "'");
    if (static_cast<size_t>(n) >= reports.size())
      throw Error("device " + req + ": there are only " + std::to_string(reports.size()) +
                  " Vulkan device(s) (see `sand info`)");
    if (!reports[static_cast<size_t>(n)].suitable)
      throw Error("device " + req + " (" + reports[static_cast<size_t>(n)].name +
                  ") cannot run sand: " + reports[static_cast<size_t>(n)].reason);
    pick = static_cast<uint32_t>(n);
  }
  chosen_ = reports[*pick];
  physical_ = std::move(devices[*pick]);
  queue_family_ = *find_queue_family(physical_);
  if (options.verbose)
    std::fprintf(stderr, "sand: using device %u: %s (%s, %s %s)%s\n", chosen_.index, chosen_.name.c_str(),
                 chosen_.type.c_str(), chosen_.driver_name.c_str(), chosen_.driver_info.c_str(),
                 validation_ ? ", Vulkan validation layer on" : "");

  const float priority = 1.0f;
  vk::DeviceQueueCreateInfo qinfo{{}, queue_family_, 1, &priority};
  vk::PhysicalDeviceFeatures feats{};
  feats.shaderClipDistance = VK_TRUE;
  // 64-bit integers make the filter's resampling prefix sums exact; enabled where available.
  feats.shaderInt64 = physical_.getFeatures().shaderInt64;
  vk::DeviceCreateInfo dinfo{{}, qinfo, {}, {}, &feats};
  device_ = std::make_unique<vk::raii::Device>(physical_, dinfo);
  queue_ = std::make_unique<vk::raii::Queue>(*device_, queue_family_, 0);
  pool_ = std::make_unique<vk::raii::CommandPool>(
      *device_, vk::CommandPoolCreateInfo{vk::CommandPoolCreateFlagBits::eResetCommandBuffer, queue_family_});
}

Context::~Context() {
  if (device_) device_->waitIdle();
}

std::vector<DeviceReport> Context::list_devices() const {
  std::vector<DeviceReport> out;
  vk::raii::PhysicalDevices devices(instance_);
  for (uint32_t i = 0; i < devices.size(); ++i) out.push_back(describe(devices[i], i));
  return out;
}

uint32_t Context::memory_type(uint32_t type_bits, vk::MemoryPropertyFlags required,
                              vk::MemoryPropertyFlags preferred) const {
  const auto props = physical_.getMemoryProperties();
  std::optional<uint32_t> fallback;
  for (uint32_t i = 0; i < props.memoryTypeCount; ++i) {
    if (!(type_bits & (1u << i))) continue;
    const auto flags = props.memoryTypes[i].propertyFlags;
    if ((flags & required) != required) continue;
    if ((flags & preferred) == preferred) return i;
    if (!fallback) fallback = i;
  }
  if (!fallback) throw Error("no Vulkan memory type with " + vk::to_string(required) + " on " + chosen_.name);
  return *fallback;
}

vk::raii::CommandBuffer Context::allocate_command_buffer() const {
  vk::raii::CommandBuffers cbs(*device_, vk::CommandBufferAllocateInfo{**pool_, vk::CommandBufferLevel::ePrimary, 1});
  return std::move(cbs.front());
}

void Context::submit_and_wait(const vk::raii::CommandBuffer& cb) const {
  vk::raii::Fence fence(*device_, vk::FenceCreateInfo{});
  const vk::CommandBuffer handle = *cb;
  queue_->submit(vk::SubmitInfo{{}, {}, handle}, *fence);
  if (device_->waitForFences(*fence, VK_TRUE, UINT64_MAX) != vk::Result::eSuccess)
    throw Error("waiting for the Vulkan queue failed");
}

void Context::set_name_raw(vk::ObjectType type, uint64_t handle, const std::string& name) const {
  if (!debug_utils_) return;
  device_->setDebugUtilsObjectNameEXT(vk::DebugUtilsObjectNameInfoEXT{type, handle, name.c_str()});
}

uint32_t Context::validation_errors() const { return counters_->errors.load(); }
uint32_t Context::validation_warnings() const { return counters_->warnings.load(); }

}  // namespace sand
