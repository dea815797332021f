#pragma once
// What `sand estimate` runs with, as one value a run can be repeated from: the filter's
// parameters, stage 1's options for detector boxes, and the noise made on given boxes.
//
// JSON (`sand estimate --config FILE`, `--print-config`):
//   {"filter": {the keys of a results JSON's "params" block (sand/io/results.hpp), units in the
//               names: "epsilon_m", "sigma_r0_deg", ...},
//    "detector": {"min_peak", "top_k", "min_box", "class_map"},
//    "box_noise": {"jitter", "distractors"},
//    "polish": {"icp", "iterations"},
//    "seeds": {"fpfh"}}
// A file may give any subset of the keys: the others keep the value they had (the preset's).
// An unknown key, a value of the wrong type (a string for a number, a negative or fractional
// count) is an error naming the file and the key; validate() then checks the ranges.
#include <cstddef>
#include <filesystem>
#include <string>

#include "sand/io/boxes.hpp"
#include "sand/stage2/filter.hpp"

namespace sand {

// Stage 1 for `--boxes detector` (sand/detector/detector.hpp DetectOptions).
struct DetectorBoxOptions {
  double min_peak = 0.2;  // classes whose best box confidence is under this are not looked for (0..1)
  size_t top_k = 100;     // boxes per class passed to stage 2 (0 = every cell of every level)
  double min_box = 40;    // pixels: the smallest object box the pyramid covers
  // Detector classes bound to model ids by hand, over the models' SHA-256:
  // "CLASS=OBJ_ID[,...]" (sand/detector/class_binding.hpp parse_class_map; "" = none).
  std::string class_map;
};

// An ICP polish of each present estimate after the filter (issue 24 item 2; off by default):
// point-to-plane ICP (sand/baseline/baseline.hpp: the model points facing the camera, Tukey's
// loss) at 2 cm then 1 cm, `iterations` each, from the estimate on its box's observed points.
// The polished pose replaces the estimate only when its weight, scored beside the estimate in
// one pass of the filter (without the explained-away pixels), is not lower. best_weight stays
// the search's.
struct PolishOptions {
  bool icp = false;
  uint32_t iterations = 10;
};

// Seed poses for the proposal search (issue 21): with fpfh, each object's filter.proposal_boxes
// most confident boxes are registered to the model by FPFH + RANSAC + ICP (sand::Baseline's
// heatmap-fpfh, one fit per box) before the filter runs, and each fit joins the proposals
// (ObjectQuery::seeds) in place of a grid candidate: the weight decides between them and the grid.
// On for the sand search (preset_config), off for the paper's (it has no proposals).
struct SeedOptions {
  bool fpfh = true;
};

struct EstimateConfig {
  FilterParams filter = sand_defaults();
  DetectorBoxOptions detector;
  BoxNoise box_noise;  // its seed is the filter's (filter.seed)
  PolishOptions polish;
  SeedOptions seeds;
};

// The defaults of a run: the filter with `weight` and the search `search` (set_search), FPFH
// seeds with the sand search only; the
// sand weight's presence threshold k_sand_presence; with the paper's weight and detector boxes
// (graded confidences) gamma, tau and the presence threshold k_graded_*.
EstimateConfig preset_config(WeightKind weight, SearchKind search, bool detector_boxes);

// The "filter" block alone, as one line of JSON (what results JSON files carry as "params").
std::string filter_json(const FilterParams& params);
// Every key, pretty-printed (what --print-config prints and --config reads back exactly).
std::string config_json(const EstimateConfig& config);
// The keys `text` gives replace those fields of `config`; `where` names the source in errors.
void apply_config_json(const std::string& text, const std::string& where, EstimateConfig& config);
void apply_config_file(const std::filesystem::path& file, EstimateConfig& config);

// Throws sand::Error naming the field (e.g. "filter.particles must be at least 1, got 0") for
// a value the pipeline cannot run with.
void validate(const EstimateConfig& config);

}  // namespace sand
