// The paper's baselines by Open3D (sand/baseline/baseline.hpp): observed points per box, model
// points sampled once per model, point-to-plane ICP coarse to fine, FPFH + RANSAC.
#include "sand/baseline/baseline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <Eigen/Geometry>
#include <open3d/geometry/KDTreeFlann.h>
#include <open3d/geometry/KDTreeSearchParam.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>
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
#include "sand/synth/random.hpp"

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

// Open3D's loops in the calling thread only: its OpenMP reductions (ICP's normal equations) add
// per-thread partial sums in whatever order the threads finish, so with several threads the same
// input gave fits differing in the last bits; in one thread a fit is a function of its input.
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

namespace {

// FPFH correspondences and RANSAC over them: Open3D 0.16's RegistrationRANSACBasedOnFeatureMatching
// (no mutual filter, 3 correspondences per draw, the edge-length checker at 0.9 and the distance
// checker, point-to-point estimation, a draw's fitness over the source's points, the best by
// fitness then RMS, the confidence stop from the correspondences' inlier ratio) with a generator of our own. Open3D's draws come from
// one process-wide generator under a mutex, in whatever order its threads reach it, so neither
// its threads nor two registrations at once give fits that are a function of the seed; with one
// generator per registration, boxes are registered in parallel and each fit is the same whatever
// the threads. Differences from Open3D: the 3 correspondences of a draw are distinct (Open3D's may
// repeat one, a degenerate draw the edge checker lets through), and the edge check comes before
// the estimate, which it does not need.
reg::RegistrationResult ransac_fpfh(const o3g::PointCloud& source, const reg::Feature& source_fpfh,
                                    const o3g::PointCloud& target, const reg::Feature& target_fpfh, double distance,
                                    int max_iterations, double confidence, uint64_t seed) {
  reg::RegistrationResult best;
  const int n = static_cast<int>(source.points_.size());
  if (n < 3 || target.points_.size() < 3) return best;
  // Each source point's nearest target point in feature space.
  std::vector<int> corr(static_cast<size_t>(n));
  {
    const o3g::KDTreeFlann features(target_fpfh);
    std::vector<int> idx(1);
    std::vector<double> d2(1);
    for (int i = 0; i < n; ++i) {
      features.SearchKNN(Eigen::VectorXd(source_fpfh.data_.col(i)), 1, idx, d2);
      corr[static_cast<size_t>(i)] = idx[0];
    }
  }
  const o3g::KDTreeFlann tree(target);
  std::vector<int> idx(1);
  std::vector<double> d2(1);
  synth::Rng rng(seed);
  long stop = max_iterations;  // the confidence stop: draws needed to see an all-inlier triple
  for (long it = 0; it < stop; ++it) {
    int s[3];
    s[0] = rng.uniform_int(0, n - 1);
    do s[1] = rng.uniform_int(0, n - 1); while (s[1] == s[0]);
    do s[2] = rng.uniform_int(0, n - 1); while (s[2] == s[0] || s[2] == s[1]);
    Eigen::Matrix3d S, D;
    for (int k = 0; k < 3; ++k) {
      S.col(k) = source.points_[static_cast<size_t>(s[k])];
      D.col(k) = target.points_[static_cast<size_t>(corr[static_cast<size_t>(s[k])])];
    }
    bool ok = true;
    for (int a = 0; a < 3 && ok; ++a)
      for (int b = a + 1; b < 3 && ok; ++b) {
        const double ds = (S.col(a) - S.col(b)).norm(), dt = (D.col(a) - D.col(b)).norm();
        ok = !(ds < 0.9 * dt || dt < 0.9 * ds);
      }
    if (!ok) continue;
    const Eigen::Matrix4d T = Eigen::umeyama(S, D, false);
    const Eigen::Matrix3d R = T.block<3, 3>(0, 0);
    const Eigen::Vector3d t = T.block<3, 1>(0, 3);
    for (int k = 0; k < 3 && ok; ++k) ok = (R * S.col(k) + t - D.col(k)).norm() <= distance;
    if (!ok) continue;
    size_t inliers = 0;
    double err = 0;
    for (const Eigen::Vector3d& p : source.points_)
      if (tree.SearchHybrid(Eigen::Vector3d(R * p + t), distance, 1, idx, d2) > 0) {
        ++inliers;
        err += d2[0];
      }
    const double fitness = static_cast<double>(inliers) / n;
    const double rmse = inliers > 0 ? std::sqrt(err / static_cast<double>(inliers)) : 0.0;
    if (fitness > best.fitness_ || (fitness == best.fitness_ && fitness > 0 && rmse < best.inlier_rmse_)) {
      best.transformation_ = T;
      best.fitness_ = fitness;
      best.inlier_rmse_ = rmse;
      // The stop, as Open3D's: from the fraction of the feature correspondences (not of the
      // source's points) that this pose makes inliers, the chance of a draw of three of them.
      size_t agree = 0;
      for (int i = 0; i < n; ++i)
        agree += (R * source.points_[static_cast<size_t>(i)] + t - target.points_[static_cast<size_t>(corr[static_cast<size_t>(i)])])
                     .norm() < distance;
      const double p3 = std::pow(static_cast<double>(agree) / n, 3);
      const double need = p3 >= 1.0 ? 1.0 : p3 > 0.0 ? std::log(1.0 - confidence) / std::log(1.0 - p3) : static_cast<double>(stop);
      if (need < static_cast<double>(stop)) stop = std::max(it + 1, static_cast<long>(std::ceil(need)));
    }
  }
  return best;
}

}  // namespace

