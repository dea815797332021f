#include "sand/estimate_config.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <type_traits>
#include <utility>

#include <nlohmann/json.hpp>

#include "sand/core/json_file.hpp"
#include "sand/engine/error.hpp"

namespace sand {
using nlohmann::json;

namespace {

// Calls f(key, field) for every field of the filter's parameters, in one order for both
// directions (so that what is written is what is read).
template <class P, class F>
void visit_filter(P& p, F&& f) {
  f("particles", p.particles);
  f("weight", p.weight);
  f("violation_weight", p.violation_weight);
  f("occlusion_weight", p.occlusion_weight);
  f("colour_weight", p.colour_weight);
  f("colour_angle_deg", p.colour_angle_deg);
  f("max_iterations", p.max_iterations);
  f("min_iterations", p.min_iterations);
  f("alpha", p.alpha);
  f("beta", p.beta);
  f("gamma", p.gamma);
  f("epsilon_m", p.epsilon);
  f("sharpness", p.sharpness);
  f("sharpness_start", p.sharpness_start);
  f("sharpness_ramp", p.sharpness_ramp);
  f("tau", p.tau);
  f("presence_threshold", p.presence_threshold);
  f("tile_size", p.tile_size);
  f("lod_triangles", p.lod_triangles);
  f("z_near_m", p.z_near);
  f("z_far_m", p.z_far);
  f("init_depth_quantile_min", p.init_depth_quantile_min);
  f("init_depth_quantile_max", p.init_depth_quantile_max);
  f("init_depth_offset", p.init_depth_offset);
  f("sigma_t0_m", p.noise.sigma_t0);
  f("sigma_t_min_m", p.noise.sigma_t_min);
  f("sigma_r0_deg", p.noise.sigma_r0_deg);
  f("sigma_r_min_deg", p.noise.sigma_r_min_deg);
  f("decay", p.noise.decay);
  f("seed", p.seed);
  f("proposals", p.proposals);
  f("proposal_boxes", p.proposal_boxes);
  f("proposal_depths", p.proposal_depths);
  f("stall_iterations", p.stall_iterations);
  f("stall_tolerance", p.stall_tolerance);
  f("give_up_iterations", p.give_up_iterations);
  f("give_up_fraction", p.give_up_fraction);
  f("explain_away", p.explain_away);
  f("explain_support", p.explain_support);
  f("claim_threshold", p.claim_threshold);
  f("modes", p.modes);
  f("mode_separation_deg", p.mode_separation_deg);
  f("mode_margin", p.mode_margin);
  f("mode_prune_iterations", p.mode_prune_iterations);
  f("symmetry_turns", p.symmetry_turns);
  f("turn_stall_iterations", p.turn_stall_iterations);
}

json to_json_value(WeightKind w) { return to_string(w); }
template <class T>
json to_json_value(const T& v) {
  return v;
}

// One value of the type of `out` from j, or an error naming where and the key.
template <class T>
void read_value(const json& j, const std::string& name, T& out) {
  const auto bad = [&](const char* what) { throw Error(name + " must be " + what + ", got " + j.dump()); };
  if constexpr (std::is_same_v<T, std::string>) {
    if (!j.is_string()) bad("a string");
    out = j.get<std::string>();
  } else if constexpr (std::is_same_v<T, WeightKind>) {
    if (j == "sand") out = WeightKind::sand;
    else if (j == "paper") out = WeightKind::paper;
    else bad("\"sand\" or \"paper\"");
  } else if constexpr (std::is_same_v<T, bool>) {
    if (!j.is_boolean()) bad("true or false");
    out = j.get<bool>();
  } else if constexpr (std::is_integral_v<T>) {
    // A count: a whole number >= 0 that fits the field (JSON has one number type).
    if (!j.is_number()) bad("a whole number >= 0");
    const double v = j.get<double>();
    if (!(v >= 0) || v != std::floor(v) || v > static_cast<double>(std::numeric_limits<T>::max())) bad("a whole number >= 0");
    out = j.is_number_unsigned() ? static_cast<T>(j.get<uint64_t>()) : static_cast<T>(v);
  } else {
    if (!j.is_number() || !std::isfinite(j.get<double>())) bad("a finite number");
    out = static_cast<T>(j.get<double>());
  }
}

// Applies the keys of object `j` to the fields `visit` lists; unknown keys are errors.
template <class Visit>
void apply_object(const json& j, const std::string& where, Visit&& visit) {
  if (!j.is_object()) throw Error(where + " must be a JSON object");
  std::set<std::string> known;
  visit([&](const char* key, auto& field) {
    known.insert(key);
    if (j.contains(key)) read_value(j[key], where + " \"" + key + "\"", field);
  });
  for (const auto& [key, value] : j.items())
    if (!known.count(key)) throw Error(where + ": unknown key \"" + key + "\"");
}

template <class F>
void visit_detector(DetectorBoxOptions& d, F&& f) {
  f("min_peak", d.min_peak);
  f("top_k", d.top_k);
  f("min_box", d.min_box);
  f("class_map", d.class_map);
}

template <class F>
void visit_noise(BoxNoise& n, F&& f) {
  f("jitter", n.jitter);
  f("distractors", n.distractors);
}

template <class F>
void visit_polish(PolishOptions& p, F&& f) {
  f("icp", p.icp);
  f("iterations", p.iterations);
}

template <class F>
void visit_seeds(SeedOptions& p, F&& f) {
  f("fpfh", p.fpfh);
}

template <class Visit>
json object_of(Visit&& visit) {
  json out = json::object();
  visit([&](const char* key, const auto& field) { out[key] = to_json_value(field); });
  return out;
}

json filter_params_to_json(const FilterParams& p) {
  FilterParams copy = p;
  return object_of([&](auto&& f) { visit_filter(copy, f); });
}

void filter_params_from_json(const json& j, const std::string& where, FilterParams& p) {
  apply_object(j, where, [&](auto&& f) { visit_filter(p, f); });
}

}  // namespace

std::string filter_json(const FilterParams& params) { return filter_params_to_json(params).dump(); }

EstimateConfig preset_config(WeightKind weight, SearchKind search, bool detector_boxes) {
  EstimateConfig c;
  c.filter = FilterParams{};
  c.filter.weight = weight;
  set_search(c.filter, search);
  c.seeds.fpfh = search == SearchKind::sand;
  if (weight == WeightKind::sand) c.filter.presence_threshold = k_sand_presence;
  if (weight == WeightKind::paper && detector_boxes) {
    c.filter.gamma = k_graded_gamma;
    c.filter.tau = k_graded_tau;
    c.filter.presence_threshold = k_graded_presence;
  }
  return c;
}

std::string config_json(const EstimateConfig& config) {
  EstimateConfig c = config;
  json doc = {{"filter", filter_params_to_json(c.filter)},
              {"detector", object_of([&](auto&& f) { visit_detector(c.detector, f); })},
              {"box_noise", object_of([&](auto&& f) { visit_noise(c.box_noise, f); })},
              {"polish", object_of([&](auto&& f) { visit_polish(c.polish, f); })},
              {"seeds", object_of([&](auto&& f) { visit_seeds(c.seeds, f); })}};
  return doc.dump(2) + "\n";
}

namespace {
void apply_doc(const json& doc, const std::string& where, EstimateConfig& config) {
  if (!doc.is_object())
    throw Error(where + " must be a JSON object {\"filter\": {...}, \"detector\": {...}, \"box_noise\": {...}, \"polish\": {...}, \"seeds\": {...}}");
  for (const auto& [key, value] : doc.items()) {
    if (key == "filter") filter_params_from_json(value, where + " filter", config.filter);
    else if (key == "detector") apply_object(value, where + " detector", [&](auto&& f) { visit_detector(config.detector, f); });
    else if (key == "box_noise") apply_object(value, where + " box_noise", [&](auto&& f) { visit_noise(config.box_noise, f); });
    else if (key == "polish") apply_object(value, where + " polish", [&](auto&& f) { visit_polish(config.polish, f); });
    else if (key == "seeds") apply_object(value, where + " seeds", [&](auto&& f) { visit_seeds(config.seeds, f); });
    else throw Error(where + ": unknown key \"" + key + "\" (a configuration has \"filter\", \"detector\", \"box_noise\", \"polish\" and \"seeds\")");
  }
}
}  // namespace

void apply_config_json(const std::string& text, const std::string& where, EstimateConfig& config) {
  json doc;
  try {
    doc = json::parse(text);
  } catch (const json::exception& e) {
    throw Error(where + ": malformed JSON (" + e.what() + ")");
  }
  apply_doc(doc, where, config);
}

void apply_config_file(const std::filesystem::path& file, EstimateConfig& config) {
  apply_doc(read_json_file(file), file.string(), config);
}

void validate(const EstimateConfig& c) {
  const FilterParams& p = c.filter;
  const auto need = [](bool ok, const std::string& what) {
    if (!ok) throw Error(what);
  };
  const auto got = [](double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, ", got %g", v);
    return std::string(buf);
  };
  need(p.particles >= 1, "filter.particles must be at least 1" + got(p.particles));
  need(p.max_iterations >= 1, "filter.max_iterations must be at least 1" + got(p.max_iterations));
  need(p.tile_size >= 1 && p.tile_size <= 1024, "filter.tile_size must be 1-1024 samples" + got(p.tile_size));
  need(p.lod_triangles >= 1, "filter.lod_triangles must be at least 1" + got(static_cast<double>(p.lod_triangles)));
  need(p.epsilon > 0, "filter.epsilon_m must be > 0 metres" + got(p.epsilon));
  need(p.z_near > 0 && p.z_near < p.z_far, "filter.z_near_m and z_far_m: need 0 < z_near < z_far (metres)");
  need(p.sharpness >= 1 && p.sharpness <= 16, "filter.sharpness must be 1-16" + got(p.sharpness));
  need(p.sharpness_start >= 1 && p.sharpness_start <= 16, "filter.sharpness_start must be 1-16" + got(p.sharpness_start));
  need(p.init_depth_quantile_min >= 0 && p.init_depth_quantile_min <= p.init_depth_quantile_max && p.init_depth_quantile_max <= 1,
       "filter.init_depth_quantile_min and _max: need 0 <= min <= max <= 1");
  need(p.noise.sigma_t0 >= 0 && p.noise.sigma_t_min >= 0 && p.noise.sigma_r0_deg >= 0 && p.noise.sigma_r_min_deg >= 0,
       "filter.sigma_t0_m, sigma_t_min_m, sigma_r0_deg and sigma_r_min_deg must be >= 0");
  need(p.noise.decay > 0 && p.noise.decay <= 1, "filter.decay must be in (0, 1]" + got(p.noise.decay));
  need(p.proposals == 0 || p.proposal_boxes >= 1, "filter.proposal_boxes must be at least 1 when filter.proposals > 0");
  need(p.proposals == 0 || p.proposal_depths >= 1, "filter.proposal_depths must be at least 1 when filter.proposals > 0");
  need(p.stall_tolerance >= 0, "filter.stall_tolerance must be >= 0" + got(p.stall_tolerance));
  need(p.modes >= 1 && p.modes <= p.particles, "filter.modes must be 1 to filter.particles" + got(p.modes));
  need(p.modes == 1 || p.proposals > 0, "filter.modes above 1 needs filter.proposals > 0 (modes start from the proposals)");
  need(p.mode_separation_deg >= 0 && p.mode_separation_deg <= 180, "filter.mode_separation_deg must be 0-180 degrees" + got(p.mode_separation_deg));
  need(p.mode_margin >= 0, "filter.mode_margin must be >= 0" + got(p.mode_margin));
  need(p.give_up_fraction >= 0, "filter.give_up_fraction must be >= 0" + got(p.give_up_fraction));
  need(std::isfinite(p.claim_threshold), "filter.claim_threshold must be finite (a weight)" + got(p.claim_threshold));
  // The weight's coefficients (the filter checks them again when it is built, naming no field).
  for (const auto& [name, v] : {std::pair<const char*, double>{"alpha", p.alpha}, {"beta", p.beta}, {"gamma", p.gamma},
                                {"violation_weight", p.violation_weight}, {"occlusion_weight", p.occlusion_weight},
                                {"colour_weight", p.colour_weight}})
    need(v >= 0 && std::isfinite(v), std::string("filter.") + name + " must be finite and >= 0" + got(v));
  need(p.colour_angle_deg > 0 && p.colour_angle_deg < 90,
       "filter.colour_angle_deg must be between 0 and 90 degrees" + got(p.colour_angle_deg));
  need(c.detector.min_peak >= 0 && c.detector.min_peak <= 1, "detector.min_peak must be in [0, 1]" + got(c.detector.min_peak));
  need(c.detector.min_box > 0, "detector.min_box must be > 0 pixels" + got(c.detector.min_box));
  need(c.box_noise.jitter >= 0, "box_noise.jitter must be >= 0" + got(c.box_noise.jitter));
  need(c.box_noise.distractors >= 0, "box_noise.distractors must be >= 0" + got(c.box_noise.distractors));
  need(c.polish.iterations >= 1, "polish.iterations must be at least 1" + got(c.polish.iterations));
}

}  // namespace sand
