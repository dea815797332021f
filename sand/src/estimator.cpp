#include "sand/estimator.hpp"

#include <algorithm>
#include <chrono>
#include <optional>

#include "sand/baseline/baseline.hpp"
#include "sand/engine/error.hpp"
#include "sand/eval/pose_error.hpp"
#include "sand/stage2/observed_colour.hpp"

namespace sand {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

ObjectEstimate absent(int obj_id, std::string reason) {
  ObjectEstimate e;
  e.obj_id = obj_id;
  e.reason = std::move(reason);
  return e;
}

// The looked-for objects, each either a query (with its mesh) or absent already.
struct Plan {
  std::vector<int> ids;
  std::vector<ObjectQuery> queries;
  std::vector<int> mesh_ids;               // per query: its object id
  std::map<int, ObjectEstimate> skipped;  // absent before the filter, with the reason
  std::map<int, size_t> query_of;
};

Plan make_plan(const Frame& frame, const BoxMap& boxes, ModelLibrary& models, const std::vector<int>& objects) {
  Plan p;
  p.ids = objects;
  if (p.ids.empty())
    for (const auto& [id, list] : boxes) p.ids.push_back(id);
  for (int id : p.ids) {
    if (!models.has(id)) throw Error("object " + std::to_string(id) + " has no model in " + models.folder().string());
    const auto it = boxes.find(id);
    const std::vector<Box> clipped =
        clip_boxes(it == boxes.end() ? std::vector<Box>{} : it->second, frame.K.width, frame.K.height);
    if (clipped.empty()) {
      const bool had = it != boxes.end() && !it->second.empty();
      p.skipped[id] = absent(id, had ? "every box lies outside the image" : "no box for this object");
      continue;
    }
    p.query_of[id] = p.queries.size();
    p.queries.push_back(ObjectQuery{id, static_cast<uint32_t>(p.mesh_ids.size()), clipped});
    p.mesh_ids.push_back(id);
  }
  return p;
}

// Each query's first box in the filter's flattened box list.
std::vector<uint32_t> first_boxes(const Plan& p) {
  std::vector<uint32_t> first(p.queries.size(), 0);
  for (size_t o = 1; o < p.queries.size(); ++o) first[o] = first[o - 1] + static_cast<uint32_t>(p.queries[o - 1].boxes.size());
  return first;
}

// The estimate and the ground-truth pose (with every box of the object, as many as there are
// particle slots) scored in one pass of the filter that made the estimates.
std::vector<GtScore> score_gt(ParticleFilter& filter, const Observation& obs, const Frame& frame, const Plan& p,
                              const std::vector<ObjectEstimate>& est) {
  filter.load(obs, p.queries);
  std::vector<gpu::Particle> parts = filter.particles();
  const auto& objects = filter.objects();
  const std::vector<uint32_t> first_box = first_boxes(p);
  std::vector<GtScore> rows(p.queries.size());
  for (size_t o = 0; o < p.queries.size(); ++o) {
    rows[o].obj_id = p.queries[o].obj_id;
    int gt_of = -1;
    for (size_t g = 0; g < frame.gt.size(); ++g)
      if (frame.gt[g].obj_id == p.queries[o].obj_id) gt_of = static_cast<int>(g);
    if (gt_of < 0 || objects[o].range.y < 3 || est[o].iterations == 0) continue;
    const uint32_t first = objects[o].range.x, count = objects[o].range.y;
    const uint32_t own = first_box[o] + est[o].box_index, ob = static_cast<uint32_t>(o);
    const glm::mat4& gt = frame.gt[static_cast<size_t>(gt_of)].T_cam_obj;
    parts[first] = make_particle(est[o].T_cam_obj, own, ob);
    parts[first + 1] = make_particle(gt, own, ob);
    rows[o].boxes = std::min<uint32_t>(count - 2, static_cast<uint32_t>(p.queries[o].boxes.size()));
    rows[o].scored = true;
    for (uint32_t j = 0; j < rows[o].boxes; ++j) parts[first + 2 + j] = make_particle(gt, first_box[o] + j, ob);
  }
  filter.set_particles(parts);
  filter.score();
  const std::vector<gpu::TileScore> sc = filter.scores();
  for (size_t o = 0; o < p.queries.size(); ++o) {
    GtScore& r = rows[o];
    if (!r.scored) continue;
    const uint32_t first = objects[o].range.x;
    uint32_t best = 0;
    for (uint32_t j = 1; j < r.boxes; ++j)
      if (sc[first + 2 + j].weight.x > sc[first + 2 + best].weight.x) best = j;
    const gpu::TileScore& e = sc[first];
    const gpu::TileScore& g = sc[first + 2 + best];
    r.w_est = e.weight.x;
    r.w_gt = sc[first + 1].weight.x;
    r.w_gt_best = g.weight.x;
    r.best_box = best;
    r.best_c = p.queries[o].boxes[best].c;
    const uint32_t ec[4] = {e.n_b, e.n_r, e.n_in_box, e.n_in}, gc[4] = {g.n_b, g.n_r, g.n_in_box, g.n_in};
    std::copy(ec, ec + 4, r.est_counts);
    std::copy(gc, gc + 4, r.gt_counts);
  }
  return rows;
}

// ADD (ADD-S for symmetric objects) against the nearest ground-truth instance of the object.
void evaluate(ObjectResult& r, const Frame& frame, ModelLibrary& models) {
  if (frame.gt.empty() || r.estimate.iterations == 0) return;
  const ModelInfo* info = models.info(r.estimate.obj_id);
  score_against_gt(r, frame.gt, info && info->symmetric,
                   [&]() -> const std::vector<glm::vec3>& { return models.eval_points(r.estimate.obj_id); });
}

// config.polish: ICP from each present estimate on its box; the polished pose and the estimate
// scored side by side in one pass; the polished pose kept where its weight is not lower.
size_t polish(ParticleFilter& filter, Baseline& icp, const Observation& obs, const Frame& frame, const Plan& p,
              ModelLibrary& models, std::vector<ObjectEstimate>& est) {
  std::vector<std::optional<glm::mat4>> cand(p.queries.size());
  bool any = false;
  for (size_t o = 0; o < p.queries.size(); ++o) {
    if (!est[o].present || est[o].iterations == 0) continue;
    const BaselineFit f = icp.refine(frame, est[o].box, models.mesh(p.mesh_ids[o]), est[o].T_cam_obj);
    if (f.found) cand[o] = f.T_cam_obj, any = true;
  }
  if (!any) return 0;
  filter.load(obs, p.queries);
  std::vector<gpu::Particle> parts = filter.particles();
  const auto& objects = filter.objects();
  const std::vector<uint32_t> first_box = first_boxes(p);
  for (size_t o = 0; o < p.queries.size(); ++o) {
    if (!cand[o] || objects[o].range.y < 2) continue;
    const uint32_t own = first_box[o] + est[o].box_index, ob = static_cast<uint32_t>(o);
    parts[objects[o].range.x] = make_particle(est[o].T_cam_obj, own, ob);
    parts[objects[o].range.x + 1] = make_particle(*cand[o], own, ob);
  }
  filter.set_particles(parts);
  filter.score();
  const std::vector<gpu::TileScore> sc = filter.scores();
  size_t n = 0;
  for (size_t o = 0; o < p.queries.size(); ++o) {
    if (!cand[o] || objects[o].range.y < 2) continue;
    if (sc[objects[o].range.x + 1].weight.x >= sc[objects[o].range.x].weight.x) {
      est[o].T_cam_obj = *cand[o];
      ++n;
    }
  }
  return n;
}

}  // namespace

