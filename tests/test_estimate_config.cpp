// The run configuration (sand/estimate_config.hpp): presets, JSON both ways, errors that name
// the key, validation that names the field, and `sand estimate --config / --print-config`.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <string>

#include <nlohmann/json.hpp>

#include "sand/engine/error.hpp"
#include "sand/estimate_config.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using sand::EstimateConfig;

using sand::test::error_of;

TEST_CASE("config: presets are the sand defaults, the paper's method, and the paper's with detector boxes") {
  const EstimateConfig s = sand::preset_config(sand::WeightKind::sand, sand::SearchKind::sand, false);
  const sand::FilterParams d = sand::sand_defaults();
  CHECK(sand::config_json(s) == sand::config_json(EstimateConfig{}));  // the default value is the sand preset
  CHECK(s.filter.particles == d.particles);
  CHECK(s.filter.presence_threshold == sand::k_sand_presence);
  const EstimateConfig p = sand::preset_config(sand::WeightKind::paper, sand::SearchKind::paper, false);
  CHECK(p.filter.weight == sand::WeightKind::paper);
  CHECK(p.filter.particles == 625);
  CHECK(p.filter.max_iterations == 200);
  CHECK(p.filter.proposals == 0);
  CHECK(p.filter.modes == 1);
  CHECK(p.filter.noise.sigma_r0_deg == sand::NoiseSchedule{}.sigma_r0_deg);
  CHECK(s.filter.modes == 3);  // three populations, their seeds at least 90 degrees apart
  CHECK(s.filter.mode_separation_deg == 90.0);
  CHECK(s.seeds.fpfh);        // the sand search starts from FPFH seeds as well as the grid
  CHECK_FALSE(p.seeds.fpfh);  // the paper's from uniform rotations only
  CHECK(p.filter.presence_threshold == sand::FilterParams{}.presence_threshold);
  const EstimateConfig pd = sand::preset_config(sand::WeightKind::paper, sand::SearchKind::paper, true);
  CHECK(pd.filter.gamma == sand::k_graded_gamma);
  CHECK(pd.filter.tau == sand::k_graded_tau);
  CHECK(pd.filter.presence_threshold == sand::k_graded_presence);
  // Detector boxes change nothing for the sand weight.
  CHECK(sand::config_json(sand::preset_config(sand::WeightKind::sand, sand::SearchKind::sand, true)) == sand::config_json(s));
}

TEST_CASE("config: JSON round trip of every key, partial files, and errors naming the key") {
  EstimateConfig c;
  c.filter.particles = 77;
  c.filter.weight = sand::WeightKind::paper;
  c.filter.epsilon = 0.0125;
  c.filter.z_near = 0.07f;
  c.filter.noise.sigma_r0_deg = 33;
  c.filter.seed = 123456789012345ull;
  c.filter.explain_away = false;
  c.detector.top_k = 7;
  c.box_noise.jitter = 0.05;
  c.box_noise.distractors = 3;
  c.seeds.fpfh = !c.seeds.fpfh;
  const std::string text = sand::config_json(c);
  EstimateConfig back;
  sand::apply_config_json(text, "t", back);
  CHECK(sand::config_json(back) == text);  // every key written is read back to the same value
  CHECK(back.filter.z_near == c.filter.z_near);
  CHECK(back.filter.seed == c.filter.seed);
  CHECK(back.box_noise.distractors == 3);
  CHECK(back.seeds.fpfh == c.seeds.fpfh);
  const nlohmann::json j = nlohmann::json::parse(text);
  CHECK(j["filter"]["epsilon_m"] == 0.0125);  // units in the names, as in a results JSON's params
  CHECK(j["filter"]["weight"] == "paper");
  CHECK(j["filter"].size() >= 35);

  // A partial file changes only what it gives.
  EstimateConfig part;
  sand::apply_config_json(R"({"filter": {"max_iterations": 9}, "detector": {"min_peak": 0.5}})", "t", part);
  CHECK(part.filter.max_iterations == 9);
  CHECK(part.detector.min_peak == 0.5);
  part.filter.max_iterations = EstimateConfig{}.filter.max_iterations;
  part.detector.min_peak = EstimateConfig{}.detector.min_peak;
  CHECK(sand::config_json(part) == sand::config_json(EstimateConfig{}));

  EstimateConfig x;
  CHECK(error_of([&] { sand::apply_config_json(R"({"filter": {"partcles": 3}})", "f.json", x); }) ==
        "f.json filter: unknown key \"partcles\"");
  CHECK(error_of([&] { sand::apply_config_json(R"({"filters": {}})", "f.json", x); }).find("unknown key \"filters\"") != std::string::npos);
  CHECK(error_of([&] { sand::apply_config_json(R"({"filter": {"particles": -1}})", "f.json", x); }) ==
        "f.json filter \"particles\" must be a whole number >= 0, got -1");
  CHECK(error_of([&] { sand::apply_config_json(R"({"filter": {"particles": 2.5}})", "f.json", x); }).find("whole number") != std::string::npos);
  CHECK(error_of([&] { sand::apply_config_json(R"({"filter": {"gamma": "1"}})", "f.json", x); }).find("\"gamma\" must be a finite number") != std::string::npos);
  CHECK(error_of([&] { sand::apply_config_json(R"({"filter": {"weight": "best"}})", "f.json", x); }).find("\"sand\" or \"paper\"") != std::string::npos);
  CHECK(error_of([&] { sand::apply_config_json(R"({"filter": {"explain_away": 1}})", "f.json", x); }).find("true or false") != std::string::npos);
  CHECK(error_of([&] { sand::apply_config_json(R"({"filter": [1]})", "f.json", x); }).find("must be a JSON object") != std::string::npos);
  CHECK(error_of([&] { sand::apply_config_json("{\"filter\": ", "f.json", x); }).find("f.json: malformed JSON") == 0);
  CHECK(error_of([&] { sand::apply_config_file("/nonexistent/c.json", x); }).find("/nonexistent/c.json: cannot open") == 0);
}

