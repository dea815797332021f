#include "test_support.hpp"

#include "sand/engine/error.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <sstream>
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
  // Every subprocess runs with the validation layer (SAND_VALIDATION=1 in the ctest environment):
  // a message of severity error fails the calling test, whatever the exit code.
  CHECK_MESSAGE(output.find("[vulkan] error:") == std::string::npos, "a Vulkan validation error in `sand " << args << "`:\n" << output);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

void write_file(const std::filesystem::path& file, const std::string& text) { std::ofstream(file) << text; }

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const sand::Error& e) {
    return e.what();
  }
  return "";
}

std::string filter_config(const std::string& filter_keys) {
  static int n = 0;
  const std::filesystem::path file = temp_dir("config") / ("config_" + std::to_string(n++) + ".json");
  write_file(file, "{\"filter\": {" + filter_keys + "}}\n");
  return " --config " + file.string();
}

std::string read_file(const std::filesystem::path& file) {
  std::stringstream ss;
  ss << std::ifstream(file).rdbuf();
  return ss.str();
}

size_t check_same_files(const std::filesystem::path& a, const std::filesystem::path& b) {
  const auto bytes = [](const std::filesystem::path& p) {
    std::ifstream f(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
  };
  size_t files = 0;
  for (const auto& e : std::filesystem::recursive_directory_iterator(a)) {
    if (!e.is_regular_file()) continue;
    const std::filesystem::path rel = std::filesystem::relative(e.path(), a);
    CAPTURE(rel.string());
    REQUIRE(std::filesystem::exists(b / rel));
    CHECK(bytes(e.path()) == bytes(b / rel));
    ++files;
  }
  return files;
}

void expect_sand_error(const std::string& args, const std::string& needle, const std::string& env) {
  std::string out;
  const int rc = run_sand(args, out, env);
  INFO("sand ", args, " -> ", rc, ": ", out);
  CHECK(rc == 2);
  CHECK(out.find("sand: error: ") != std::string::npos);
  CHECK(out.find(needle) != std::string::npos);
  CHECK(out.find("internal error") == std::string::npos);
}

std::string ycbv() { return (assets() / "ycbv-real").string(); }

std::filesystem::path dataset_copy(const std::string& tag) {
  const std::filesystem::path dir = temp_dir(tag) / "ds";
  std::filesystem::copy(ycbv(), dir, std::filesystem::copy_options::recursive);
  return dir;
}

bool same_box(const Box& a, const Box& b) {
  return a.xmin == b.xmin && a.ymin == b.ymin && a.xmax == b.xmax && a.ymax == b.ymax && a.c == b.c;
}

Box mask_box(const cv::Mat& mask, double c) {
  if (mask.empty()) throw std::runtime_error("mask_box of an empty mask");
  int x0 = mask.cols, y0 = mask.rows, x1 = -1, y1 = -1;
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x)
      if (mask.at<uint8_t>(y, x)) {
        x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
      }
  if (x1 < 0) throw std::runtime_error("mask_box of a mask with no pixel set");
  return Box{double(x0), double(y0), double(x1 + 1), double(y1 + 1), c};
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

ObjectResult present_result(int obj_id, const glm::mat4& T_cam_obj, double best_weight) {
  ObjectResult o;
  o.estimate.obj_id = obj_id;
  o.estimate.T_cam_obj = T_cam_obj;
  o.estimate.best_weight = best_weight;
  o.estimate.present = true;
  o.estimate.iterations = 50;
  return o;
}

Mesh box_mesh(glm::vec3 half) {
  Mesh m;
  m.name = "box";
  for (int i = 0; i < 8; ++i) m.positions.emplace_back(i & 1 ? half.x : -half.x, i & 2 ? half.y : -half.y, i & 4 ? half.z : -half.z);
  const uint32_t f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                             {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  for (const auto& t : f) m.indices.insert(m.indices.end(), {t[0], t[1], t[2]});
  return m;
}

}  // namespace sand::test
