#include "sand/eval/eval.hpp"

#include <algorithm>
#include <cstdio>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <numeric>
#include <set>
#include <sstream>
#include <tuple>

#include "sand/engine/error.hpp"
#include "sand/eval/pose_error.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/model_points.hpp"
#include "sand/io/results.hpp"

namespace sand {
namespace fs = std::filesystem;

namespace {

// --- BOP results CSV ---------------------------------------------------------------------------

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string item;
  std::istringstream in(s);
  while (std::getline(in, item, sep)) out.push_back(item);
  if (!s.empty() && s.back() == sep) out.emplace_back();
  return out;
}

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  return s.substr(a, s.find_last_not_of(" \t\r") - a + 1);
}

struct CsvLine {
  const fs::path& file;
  size_t number;
  std::string where() const { return file.string() + ": line " + std::to_string(number); }
  [[noreturn]] void fail(const std::string& what) const {
    throw Error(where() + ": " + what);
  }
  int integer(const std::string& field, const char* name) const {
    const std::string t = trim(field);
    char* end = nullptr;
    const long v = std::strtol(t.c_str(), &end, 10);
    if (t.empty() || *end != '\0' || v < 0 || v > std::numeric_limits<int>::max())
      fail(std::string(name) + " \"" + t + "\" is not a non-negative integer");
    return static_cast<int>(v);
  }
  std::vector<double> reals(const std::string& field, size_t n, const char* name) const {
    std::istringstream in(field);
    std::vector<double> v;
    for (std::string tok; in >> tok;) {
      char* end = nullptr;
      const double x = std::strtod(tok.c_str(), &end);
      if (*end != '\0' || !std::isfinite(x)) fail(std::string(name) + ": \"" + tok + "\" is not a finite number");
      v.push_back(x);
    }
    if (v.size() != n)
      fail(std::string(name) + " must be " + std::to_string(n) + " space-separated numbers, got " + std::to_string(v.size()));
    return v;
  }
};

const char* kCsvHeader = "scene_id,im_id,obj_id,score,R,t,time";

ResultRow parse_csv_row(const CsvLine& line, const std::vector<std::string>& f, double& time_s) {
  ResultRow r;
  r.where = line.where();
  r.scene_id = line.integer(f[0], "scene_id");
  r.im_id = line.integer(f[1], "im_id");
  r.obj_id = line.integer(f[2], "obj_id");
  r.score = line.reals(f[3], 1, "score")[0];
  const auto R = line.reals(f[4], 9, "R");
  const auto t = line.reals(f[5], 3, "t");
  time_s = line.reals(f[6], 1, "time")[0];
  r.T_cam_obj = bop_pose(R, t, line.where() + ": R", line.where() + ": t:");
  return r;
}

// The first mention of a frame gives its time and its place in the file.
void cover(ResultsFile& out, int scene, int im, double time_s, const std::string& where) {
  out.frames.try_emplace({scene, im}, CoveredFrame{time_s, where});
}

// --- matching ----------------------------------------------------------------------------------

using FrameKey = std::pair<int, int>;
using GroupKey = std::tuple<int, int, int>;  // scene, im, obj

// What the evaluation needs of one scene of the dataset.
struct SceneData {
  std::map<int, std::vector<GtPose>> gt;
  std::optional<std::map<int, std::vector<GtInfo>>> info;
};

const GtInfo* gt_info_of(const SceneData& s, int im, size_t index) {
  if (!s.info) return nullptr;
  const auto it = s.info->find(im);
  if (it == s.info->end() || index >= it->second.size()) return nullptr;
  return &it->second[index];
}

struct Evaluator {
  const BopDataset& dataset;
  const ResultsFile& results;
  const EvalOptions& opt;
  std::map<int, SceneData> scenes;
  std::map<int, std::vector<glm::vec3>> points;
  EvalResult out;
  std::map<int, Summary> per_object;

  [[noreturn]] void fail(const std::string& where, const std::string& what) const {
    throw Error(where + ": " + what);
  }
  const SceneData& scene(int id);
  void check_frames();
  std::vector<FrameKey> evaluated_frames();
  double error(int obj_id, const glm::mat4& T_est, const glm::mat4& T_gt);
  Summary& object(int obj_id);
  void match_group(const GroupKey& key, std::vector<size_t>& targets, std::vector<const ResultRow*>& rows, bool ignored);
  void run();
};

