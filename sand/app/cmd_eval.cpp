// `sand eval`: scores results files (BOP CSV, or sand's JSON) against a BOP dataset: ADD / ADD-S,
// accuracy-threshold curves and their AUC, accuracy at 2 cm, recall at 0.1 d, presence precision
// and recall, refined-box IoU; a table on stdout, JSON, CSV and a PNG plot of the curves. The
// semantics are in sand/include/sand/eval/eval.hpp.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "common.hpp"
#include "eval_plot.hpp"
#include "sand/engine/error.hpp"
#include "sand/eval/eval.hpp"
#include "sand/io/bop.hpp"

namespace sand::app {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct EvalArgs {
  std::string dataset;
  std::vector<std::string> results, labels;
  std::string frames = "all";
  EvalOptions opt;
  std::string out_json, out_csv, plot;
  bool per_instance = false;
};

struct Run {
  std::string label;
  ResultsFile file;
  EvalResult eval;
};

std::string opt_num(const std::optional<double>& v, const char* f, double scale = 1.0) {
  if (!v) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, f, *v * scale);
  return buf;
}

std::string num(double v, const char* f) { return opt_num(v, f); }

// --- stdout -------------------------------------------------------------------------------------

void print_counts(const Run& r, const EvalArgs& a) {
  const EvalCounts& c = r.eval.counts;
  std::printf("== %s: %s (%s) ==\n", r.label.c_str(), r.file.file.string().c_str(), r.file.format.c_str());
  std::printf("frames: %zu evaluated in %zu scene(s) (%s), the results cover %zu\n", c.frames, c.scenes,
              a.frames == "all" ? "every frame of scene_gt.json" : "the frames the results cover", c.frames_covered);
  std::printf("rows: %zu present claims: %zu estimates, %zu duplicates (lower-scored, not scored), %zu of objects not in "
              "the frame (presence false positives), %zu of ignored instances; %zu absent entries (JSON)\n",
              c.rows, c.rows_matched, c.rows_duplicate, c.rows_no_instance, c.rows_ignored, c.absent_entries);
  const Summary& o = r.eval.overall;
  std::printf("ground-truth instances: %zu targets (%zu estimated, %zu missing = failures), %zu ignored (visib_fract < %g)%s%s\n",
              o.instances, o.estimated, o.instances - o.estimated, c.instances_ignored, a.opt.min_visib_fract,
              c.mean_time_s ? "; time per frame " : "", c.mean_time_s ? opt_num(c.mean_time_s, "%.3f s").c_str() : "");
}

void print_summary_row(const Summary& s, const char* id) {
  std::printf("%-7s %-20s %-7s %5zu %5zu %6s %6s %6s %9s %9s %4zu %4zu %4zu %6s %6s %6s %4zu\n", id, s.name.c_str(),
              s.metric.c_str(), s.instances, s.estimated, s.instances ? num(s.auc, "%.3f").c_str() : "-",
              s.instances ? num(s.accuracy_at, "%.3f").c_str() : "-", s.instances ? num(s.recall_diameter, "%.3f").c_str() : "-",
              opt_num(s.mean_error_m, "%.1f", 1000).c_str(), opt_num(s.median_error_m, "%.1f", 1000).c_str(), s.tp, s.fp, s.fn,
              opt_num(s.precision, "%.3f").c_str(), opt_num(s.recall, "%.3f").c_str(), opt_num(s.mean_iou, "%.3f").c_str(),
              s.iou_count);
}

void print_table(const Run& r, const EvalArgs& a) {
  print_counts(r, a);
  char acc[32], rec[32];
  std::snprintf(acc, sizeof acc, "<%gcm", a.opt.accuracy_threshold_m * 100);
  std::snprintf(rec, sizeof rec, "<%gd", a.opt.diameter_fraction);
  std::printf("%-7s %-20s %-7s %5s %5s %6s %6s %6s %9s %9s %4s %4s %4s %6s %6s %6s %4s\n", "obj_id", "name", "metric", "inst",
              "est", "AUC", acc, rec, "mean(mm)", "median", "TP", "FP", "FN", "prec", "recall", "IoU", "n");
  for (const Summary& s : r.eval.objects) print_summary_row(s, std::to_string(s.obj_id).c_str());
  print_summary_row(r.eval.overall, "all");
  if (!r.eval.visibility.empty()) {
    std::printf("by visible fraction (scene_gt_info visib_fract):\n");
    for (const VisibBin& b : r.eval.visibility) print_summary_row(b.summary, "");
  }
  if (!a.per_instance) return;
  std::printf("%-6s %-6s %-4s %-7s %10s %8s %6s  %s\n", "scene", "im_id", "gt", "obj_id", "error(mm)", "score", "IoU", "row");
  for (const InstanceEval& i : r.eval.instances)
    std::printf("%-6d %-6d %-4d %-7d %10s %8.3f %6s  %s\n", i.scene_id, i.im_id, i.gt_index, i.obj_id,
                i.error_m ? opt_num(i.error_m, "%.2f", 1000).c_str() : "missing", i.score, opt_num(i.iou, "%.3f").c_str(),
                i.where.c_str());
}

