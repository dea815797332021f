// `sand verify`: re-decides the presence of every estimate of a results JSON with the colour and
// exclusive-explanation checks (sand/verify.hpp), without running stage 2 again, after the flip
// disambiguation (sand/flips.hpp; --flips false skips it). `sand estimate` runs the same steps
// after the filter; this command lets the checks' parameters be studied on
// results already computed, and prints, where the dataset has ground truth, how the decisions split
// between objects that are in the frame and objects that are not.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>

#include <nlohmann/json.hpp>

#include "common.hpp"
#include "sand/bop.hpp"
#include "sand/engine/error.hpp"
#include "sand/flips.hpp"
#include "sand/json_file.hpp"
#include "sand/results.hpp"
#include "sand/verify.hpp"

namespace sand::app {

namespace {

namespace fs = std::filesystem;

struct VerifyArgs {
  std::string dataset, results, out_json, out_csv;
  VerifyParams params;
  FlipParams flips;
  bool quiet = false;
};

// Decisions against ground truth: claims of objects in the frame (and of those with an error
// under 2 cm) and of objects not in it, kept or rejected.
struct Tally {
  size_t in_kept = 0, in_rejected = 0, good_kept = 0, good_rejected = 0, out_kept = 0, out_rejected = 0;
};

void run_verify(const VerifyArgs& a) {
  const BopDataset ds(a.dataset);
  std::vector<FrameResult> frames = read_results_json(a.results);
  nlohmann::json doc = read_json_file(a.results);
  std::map<int, std::unique_ptr<Mesh>> meshes;
  std::map<int, ModelFlips> flip_models;  // with --flips
  std::map<int, std::vector<glm::vec3>> points;  // for the errors of flipped estimates
  const std::map<int, ModelInfo>& models = ds.models();
  size_t flipped = 0;
  Tally t;
  size_t before = 0, after = 0;
  for (size_t f = 0; f < frames.size(); ++f) {
    FrameResult& fr = frames[f];
    const Frame frame = ds.load_frame(fr.scene_id, fr.im_id);
    std::vector<VerifyItem> items;
    const ObservedFrame observed = observe(frame.depth, frame.rgb, frame.K, true, "flips");
    for (size_t i = 0; i < fr.objects.size(); ++i) {
      ObjectResult& r = fr.objects[i];
      const int id = r.estimate.obj_id;
      if (r.estimate.present && !meshes.count(id)) {
        meshes[id] = std::make_unique<Mesh>(load_mesh(ds.model_path(id)));
        if (a.flips.enabled) flip_models[id] = model_flips(*meshes[id], a.flips);
      }
      if (r.estimate.present && a.flips.enabled) {
        const ModelFlips& m = flip_models.at(id);
        const FlipDecision d = disambiguate_flips(observed, *meshes[id], m.axes, r.estimate.T_cam_obj, a.flips, m.turns);
        if (!a.quiet) {
          std::printf("flips of %d: scores", id);
          for (size_t k = 0; k < 4; ++k) std::printf(" %.0f", d.score[k]);
          if (d.turns > 0) {
            const auto best = std::max_element(d.score.begin() + 4, d.score.end());
            std::printf(", %zu turn(s), best %.0f (candidate %td)", d.turns, *best, best - d.score.begin());
          }
          std::printf(", texture");
          for (size_t k = 0; k < 4; ++k) d.texture_correlation[k] >= -1 ? std::printf(" %.2f", d.texture_correlation[k]) : std::printf(" -");
          std::printf("%s%s -> candidate %d\n", d.colour_used ? " (with colour)" : "", d.texture_used ? " (with texture)" : "",
                      d.chosen);
        }
        if (apply_flip(d, r.estimate)) {
          ++flipped;
          nlohmann::json& jo = doc["frames"][f]["objects"][i];
          jo.update(nlohmann::json::parse(pose_json(r.estimate)));
          // The error of the new pose, as sand estimate writes it (bug fixed: the old pose's was
          // dropped, so the table and the tally of claims under 2 cm missed every flipped estimate).
          score_against_gt(r, frame.gt, models.count(id) && models.at(id).symmetric, [&]() -> const std::vector<glm::vec3>& {
            if (!points.count(id)) points[id] = model_points(ds, id);
            return points[id];
          });
          jo.erase("error_mm");
          jo.erase("metric");
          jo.update(nlohmann::json::parse(error_json(r)));
        }
        doc["frames"][f]["objects"][i]["flip"] = nlohmann::json::parse(flip_json(d));
      }
      items.push_back({id, r.estimate.present ? meshes[id].get() : nullptr, r.estimate.T_cam_obj, r.estimate.best_weight,
                       r.estimate.present});
    }
    const std::vector<Verification> v = verify_estimates(frame.depth, frame.rgb, frame.K, items, a.params);
    if (!a.quiet)
      std::printf("== scene %d image %d\n%-7s %-22s %7s %9s %13s %7s %7s %7s %9s  %s\n", fr.scene_id, fr.im_id, "obj_id",
                  "name", "in gt", "error(mm)", "inl/foot", "colour", "shared", "present", "verified", "reason");
    nlohmann::json& jobjs = doc["frames"][f]["objects"];
    for (size_t i = 0; i < fr.objects.size(); ++i) {
      ObjectEstimate& e = fr.objects[i].estimate;
      bool in_gt = false;
      for (const GtPose& g : frame.gt) in_gt |= g.obj_id == e.obj_id;
      const nlohmann::json& jo = jobjs[i];
      const double err_mm = jo.contains("error_mm") ? jo["error_mm"].get<double>() : -1;
      const bool was = e.present;
      before += was;
      if (was) {
        e.present = v[i].present;
        if (!v[i].present) e.reason = v[i].reason;
        after += e.present;
        if (!frame.gt.empty()) {
          if (in_gt) (e.present ? t.in_kept : t.in_rejected)++;
          else (e.present ? t.out_kept : t.out_rejected)++;
          if (in_gt && err_mm >= 0 && err_mm < 20) (e.present ? t.good_kept : t.good_rejected)++;
        }
      }
      if (was) jobjs[i]["verify"] = nlohmann::json::parse(verification_json(v[i]));
      jobjs[i]["present"] = e.present;
      jobjs[i]["reason"] = e.reason;
      if (!a.quiet) {
        char err[32] = "-", col[16] = "-", inl[32];
        std::snprintf(inl, sizeof inl, "%u/%u", v[i].inliers, v[i].footprint);
        if (err_mm >= 0) std::snprintf(err, sizeof err, "%.1f", err_mm);
        if (v[i].colour_agreement >= 0) std::snprintf(col, sizeof col, "%.2f", v[i].colour_agreement);
        std::printf("%-7d %-22s %7s %9s %13s %7s %7.2f %7s %9s  %s\n", e.obj_id, fr.objects[i].name.c_str(),
                    frame.gt.empty() ? "?" : in_gt ? "yes" : "no", err, inl, col, v[i].shared, was ? "yes" : "no",
                    e.present ? "yes" : "no", was && !e.present ? e.reason.c_str() : "");
      }
    }
  }
  if (a.flips.enabled) std::printf("flips: %zu estimate(s) replaced by a flip\n", flipped);
  std::printf("verified %zu frames: %zu of %zu present claims kept\n", frames.size(), after, before);
  if (t.in_kept + t.in_rejected + t.out_kept + t.out_rejected > 0)
    std::printf("against ground truth: objects in the frame kept %zu, rejected %zu (of those under 2 cm: kept %zu, "
                "rejected %zu); objects not in the frame kept %zu, rejected %zu\n",
                t.in_kept, t.in_rejected, t.good_kept, t.good_rejected, t.out_kept, t.out_rejected);
  doc["verify_params"] = nlohmann::json::parse(verify_params_json(a.params));
  if (a.flips.enabled) doc["flip_params"] = nlohmann::json::parse(flip_params_json(a.flips));
  if (!a.out_json.empty()) write_json_file(a.out_json, doc);
  if (!a.out_csv.empty()) write_bop_csv(a.out_csv, frames);
}

}  // namespace

void add_verify_options(CLI::App& cmd, VerifyParams& p) {
  const char* g = "Presence verification (after the filter)";
  cmd.add_option("--verify-colour", p.colour, "Colour check: absent when the model's colours disagree with the image (true/false)")->capture_default_str()->group(g);
  cmd.add_option("--verify-exclusive", p.exclusive, "Exclusive check: absent when a better estimate already explains most of its depth inliers (true/false)")->capture_default_str()->group(g);
  cmd.add_option("--colour-angle", p.colour_angle_deg, "Colour check: a pixel agrees when its linear RGB is within this angle (degrees) of the model's albedo")->capture_default_str()->group(g);
  cmd.add_option("--min-colour-agreement", p.min_colour_agreement, "Colour check: fraction of compared pixels that must agree (0..1)")->capture_default_str()->check(CLI::Range(0.0, 1.0))->group(g);
  cmd.add_option("--min-colour-pixels", p.min_colour_pixels, "Colour check: fewer compared pixels than this and the check passes (not measured)")->capture_default_str()->group(g);
  cmd.add_option("--dark", p.dark, "Colour check: observed pixels whose largest linear channel (0..1) is under this are not compared")->capture_default_str()->group(g);
  cmd.add_option("--max-shared", p.max_shared, "Exclusive check: the largest fraction of its inliers an earlier estimate may have claimed (0..1)")->capture_default_str()->check(CLI::Range(0.0, 1.0))->group(g);
}

void add_flip_options(CLI::App& cmd, FlipParams& p) {
  const char* g = "Flip disambiguation (after the filter, before the verification)";
  cmd.add_option("--flips", p.enabled, "Re-choose each present estimate among itself, its half turns about the model's principal axes and (--flip-turns) its turns by the model's near-symmetries, by inliers x support x colour agreement x texture factor (true/false)")->capture_default_str()->group(g);
  cmd.add_option("--flip-min-gain", p.min_gain, "A flip replaces the estimate only if its score exceeds the estimate's by more than this fraction")->capture_default_str()->check(CLI::NonNegativeNumber)->group(g);
  cmd.add_option("--flip-texture", p.texture, "Also score each candidate by how well its albedo's pattern (ln-luminance minus its local mean) correlates with the image's, where the model has one (true/false)")->capture_default_str()->group(g);
  cmd.add_option("--flip-texture-window", p.evidence.texture_window, "Texture score: pixels of the neighbourhood whose mean (the shading) is removed before the correlation")->capture_default_str()->check(CLI::PositiveNumber)->group(g);
  cmd.add_option("--flip-texture-shift", p.evidence.texture_shift, "Texture score: the largest shift (pixels, in x and y) of the image against the rendered albedo tried, for poses a few pixels off")->capture_default_str()->check(CLI::NonNegativeNumber)->group(g);
  cmd.add_option("--flip-min-texture-std", p.min_texture_std, "Texture score: the albedo's pattern must vary by at least this standard deviation (ln-luminance) over the compared pixels, else not measured")->capture_default_str()->check(CLI::NonNegativeNumber)->group(g);
  cmd.add_option("--flip-turns", p.turns, "Also try the estimate turned by each of the model's near-symmetries: motions (found from the mesh) that map its surface to within --turn-max-excess of itself while moving it by over 2 cm on average, e.g. a mug's turns about its body axis (true/false)")->capture_default_str()->group(g);
  cmd.add_option("--turn-max-excess", p.symmetry.max_excess, "Near-symmetries: the largest mean surface distance (metres) of the moved model from itself, over the grid's own error")->capture_default_str()->check(CLI::NonNegativeNumber)->group(g);
  cmd.add_option("--turn-step", p.symmetry.step_deg, "Near-symmetries: angle step (degrees) of the rotations tried, and the least angle between two kept")->capture_default_str()->check(CLI::Range(1.0, 90.0))->group(g);
  cmd.add_option("--flip-texture-floor", p.texture_floor, "Texture score: each candidate's score is multiplied by this + max(0, correlation); not measured counts as 0")->capture_default_str()->check(CLI::NonNegativeNumber)->group(g);
}

void flip_params_from(const VerifyParams& verify, FlipParams& flips) {
  flips.evidence.epsilon = verify.epsilon;
  flips.evidence.colour_angle_deg = verify.colour_angle_deg;
  flips.evidence.dark = verify.dark;
  flips.min_colour_pixels = verify.min_colour_pixels;
}

void register_verify(CLI::App& app) {
  auto* cmd = app.add_subcommand("verify",
      "Re-decide the presence of a results JSON's estimates with the colour and exclusive-explanation checks "
      "(the ones sand estimate runs after the filter, after the same flip disambiguation) without running stage 2 "
      "again; prints per object the "
      "inliers, colour agreement and shared fraction, and with ground truth how the decisions split");
  auto a = std::make_shared<VerifyArgs>();
  cmd->add_option("--dataset", a->dataset, "BOP dataset folder the results were computed on")->required();
  cmd->add_option("--results", a->results, "Results JSON written by sand estimate --out-json")->required();
  cmd->add_option("--out-json", a->out_json, "The results JSON with presence re-decided and a \"verify\" block per object");
  cmd->add_option("--out-csv", a->out_csv, "BOP results CSV of the objects still present");
  cmd->add_option("--epsilon", a->params.epsilon, "Depth inlier distance (metres; use the filter's)")->capture_default_str();
  add_verify_options(*cmd, a->params);
  add_flip_options(*cmd, a->flips);
  cmd->add_flag("--quiet", a->quiet, "Only the summary lines");
  cmd->callback([a] {
    flip_params_from(a->params, a->flips);
    run_verify(*a);
  });
}

}  // namespace sand::app
