// The paper's baselines by Open3D (sand/baseline/baseline.hpp): observed points per box, model
// points sampled once per model, point-to-plane ICP coarse to fine, FPFH + RANSAC.
#include "sand/baseline/baseline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <open3d/geometry/KDTreeSearchParam.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>
#include <open3d/pipelines/registration/CorrespondenceChecker.h>
#include <open3d/pipelines/registration/Feature.h>
#include <open3d/pipelines/registration/Registration.h>
#include <open3d/pipelines/registration/RobustKernel.h>
#include <open3d/pipelines/registration/TransformationEstimation.h>
#include <open3d/utility/Logging.h>
#include <open3d/utility/Random.h>
#include <omp.h>

#include "sand/engine/error.hpp"
#include "sand/eval/pose_error.hpp"
#include "sand/stage2/filter.hpp"

namespace sand {

namespace o3g = open3d::geometry;
namespace reg = open3d::pipelines::registration;

const char* to_string(BaselineMethod m) {
  switch (m) {
    case BaselineMethod::topbox_icp: return "topbox-icp";
    case BaselineMethod::heatmap_icp: return "heatmap-icp";
    case BaselineMethod::heatmap_fpfh: return "heatmap-fpfh";
  }
  return "?";
}

void validate(const BaselineParams& p) {
  if (p.boxes == 0) throw Error("baseline: boxes must be at least 1");
  if (p.orientations == 0) throw Error("baseline: orientations must be at least 1");
  if (!(p.voxel_m > 0) || !std::isfinite(p.voxel_m)) throw Error("baseline: voxel_m must be a positive length (metres)");
  if (!(p.depth_window_diameters > 0) || !std::isfinite(p.depth_window_diameters))
    throw Error("baseline: depth_window_diameters must be positive");
  if (p.icp_distances_m.empty()) throw Error("baseline: icp_distances_m needs at least one distance");
  for (double d : p.icp_distances_m)
    if (!(d > 0) || !std::isfinite(d)) throw Error("baseline: every ICP distance must be a positive length (metres)");
  if (p.icp_iterations < 1) throw Error("baseline: icp_iterations must be at least 1");
  if (p.ransac_iterations < 1) throw Error("baseline: ransac_iterations must be at least 1");
  if (p.model_points < 10) throw Error("baseline: model_points must be at least 10");
}

namespace {

// Open3D's RANSAC draws from one shared generator in all its OpenMP threads, in whatever order
// they reach it: with two threads the same seed gave different fits from run to run (under
// load). One thread while it runs makes a fit a function of the seed.
struct OneThread {
  int was = omp_get_max_threads();
  OneThread() { omp_set_num_threads(1); }
  ~OneThread() { omp_set_num_threads(was); }
  OneThread(const OneThread&) = delete;
  OneThread& operator=(const OneThread&) = delete;
};

Eigen::Matrix4d to_eigen(const glm::mat4& T) {
  Eigen::Matrix4d E;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) E(r, c) = T[c][r];
  return E;
}

glm::mat4 to_glm(const Eigen::Matrix4d& E) {
  glm::mat4 T(1.0f);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) T[c][r] = static_cast<float>(E(r, c));
  return T;
}

// A box's observed points (camera frame, metres): valid depth pixels whose centre lies in the box
// and whose depth is within `window` of the box's median depth; the median is returned too.
std::vector<Eigen::Vector3d> box_points(const Frame& f, const Box& b, double window, double& median) {
  const DepthImage& D = f.depth;
  // Pixel (x, y) is inside when xmin <= x < xmax (sand/core/box.hpp); its centre is at (x, y).
  const int x0 = std::max(0, static_cast<int>(std::ceil(b.xmin))), y0 = std::max(0, static_cast<int>(std::ceil(b.ymin)));
  const int x1 = std::min(D.width, static_cast<int>(std::ceil(b.xmax))), y1 = std::min(D.height, static_cast<int>(std::ceil(b.ymax)));
  std::vector<float> depths;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x)
      if (const float d = D.at(x, y); d > 0 && std::isfinite(d)) depths.push_back(d);
  median = 0;
  if (depths.empty()) return {};
  std::nth_element(depths.begin(), depths.begin() + static_cast<long>(depths.size() / 2), depths.end());
  median = depths[depths.size() / 2];
  const auto& c = f.K.cam;
  std::vector<Eigen::Vector3d> pts;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const float d = D.at(x, y);
      if (!(d > 0) || !std::isfinite(d) || std::abs(d - median) > window) continue;
      pts.emplace_back((x - c.cx) / c.fx * d, (y - c.cy) / c.fy * d, d);
    }
  return pts;
}

}  // namespace

