// The `sand` command line: subcommands work on the bundled real frame, and bad input gives a
// clear one-line error and a non-zero exit, never a crash.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <regex>

#include "sand/core/json_file.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using sand::test::dataset_copy;
using sand::test::expect_sand_error;
using sand::test::run_sand;
using sand::test::ycbv;


TEST_CASE("cli: sand info lists lavapipe and marks the chosen device") {
  std::string out;
  REQUIRE(run_sand("info", out) == 0);
  CHECK(out.find("llvmpipe") != std::string::npos);
  CHECK(out.find("* [") != std::string::npos);
  CHECK(out.find("clip distances") != std::string::npos);
}

TEST_CASE("cli: --help explains units and defaults") {
  std::string out;
  REQUIRE(run_sand("render --help", out) == 0);
  CHECK(out.find("metres") != std::string::npos);
  CHECK(out.find("128") != std::string::npos);  // the default tile size is shown
  REQUIRE(run_sand("bench --help", out) == 0);
  CHECK(out.find("625") != std::string::npos);
}

TEST_CASE("cli: sand render writes an atlas and the ground truth agrees with the real depth") {
  const fs::path png = sand::test::temp_dir("render") / "atlas.png";
  std::string out;
  REQUIRE(run_sand("render --validation --dataset " + ycbv() + " --scene 0 --frame 1 --perturb 2 --tile 64 --out " +
                       png.string(), out) == 0);
  INFO(out);
  CHECK(fs::file_size(png) > 1000);
  CHECK(out.find("[vulkan]") == std::string::npos);
  // Per object: "<id> <name> <pixels> <all>% <visible>%"; the visible fraction must be high.
  const std::regex row(R"((\d+)\s+\S+\s+(\d+)\s+([\d.]+)%\s+([\d.]+)%)");
  int rows = 0;
  for (std::sregex_iterator it(out.begin(), out.end(), row), end; it != end; ++it, ++rows)
    CHECK(std::stod((*it)[4]) > 90.0);
  CHECK(rows == 3);
}

TEST_CASE("cli: sand bench --render-only runs (a smoke test; speed is reported, not tested)") {
  std::string out;
  REQUIRE(run_sand("bench --render-only --hypotheses 20 --tiles 32 --passes 1 --cpu-passes 1", out) == 0);
  CHECK(out.find("hyp/s") != std::string::npos);
  CHECK(out.find("LOD") != std::string::npos);
  CHECK(out.find("full") != std::string::npos);
}

TEST_CASE("cli: sand bench (the filter) runs, times the paper's configuration at --paper-tile and writes --json (a smoke test)") {
  const fs::path json = sand::test::temp_dir("bench") / "bench.json";
  std::string out;
  REQUIRE(run_sand("bench --validation --tiles 16 --objects 1 --particles 8 --iterations 1 --cpu-iterations 1 "
                   "--lod-triangles 100 --paper-objects 1 --paper-tile 16 --json " + json.string(), out) == 0);
  INFO(out);
  CHECK(out.find("[vulkan]") == std::string::npos);
  CHECK(out.find("hyp/s") != std::string::npos);
  CHECK(out.find("paper configuration (625 x 200), object 8, T=16,") != std::string::npos);
  CHECK(out.find("(200 iterations)") != std::string::npos);
  // The JSON says what the table and the paper-configuration line say.
  const nlohmann::json j = sand::read_json_file(json);
  CHECK(j.at("device").get<std::string>().find("llvmpipe") != std::string::npos);
  CHECK(j.at("cpu_device").get<bool>());
  CHECK_FALSE(j.at("stage_ms_reliable").get<bool>());  // lavapipe's timestamps (see bench_filter.cpp)
  CHECK(out.find("Only wall ms is a measurement here") != std::string::npos);  // and the table says so
  CHECK(j.at("rows").size() == 2);                      // T 16, the paper and the sand weight
  const auto& g = j.at("backends").at("graphics");
  CHECK(g.at("tile_size") == 16);
  CHECK(g.at("weight") == "paper");
  const double ms = g.at("iteration_ms").get<double>();
  CHECK(ms > 0.0);
  CHECK(g.at("hypotheses_per_s").get<double>() == doctest::Approx(1000.0 * 8 / ms));
  CHECK(g.at("cpu_over_device").get<double>() == doctest::Approx(g.at("cpu_iteration_ms").get<double>() / ms));
  std::smatch m;
  REQUIRE(std::regex_search(out, m, std::regex(R"(LOD triangles: ([\d.]+) s wall)")));
  CHECK(g.at("paper_config_s_per_object").get<double>() == doctest::Approx(std::stod(m[1])).epsilon(0.01));
  // --json belongs to the filter bench: asking it of --render-only is a usage error naming it.
  CHECK(run_sand("bench --render-only --json " + json.string(), out) != 0);
  CHECK(out.find("--json") != std::string::npos);
}