Estimator::Estimator(EstimateConfig config, const ContextOptions& device) : config_(std::move(config)) {
  validate(config_);
  ctx_ = std::make_unique<Context>(device);
  if (config_.polish.icp) {
    BaselineParams bp;
    bp.icp_distances_m = {0.02, 0.01};
    bp.icp_iterations = static_cast<int>(config_.polish.iterations);
    bp.seed = config_.filter.seed;
    polish_ = std::make_unique<Baseline>(bp);
  }
  if (config_.seeds.fpfh) {
    BaselineParams bp;
    bp.method = BaselineMethod::heatmap_fpfh;
    bp.boxes = config_.filter.proposal_boxes;
    bp.seed = config_.filter.seed;
    seeder_ = std::make_unique<Baseline>(bp);
  }
}

Estimator::~Estimator() = default;

FrameEstimate Estimator::estimate(const Frame& frame, const BoxMap& boxes, ModelLibrary& models,
                                  const EstimateOptions& options) {
  BoxNoise noise = config_.box_noise;
  noise.seed = config_.filter.seed;
  const BoxMap noisy = perturb_boxes(boxes, noise, frame.K.width, frame.K.height);
  Plan plan = make_plan(frame, noisy, models, options.objects);
  FrameEstimate out;
  out.result.scene_id = frame.scene;
  out.result.im_id = frame.im_id;
  out.queries = plan.queries.size();
  std::vector<ObjectEstimate> est;
  if (!plan.queries.empty()) {
    out.device = ctx_->chosen().name;
    auto t0 = Clock::now();
    std::vector<FilterModel> filter_models;
    for (int id : plan.mesh_ids) {
      const auto key = std::make_pair(models.path(id), config_.filter.lod_triangles);
      auto it = filter_models_.find(key);
      if (it == filter_models_.end())
        it = filter_models_.emplace(key, make_filter_model(models.mesh(id), config_.filter.lod_triangles)).first;
      filter_models.push_back(it->second);
    }
    ParticleFilter filter(*ctx_, std::span<const FilterModel>(filter_models), config_.filter);
    out.setup_s = seconds_since(t0);
    const std::vector<glm::vec4> colour = config_.filter.weight == WeightKind::sand
                                              ? observed_colour(frame.rgb, frame.depth)
                                              : std::vector<glm::vec4>{};
    const Observation obs{&frame.depth, frame.K, &colour};
    t0 = Clock::now();  // stage 2 includes the seeds' registration
    if (seeder_ && config_.filter.proposals > 0)
      for (size_t o = 0; o < plan.queries.size(); ++o)
        for (const BaselineFit& f : seeder_->fit_each(frame, plan.queries[o].boxes, models.mesh(plan.mesh_ids[o]))) {
          plan.queries[o].seeds.push_back(SeedPose{f.box_index, f.T_cam_obj});
          ++out.seeds;
        }
    out.seeds_s = seeder_ ? seconds_since(t0) : 0.0;
    est = filter.estimate(obs, plan.queries, options.progress);
    out.support = filter.support();
    if (polish_) {
      const auto tp = Clock::now();
      out.polished = polish(filter, *polish_, obs, frame, plan, models, est);
      out.polish_s = seconds_since(tp);
    }
    out.stage2_s = seconds_since(t0);
    if (options.score_gt) out.gt_scores = score_gt(filter, obs, frame, plan, est);
    if (ctx_->validation_enabled() && ctx_->validation_errors() > 0)
      throw Error(std::to_string(ctx_->validation_errors()) + " Vulkan validation error(s)");
    for (const ObjectQuery& q : plan.queries)
      out.input_box[q.obj_id] =
          *std::max_element(q.boxes.begin(), q.boxes.end(), [](const Box& x, const Box& y) { return x.c < y.c; });
  }
  out.result.time_s = out.stage2_s;
  for (int id : plan.ids) {
    ObjectResult r;
    const auto q = plan.query_of.find(id);
    r.estimate = q != plan.query_of.end() ? est.at(q->second) : plan.skipped.at(id);
    r.name = models.name(id);
    evaluate(r, frame, models);
    out.result.objects.push_back(r);
  }
  return out;
}

}  // namespace sand