struct Baseline::ModelCloud {
  std::shared_ptr<o3g::PointCloud> cloud;  // downsampled, with outward normals
  std::shared_ptr<reg::Feature> fpfh;      // heatmap-fpfh only
  Eigen::Vector3d centre;                  // of the bounding box (model frame)
  double radius = 0, diameter = 0;         // of the bounding sphere about centre; the largest vertex distance
};

Baseline::Baseline(BaselineParams params) : params_(std::move(params)) {
  validate(params_);
  rotations_ = params_.orientations == 1 ? std::vector<glm::vec4>{glm::vec4(0, 0, 0, 1)} : so3_grid(params_.orientations);
  open3d::utility::SetVerbosityLevel(open3d::utility::VerbosityLevel::Error);
}

Baseline::~Baseline() = default;

const Baseline::ModelCloud& Baseline::model_cloud(const Mesh& model) {
  const std::string key = model.name + "/" + std::to_string(model.vertex_count()) + "/" + std::to_string(model.triangle_count());
  auto& slot = clouds_[key];
  if (slot) return *slot;
  if (model.triangle_count() == 0) throw Error("model '" + model.name + "' has no triangles");
  o3g::TriangleMesh mesh;
  for (const glm::vec3& p : model.positions) mesh.vertices_.emplace_back(p.x, p.y, p.z);
  for (size_t t = 0; t < model.triangle_count(); ++t)
    mesh.triangles_.emplace_back(static_cast<int>(model.indices[3 * t]), static_cast<int>(model.indices[3 * t + 1]),
                                 static_cast<int>(model.indices[3 * t + 2]));
  mesh.ComputeTriangleNormals();
  open3d::utility::random::Seed(static_cast<int>(params_.seed & 0x7fffffff));
  auto sampled = mesh.SamplePointsUniformly(params_.model_points, true);
  auto m = std::make_unique<ModelCloud>();
  m->cloud = sampled->VoxelDownSample(params_.voxel_m);
  m->cloud->NormalizeNormals();
  Eigen::Vector3d lo = mesh.GetMinBound(), hi = mesh.GetMaxBound();
  m->centre = 0.5 * (lo + hi);
  for (const auto& v : mesh.vertices_) m->radius = std::max(m->radius, (v - m->centre).norm());
  m->diameter = 2.0 * m->radius;
  if (params_.method == BaselineMethod::heatmap_fpfh)
    m->fpfh = reg::ComputeFPFHFeature(*m->cloud, o3g::KDTreeSearchParamHybrid(5.0 * params_.voxel_m, 100));
  slot = std::move(m);
  return *slot;
}

BaselineFit Baseline::fit(const Frame& frame, const std::vector<Box>& boxes, const Mesh& model) {
  return fit_from(frame, boxes, model, nullptr, nullptr);
}

std::vector<BaselineFit> Baseline::fit_each(const Frame& frame, const std::vector<Box>& boxes, const Mesh& model) {
  std::vector<BaselineFit> each;
  fit_from(frame, boxes, model, nullptr, &each);
  return each;
}

BaselineFit Baseline::refine(const Frame& frame, const Box& box, const Mesh& model, const glm::mat4& T0) {
  return fit_from(frame, {box}, model, &T0, nullptr);
}

