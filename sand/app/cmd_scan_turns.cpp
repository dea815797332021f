// sand scan-turns: the filter's weight of a ground-truth pose turned about an axis of its model,
// with ADD and ADD-S of each turn, so that a frame that cannot decide a pose shows it.
#include <cstdio>
#include <map>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "common.hpp"
#include "sand/engine/error.hpp"
#include "sand/eval/pose_error.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/model_points.hpp"
#include "sand/io/results.hpp"
#include "sand/stage2/observed_colour.hpp"
#include "sand/stage2/pose_scan.hpp"
#include "sand/symmetry/near_symmetry.hpp"

namespace sand::app {

namespace {

struct ScanArgs {
  std::string dataset;
  int scene = 0, frame = 1, object = 0;
  std::string axis = "auto";
  double step_deg = 5;
  FilterParams params;
  DeviceFlags device;
};

void run_scan(const ScanArgs& a) {
  const BopDataset ds(a.dataset);
  const Frame frame = ds.load_frame(a.scene, a.frame);
  size_t gi = frame.gt.size();
  for (size_t i = 0; i < frame.gt.size(); ++i)
    if (frame.gt[i].obj_id == a.object) gi = i;
  if (gi == frame.gt.size())
    throw Error("object " + std::to_string(a.object) + " has no ground truth in frame " + std::to_string(a.frame));
  const BoxMap boxes = gt_boxes(ds, frame);
  const auto it = boxes.find(a.object);
  if (it == boxes.end() || it->second.empty()) throw Error("object " + std::to_string(a.object) + " has no ground-truth box");
  const Mesh mesh = load_mesh(ds.model_path(a.object));
  TurnAxis axis;
  if (a.axis == "auto") {
    const std::vector<NearSymmetry> sym = near_symmetries(mesh);
    if (sym.empty()) throw Error("the model has no near-symmetry to take an axis from: give --axis x, y or z");
    axis = motion_axis(sym.front().M);
  } else {
    const int k = a.axis == "x" ? 0 : a.axis == "y" ? 1 : 2;
    axis.axis = glm::vec3(0.0f);
    axis.axis[k] = 1.0f;
    axis.point = bounding_sphere(mesh).centre;
    axis.point[k] = 0.0f;
  }
  std::vector<double> angles;
  for (double d = -180; d < 180 - 1e-9; d += a.step_deg) angles.push_back(d);
  const Context ctx(context_options(a.device));
  ParticleFilter filter(ctx, std::span(&mesh, 1), a.params);
  const std::vector<glm::vec4> colour =
      a.params.weight == WeightKind::sand ? observed_colour(frame.rgb, frame.depth) : std::vector<glm::vec4>{};
  const Observation obs{&frame.depth, frame.K, &colour};
  const ObjectQuery q{a.object, 0, {it->second.front()}};
  const glm::mat4 T_gt = frame.gt[gi].T_cam_obj;
  const std::vector<TurnScore> sc = scan_turns(filter, obs, q, T_gt, axis, angles);
  const std::vector<glm::vec3> pts = model_points(ds, a.object);
  std::printf("object %d, frame %d: the ground-truth pose turned about the model axis (%.3f %.3f %.3f) through "
              "(%.1f %.1f %.1f) mm; weight %s\n",
              a.object, a.frame, axis.axis.x, axis.axis.y, axis.axis.z, 1e3 * axis.point.x, 1e3 * axis.point.y,
              1e3 * axis.point.z, to_string(a.params.weight));
  std::printf("%8s %8s %8s %10s %6s %6s %6s %6s %6s %6s\n", "turn deg", "W", "W-W(0)", "ADD mm", "ADD-S", "n_in",
              "n_occ", "n_viol", "n_col", "agree");
  double w0 = 0;
  for (const auto& s : sc)
    if (s.angle_deg == 0) w0 = s.score.weight.x;
  for (const auto& s : sc) {
    const glm::mat4 T = turned(T_gt, axis, s.angle_deg);
    std::printf("%8.1f %8.4f %+8.4f %10.1f %6.1f %6u %6u %6u %6u %6u\n", s.angle_deg, s.score.weight.x,
                s.score.weight.x - w0, 1e3 * add_error(pts, T, T_gt), 1e3 * adds_error(pts, T, T_gt), s.score.n_in,
                s.score.n_occ, s.score.n_viol, s.score.n_col, s.score.n_agree);
  }
}

}  // namespace

void register_scan_turns(CLI::App& app) {
  auto* cmd = app.add_subcommand("scan-turns",
      "Score a ground-truth pose turned about an axis of its model with the filter's weight (the object's ground-truth "
      "box), printing per turn the weight, its counts and ADD / ADD-S: which turns the frame cannot tell from the "
      "true pose (e.g. a mug whose handle is hidden)");
  auto a = std::make_shared<ScanArgs>();
  cmd->add_option("--dataset", a->dataset, "BOP dataset folder")->required();
  cmd->add_option("--scene", a->scene, "Scene id")->capture_default_str();
  cmd->add_option("--frame", a->frame, "Image id")->capture_default_str();
  cmd->add_option("--object", a->object, "Object id (must have ground truth in the frame)")->required();
  cmd->add_option("--axis", a->axis, "auto (the axis of the model's first near-symmetry, e.g. a mug's body axis), or x, y, z (a model-frame axis through the bounding sphere's centre)")->capture_default_str()->check(CLI::IsMember({"auto", "x", "y", "z"}));
  cmd->add_option("--step", a->step_deg, "Angle step (degrees) over [-180, 180)")->capture_default_str()->check(CLI::Range(0.5, 90.0));
  static const std::map<std::string, WeightKind> weights{{"paper", WeightKind::paper}, {"sand", WeightKind::sand}};
  a->params.weight = WeightKind::sand;
  cmd->add_option("--weight", a->params.weight, "paper or sand (default sand), as sand estimate --weight")->transform(CLI::CheckedTransformer(weights, CLI::ignore_case));
  cmd->add_option("--tile", a->params.tile_size, "Tile side T (samples)")->capture_default_str();
  add_device_flags(*cmd, a->device);
  cmd->callback([a] { run_scan(*a); });
}

}  // namespace sand::app
