// The GPU particle filter: buffers, the shared descriptor set, the four compute pipelines, the
// per-iteration command buffer, and the host loop (convergence, estimate, presence).
#include "filter_impl.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "sand/engine/error.hpp"
#include "sand/symmetry/near_symmetry.hpp"

namespace sand {

static_assert(sizeof(gpu::Particle) == 48 && offsetof(gpu::Particle, meta) == 32);
static_assert(sizeof(gpu::BoxData) == 32);
static_assert(sizeof(gpu::ObjectData) == 48 && offsetof(gpu::ObjectData, noise) == 32);
static_assert(sizeof(gpu::TileScore) == 48 && offsetof(gpu::TileScore, weight) == 32);
static_assert(sizeof(gpu::ObjectReduction) == 32);
static_assert(sizeof(gpu::FilterPush) == 112 && offsetof(gpu::FilterPush, extra) == 80 &&
              offsetof(gpu::FilterPush, sand) == 96);

namespace {
constexpr uint32_t k_instances_group = 64, k_score_group = 256, k_reduce_group = 128, k_resample_group = 64;
// On a CPU device (lavapipe) a workgroup's invocations run as batches of one SIMD width each, switched
// at every barrier, so score_tiles' reduction costs less with fewer of them: 32 per tile there
// (sand bench: 3-6 % less per iteration than 256, 64 level with 32; docs/benchmarks.md). The
// counts are sums of integers, so the scores are the same with any group size.
constexpr uint32_t k_score_group_cpu = 32;
constexpr uint32_t k_bindings = 19;
enum Stamp : uint32_t { t_begin, t_resampled, t_instances, t_rendered, t_scored, t_reduced, t_count };

vk::DescriptorType binding_type(uint32_t b) {
  return b == SAND_FB_ATLAS || b == SAND_FB_ID_ATLAS ? vk::DescriptorType::eCombinedImageSampler
                                                     : vk::DescriptorType::eStorageBuffer;
}
}  // namespace

uint32_t ParticleFilter::Impl::score_group() const { return ctx->is_cpu_device() ? k_score_group_cpu : k_score_group; }

// A compute pipeline of `name` on the filter's layout, with k_group = `group` (constant 0) and,
// where `keep` is not 0, score_tiles' k_keep_tiles (constant 1).
vk::raii::Pipeline ParticleFilter::Impl::make_pipeline(const char* name, uint32_t group, uint32_t keep) const {
  const auto module = make_shader_module(*ctx, name);
  const uint32_t values[] = {group, keep};
  const vk::SpecializationMapEntry entries[] = {{0, 0, 4}, {1, 4, 4}};
  const vk::SpecializationInfo spec{keep ? 2u : 1u, entries, keep ? 8u : 4u, values};
  const vk::PipelineShaderStageCreateInfo stage{{}, vk::ShaderStageFlagBits::eCompute, *module, "main", &spec};
  vk::raii::Pipeline p(ctx->device(), nullptr, vk::ComputePipelineCreateInfo{{}, stage, *layout});
  ctx->set_name(*p, name);
  return p;
}

void ParticleFilter::Impl::create_pipelines() {
  const auto& dev = ctx->device();
  std::vector<vk::DescriptorSetLayoutBinding> bindings;
  for (uint32_t b = 0; b < k_bindings; ++b)
    bindings.push_back({b, binding_type(b), 1, vk::ShaderStageFlagBits::eCompute});
  set_layout = vk::raii::DescriptorSetLayout(dev, vk::DescriptorSetLayoutCreateInfo{{}, bindings});
  const vk::PushConstantRange range{vk::ShaderStageFlagBits::eCompute, 0, sizeof(gpu::FilterPush)};
  const vk::DescriptorSetLayout sl = *set_layout;
  layout = vk::raii::PipelineLayout(dev, vk::PipelineLayoutCreateInfo{{}, sl, range});
  auto make = [&](const char* name, uint32_t group) { return make_pipeline(name, group, 0); };
  make_instances = make("make_instances.comp", k_instances_group);
  score_tiles = make("score_tiles.comp", score_group());
  reduce_weights = make("reduce_weights.comp", k_reduce_group);
  resample_perturb = make("resample_perturb.comp", k_resample_group);
  vk::SamplerCreateInfo si{};
  si.magFilter = si.minFilter = vk::Filter::eNearest;
  si.addressModeU = si.addressModeV = si.addressModeW = vk::SamplerAddressMode::eClampToEdge;
  sampler = vk::raii::Sampler(dev, si);
  const vk::DescriptorPoolSize sizes[] = {{vk::DescriptorType::eStorageBuffer, 2 * (k_bindings - 2)},
                                          {vk::DescriptorType::eCombinedImageSampler, 4}};
  pool = vk::raii::DescriptorPool(dev, vk::DescriptorPoolCreateInfo{vk::DescriptorPoolCreateFlagBits::eFreeDescriptorSet, 2, sizes});
  const vk::DescriptorSetLayout layouts[] = {sl, sl};
  vk::raii::DescriptorSets ds(dev, vk::DescriptorSetAllocateInfo{*pool, layouts});
  sets[0] = std::move(ds[0]);
  sets[1] = std::move(ds[1]);
  cb = ctx->allocate_command_buffer();
  stamps = Timestamps(*ctx, t_count);
}

void ParticleFilter::Impl::allocate(uint32_t n, uint32_t box_count, uint32_t object_count) {
  const auto storage = vk::BufferUsageFlagBits::eStorageBuffer;
  if (n > capacity) {
    TileRendererOptions ro;
    ro.tile_size = params.tile_size;
    ro.max_tiles = n;
    ro.z_near = params.z_near;
    ro.z_far = params.z_far;
    ro.cull_closed_meshes = true;
    ro.primitive_ids = true;
    renderer = std::make_unique<TileRenderer>(*ctx, lods, ro);
    tile_ids = Buffer(*ctx, static_cast<vk::DeviceSize>(n) * params.tile_size * params.tile_size * sizeof(uint32_t), storage,
                      "filter.tile_ids");
    for (int i = 0; i < 2; ++i) particles[i] = Buffer(*ctx, n * sizeof(gpu::Particle), storage, "filter.particles" + std::to_string(i));
    windows = Buffer(*ctx, n * sizeof(glm::vec4), storage, "filter.windows");
    scores = Buffer(*ctx, n * sizeof(gpu::TileScore), storage, "filter.scores");
    cumsum = Buffer(*ctx, n * sizeof(uint64_t), storage, "filter.cumsum");
    ancestors = Buffer(*ctx, n * sizeof(uint32_t), storage, "filter.ancestors");
    capacity = n;
  }
  if (box_buf.size() < box_count * sizeof(gpu::BoxData)) box_buf = Buffer(*ctx, box_count * sizeof(gpu::BoxData), storage, "filter.boxes");
  if (object_buf.size() < object_count * sizeof(gpu::ObjectData)) {
    object_buf = Buffer(*ctx, object_count * sizeof(gpu::ObjectData), storage, "filter.objects");
    reductions = Buffer(*ctx, object_count * sizeof(gpu::ObjectReduction), storage, "filter.reductions");
  }
  const vk::DeviceSize depth_bytes = static_cast<vk::DeviceSize>(K.width) * K.height * sizeof(float);
  if (depth.size() < depth_bytes) depth = Buffer(*ctx, depth_bytes, storage, "filter.observed_depth");
  if (colour.size() < depth_bytes * 4) colour = Buffer(*ctx, depth_bytes * 4, storage, "filter.observed_colour");
  if (claim_buf.size() < depth_bytes) claim_buf = Buffer(*ctx, depth_bytes, storage, "filter.claims");
  if (!albedo_buf.handle()) {
    std::vector<glm::vec4> all;
    std::vector<glm::uvec4> info;
    for (const auto& a : albedo) {
      info.emplace_back(static_cast<uint32_t>(all.size()), static_cast<uint32_t>(a.size()), 0u, 0u);
      all.insert(all.end(), a.begin(), a.end());
    }
    albedo_buf = Buffer(*ctx, all.size() * sizeof(glm::vec4), storage, "filter.albedo");
    albedo_buf.write(all.data(), all.size() * sizeof(glm::vec4));
    mesh_buf = Buffer(*ctx, info.size() * sizeof(glm::uvec4), storage, "filter.meshes");
    mesh_buf.write(info.data(), info.size() * sizeof(glm::uvec4));
  }
}

void ParticleFilter::Impl::write_sets() {
  for (uint32_t s = 0; s < 2; ++s) {
    const Buffer* bufs[k_bindings] = {&particles[s], &particles[1 - s], &box_buf, &object_buf, &renderer->instance_buffer(),
                                      &windows, &scores, &reductions, &cumsum, &depth, nullptr, &ancestors,
                                      &renderer->tile_buffer(), nullptr, &tile_ids, &colour, &albedo_buf, &mesh_buf, &claim_buf};
    std::vector<vk::DescriptorBufferInfo> infos(k_bindings);
    std::vector<vk::WriteDescriptorSet> writes;
    const vk::DescriptorImageInfo img{*sampler, renderer->depth_atlas().view(), vk::ImageLayout::eShaderReadOnlyOptimal};
    const vk::DescriptorImageInfo ids{*sampler, renderer->id_atlas().view(), vk::ImageLayout::eShaderReadOnlyOptimal};
    for (uint32_t b = 0; b < k_bindings; ++b) {
      if (b == SAND_FB_ATLAS || b == SAND_FB_ID_ATLAS) {
        writes.push_back({*sets[s], b, 0, vk::DescriptorType::eCombinedImageSampler, b == SAND_FB_ATLAS ? img : ids});
        continue;
      }
      infos[b] = vk::DescriptorBufferInfo{bufs[b]->handle(), 0, VK_WHOLE_SIZE};
      writes.push_back({*sets[s], b, 0, vk::DescriptorType::eStorageBuffer, {}, infos[b]});
    }
    ctx->device().updateDescriptorSets(writes, {});
  }
}

gpu::FilterPush ParticleFilter::Impl::push(uint32_t iteration) const {
  gpu::FilterPush p{};
  p.camera = glm::vec4(static_cast<float>(K.cam.fx), static_cast<float>(K.cam.fy), static_cast<float>(K.cam.cx),
                       static_cast<float>(K.cam.cy));
  p.weights = glm::vec4(static_cast<float>(params.alpha), static_cast<float>(params.beta), static_cast<float>(params.gamma),
                        static_cast<float>(params.epsilon));
  p.image = glm::uvec4(static_cast<uint32_t>(K.width), static_cast<uint32_t>(K.height), params.tile_size, total);
  p.rng = glm::uvec4(static_cast<uint32_t>(params.seed & 0xFFFFFFFFu), static_cast<uint32_t>(params.seed >> 32), iteration,
                     renderer->grid_columns());
  const vk::Extent2D ext = renderer->atlas_extent();
  p.render = glm::vec4(static_cast<float>(ext.width), static_cast<float>(ext.height), params.z_near, params.z_far);
  p.extra = glm::uvec4(params.sharpness_at(iteration), params.weight == WeightKind::sand ? SAND_WEIGHT_SAND : SAND_WEIGHT_PAPER,
                       colour_pass() ? 1u : 0u, std::max<uint32_t>(params.modes, 1));
  p.sand = sand_push(params);
  return p;
}

namespace {
void compute_barrier(const vk::raii::CommandBuffer& cb, vk::PipelineStageFlags dst, vk::AccessFlags dst_access) {
  const vk::MemoryBarrier b{vk::AccessFlagBits::eShaderWrite, dst_access};
  cb.pipelineBarrier(vk::PipelineStageFlagBits::eComputeShader, dst, {}, b, {}, {});
}
}  // namespace

// One submission: [resample + perturb] then [instances, depth pass, scores, reduction] for the
// active objects. Timestamps between the stages; one wait at the end.
void ParticleFilter::Impl::record_and_run(bool resample, uint32_t iteration, bool score) {
  const auto t0 = std::chrono::steady_clock::now();
  const gpu::FilterPush pc = push(iteration);
  const uint32_t groups64 = (total + 63) / 64;
  cb.reset();
  cb.begin(vk::CommandBufferBeginInfo{vk::CommandBufferUsageFlagBits::eOneTimeSubmit});
  stamps.reset(cb);
  // Work of the previous submission (compute writes, host reads) happens-before this one's.
  const vk::MemoryBarrier prior{vk::AccessFlagBits::eShaderWrite | vk::AccessFlagBits::eHostRead | vk::AccessFlagBits::eHostWrite,
                                vk::AccessFlagBits::eShaderWrite | vk::AccessFlagBits::eShaderRead};
  cb.pipelineBarrier(vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eHost,
                     vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eVertexShader, {}, prior, {}, {});
  stamps.write(cb, t_begin, vk::PipelineStageFlagBits::eTopOfPipe);
  if (resample) {
    cb.bindPipeline(vk::PipelineBindPoint::eCompute, *resample_perturb);
    cb.bindDescriptorSets(vk::PipelineBindPoint::eCompute, *layout, 0, *sets[current], {});
    cb.pushConstants<gpu::FilterPush>(*layout, vk::ShaderStageFlagBits::eCompute, 0, pc);
    cb.dispatch(groups64, 1, 1);
    compute_barrier(cb, vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eHost,
                    vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eHostRead);
    current = 1 - current;
  }
  stamps.write(cb, t_resampled, vk::PipelineStageFlagBits::eBottomOfPipe);
  std::vector<TileRenderer::DrawRange> draws;
  for (const auto& o : objects)
    if (o.range.z && o.range.y) draws.push_back({o.range.w, o.range.x, o.range.y});
  if (score) {
    cb.bindPipeline(vk::PipelineBindPoint::eCompute, *make_instances);
    cb.bindDescriptorSets(vk::PipelineBindPoint::eCompute, *layout, 0, *sets[current], {});
    cb.pushConstants<gpu::FilterPush>(*layout, vk::ShaderStageFlagBits::eCompute, 0, pc);
    cb.dispatch(groups64, 1, 1);
    compute_barrier(cb, vk::PipelineStageFlagBits::eVertexShader | vk::PipelineStageFlagBits::eComputeShader,
                    vk::AccessFlagBits::eShaderRead);
  }
  stamps.write(cb, t_instances, vk::PipelineStageFlagBits::eBottomOfPipe);
  if (score) renderer->record_depth_pass(cb, draws, colour_pass());
  stamps.write(cb, t_rendered, vk::PipelineStageFlagBits::eBottomOfPipe);
  if (score) {
    cb.bindPipeline(vk::PipelineBindPoint::eCompute, keep_tiles ? *score_tiles_kept : *score_tiles);
    cb.dispatch(total, 1, 1);
    compute_barrier(cb, vk::PipelineStageFlagBits::eComputeShader, vk::AccessFlagBits::eShaderRead);
  }
  stamps.write(cb, t_scored, vk::PipelineStageFlagBits::eBottomOfPipe);
  if (score) {
    cb.bindPipeline(vk::PipelineBindPoint::eCompute, *reduce_weights);
    cb.dispatch(static_cast<uint32_t>(objects.size()), 1, 1);
  }
  compute_barrier(cb, vk::PipelineStageFlagBits::eHost, vk::AccessFlagBits::eHostRead);
  stamps.write(cb, t_reduced, vk::PipelineStageFlagBits::eBottomOfPipe);
  cb.end();
  ctx->submit_and_wait(cb);
  const auto ns = stamps.read_ns();
  timings.resample_ms = (ns[t_resampled] - ns[t_begin]) * 1e-6;
  timings.instances_ms = (ns[t_instances] - ns[t_resampled]) * 1e-6;
  timings.render_ms = (ns[t_rendered] - ns[t_instances]) * 1e-6;
  timings.score_ms = (ns[t_scored] - ns[t_rendered]) * 1e-6;
  timings.reduce_ms = (ns[t_reduced] - ns[t_scored]) * 1e-6;
  timings.wall_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

namespace {

void check_params(const FilterParams& params) {
  if (params.particles == 0) throw Error("the filter needs at least one particle per object (FilterParams::particles)");
  if (params.modes == 0 || params.modes > params.particles)
    throw Error("the modes must number 1 to the particle count (FilterParams::modes)");
  if (params.modes > 1 && params.proposals == 0) throw Error("modes start from the proposals: set FilterParams::proposals");
  if (params.tile_size == 0 || params.tile_size > 1024) throw Error("tile size must be between 1 and 1024");
  if (!(params.epsilon > 0)) throw Error("epsilon must be positive (metres)");
  if (params.sharpness < 1 || params.sharpness > 16) throw Error("sharpness must be an integer from 1 to 16");
  if (params.sharpness_ramp && (params.sharpness_start < 1 || params.sharpness_start > 16))
    throw Error("sharpness start must be an integer from 1 to 16");
  if (!(params.alpha >= 0 && params.beta >= 0 && params.gamma >= 0) ||
      !std::isfinite(params.alpha + params.beta + params.gamma))
    throw Error("the weight coefficients alpha, beta and gamma must be finite and >= 0");
  if (!(params.violation_weight >= 0 && params.occlusion_weight >= 0 && params.colour_weight >= 0) ||
      !std::isfinite(params.violation_weight + params.occlusion_weight + params.colour_weight))
    throw Error("the sand weight's violation, occlusion and colour weights must be finite and >= 0");
  if (!(params.colour_angle_deg > 0 && params.colour_angle_deg < 90))
    throw Error("the colour angle must be between 0 and 90 degrees");
  {
    // Resampling sums W^s in 40.24 fixed point over an object's particles in 64 bits; W is at most
    // alpha + beta + gamma (c in [0, 1]). Refuse what would wrap instead of resampling garbage.
    const double s = std::max<double>(params.sharpness, params.sharpness_ramp ? params.sharpness_start : 1);
    const double kappa = params.weight == WeightKind::sand ? params.colour_weight : 0.0;
    const double total = std::pow(params.alpha + params.beta + params.gamma + kappa, s) * SAND_WEIGHT_ONE * params.particles;
    if (!(total < 9.0e18))
      throw Error("(alpha + beta + gamma)^sharpness x particles is too large for the resampling's 64-bit fixed-point "
                  "sums (at most about 5e11): lower the weight coefficients, the sharpness or the particle count");
  }
}

std::vector<FilterModel> checked_models(std::span<const Mesh> meshes, const FilterParams& params) {
  check_params(params);  // before the simplification, which takes a while for large meshes
  std::vector<FilterModel> models;
  for (const Mesh& mesh : meshes) models.push_back(make_filter_model(mesh, params.lod_triangles));
  return models;
}

}  // namespace

FilterModel make_filter_model(const Mesh& mesh, size_t lod_triangles) {
  if (mesh.triangle_count() == 0) throw Error("model '" + mesh.name + "' has no triangles");
  FilterModel m;
  m.lod = simplify_mesh(mesh, LodOptions{lod_triangles});
  m.albedo = triangle_albedo(mesh, m.lod);
  return m;
}

std::vector<glm::mat4> symmetry_turns(const Mesh& lod, uint32_t count) {
  std::vector<glm::mat4> out;
  if (count == 0) return out;
  NearSymmetryParams sp;
  sp.max_count = count;
  for (const NearSymmetry& s : near_symmetries(lod, sp)) out.push_back(s.M);
  return out;
}

const std::vector<glm::mat4>& TurnCache::get(const Mesh& lod, uint32_t count) {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (!found_ || count_ != count) {
    turns_ = symmetry_turns(lod, count);
    count_ = count;
    found_ = true;
  }
  return turns_;
}

ParticleFilter::ParticleFilter(const Context& ctx, std::span<const Mesh> meshes, const FilterParams& params)
    : ParticleFilter(ctx, std::span<const FilterModel>(checked_models(meshes, params)), params) {}

ParticleFilter::ParticleFilter(const Context& ctx, std::span<const FilterModel> models, const FilterParams& params)
    : impl_(std::make_unique<Impl>()) {
  check_params(params);
  if (models.empty()) throw Error("the filter needs at least one model");
  if (!ctx.physical_device().getFeatures().shaderInt64)
    throw Error(ctx.chosen().name + " lacks shaderInt64, which the filter's exact resampling needs");
  Impl& m = *impl_;
  m.ctx = &ctx;
  m.params = params;
  for (const FilterModel& model : models) {
    if (model.lod.triangle_count() == 0) throw Error("model '" + model.lod.name + "' has no triangles");
    if (model.albedo.size() != model.lod.triangle_count())
      throw Error("model '" + model.lod.name + "': " + std::to_string(model.albedo.size()) + " albedo entries for " +
                  std::to_string(model.lod.triangle_count()) + " triangles");
    m.lods.push_back(model.lod);
    m.turns.push_back(model.turns ? model.turns : std::make_shared<TurnCache>());
    m.albedo.push_back(model.albedo);
  }
  m.create_pipelines();
}

ParticleFilter::~ParticleFilter() = default;

void ParticleFilter::load(const Observation& obs, std::span<const ObjectQuery> objects) {
  Impl& m = *impl_;
  if (!obs.depth) throw Error("no depth image");
  if (obs.depth->width != obs.K.width || obs.depth->height != obs.K.height)
    throw Error("depth image is " + std::to_string(obs.depth->width) + "x" + std::to_string(obs.depth->height) +
                " but the camera is " + std::to_string(obs.K.width) + "x" + std::to_string(obs.K.height));
  if (objects.empty()) throw Error("no objects to look for");
  // NaN, infinite or negative depth counts as invalid (0), like a hole.
  DepthImage clean = *obs.depth;
  for (float& d : clean.depth)
    if (!std::isfinite(d) || d < 0) d = 0;
  const Observation cleaned{&clean, obs.K};
  m.observed = clean;
  InitialState init = initialize_particles(cleaned, objects, m.lods, m.params);
  m.K = obs.K;
  m.boxes = std::move(init.boxes);
  m.objects = std::move(init.objects);
  m.absent_reason = std::move(init.absent_reason);
  m.total = static_cast<uint32_t>(init.particles.size());
  m.allocate(m.total, static_cast<uint32_t>(m.boxes.size()), static_cast<uint32_t>(m.objects.size()));
  m.write_sets();
  m.current = 0;
  m.particles[0].write(init.particles.data(), init.particles.size() * sizeof(gpu::Particle));
  m.box_buf.write(m.boxes.data(), m.boxes.size() * sizeof(gpu::BoxData));
  m.object_buf.write(m.objects.data(), m.objects.size() * sizeof(gpu::ObjectData));
  m.depth.write(clean.depth.data(), clean.depth.size() * sizeof(float));
  m.claims.assign(clean.depth.size(), 0u);
  m.support = SupportPlane{};
  if (m.params.explain_support) {
    SupportParams sp;
    sp.distance = m.params.epsilon;
    m.support = find_support_plane(clean, obs.K, sp);
    const std::vector<uint8_t> on = support_mask(clean, obs.K, m.support, sp.distance);
    for (size_t i = 0; i < on.size(); ++i)
      if (on[i]) m.claims[i] = k_support_claim;
  }
  m.proposal_pool.clear();
  m.claim_buf.write(m.claims.data(), m.claims.size() * sizeof(uint32_t));
  m.has_colour = obs.colour && !obs.colour->empty();
  if (m.has_colour) {
    if (obs.colour->size() != clean.depth.size())
      throw Error("the observed colour has " + std::to_string(obs.colour->size()) + " pixels, the depth image " +
                  std::to_string(clean.depth.size()));
    m.colour.write(obs.colour->data(), obs.colour->size() * sizeof(glm::vec4));
  }
  std::vector<gpu::TileScore> zero(m.total);
  m.scores.write(zero.data(), zero.size() * sizeof(gpu::TileScore));
  std::vector<gpu::ObjectReduction> zred(m.objects.size());
  m.reductions.write(zred.data(), zred.size() * sizeof(gpu::ObjectReduction));
}

void ParticleFilter::set_particles(std::span<const gpu::Particle> p) {
  Impl& m = *impl_;
  if (p.size() != m.total) throw Error("set_particles: expected " + std::to_string(m.total) + " particles");
  m.particles[m.current].write(p.data(), p.size() * sizeof(gpu::Particle));
}

void ParticleFilter::set_active(uint32_t object, bool active) {
  Impl& m = *impl_;
  m.objects.at(object).range.z = active ? 1u : 0u;
  m.object_buf.write(&m.objects[object], sizeof(gpu::ObjectData), object * sizeof(gpu::ObjectData));
}

void ParticleFilter::score() { impl_->record_and_run(false, 0, true); }

void ParticleFilter::Impl::set_noise(uint32_t iteration) {
  for (auto& od : objects)
    od.noise = glm::vec4(static_cast<float>(params.noise.sigma_t(iteration)), static_cast<float>(params.noise.sigma_r(iteration)),
                         0.0f, 0.0f);
  object_buf.write(objects.data(), objects.size() * sizeof(gpu::ObjectData));
}

void ParticleFilter::resample(uint32_t iteration) {
  impl_->set_noise(iteration);
  impl_->record_and_run(true, iteration, false);
}

void ParticleFilter::step(uint32_t iteration) {
  impl_->set_noise(iteration);
  impl_->record_and_run(true, iteration, true);
}

namespace {
template <typename T>
std::vector<T> read_all(const Buffer& b, size_t n) {
  std::vector<T> out(n);
  if (n) b.read(out.data(), n * sizeof(T));
  return out;
}
}  // namespace

std::vector<gpu::Particle> ParticleFilter::particles() const { return read_all<gpu::Particle>(impl_->particles[impl_->current], impl_->total); }
std::vector<gpu::TileScore> ParticleFilter::scores() const { return read_all<gpu::TileScore>(impl_->scores, impl_->total); }
std::vector<glm::vec4> ParticleFilter::windows() const { return read_all<glm::vec4>(impl_->windows, impl_->total); }
std::vector<gpu::ObjectReduction> ParticleFilter::reductions() const {
  return read_all<gpu::ObjectReduction>(impl_->reductions, impl_->objects.size());
}
std::vector<uint32_t> ParticleFilter::ancestors() const { return read_all<uint32_t>(impl_->ancestors, impl_->total); }
void ParticleFilter::keep_tiles(bool keep) {
  // The pipeline that writes the tiles is made the first time it is asked for (tests and tools).
  if (keep && !*impl_->score_tiles_kept) impl_->score_tiles_kept = impl_->make_pipeline("score_tiles.comp", impl_->score_group(), 1);
  impl_->keep_tiles = keep;
}
std::span<const uint32_t> ParticleFilter::tile_ids(uint32_t particle) const {
  const size_t tt = static_cast<size_t>(impl_->params.tile_size) * impl_->params.tile_size;
  if (!impl_->keep_tiles) throw std::logic_error("tile_ids: the filter keeps no tiles (keep_tiles(true) before score())");
  if (particle >= impl_->total) throw std::out_of_range("particle index out of range");
  return {static_cast<const uint32_t*>(impl_->tile_ids.mapped()) + particle * tt, tt};
}
const std::vector<glm::vec4>& ParticleFilter::albedo(uint32_t mesh) const { return impl_->albedo.at(mesh); }
const std::vector<uint32_t>& ParticleFilter::claims() const { return impl_->claims; }
const SupportPlane& ParticleFilter::support() const { return impl_->support; }

uint32_t ParticleFilter::claim(uint32_t object, const glm::mat4& T_cam_obj) {
  Impl& m = *impl_;
  const uint32_t mesh = m.objects.at(object).range.w;
  const DepthImage r = cpu_render_image(m.lods[mesh], T_cam_obj, m.K, RasterOptions{m.params.z_near, m.params.z_far});
  const float eps2 = static_cast<float>(m.params.epsilon * m.params.epsilon);
  uint32_t n = 0;
  for (int y = 0; y < r.height; ++y)
    for (int x = 0; x < r.width; ++x) {
      const size_t i = static_cast<size_t>(y) * static_cast<size_t>(r.width) + static_cast<size_t>(x);
      const float d = r.depth[i], D = m.observed.depth[i];
      if (!(d > 0) || !(D > 0) || m.claims[i] != 0) continue;
      const float u = (static_cast<float>(x) - static_cast<float>(m.K.cam.cx)) / static_cast<float>(m.K.cam.fx);
      const float v = (static_cast<float>(y) - static_cast<float>(m.K.cam.cy)) / static_cast<float>(m.K.cam.fy);
      const float diff = d - D;
      if (diff * diff * (u * u + v * v + 1.0f) < eps2) {
        m.claims[i] = object + 1;
        ++n;
      }
    }
  m.claim_buf.write(m.claims.data(), m.claims.size() * sizeof(uint32_t));
  return n;
}
void ParticleFilter::unclaim() {
  Impl& m = *impl_;
  for (uint32_t& c : m.claims)
    if (c != k_support_claim) c = 0;
  m.claim_buf.write(m.claims.data(), m.claims.size() * sizeof(uint32_t));
}
std::span<const float> ParticleFilter::tile(uint32_t particle) const {
  const size_t tt = static_cast<size_t>(impl_->params.tile_size) * impl_->params.tile_size;
  if (!impl_->keep_tiles) throw std::logic_error("tile: the filter keeps no tiles (keep_tiles(true) before score())");
  if (particle >= impl_->total) throw std::out_of_range("particle index out of range");
  return {static_cast<const float*>(impl_->renderer->tile_buffer().mapped()) + particle * tt, tt};
}
const std::vector<gpu::BoxData>& ParticleFilter::boxes() const { return impl_->boxes; }
const std::vector<gpu::ObjectData>& ParticleFilter::objects() const { return impl_->objects; }
const StageTimings& ParticleFilter::last_timings() const { return impl_->timings; }
const FilterParams& ParticleFilter::params() const { return impl_->params; }
const Mesh& ParticleFilter::lod(uint32_t mesh) const { return impl_->lods.at(mesh); }
uint32_t ParticleFilter::atlas_columns() const { return impl_->renderer ? impl_->renderer->grid_columns() : 0; }

glm::vec4 sand_push(const FilterParams& p) {
  return glm::vec4(static_cast<float>(p.violation_weight), static_cast<float>(p.occlusion_weight),
                   static_cast<float>(p.colour_weight), static_cast<float>(std::cos(p.colour_angle_deg * M_PI / 180.0)));
}

}  // namespace sand