BaselineFit Baseline::fit_from(const Frame& frame, const std::vector<Box>& boxes, const Mesh& model, const glm::mat4* T0,
                               std::vector<BaselineFit>* each) {
  const ModelCloud& mc = model_cloud(model);
  BaselineFit best;
  if (boxes.empty()) {
    best.reason = "no boxes";
    return best;
  }
  // The boxes tried: the most confident (topbox-icp) or the K most confident, best first.
  std::vector<uint32_t> order(boxes.size());
  for (uint32_t j = 0; j < order.size(); ++j) order[j] = j;
  std::stable_sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) { return boxes[a].c > boxes[b].c; });
  order.resize(T0 || params_.method == BaselineMethod::topbox_icp ? 1 : std::min<size_t>(order.size(), params_.boxes));
  const double v = params_.voxel_m;
  uint32_t skipped = 0;
  for (const uint32_t j : order) {
    double median = 0;
    o3g::PointCloud scene;
    scene.points_ = box_points(frame, boxes[j], params_.depth_window_diameters * mc.diameter, median);
    auto target = scene.VoxelDownSample(v);
    if (target->points_.size() < params_.min_points) {
      ++skipped;
      continue;
    }
    target->EstimateNormals(o3g::KDTreeSearchParamHybrid(3.0 * v, 30));
    target->OrientNormalsTowardsCameraLocation(Eigen::Vector3d::Zero());
    // ICP of the model's points that face the camera at the current pose (the back of the model
    // has no observed counterpart and drags point-to-plane ICP off), chosen again at each distance.
    const auto facing_points = [&](const Eigen::Matrix4d& T) {
      const Eigen::Matrix3d R = T.block<3, 3>(0, 0);
      const Eigen::Vector3d t = T.block<3, 1>(0, 3);
      o3g::PointCloud facing;
      for (size_t i = 0; i < mc.cloud->points_.size(); ++i)
        if ((R * mc.cloud->normals_[i]).dot(R * mc.cloud->points_[i] + t) < 0) {
          facing.points_.push_back(mc.cloud->points_[i]);
          facing.normals_.push_back(mc.cloud->normals_[i]);
        }
      return facing;
    };
    const auto icp = [&](Eigen::Matrix4d T) {
      for (double d : params_.icp_distances_m) {
        const o3g::PointCloud facing = facing_points(T);
        if (facing.points_.empty()) break;
        // Tukey's loss at half the distance: plain least squares point-to-plane ICP diverged here
        // from 2 cm off the true pose (tests/test_baseline.cpp), the robust loss does not.
        const reg::TransformationEstimationPointToPlane point_to_plane(std::make_shared<reg::TukeyLoss>(0.5 * d));
        const reg::RegistrationResult r = reg::RegistrationICP(
            facing, *target, d, T, point_to_plane, reg::ICPConvergenceCriteria(1e-6, 1e-6, params_.icp_iterations));
        // A step that leaves no model point within the distance has diverged (a near-degenerate
        // system: a flat patch, a wrong orientation): the stage is undone and ICP stops there.
        if (r.correspondence_set_.empty()) break;
        T = r.transformation_;
      }
      return reg::EvaluateRegistration(facing_points(T), *target, params_.icp_distances_m.back(), T);
    };
    BaselineFit here;  // this box's best fit
    const auto consider = [&](const reg::RegistrationResult& r) {
      ++best.starts;
      ++here.starts;
      // Over all the model's points (not only those facing the camera at this pose): poses are
      // ranked by how much of the model's surface meets observed points.
      const double fitness = static_cast<double>(r.correspondence_set_.size()) / static_cast<double>(mc.cloud->points_.size());
      if (!here.found || fitness > here.fitness) {
        here.found = true;
        here.T_cam_obj = to_glm(r.transformation_);
        here.fitness = fitness;
        here.rmse = r.inlier_rmse_;
        here.box_index = j;
      }
    };
    // This box's fit joins the list (fit_each) and competes for the best.
    const auto done_box = [&] {
      if (each) each->push_back(here);
      if (here.found && (!best.found || here.fitness > best.fitness)) {
        const uint32_t starts = best.starts;
        best = here;
        best.starts = starts;
      }
    };
    if (T0) {
      consider(icp(to_eigen(*T0)));
      done_box();
      continue;
    }
    if (params_.method == BaselineMethod::heatmap_fpfh) {
      auto feat = reg::ComputeFPFHFeature(*target, o3g::KDTreeSearchParamHybrid(5.0 * v, 100));
      const reg::CorrespondenceCheckerBasedOnEdgeLength edge(0.9);
      const reg::CorrespondenceCheckerBasedOnDistance dist(1.5 * v);
      open3d::utility::random::Seed(static_cast<int>((params_.seed + j) & 0x7fffffff));
      const OneThread one_thread;
      const reg::RegistrationResult g = reg::RegistrationRANSACBasedOnFeatureMatching(
          *mc.cloud, *target, *mc.fpfh, *feat, false, 1.5 * v, reg::TransformationEstimationPointToPoint(false), 3,
          {edge, dist}, reg::RANSACConvergenceCriteria(params_.ransac_iterations, 0.999));
      consider(icp(g.transformation_));
      done_box();
      continue;
    }
    // ICP from the box centre back-projected at the median depth plus the model's radius (the
    // visible surface is in front of the centre), each start rotation about the model's centre.
    const auto& c = frame.K.cam;
    const double cx = 0.5 * (boxes[j].xmin + boxes[j].xmax - 1.0), cy = 0.5 * (boxes[j].ymin + boxes[j].ymax - 1.0);
    const double z = median + mc.radius;
    const Eigen::Vector3d at((cx - c.cx) / c.fx * z, (cy - c.cy) / c.fy * z, z);
    for (const glm::vec4& q : rotations_) {
      const Eigen::Matrix3d R = Eigen::Quaterniond(q.w, q.x, q.y, q.z).normalized().toRotationMatrix();
      Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
      T.block<3, 3>(0, 0) = R;
      T.block<3, 1>(0, 3) = at - R * mc.centre;
      consider(icp(T));
    }
    done_box();
  }
  if (!best.found)
    best.reason = "fewer than " + std::to_string(params_.min_points) + " observed points in each of its " +
                  std::to_string(skipped) + " box(es) tried";
  return best;
}