const SceneData& Evaluator::scene(int id) {
  auto it = scenes.find(id);
  if (it != scenes.end()) return it->second;
  SceneData s;
  s.gt = dataset.scene_gt(id);
  s.info = dataset.scene_gt_info(id);
  const fs::path info_file = dataset.scene_dir(id) / "scene_gt_info.json";
  for (const auto& [im, gt] : s.gt) {
    if (!s.info) break;
    const auto frame = s.info->find(im);
    const size_t n = frame == s.info->end() ? 0 : frame->second.size();
    if (n != gt.size())
      throw Error(info_file.string() + ": frame " + std::to_string(im) + " has " + std::to_string(n) + " entries, scene_gt.json " +
                  std::to_string(gt.size()));
  }
  if (opt.min_visib_fract > 0 && !s.info)
    throw Error(info_file.string() + ": no such file, and a minimum visible fraction needs it");
  return scenes.emplace(id, std::move(s)).first->second;
}

// Every frame and object the file names must exist in the dataset.
void Evaluator::check_frames() {
  const std::vector<int> known = dataset.scenes();
  for (const auto& [key, f] : results.frames) {
    if (!std::binary_search(known.begin(), known.end(), key.first))
      fail(f.where, "scene " + std::to_string(key.first) + " is not in the dataset (" +
                        dataset.scene_dir(key.first).string() + " not found)");
    if (!scene(key.first).gt.count(key.second))
      fail(f.where, "frame " + std::to_string(key.second) + " of scene " + std::to_string(key.first) +
                        " is not in " + (dataset.scene_dir(key.first) / "scene_gt.json").string());
  }
  for (const ResultRow& r : results.rows)
    if (!dataset.models().count(r.obj_id))
      fail(r.where, "object " + std::to_string(r.obj_id) + " is not in " +
                        (dataset.root() / "models" / "models_info.json").string());
}

std::vector<FrameKey> Evaluator::evaluated_frames() {
  std::vector<FrameKey> frames;
  if (opt.frames == EvalOptions::Frames::results) {
    for (const auto& [key, f] : results.frames) frames.push_back(key);
    return frames;
  }
  const std::vector<int> ids = dataset.scenes();
  if (ids.empty()) throw Error((dataset.root() / "test").string() + ": no scene folders");
  for (int s : ids)
    for (const auto& [im, gt] : scene(s).gt) frames.emplace_back(s, im);
  return frames;
}

double Evaluator::error(int obj_id, const glm::mat4& T_est, const glm::mat4& T_gt) {
  auto it = points.find(obj_id);
  if (it == points.end()) it = points.emplace(obj_id, model_points(dataset, obj_id)).first;
  return dataset.model_info(obj_id).symmetric ? adds_error(it->second, T_est, T_gt) : add_error(it->second, T_est, T_gt);
}

Summary& Evaluator::object(int obj_id) {
  auto it = per_object.find(obj_id);
  if (it != per_object.end()) return it->second;
  const ModelInfo& m = dataset.model_info(obj_id);
  Summary s;
  s.obj_id = obj_id;
  s.name = m.name;
  s.metric = m.symmetric ? "ADD-S" : "ADD";
  s.diameter_m = m.diameter;
  return per_object.emplace(obj_id, s).first->second;
}

