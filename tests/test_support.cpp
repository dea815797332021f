#include "test_support.hpp"

#include <array>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <stdexcept>
#include <vector>
#include <stdlib.h>
#include <sys/wait.h>

namespace sand::test {

std::filesystem::path assets() { return SAND_ASSETS_DIR; }

namespace {
std::unique_ptr<Context>& gpu_slot() {
  static std::unique_ptr<Context> ctx;
  return ctx;
}
}  // namespace

Context& gpu() {
  auto& ctx = gpu_slot();
  if (!ctx) {
    ContextOptions opt;
    opt.device = resolve_device_request("");
    opt.validation = true;
    ctx = std::make_unique<Context>(opt);
  }
  return *ctx;
}

bool gpu_created() { return gpu_slot() != nullptr; }

int run_sand(const std::string& args, std::string& output, const std::string& env) {
  const std::string cmd = (env.empty() ? "" : "env " + env + " ") + std::string(SAND_BINARY) + " " + args + " 2>&1";
  output.clear();
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buf{};
  size_t n = 0;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) output.append(buf.data(), n);
  const int status = pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::filesystem::path temp_dir(const std::string& tag) {
  static std::vector<std::filesystem::path> made;
  static const struct Cleanup {
    ~Cleanup() {
      std::error_code ec;
      for (const auto& p : made) std::filesystem::remove_all(p, ec);
    }
  } cleanup;
  (void)cleanup;
  std::string templ = (std::filesystem::temp_directory_path() / ("sand-" + tag + "-XXXXXX")).string();
  if (!mkdtemp(templ.data())) throw std::runtime_error("mkdtemp failed for " + templ);
  made.emplace_back(templ);
  return templ;
}

}  // namespace sand::test
