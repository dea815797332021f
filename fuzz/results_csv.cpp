// BOP results CSV (sand eval --results FILE.csv: read_bop_results_csv).
#include "common.hpp"
#include "sand/eval/eval.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const fs::path file = fuzz::work_dir() / "results.csv";
  fuzz::write_file(file, data, size);
  fuzz::expect_clear_error("read_bop_results_csv", [&] { (void)sand::read_results_file(file); });
  return 0;
}