TEST_CASE("config: validate names the field and the value") {
  const auto msg = [](auto change) {
    EstimateConfig c;
    change(c);
    return error_of([&] { sand::validate(c); });
  };
  CHECK(msg([](EstimateConfig&) {}) == "");
  CHECK(msg([](EstimateConfig& c) { c.filter.particles = 0; }) == "filter.particles must be at least 1, got 0");
  CHECK(msg([](EstimateConfig& c) { c.filter.tile_size = 2000; }).find("filter.tile_size") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.epsilon = 0; }).find("filter.epsilon_m must be > 0") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.z_near = 30; }).find("filter.z_near_m") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.noise.decay = 1.5; }).find("filter.decay") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.init_depth_quantile_min = 0.6; }).find("filter.init_depth_quantile") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.sharpness = 0; }).find("filter.sharpness must be 1-16") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.modes = 0; }).find("filter.modes must be 1 to filter.particles") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.modes = c.filter.particles + 1; }).find("filter.modes must be 1 to") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.modes = 2; c.filter.proposals = 0; }).find("filter.modes above 1 needs filter.proposals") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.mode_separation_deg = 200; }).find("filter.mode_separation_deg") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.violation_weight = -1; }) == "filter.violation_weight must be finite and >= 0, got -1");
  CHECK(msg([](EstimateConfig& c) { c.filter.alpha = INFINITY; }).find("filter.alpha must be finite") == 0);
  CHECK(msg([](EstimateConfig& c) { c.filter.colour_angle_deg = 90; }).find("filter.colour_angle_deg must be between 0 and 90") == 0);
  CHECK(msg([](EstimateConfig& c) { c.detector.min_peak = 2; }).find("detector.min_peak") == 0);
  CHECK(msg([](EstimateConfig& c) { c.box_noise.jitter = -0.1; }).find("box_noise.jitter") == 0);
}

TEST_CASE("estimate cli: --print-config prints what --config reads back, flags win over the file") {
  const fs::path dir = sand::test::temp_dir("printcfg");
  std::string out;
  const std::string base = "estimate --dataset " + sand::test::ycbv() + " --boxes gt --print-config";
  REQUIRE(sand::test::run_sand(base + " --weight paper --search paper --particles 99", out) == 0);
  const nlohmann::json printed = nlohmann::json::parse(out);  // nothing else on stdout: no run
  CHECK(printed["filter"]["particles"] == 99);
  CHECK(printed["filter"]["weight"] == "paper");
  CHECK(printed["filter"]["max_iterations"] == 200);
  sand::test::write_file(dir / "c.json", out);
  // The printed file alone reproduces the configuration, whatever preset it is applied over.
  REQUIRE(sand::test::run_sand(base + " --config " + (dir / "c.json").string(), out) == 0);
  CHECK(nlohmann::json::parse(out) == printed);
  // A flag wins over the file.
  REQUIRE(sand::test::run_sand(base + " --config " + (dir / "c.json").string() + " --presence 0.25", out) == 0);
  CHECK(nlohmann::json::parse(out)["filter"]["presence_threshold"] == 0.25);
  // Bad files are one clear error.
  sand::test::write_file(dir / "bad.json", R"({"filter": {"tile": 32}})");
  sand::test::expect_sand_error(base + " --config " + (dir / "bad.json").string(), "filter: unknown key \"tile\"");
  sand::test::write_file(dir / "zero.json", R"({"filter": {"max_iterations": 0}})");
  sand::test::expect_sand_error(base + " --config " + (dir / "zero.json").string(), "filter.max_iterations must be at least 1");
}