// One (frame, object): rows by decreasing score; the first targets.size() are estimates, each
// taking the unmatched instance with the smallest error.
void Evaluator::match_group(const GroupKey& key, std::vector<size_t>& targets, std::vector<const ResultRow*>& rows,
                            bool ignored) {
  const auto [scene_id, im_id, obj_id] = key;
  Summary& s = object(obj_id);
  if (targets.empty()) {
    if (rows.empty()) return;
    (ignored ? out.counts.rows_ignored : out.counts.rows_no_instance) += rows.size();
    if (!ignored) ++s.fp;
    return;
  }
  ++(rows.empty() ? s.fn : s.tp);
  std::stable_sort(rows.begin(), rows.end(), [](const ResultRow* a, const ResultRow* b) { return a->score > b->score; });
  const size_t n = std::min(rows.size(), targets.size());
  out.counts.rows_matched += n;
  out.counts.rows_duplicate += rows.size() - n;
  const SceneData& sd = scene(scene_id);
  const std::vector<GtPose>& gt = sd.gt.at(im_id);
  std::vector<bool> taken(targets.size(), false);
  for (size_t k = 0; k < n; ++k) {
    const ResultRow& r = *rows[k];
    size_t best = 0;
    double best_e = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < targets.size(); ++j) {
      if (taken[j]) continue;
      const double e = error(obj_id, r.T_cam_obj, gt[static_cast<size_t>(out.instances[targets[j]].gt_index)].T_cam_obj);
      if (e < best_e || best_e == std::numeric_limits<double>::infinity()) best = j, best_e = e;
    }
    taken[best] = true;
    InstanceEval& inst = out.instances[targets[best]];
    inst.error_m = best_e;
    inst.score = r.score;
    inst.where = r.where;
    const GtInfo* info = gt_info_of(sd, im_id, static_cast<size_t>(inst.gt_index));
    if (r.refined_box && info && info->bbox_visib_valid()) {
      const glm::dvec4& b = info->bbox_visib;
      inst.iou = box_iou(*r.refined_box, Box{b[0], b[1], b[0] + b[2], b[1] + b[3], 1.0});
    } else {
      ++out.counts.iou_no_box;
    }
  }
}

void summarise(Summary& s, std::span<const InstanceEval* const> inst, const EvalOptions& opt,
               std::span<const double> thresholds, const std::map<int, Summary>& objects) {
  std::vector<std::optional<double>> errors;
  std::vector<double> estimated, ious;
  size_t within_d = 0;
  for (const InstanceEval* i : inst) {
    errors.push_back(i->error_m);
    if (i->error_m) {
      estimated.push_back(*i->error_m);
      if (*i->error_m < opt.diameter_fraction * objects.at(i->obj_id).diameter_m) ++within_d;
    }
    if (i->iou) ious.push_back(*i->iou);
  }
  s.instances = inst.size();
  s.estimated = estimated.size();
  s.curve = accuracy_curve(errors, thresholds);
  s.auc = curve_auc(errors, opt.max_threshold_m);
  const double th[] = {opt.accuracy_threshold_m};
  s.accuracy_at = accuracy_curve(errors, th)[0];
  s.recall_diameter = inst.empty() ? 0.0 : double(within_d) / double(inst.size());
  if (!estimated.empty()) {
    s.mean_error_m = std::accumulate(estimated.begin(), estimated.end(), 0.0) / double(estimated.size());
    std::sort(estimated.begin(), estimated.end());
    const size_t m = estimated.size() / 2;
    s.median_error_m = estimated.size() % 2 ? estimated[m] : 0.5 * (estimated[m - 1] + estimated[m]);
  }
  if (s.tp + s.fp > 0) s.precision = double(s.tp) / double(s.tp + s.fp);
  if (s.tp + s.fn > 0) s.recall = double(s.tp) / double(s.tp + s.fn);
  s.iou_count = ious.size();
  if (!ious.empty()) s.mean_iou = std::accumulate(ious.begin(), ious.end(), 0.0) / double(ious.size());
}