void print_comparison(const std::vector<Run>& runs) {
  std::printf("== side by side ==\n%-20s %6s %6s %6s %6s %6s %6s %5s\n", "label", "AUC", "<2cm", "<0.1d", "prec", "recall",
              "IoU", "inst");
  for (const Run& r : runs) {
    const Summary& o = r.eval.overall;
    std::printf("%-20s %6.3f %6.3f %6.3f %6s %6s %6s %5zu\n", r.label.c_str(), o.auc, o.accuracy_at, o.recall_diameter,
                opt_num(o.precision, "%.3f").c_str(), opt_num(o.recall, "%.3f").c_str(), opt_num(o.mean_iou, "%.3f").c_str(),
                o.instances);
  }
}

// --- files --------------------------------------------------------------------------------------

json opt_json(const std::optional<double>& v, double scale = 1.0) { return v ? json(*v * scale) : json(nullptr); }

json summary_json(const Summary& s) {
  const bool any = s.instances > 0;
  json j = {{"name", s.name}, {"metric", s.metric}, {"instances", s.instances}, {"estimated", s.estimated},
            {"missing", s.instances - s.estimated}, {"auc", any ? json(s.auc) : json(nullptr)},
            {"accuracy_at_threshold", any ? json(s.accuracy_at) : json(nullptr)},
            {"recall_at_diameter_fraction", any ? json(s.recall_diameter) : json(nullptr)},
            {"mean_error_mm", opt_json(s.mean_error_m, 1000)}, {"median_error_mm", opt_json(s.median_error_m, 1000)},
            {"presence_tp", s.tp}, {"presence_fp", s.fp}, {"presence_fn", s.fn}, {"precision", opt_json(s.precision)},
            {"recall", opt_json(s.recall)}, {"iou_count", s.iou_count}, {"mean_iou", opt_json(s.mean_iou)},
            {"curve", any ? json(s.curve) : json(nullptr)}};
  if (s.obj_id) j["obj_id"] = s.obj_id, j["diameter_mm"] = s.diameter_m * 1000;
  return j;
}

json counts_json(const EvalCounts& c) {
  return {{"scenes", c.scenes}, {"frames", c.frames}, {"frames_covered", c.frames_covered}, {"rows", c.rows},
          {"rows_matched", c.rows_matched}, {"rows_duplicate", c.rows_duplicate}, {"rows_no_instance", c.rows_no_instance},
          {"rows_ignored", c.rows_ignored}, {"absent_entries", c.absent_entries}, {"instances_ignored", c.instances_ignored},
          {"iou_no_box", c.iou_no_box}, {"mean_time_s", opt_json(c.mean_time_s)}};
}

json run_json(const Run& r) {
  json objects = json::array(), instances = json::array();
  for (const Summary& s : r.eval.objects) objects.push_back(summary_json(s));
  for (const InstanceEval& i : r.eval.instances)
    instances.push_back({{"scene_id", i.scene_id}, {"im_id", i.im_id}, {"gt_index", i.gt_index}, {"obj_id", i.obj_id},
                         {"error_mm", opt_json(i.error_m, 1000)}, {"score", i.error_m ? json(i.score) : json(nullptr)},
                         {"iou", opt_json(i.iou)}, {"row", i.error_m ? json(i.where) : json(nullptr)},
                         {"visib_fract", opt_json(i.visib_fract)}});
  json visibility = json::array();
  for (const VisibBin& b : r.eval.visibility) {
    json j = summary_json(b.summary);
    j["visib_lo"] = b.lo, j["visib_hi"] = b.hi;
    visibility.push_back(j);
  }
  return {{"label", r.label}, {"results", r.file.file.string()}, {"format", r.file.format}, {"counts", counts_json(r.eval.counts)},
          {"overall", summary_json(r.eval.overall)}, {"objects", objects}, {"instances", instances},
          {"visibility", visibility}};
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  if (!out) throw Error(path + ": cannot write file");
  out << text;
  if (!out) throw Error(path + ": write failed");
}

