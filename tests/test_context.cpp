// The Vulkan context: device choice, reasons for rejection, validation routing, timestamps.
#include <doctest/doctest.h>

#include <cstdlib>

#include "sand/engine/error.hpp"
#include "sand/engine/gpu_resources.hpp"
#include "test_support.hpp"

using namespace sand;

TEST_CASE("context: the test device is lavapipe with validation on") {
  Context& ctx = test::gpu();
  CHECK(ctx.validation_enabled());
  const auto& d = ctx.chosen();
  MESSAGE("device: ", d.name, " driver: ", d.driver_name, " ", d.driver_info);
  CHECK(d.suitable);
  CHECK(d.type == "Cpu");
  CHECK(d.max_clip_distances >= 4);
  CHECK(d.max_image_dimension_2d >= 4096);
  CHECK(d.timestamp_valid_bits > 0);
  const auto all = ctx.list_devices();
  REQUIRE(!all.empty());
  CHECK(all[d.index].name == d.name);
}

TEST_CASE("context: device requests") {
  SUBCASE("SAND_DEVICE is used when the command line says nothing") {
    setenv("SAND_DEVICE", "cpu", 1);
    CHECK(resolve_device_request("") == "cpu");
    CHECK(resolve_device_request("0") == "0");
    unsetenv("SAND_DEVICE");
    CHECK(resolve_device_request("") == "auto");
    setenv("SAND_DEVICE", "cpu", 1);
  }
  SUBCASE("an index past the end names the count") {
    try {
      Context bad(ContextOptions{"17", false, false});
      FAIL("no error for device 17");
    } catch (const Error& e) {
      CHECK(std::string(e.what()).find("only") != std::string::npos);
    }
  }
  SUBCASE("garbage is rejected with the accepted forms") {
    CHECK_THROWS_WITH_AS(Context(ContextOptions{"banana", false, false}),
                         doctest::Contains("auto, cpu, gpu"), Error);
  }
  SUBCASE("gpu on a CPU-only loader says why each device was rejected") {
    // ctest points the loader at lavapipe alone, so there is no GPU.
    try {
      Context bad(ContextOptions{"gpu", false, false});
      WARN_MESSAGE(false, "a GPU is visible in the test environment: ", bad.chosen().name);
    } catch (const Error& e) {
      const std::string what = e.what();
      CHECK(what.find("--device gpu") != std::string::npos);
      CHECK(what.find("llvmpipe") != std::string::npos);
    }
  }
}

TEST_CASE("context: buffers map, one-shot commands run, timestamps tick") {
  Context& ctx = test::gpu();
  Buffer buf(ctx, 1024, vk::BufferUsageFlagBits::eTransferDst | vk::BufferUsageFlagBits::eTransferSrc, "test.buf");
  std::vector<uint32_t> ones(256, 1u);
  buf.write(ones.data(), 1024);
  Timestamps ts(ctx, 2);
  REQUIRE(ts.supported());
  ctx.run_once([&](const vk::raii::CommandBuffer& cb) {
    ts.reset(cb);
    ts.write(cb, 0, vk::PipelineStageFlagBits::eTopOfPipe);
    cb.fillBuffer(buf.handle(), 0, 512, 0xdeadbeefu);
    const vk::MemoryBarrier to_host{vk::AccessFlagBits::eTransferWrite, vk::AccessFlagBits::eHostRead};
    cb.pipelineBarrier(vk::PipelineStageFlagBits::eTransfer, vk::PipelineStageFlagBits::eHost, {}, to_host, {}, {});
    ts.write(cb, 1, vk::PipelineStageFlagBits::eBottomOfPipe);
  });
  std::vector<uint32_t> back(256);
  buf.read(back.data(), 1024);
  CHECK(back[0] == 0xdeadbeefu);
  CHECK(back[127] == 0xdeadbeefu);
  CHECK(back[128] == 1u);
  const auto ns = ts.read_ns();
  CHECK(ns[1] >= ns[0]);
  CHECK(ctx.validation_errors() == 0);
}

TEST_CASE("context: a validation error is counted") {
  // Proves the counter can fail a test: an invalid call (a buffer of zero size is a VUID
  // violation) must be seen. Uses its own context so the shared one stays clean.
  Context ctx(ContextOptions{"cpu", true, false});
  const uint32_t before = ctx.validation_errors();
  VkBufferCreateInfo info{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO, nullptr, 0, 0, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                          VK_SHARING_MODE_EXCLUSIVE, 0, nullptr};
  VkBuffer raw = VK_NULL_HANDLE;
  const VkDevice dev = *ctx.device();
  const auto create = reinterpret_cast<PFN_vkCreateBuffer>(ctx.device().getProcAddr("vkCreateBuffer"));
  const auto destroy = reinterpret_cast<PFN_vkDestroyBuffer>(ctx.device().getProcAddr("vkDestroyBuffer"));
  if (create(dev, &info, nullptr, &raw) == VK_SUCCESS && raw) destroy(dev, raw, nullptr);
  CHECK(ctx.validation_errors() > before);
}
