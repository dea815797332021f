// `sand info`: the Vulkan devices, which one sand picks, and the limits that matter.
#include <cstdio>

#include "common.hpp"

namespace sand::app {

namespace {
void print_device(const DeviceReport& d, bool chosen) {
  std::printf("%s [%u] %s (%s)\n", chosen ? "*" : " ", d.index, d.name.c_str(), d.type.c_str());
  std::printf("      driver %s %s, Vulkan %s\n", d.driver_name.c_str(), d.driver_info.c_str(), d.api_version.c_str());
  if (!d.suitable) std::printf("      rejected: %s\n", d.reason.c_str());
  std::printf("      max image 2D %u, framebuffer %ux%u, layers %u, viewports %u, clip distances %u\n",
              d.max_image_dimension_2d, d.max_framebuffer_width, d.max_framebuffer_height, d.max_framebuffer_layers,
              d.max_viewports, d.max_clip_distances);
  std::printf("      push constants %u B, compute shared memory %u B, storage buffer range %llu B, subgroup %u\n",
              d.max_push_constants, d.max_compute_shared_memory,
              static_cast<unsigned long long>(d.max_storage_buffer_range), d.subgroup_size);
  std::printf("      timestamps: %u valid bits, period %.3g ns\n", d.timestamp_valid_bits, d.timestamp_period_ns);
}
}  // namespace

void register_info(CLI::App& app) {
  auto* cmd = app.add_subcommand("info", "List Vulkan devices, the one sand picks (*) and their limits");
  auto flags = std::make_shared<DeviceFlags>();
  add_device_flags(*cmd, *flags);
  cmd->callback([flags] {
    const Context ctx(context_options(*flags));
    std::printf("Vulkan devices (request: %s):\n", resolve_device_request(flags->device).c_str());
    for (const auto& d : ctx.list_devices()) print_device(d, d.index == ctx.chosen().index);
  });
}

}  // namespace sand::app