BaselineFit Baseline::fit_box(const Frame& frame, const Box& box, uint32_t j, const ModelCloud& mc,
                              const glm::mat4* T0) const {
  const OneThread one_thread;  // Open3D's own loops (normals, FPFH, ICP) in this thread: the same sums every run
  const double v = params_.voxel_m;
  BaselineFit here;  // this box's best fit
  here.box_index = j;
  double median = 0;
  o3g::PointCloud scene;
  scene.points_ = box_points(frame, box, params_.depth_window_diameters * mc.diameter, median);
  auto target = scene.VoxelDownSample(v);
  if (target->points_.size() < params_.min_points) {
    here.reason = "fewer than " + std::to_string(params_.min_points) + " observed points";
    return here;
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
      const reg::RegistrationResult r = reg::RegistrationICP(facing, *target, d, T, point_to_plane,
                                                             reg::ICPConvergenceCriteria(1e-6, 1e-6, params_.icp_iterations));
      // A step that leaves no model point within the distance has diverged (a near-degenerate
      // system: a flat patch, a wrong orientation): the stage is undone and ICP stops there.
      if (r.correspondence_set_.empty()) break;
      T = r.transformation_;
    }
    return reg::EvaluateRegistration(facing_points(T), *target, params_.icp_distances_m.back(), T);
  };
  const auto consider = [&](const reg::RegistrationResult& r) {
    ++here.starts;
    // Over all the model's points (not only those facing the camera at this pose): poses are
    // ranked by how much of the model's surface meets observed points.
    const double fitness = static_cast<double>(r.correspondence_set_.size()) / static_cast<double>(mc.cloud->points_.size());
    if (!here.found || fitness > here.fitness) {
      here.found = true;
      here.T_cam_obj = to_glm(r.transformation_);
      here.fitness = fitness;
      here.rmse = r.inlier_rmse_;
    }
  };
  if (T0) {
    consider(icp(to_eigen(*T0)));
  } else if (params_.method == BaselineMethod::heatmap_fpfh) {
    const auto feat = reg::ComputeFPFHFeature(*target, o3g::KDTreeSearchParamHybrid(5.0 * v, 100));
    const reg::RegistrationResult g = ransac_fpfh(*mc.cloud, *mc.fpfh, *target, *feat, 1.5 * v, params_.ransac_iterations,
                                                  0.999, synth::derive_seed(params_.seed, j));
    consider(icp(g.transformation_));
  } else {
    // ICP from the box centre back-projected at the median depth plus the model's radius (the
    // visible surface is in front of the centre), each start rotation about the model's centre.
    const auto& c = frame.K.cam;
    const double cx = 0.5 * (box.xmin + box.xmax - 1.0), cy = 0.5 * (box.ymin + box.ymax - 1.0);
    const double z = median + mc.radius;
    const Eigen::Vector3d at((cx - c.cx) / c.fx * z, (cy - c.cy) / c.fy * z, z);
    for (const glm::vec4& q : rotations_) {
      const Eigen::Matrix3d R = Eigen::Quaterniond(q.w, q.x, q.y, q.z).normalized().toRotationMatrix();
      Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
      T.block<3, 3>(0, 0) = R;
      T.block<3, 1>(0, 3) = at - R * mc.centre;
      consider(icp(T));
    }
  }
  return here;
}

BaselineFit Baseline::fit_from(const Frame& frame, const std::vector<Box>& boxes, const Mesh& model, const glm::mat4* T0,
                               std::vector<BaselineFit>* each) {
  const ModelCloud& mc = model_cloud(model);  // before the threads: the cache is not shared-writable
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
  // Each box's fit on its own (its own generator, Open3D in one thread inside), the boxes spread
  // over the cores; the results are then taken in the order above, so the choice does not
  // depend on the threads.
  std::vector<BaselineFit> fits(order.size());
  std::vector<std::string> errors(order.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (size_t i = 0; i < order.size(); ++i) {
    try {
      fits[i] = fit_box(frame, boxes[order[i]], order[i], mc, T0);
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  }
  for (const std::string& e : errors)
    if (!e.empty()) throw Error(e);
  uint32_t skipped = 0;
  for (const BaselineFit& here : fits) {
    if (!here.found && here.starts == 0) {
      ++skipped;
      continue;
    }
    // This box's fit joins the list (fit_each) and competes for the best.
    if (each) each->push_back(here);
    best.starts += here.starts;
    if (here.found && (!best.found || here.fitness > best.fitness)) {
      const uint32_t starts = best.starts;
      best = here;
      best.starts = starts;
    }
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