FrameResult Baseline::run(const Frame& frame, const BoxMap& boxes, ModelLibrary& models, const std::vector<int>& objects) {
  const auto t0 = std::chrono::steady_clock::now();
  FrameResult out;
  out.scene_id = frame.scene;
  out.im_id = frame.im_id;
  std::vector<int> ids = objects;
  if (ids.empty())
    for (const auto& [id, list] : boxes) ids.push_back(id);
  for (int id : ids) {
    if (!models.has(id)) throw Error("object " + std::to_string(id) + " has no model");
    ObjectResult r;
    r.name = models.name(id);
    r.estimate.obj_id = id;
    const auto it = boxes.find(id);
    const BaselineFit f = fit(frame, it == boxes.end() ? std::vector<Box>{} : it->second, models.mesh(id));
    r.estimate.present = f.found;
    r.estimate.reason = f.reason;
    if (f.found) {
      r.estimate.T_cam_obj = f.T_cam_obj;
      r.estimate.best_weight = f.fitness;
      r.estimate.mean_weight = f.rmse;
      r.estimate.iterations = f.starts;
      r.estimate.box_index = f.box_index;
      r.estimate.box = it->second[f.box_index];
      if (!frame.gt.empty()) {
        const ModelInfo* info = models.info(id);
        score_against_gt(r, frame.gt, info && info->symmetric, [&]() -> const std::vector<glm::vec3>& { return models.eval_points(id); });
      }
    }
    out.objects.push_back(std::move(r));
  }
  out.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace sand