void Evaluator::run() {
  check_frames();
  const std::vector<FrameKey> frames = evaluated_frames();
  out.thresholds_m = curve_thresholds(opt.max_threshold_m, opt.curve_step_m);
  out.counts.frames = frames.size();
  out.counts.frames_covered = results.frames.size();
  out.counts.rows = results.rows.size();
  out.counts.absent_entries = results.absent_entries;

  std::map<GroupKey, std::vector<size_t>> targets;
  std::set<GroupKey> ignored;
  std::set<int> scene_ids;
  for (const auto& [s, im] : frames) {
    scene_ids.insert(s);
    const SceneData& sd = scene(s);
    const std::vector<GtPose>& gt = sd.gt.at(im);
    for (size_t i = 0; i < gt.size(); ++i) {
      const GroupKey key{s, im, gt[i].obj_id};
      dataset.model_info(gt[i].obj_id);  // a gt object missing from models_info is a broken dataset
      const GtInfo* info = gt_info_of(sd, im, i);
      if (opt.min_visib_fract > 0 && (!info || info->visib_fract < opt.min_visib_fract)) {
        ++out.counts.instances_ignored;
        ignored.insert(key);
        continue;
      }
      targets[key].push_back(out.instances.size());
      out.instances.push_back(InstanceEval{s, im, static_cast<int>(i), gt[i].obj_id, std::nullopt, 0, std::nullopt, "",
                                           info ? std::optional<double>(info->visib_fract) : std::nullopt});
    }
  }
  out.counts.scenes = scene_ids.size();
  std::map<GroupKey, std::vector<const ResultRow*>> rows;
  const std::set<FrameKey> frame_set(frames.begin(), frames.end());
  for (const ResultRow& r : results.rows) {
    if (frame_set.count({r.scene_id, r.im_id})) rows[{r.scene_id, r.im_id, r.obj_id}].push_back(&r);
    else ++out.counts.rows_ignored;  // cannot happen with either frame choice; counted, not dropped
  }
  std::set<GroupKey> groups;
  for (const auto& [k, v] : targets) groups.insert(k);
  for (const auto& [k, v] : rows) groups.insert(k);
  for (const GroupKey& k : groups) match_group(k, targets[k], rows[k], ignored.count(k) > 0);

  std::map<int, std::vector<const InstanceEval*>> by_object;
  std::vector<const InstanceEval*> all;
  for (const InstanceEval& i : out.instances) {
    object(i.obj_id);
    by_object[i.obj_id].push_back(&i);
    all.push_back(&i);
  }
  std::set<std::string> metrics;
  for (auto& [id, s] : per_object) {
    summarise(s, by_object[id], opt, out.thresholds_m, per_object);
    out.overall.tp += s.tp, out.overall.fp += s.fp, out.overall.fn += s.fn;
    if (s.instances) metrics.insert(s.metric);
    out.objects.push_back(s);
  }
  out.overall.metric = metrics.size() == 1 ? *metrics.begin() : "ADD(-S)";
  out.overall.name = "all";
  summarise(out.overall, all, opt, out.thresholds_m, per_object);
  const bool visib_known = !all.empty() && std::all_of(all.begin(), all.end(), [](const InstanceEval* i) { return i->visib_fract.has_value(); });
  if (visib_known) {
    const std::vector<double> edges = visib_bin_edges();
    for (size_t b = 0; b + 1 < edges.size(); ++b) {
      VisibBin bin{edges[b], edges[b + 1], {}};
      const bool last = b + 2 == edges.size();
      std::vector<const InstanceEval*> in;
      for (const InstanceEval* i : all)
        if (*i->visib_fract >= bin.lo && (*i->visib_fract < bin.hi || (last && *i->visib_fract <= bin.hi))) in.push_back(i);
      char name[32];
      std::snprintf(name, sizeof name, "visib %.2f-%.2f", bin.lo, bin.hi);
      bin.summary.name = name;
      bin.summary.metric = out.overall.metric;
      summarise(bin.summary, in, opt, out.thresholds_m, per_object);
      out.visibility.push_back(std::move(bin));
    }
  }

  double time_sum = 0;
  size_t timed = 0;
  for (const auto& [key, f] : results.frames)
    if (f.time_s >= 0) time_sum += f.time_s, ++timed;
  if (timed) out.counts.mean_time_s = time_sum / double(timed);
}

}  // namespace

std::vector<double> visib_bin_edges() { return {0.0, 0.25, 0.5, 0.75, 0.9, 1.0}; }