TEST_CASE("cli: bad input gives a clear error and exit code 2") {
  const std::string png = (sand::test::temp_dir("bad") / "a.png").string();
  SUBCASE("missing dataset folder") { expect_sand_error("render --dataset /nonexistent/ds --out " + png, "/nonexistent/ds"); }
  SUBCASE("unknown scene") { expect_sand_error("render --dataset " + ycbv() + " --scene 7 --out " + png, "000007"); }
  SUBCASE("unknown frame") { expect_sand_error("render --dataset " + ycbv() + " --frame 99 --out " + png, "99"); }
  SUBCASE("missing depth file") {
    const fs::path ds = dataset_copy("nodepth");
    fs::remove(ds / "test/000000/depth/000001.png");
    expect_sand_error("render --dataset " + ds.string() + " --out " + png, "000001.png");
  }
  SUBCASE("corrupt model file") {
    const fs::path ds = dataset_copy("corrupt");
    std::ofstream(ds / "models/obj_000014.glb", std::ios::binary | std::ios::trunc) << "not a glb at all";
    expect_sand_error("render --dataset " + ds.string() + " --out " + png, "obj_000014.glb");
  }
  SUBCASE("empty model file") {
    const fs::path ds = dataset_copy("empty");
    std::ofstream(ds / "models/obj_000008.glb", std::ios::binary | std::ios::trunc);
    expect_sand_error("render --dataset " + ds.string() + " --out " + png, "obj_000008.glb");
  }
  SUBCASE("missing model file") {
    const fs::path ds = dataset_copy("nomodel");
    fs::remove(ds / "models/obj_000021.glb");
    expect_sand_error("render --dataset " + ds.string() + " --out " + png, "21");
  }
  SUBCASE("unwritable output") {
    expect_sand_error("render --dataset " + ycbv() + " --out /nonexistent/dir/a.png", "/nonexistent/dir");
  }
  SUBCASE("a device that does not exist") { expect_sand_error("info --device 42", "42"); }
  SUBCASE("a device kind that is not there") { expect_sand_error("info --device gpu", "llvmpipe"); }
  SUBCASE("no Vulkan driver at all") {
    expect_sand_error("info", "Vulkan", "VK_ICD_FILENAMES=/nonexistent/icd.json VK_DRIVER_FILES=/nonexistent/icd.json");
  }
  SUBCASE("bench on a missing model") { expect_sand_error("bench --render-only --model /nonexistent/m.ply", "/nonexistent/m.ply"); }
  SUBCASE("unknown option is a usage error") {
    std::string out;
    CHECK(run_sand("render --dataset " + ycbv() + " --out " + png + " --bogus", out) != 0);
    CHECK(out.find("bogus") != std::string::npos);
  }
}

TEST_CASE("cli: SAND_VALIDATION=1 turns the validation layer on in every sand the tests start; another value is an error") {
  std::string out;
  REQUIRE(run_sand("info --verbose", out, "SAND_VALIDATION=1") == 0);
  CHECK(out.find("Vulkan validation layer on") != std::string::npos);
  REQUIRE(run_sand("info --verbose", out, "SAND_VALIDATION=0") == 0);
  CHECK(out.find("Vulkan validation layer on") == std::string::npos);
  REQUIRE(run_sand("info --verbose --validation", out, "SAND_VALIDATION=0") == 0);
  CHECK(out.find("Vulkan validation layer on") != std::string::npos);
  sand::test::expect_sand_error("info", "SAND_VALIDATION must be 0 or 1", "SAND_VALIDATION=yes");
}
