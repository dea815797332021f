// Test entry point: doctest, plus a check that the Vulkan validation layer reported no error in
// this process (every GPU test shares tests/test_support.cpp's context).
#define DOCTEST_CONFIG_IMPLEMENT
#include <doctest/doctest.h>

#include <cstdio>

#include "test_support.hpp"

int main(int argc, char** argv) {
  doctest::Context runner(argc, argv);
  int rc = runner.run();
  if (runner.shouldExit()) return rc;
  if (sand::test::gpu_created()) {
    const uint32_t errors = sand::test::gpu().validation_errors();
    if (errors > 0) {
      std::fprintf(stderr, "FAILED: %u Vulkan validation error(s) in this test process\n", errors);
      rc = rc ? rc : 1;
    }
  }
  return rc;
}