ResultsFile read_bop_results_csv(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw Error(file.string() + ": cannot open file");
  ResultsFile out;
  out.file = file;
  out.format = "BOP CSV";
  std::string text;
  bool header = false;
  for (size_t n = 1; std::getline(in, text); ++n) {
    const CsvLine line{file, n};
    if (trim(text).empty()) continue;
    if (!header) {
      std::string h;
      for (const std::string& f : split(text, ',')) {
        if (!h.empty()) h += ',';
        h += trim(f);
      }
      if (h != kCsvHeader) line.fail("expected the BOP header \"" + std::string(kCsvHeader) + "\", got \"" + trim(text) + "\"");
      header = true;
      continue;
    }
    const std::vector<std::string> f = split(text, ',');
    if (f.size() != 7) line.fail("expected 7 comma-separated fields (" + std::string(kCsvHeader) + "), got " + std::to_string(f.size()));
    double time_s = -1;
    ResultRow r = parse_csv_row(line, f, time_s);
    cover(out, r.scene_id, r.im_id, time_s, r.where);
    out.rows.push_back(std::move(r));
  }
  if (!header) throw Error(file.string() + ": empty file (no BOP header \"" + std::string(kCsvHeader) + "\")");
  return out;
}

ResultsFile read_results_file(const fs::path& file) {
  std::string ext = file.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  if (ext == ".csv") return read_bop_results_csv(file);
  if (ext != ".json") throw Error(file.string() + ": results must be a BOP CSV (.csv) or sand's results JSON (.json)");
  ResultsFile out;
  out.file = file;
  out.format = "sand JSON";
  const std::vector<FrameResult> frames = read_results_json(file);
  for (size_t i = 0; i < frames.size(); ++i) {
    const FrameResult& f = frames[i];
    const std::string where = file.string() + ": frame " + std::to_string(i);
    cover(out, f.scene_id, f.im_id, f.time_s, where);
    for (size_t j = 0; j < f.objects.size(); ++j) {
      const ObjectEstimate& e = f.objects[j].estimate;
      if (!e.present) {
        ++out.absent_entries;
        continue;
      }
      out.rows.push_back(ResultRow{f.scene_id, f.im_id, e.obj_id, e.best_weight, e.T_cam_obj, e.refined_box,
                                   where + " object " + std::to_string(j)});
    }
  }
  return out;
}

ResultsFile read_results_files(std::span<const fs::path> files) {
  if (files.empty()) throw Error("no results file given");
  ResultsFile out = read_results_file(files[0]);
  for (size_t i = 1; i < files.size(); ++i) {
    ResultsFile more = read_results_file(files[i]);
    out.file = out.file.string() + "," + more.file.string();
    if (more.format != out.format) out.format = "BOP CSV + sand JSON";
    out.rows.insert(out.rows.end(), more.rows.begin(), more.rows.end());
    for (const auto& [key, f] : more.frames) out.frames.try_emplace(key, f);
    out.absent_entries += more.absent_entries;
  }
  return out;
}

EvalResult evaluate(const BopDataset& dataset, const ResultsFile& results, const EvalOptions& options) {
  if (!(options.max_threshold_m > 0) || !(options.curve_step_m > 0))
    throw Error("evaluation: the curve's range and step must be > 0");
  Evaluator ev{dataset, results, options, {}, {}, {}, {}};
  ev.run();
  return std::move(ev.out);
}

std::vector<double> curve_thresholds(double max_m, double step_m) {
  std::vector<double> t;
  const auto n = static_cast<size_t>(std::llround(max_m / step_m));
  for (size_t k = 0; k <= n; ++k) t.push_back(std::min(max_m, double(k) * step_m));
  if (t.back() < max_m) t.push_back(max_m);
  return t;
}

std::vector<double> accuracy_curve(std::span<const std::optional<double>> errors, std::span<const double> thresholds) {
  std::vector<double> curve;
  for (const double th : thresholds) {
    size_t ok = 0;
    for (const auto& e : errors) ok += e && *e < th;
    curve.push_back(errors.empty() ? 0.0 : double(ok) / double(errors.size()));
  }
  return curve;
}

double curve_auc(std::span<const std::optional<double>> errors, double max_m) {
  if (errors.empty()) return 0.0;
  double sum = 0;
  for (const auto& e : errors)
    if (e) sum += std::max(0.0, 1.0 - *e / max_m);
  return sum / double(errors.size());
}

double box_iou(const Box& a, const Box& b) {
  const double inter = box_intersection(a, b);
  const double uni = (a.xmax - a.xmin) * (a.ymax - a.ymin) + (b.xmax - b.xmin) * (b.ymax - b.ymin) - inter;
  return uni > 0 ? inter / uni : 0.0;
}

}  // namespace sand
