#pragma once
// Arguments of `sand bench` in its full-filter mode (bench_filter.cpp).
#include <string>
#include <vector>

#include "common.hpp"
#include "sand/stage2/filter.hpp"

namespace sand::app {

struct FilterBenchArgs {
  DeviceFlags device;
  std::string dataset;                   // default: the bundled real YCB-Video frames
  int scene = 0, frame = 1;
  std::vector<uint32_t> object_counts{1, 3};
  std::vector<uint32_t> tiles{32, 64, 128};
  uint32_t iterations = 10;              // timed GPU iterations per configuration (median)
  uint32_t cpu_iterations = 1;           // CPU reference iterations per configuration (0 = skip)
  uint32_t paper_objects = 3;            // objects timed in the paper's configuration (0 = skip)
  FilterParams params;
  std::string json;                      // --json FILE: the figures as JSON besides the table (empty: none)
};

void run_filter_bench(const FilterBenchArgs& a);

}  // namespace sand::app