void write_json(const EvalArgs& a, const std::vector<Run>& runs) {
  json evals = json::array();
  for (const Run& r : runs) evals.push_back(run_json(r));
  std::vector<double> th_mm;
  for (const double t : runs.front().eval.thresholds_m) th_mm.push_back(t * 1000);
  const json doc = {{"dataset", a.dataset},
                    {"options", {{"frames", a.frames}, {"min_visib_fract", a.opt.min_visib_fract},
                                 {"max_threshold_mm", a.opt.max_threshold_m * 1000}, {"curve_step_mm", a.opt.curve_step_m * 1000},
                                 {"accuracy_threshold_mm", a.opt.accuracy_threshold_m * 1000},
                                 {"diameter_fraction", a.opt.diameter_fraction}}},
                    {"thresholds_mm", th_mm},
                    {"evaluations", evals}};
  write_text(a.out_json, doc.dump(1) + "\n");
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (const char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string csv_num(const std::optional<double>& v, double scale = 1.0) { return v ? opt_num(v, "%.6g", scale) : ""; }

std::string csv_row(const Run& r, const Summary& s, const std::string& id) {
  const auto any = [&](double v) { return s.instances ? csv_num(v) : std::string(); };
  std::string row = csv_field(r.label) + "," + csv_field(r.file.file.string()) + "," + id + "," + csv_field(s.name) + "," +
                    s.metric + "," + (s.obj_id ? csv_num(s.diameter_m, 1000) : "") + "," + std::to_string(s.instances) + "," +
                    std::to_string(s.estimated) + "," + std::to_string(s.instances - s.estimated) + "," + any(s.auc) + "," +
                    any(s.accuracy_at) + "," + any(s.recall_diameter) + "," + csv_num(s.mean_error_m, 1000) + "," +
                    csv_num(s.median_error_m, 1000) + "," + std::to_string(s.tp) + "," + std::to_string(s.fp) + "," +
                    std::to_string(s.fn) + "," + csv_num(s.precision) + "," + csv_num(s.recall) + "," +
                    std::to_string(s.iou_count) + "," + csv_num(s.mean_iou);
  return row + "\n";
}

void write_csv(const EvalArgs& a, const std::vector<Run>& runs) {
  std::string out =
      "label,results,obj_id,name,metric,diameter_mm,instances,estimated,missing,auc,accuracy_at_threshold,"
      "recall_at_diameter_fraction,mean_error_mm,median_error_mm,presence_tp,presence_fp,presence_fn,precision,recall,"
      "iou_count,mean_iou\n";
  for (const Run& r : runs) {
    for (const Summary& s : r.eval.objects) out += csv_row(r, s, std::to_string(s.obj_id));
    out += csv_row(r, r.eval.overall, "all");
  }
  write_text(a.out_csv, out);
}

void write_plot(const EvalArgs& a, const std::vector<Run>& runs) {
  std::vector<PlotCurve> curves;
  std::set<std::string> metrics;
  for (const Run& r : runs) {
    const Summary& o = r.eval.overall;
    char note[96];
    std::snprintf(note, sizeof note, "AUC %.3f, <%gcm %.2f, n=%zu", o.auc, a.opt.accuracy_threshold_m * 100, o.accuracy_at,
                  o.instances);
    curves.push_back(PlotCurve{r.label, note, o.curve});
    metrics.insert(o.metric);
  }
  const std::string metric = metrics.size() == 1 ? *metrics.begin() : "ADD(-S)";
  fs::path name = fs::absolute(a.dataset).lexically_normal();
  if (name.filename().empty()) name = name.parent_path();  // "dir/" names its folder
  const std::string title = "Accuracy-threshold curve, " + name.filename().string() +
                            " (" + std::to_string(runs.front().eval.counts.frames) + " frames)";
  write_image(a.plot, plot_accuracy_curves(runs.front().eval.thresholds_m, curves, title,
                                           "accuracy: fraction of objects with " + metric + " < threshold"));
}

void run_eval(EvalArgs& a) {
  if (a.results.empty()) throw Error("give at least one --results FILE");
  if (!a.labels.empty() && a.labels.size() != a.results.size())
    throw Error("give one --label per --results (" + std::to_string(a.results.size()) + " results, " +
                std::to_string(a.labels.size()) + " labels)");
  a.opt.frames = a.frames == "results" ? EvalOptions::Frames::results : EvalOptions::Frames::all;
  const BopDataset dataset(a.dataset);
  std::vector<Run> runs;
  for (size_t i = 0; i < a.results.size(); ++i) {
    Run r;
    std::vector<fs::path> parts;
    std::stringstream list(a.results[i]);
    for (std::string part; std::getline(list, part, ',');) parts.emplace_back(part);
    r.label = a.labels.empty() ? parts.at(0).stem().string() : a.labels[i];
    r.file = read_results_files(parts);
    r.eval = evaluate(dataset, r.file, a.opt);
    print_table(r, a);
    runs.push_back(std::move(r));
  }
  if (runs.size() > 1) print_comparison(runs);
  if (!a.out_json.empty()) write_json(a, runs);
  if (!a.out_csv.empty()) write_csv(a, runs);
  if (!a.plot.empty()) write_plot(a, runs);
}

}  // namespace

void register_eval(CLI::App& app) {
  auto* cmd = app.add_subcommand("eval",
      "Score pose results (BOP results CSV, or sand's results JSON) against a BOP dataset's ground truth.\n"
      "Targets: every ground-truth instance of scene_gt.json in the evaluated frames (--frames); an instance without an "
      "estimate counts as a failure at every threshold. Per (frame, object) the rows are taken by decreasing score: as "
      "many estimates as instances (BOP: the highest score first), each matched greedily to the unmatched instance with "
      "the smallest error; further rows are counted as duplicates.\n"
      "Error: ADD for asymmetric objects, ADD-S for symmetric ones (models_info: symmetric, symmetries_discrete or "
      "symmetries_continuous), mean distance in metres (printed in mm) over models_eval/ points where present, else the "
      "model's vertices.\n"
      "Per object and pooled over all instances: the accuracy-threshold curve (fraction of instances with error < "
      "threshold, 0 to 10 cm), its AUC (the exact area under that step curve / 10 cm = mean of max(0, 1 - error / 10 cm)), "
      "accuracy at 2 cm, recall at 0.1 x diameter; presence per (frame, object): TP/FP/FN, precision, recall (a row "
      "claims presence; present = an instance in scene_gt, all of them unless --min-visib); mean IoU of the refined "
      "boxes (sand's JSON) against bbox_visib (scene_gt_info.json), else n/a.\n"
      "Prints a table per results file, side by side when several; writes JSON, CSV and a PNG of the curves.");
  auto a = std::make_shared<EvalArgs>();
  cmd->add_option("--dataset", a->dataset, "BOP dataset folder (models/models_info.json, models_eval/, test/<scene>/scene_gt.json)")
      ->required();
  cmd->add_option("--results", a->results, "Results file, .csv (BOP: scene_id,im_id,obj_id,score,R,t,time; t in mm) or "
                                            ".json (sand estimate --out-json); A.json,B.json evaluates several files as one set of results "
                                            "(e.g. one per frame); repeat --results to compare several")
      ->required();
  cmd->add_option("--label", a->labels, "Name of each results file in tables and the plot (one per --results; default the "
                                        "file name without extension)");
  cmd->add_option("--frames", a->frames, "all: every frame in the dataset's scene_gt.json files; results: only the frames the "
                                         "results cover (CSV: with a row; JSON: listed)")
      ->check(CLI::IsMember({"all", "results"}))
      ->capture_default_str();
  cmd->add_option("--min-visib", a->opt.min_visib_fract, "Ignore ground-truth instances with visib_fract below this "
                                                         "(needs scene_gt_info.json); 0 = evaluate all")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--max-threshold", a->opt.max_threshold_m, "Curve and AUC range (metres)")->capture_default_str();
  cmd->add_option("--step", a->opt.curve_step_m, "Curve sampling step (metres)")->capture_default_str();
  cmd->add_option("--accuracy-threshold", a->opt.accuracy_threshold_m, "Accuracy reported at this threshold (metres)")
      ->capture_default_str();
  cmd->add_option("--diameter-fraction", a->opt.diameter_fraction, "Recall at error < this x object diameter")->capture_default_str();
  cmd->add_option("--out-json", a->out_json, "JSON: options, thresholds (mm), per results file the counts, per-object and "
                                             "overall summaries with curves, and every instance's error (mm)");
  cmd->add_option("--out-csv", a->out_csv, "CSV: one row per results file and object, plus an \"all\" row each");
  cmd->add_option("--plot", a->plot, "PNG (800x600) of the overall accuracy-threshold curves, one per results file");
  cmd->add_flag("--instances", a->per_instance, "Also print every ground-truth instance with its error");
  cmd->callback([a] { run_eval(*a); });
}

}  // namespace sand::app
