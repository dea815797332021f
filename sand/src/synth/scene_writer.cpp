#include "sand/synth/scene_writer.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <system_error>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "sand/engine/cpu_raster.hpp"
#include "sand/engine/error.hpp"
#include "sand/io/bop.hpp"

namespace sand::synth {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Stream tags of derive_seed: one independent stream per purpose.
enum Stream : uint64_t { kObjects = 1, kRoom, kLights, kProps, kViewBase = 1000 };
enum ViewStream : uint64_t { kCamera = 1, kSensor, kRgb };

void make_dir(const fs::path& p) {
  std::error_code ec;
  fs::create_directories(p, ec);
  if (ec || !fs::is_directory(p)) throw Error("cannot create folder " + p.string() + (ec ? ": " + ec.message() : ""));
}

void write_json(const fs::path& file, const json& j) {
  std::ofstream f(file);
  f << j.dump(2) << "\n";
  if (!f) throw Error("cannot write " + file.string());
}

void write_png(const fs::path& file, const cv::Mat& image) {
  bool ok = false;
  try {
    ok = cv::imwrite(file.string(), image);
  } catch (const cv::Exception& e) {
    throw Error("cannot write " + file.string() + ": " + e.what());
  }
  if (!ok) throw Error("cannot write " + file.string());
}

json rotation_json(const glm::dmat4& T) {
  json r = json::array();
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 3; ++col) r.push_back(T[col][row]);
  return r;
}

json translation_mm_json(const glm::dmat4& T) { return json::array({T[3][0] * 1000, T[3][1] * 1000, T[3][2] * 1000}); }

json camera_k_json(const Intrinsics& K) {
  return json::array({K.cam.fx, 0.0, K.cam.cx, 0.0, K.cam.fy, K.cam.cy, 0.0, 0.0, 1.0});
}

glm::ivec4 bounding_box(const cv::Mat& mask) {
  const cv::Rect r = cv::boundingRect(mask);
  if (r.width <= 0 || r.height <= 0) return glm::ivec4(-1);
  return {r.x, r.y, r.width, r.height};
}

void check_options(const GeneratorOptions& o, size_t set_size) {
  const auto need = [](bool ok, const std::string& what) {
    if (!ok) throw Error(what);
  };
  need(set_size > 0, "the object set is empty");
  need(o.scenes >= 0, "--scenes must be >= 0");
  need(o.views >= 1, "--views must be >= 1");
  need(o.min_objects >= 1 && o.min_objects <= o.max_objects,
       "need 1 <= --min-objects <= --max-objects, got " + std::to_string(o.min_objects) + " and " + std::to_string(o.max_objects));
  need(static_cast<size_t>(o.min_objects) <= set_size, "--min-objects " + std::to_string(o.min_objects) +
       " exceeds the " + std::to_string(set_size) + " objects of the set (objects in a scene are distinct)");
  need(o.width >= 16 && o.height >= 16 && o.width <= 4096 && o.height <= 4096, "image size must be 16..4096 pixels");
  need(o.camera.min_distance > 0 && o.camera.min_distance <= o.camera.max_distance, "need 0 < min distance <= max distance");
  need(o.camera.min_elevation_deg > 0 && o.camera.min_elevation_deg <= o.camera.max_elevation_deg &&
       o.camera.max_elevation_deg <= 90, "need 0 < min elevation <= max elevation <= 90 degrees");
  need(o.rgb_noise >= 0 && o.rgb_blur_px >= 0, "RGB noise and blur must be >= 0");
  need(o.depth_scale > 0, "depth scale must be > 0");
  const HardOptions& h = o.hard;
  need(h.min_distractors >= 0 && h.min_distractors <= h.max_distractors, "need 0 <= min distractors <= max distractors");
  need(h.min_occluders >= 0 && h.min_occluders <= h.max_occluders, "need 0 <= min occluders <= max occluders");
  need(h.stack_probability >= 0 && h.lean_probability >= 0 && h.stack_probability + h.lean_probability <= 1,
       "need stack and lean probabilities >= 0 with a sum <= 1");
  need(h.lean_on_object_share >= 0 && h.lean_on_object_share <= 1, "need 0 <= lean-on-object share <= 1");
  need(h.max_stack_level >= 1 && h.max_stack_level <= 8, "need 1 <= max stack level <= 8");
  need(h.lean_contact_max_angle_deg >= 0 && h.lean_contact_max_angle_deg < 90,
       "need 0 <= lean contact angle < 90 degrees");
  need(h.occluder_min_reach <= h.occluder_max_reach, "need occluder min reach <= max reach");
  need(h.occluder_max_height > 0.02, "the occluders' max height must be > 0.02 m");
  need(h.occluder_min_width > 0 && h.occluder_min_width <= h.occluder_max_width, "need 0 < occluder min width <= max width");
  need(h.occluder_min_gap >= 0 && h.occluder_min_gap <= h.occluder_max_gap, "need 0 <= occluder min gap <= max gap");
  need(h.spread > 0, "the hard preset's spread must be > 0");
  need(h.bar_probability >= 0 && h.bar_probability <= 1, "need 0 <= bar probability <= 1");
  need(h.bar_min_length > 0 && h.bar_min_length <= h.bar_max_length, "need 0 < bar min length <= max length");
  need(h.view_spread_deg >= 0 && h.view_spread_deg <= 180 && h.view_elevation_spread_deg >= 0,
       "need 0 <= view spread <= 180 degrees and elevation spread >= 0");
}

json primitive_json(const Primitive& p) {
  return {{"shape", to_string(p.shape)}, {"role", to_string(p.role)}, {"size_m", {p.size.x, p.size.y, p.size.z}},
          {"R_p2w", rotation_json(p.T_table_prim)}, {"t_p2w_m", {p.T_table_prim[3][0], p.T_table_prim[3][1], p.T_table_prim[3][2]}}};
}

// --- renderers ------------------------------------------------------------------------------------

class CpuSceneRenderer final : public SceneRenderer {
 public:
  void set_meshes(std::span<const Mesh> meshes) override { meshes_ = meshes; }
  ColorImage render(const Intrinsics& K, std::span<const SceneObject> objects, const Lighting& lighting,
                    const ColorRenderOptions& options) override {
    return cpu_render_color(meshes_, K, objects, lighting, options);
  }

 private:
  std::span<const Mesh> meshes_;
};

class GpuSceneRenderer final : public SceneRenderer {
 public:
  GpuSceneRenderer(const Context& ctx, int w, int h) : ctx_(ctx), w_(w), h_(h) {}
  void set_meshes(std::span<const Mesh> meshes) override {
    renderer_.reset();  // release the previous scene's buffers first
    renderer_ = std::make_unique<ColorRenderer>(ctx_, meshes, w_, h_);
  }
  ColorImage render(const Intrinsics& K, std::span<const SceneObject> objects, const Lighting& lighting,
                    const ColorRenderOptions& options) override {
    return renderer_->render(K, objects, lighting, options);
  }

 private:
  const Context& ctx_;
  int w_, h_;
  std::unique_ptr<ColorRenderer> renderer_;
};

// --- one view -------------------------------------------------------------------------------------

// Blur, additive noise, and BGR order for OpenCV.
cv::Mat finish_rgb(const ColorImage& img, const GeneratorOptions& o, Rng& rng) {
  cv::Mat rgb(img.height, img.width, CV_8UC3, const_cast<uint8_t*>(img.rgb.data()));
  cv::Mat f;
  rgb.convertTo(f, CV_32FC3);
  if (o.rgb_blur_px > 0) cv::GaussianBlur(f, f, cv::Size(0, 0), o.rgb_blur_px, o.rgb_blur_px, cv::BORDER_REPLICATE);
  if (o.rgb_noise > 0)
    for (int y = 0; y < f.rows; ++y) {
      auto* row = f.ptr<float>(y);
      for (int x = 0; x < f.cols * 3; ++x) row[x] += static_cast<float>(o.rgb_noise * rng.gaussian());
    }
  cv::Mat out;
  f.convertTo(out, CV_8UC3);  // rounds and saturates
  cv::cvtColor(out, out, cv::COLOR_RGB2BGR);
  return out;
}

cv::Mat depth_png(const DepthImage& d, double depth_scale) {
  cv::Mat out(d.height, d.width, CV_16UC1);
  const double units_per_m = 1000.0 / depth_scale;
  for (int y = 0; y < d.height; ++y)
    for (int x = 0; x < d.width; ++x) {
      const double v = std::round(d.at(x, y) * units_per_m);
      out.at<uint16_t>(y, x) = static_cast<uint16_t>(v > 0 && v <= 65535 ? v : 0);
    }
  return out;
}

// The object's whole silhouette rendered alone on a canvas 3x the image (the image in the middle),
// so that bbox_obj covers what lies outside the image, as the BOP toolkit's calc_gt_info does.
struct Silhouette {
  cv::Mat in_image;  // CV_8U 0/255, the image's part
  glm::ivec4 bbox_obj{-1};
};

Silhouette silhouette(const Mesh& mesh, const glm::dmat4& T_cam_obj, const Intrinsics& K) {
  Intrinsics big = K;
  big.width = 3 * K.width;
  big.height = 3 * K.height;
  big.cam.cx += K.width;
  big.cam.cy += K.height;
  const DepthImage d = cpu_render_image(mesh, glm::mat4(T_cam_obj), big);
  cv::Mat full(big.height, big.width, CV_8U);
  for (int y = 0; y < big.height; ++y)
    for (int x = 0; x < big.width; ++x) full.at<uint8_t>(y, x) = d.at(x, y) > 0 ? 255 : 0;
  Silhouette s;
  s.bbox_obj = bounding_box(full);
  if (s.bbox_obj.z > 0) s.bbox_obj -= glm::ivec4(K.width, K.height, 0, 0);
  s.in_image = full(cv::Rect(K.width, K.height, K.width, K.height)).clone();
  return s;
}

}  // namespace

std::unique_ptr<SceneRenderer> cpu_scene_renderer() { return std::make_unique<CpuSceneRenderer>(); }
std::unique_ptr<SceneRenderer> gpu_scene_renderer(const Context& ctx, int w, int h) {
  return std::make_unique<GpuSceneRenderer>(ctx, w, h);
}

SceneGenerator::SceneGenerator(std::vector<ObjectSpec> set, GeneratorOptions options)
    : set_(std::move(set)), options_(options) {
  check_options(options_, set_.size());
  scene_meshes_.resize(kRoomMeshes);
  for (const ObjectSpec& o : set_) {
    scene_meshes_.push_back(load_mesh(o.mesh_file));
    // PLY vertex colours (BOP's are from camera images) are sRGB; the renderer takes vertex
    // colours as linear (glTF's COLOR_0 convention), so decode them here.
    if (o.mesh_file.extension() == ".ply")
      for (glm::vec4& c : scene_meshes_.back().colors)
        c = glm::vec4(srgb_to_linear(c.r), srgb_to_linear(c.g), srgb_to_linear(c.b), c.a);
    poses_.push_back(synth::stable_poses(scene_meshes_.back()));
  }
}

const char* preset_name(Preset p) { return p == Preset::hard ? "hard" : "default"; }

Preset parse_preset(const std::string& name) {
  if (name == "default") return Preset::standard;
  if (name == "hard") return Preset::hard;
  throw Error("--preset must be default or hard, got \"" + name + "\"");
}

SceneGenerator::Layout SceneGenerator::layout(int scene) const {
  Rng rng(derive_seed(derive_seed(options_.seed, static_cast<uint64_t>(scene)), kObjects));
  const int n = rng.uniform_int(options_.min_objects, std::min<int>(options_.max_objects, static_cast<int>(set_.size())));
  std::vector<size_t> order(set_.size());
  std::iota(order.begin(), order.end(), size_t{0});
  for (size_t i = 0; i < static_cast<size_t>(n); ++i)  // partial Fisher-Yates
    std::swap(order[i], order[i + static_cast<size_t>(rng.uniform_int(0, static_cast<int>(order.size() - i) - 1))]);
  Layout l;
  l.models.assign(order.begin(), order.begin() + n);
  if (options_.preset == Preset::hard) {
    HardLayout h = place_hard(meshes(), poses_, l.models, rng, options_.placement, options_.camera, options_.hard);
    l.placements = std::move(h.placements);
    l.rests = std::move(h.rests);
    l.props = std::move(h.primitives);
    l.view_azimuth = h.view_azimuth;
    l.view_elevation = h.view_elevation;
    l.centre = h.centre;
    l.radius = h.radius;
    return l;
  }
  l.placements = place_objects(meshes(), poses_, l.models, rng, options_.placement);
  l.rests.assign(l.placements.size(), Rest{});
  glm::dvec2 sum(0.0);
  size_t count = 0;
  for (const Placement& p : l.placements)
    for (const glm::dvec2& q : p.footprint) sum += q, ++count;
  l.centre = sum / static_cast<double>(std::max<size_t>(count, 1));
  for (const Placement& p : l.placements)
    for (const glm::dvec2& q : p.footprint) l.radius = std::max(l.radius, glm::length(q - l.centre));
  return l;
}

void SceneGenerator::begin(const fs::path& out) const {
  make_dir(out);
  write_models(set_, out, meshes());
  const Intrinsics K = kinect_intrinsics(options_.width, options_.height);
  write_json(out / "camera.json", {{"cx", K.cam.cx}, {"cy", K.cam.cy}, {"fx", K.cam.fx}, {"fy", K.cam.fy},
                                   {"width", K.width}, {"height", K.height}, {"depth_scale", options_.depth_scale}});
  const SensorModelParams& s = options_.sensor;
  json objects = json::array();
  for (size_t i = 0; i < set_.size(); ++i) {
    json poses = json::array();
    for (const StablePose& p : poses_[i])
      poses.push_back({{"up", {p.up.x, p.up.y, p.up.z}}, {"probability", p.probability}, {"com_height_m", p.height}});
    objects.push_back({{"obj_id", set_[i].obj_id}, {"name", set_[i].name}, {"source", set_[i].source},
                       {"stable_poses", poses}});
  }
  const CameraOptions& c = options_.camera;
  const HardOptions& h = options_.hard;
  const json hard_json = {
      {"distractors", {h.min_distractors, h.max_distractors}}, {"stack_probability", h.stack_probability},
      {"lean_probability", h.lean_probability}, {"lean_on_object_share", h.lean_on_object_share},
      {"max_stack_level", h.max_stack_level}, {"lean_contact_max_angle_deg", h.lean_contact_max_angle_deg},
      {"occluders", {h.min_occluders, h.max_occluders}},
      {"occluder_reach_m", {h.occluder_min_reach, h.occluder_max_reach}}, {"occluder_max_height_m", h.occluder_max_height},
      {"occluder_width_m", {h.occluder_min_width, h.occluder_max_width}},
      {"occluder_gap_m", {h.occluder_min_gap, h.occluder_max_gap}},
      {"bar_probability", h.bar_probability}, {"bar_length_m", {h.bar_min_length, h.bar_max_length}},
      {"view_spread_deg", h.view_spread_deg}, {"view_elevation_spread_deg", h.view_elevation_spread_deg}, {"spread", h.spread},
      {"camera_clearance_m", h.camera_clearance}, {"friction", h.friction},
      {"contact_tolerance_m", h.contact_tolerance}, {"support_margin_m", h.support_margin}};
  json generator =
             {{"generator", "sand make-scenes"},
              {"preset", preset_name(options_.preset)},
              {"seed", options_.seed}, {"scenes", options_.scenes}, {"views", options_.views},
              {"objects_per_scene", {options_.min_objects, options_.max_objects}},
              {"image", {options_.width, options_.height}},
              {"camera", {{"distance_m", {c.min_distance, c.max_distance}},
                          {"elevation_deg", {c.min_elevation_deg, c.max_elevation_deg}},
                          {"max_roll_deg", c.max_roll_deg}, {"target_jitter_m", c.target_jitter}}},
              {"sensor", {{"baseline_m", s.baseline_m}, {"disparity_step_px", s.disparity_step_px},
                          {"range_m", {s.min_range_m, s.max_range_m}}, {"max_angle_deg", s.max_angle_deg},
                          {"edge_jump_rel", s.edge_jump_rel}, {"edge_band_px", s.edge_band_px},
                          {"axial_m", {s.axial_a, s.axial_b, s.axial_z0, s.axial_c}},
                          {"lateral_px", {s.lateral_a_px, s.lateral_b_px}}, {"dropout_prob", s.dropout_prob},
                          {"dropout_blobs_per_mpx", s.dropout_blobs_per_mpx}, {"noise", s.noise}}},
              {"rgb", {{"noise_8bit", options_.rgb_noise}, {"blur_px", options_.rgb_blur_px}}},
              {"placement_min_gap_m", options_.placement.min_gap},
              {"object_set", objects}};
  if (options_.preset == Preset::hard) generator["hard"] = hard_json;
  write_json(out / "generator.json", generator);
}

SceneResult SceneGenerator::write_scene(int scene, const fs::path& out, SceneRenderer& renderer) {
  const GeneratorOptions& o = options_;
  const uint64_t scene_seed = derive_seed(o.seed, static_cast<uint64_t>(scene));
  const Layout lay = layout(scene);
  Rng room_rng(derive_seed(scene_seed, kRoom)), light_rng(derive_seed(scene_seed, kLights));
  Room room = make_room(room_rng, lay.centre, lay.radius, o.texture_size);
  for (size_t i = 0; i < kRoomMeshes; ++i) scene_meshes_[i] = std::move(room.meshes[i]);
  const WorldLighting lights = sample_lighting(light_rng);
  // The props (hard preset) follow the objects' meshes, rendered in the world frame.
  const size_t props0 = kRoomMeshes + set_.size();
  scene_meshes_.resize(props0);
  if (!lay.props.empty()) {
    Rng prop_rng(derive_seed(scene_seed, kProps));
    for (const Primitive& p : lay.props) scene_meshes_.push_back(primitive_mesh(p, prop_rng, std::min(256, o.texture_size)));
  }
  renderer.set_meshes(scene_meshes_);

  const fs::path dir = out / "test" / bop_id6(scene);
  for (const char* sub : {"rgb", "depth", "mask", "mask_visib"}) make_dir(dir / sub);
  const Intrinsics K = kinect_intrinsics(o.width, o.height);
  SceneResult result;
  result.scene_id = scene;
  json cams = json::object(), gts = json::object(), infos = json::object();
  for (int view = 0; view < o.views; ++view) {
    const uint64_t view_seed = derive_seed(scene_seed, kViewBase + static_cast<uint64_t>(view));
    Rng cam_rng(derive_seed(view_seed, kCamera)), sensor_rng(derive_seed(view_seed, kSensor)),
        rgb_rng(derive_seed(view_seed, kRgb));
    const glm::dvec3 target(lay.centre, 0.03);
    const glm::dmat4 T_cam_world = o.preset == Preset::hard
                                       ? sample_hard_camera(cam_rng, lay.props, lay.view_azimuth, lay.view_elevation, target, o.camera, o.hard)
                                       : sample_camera(cam_rng, target, o.camera);
    std::vector<SceneObject> objects;
    for (uint32_t i = 0; i < kRoomMeshes; ++i) objects.push_back({i, glm::mat4(T_cam_world)});
    ViewResult v;
    v.im_id = view;
    for (const Placement& p : lay.placements) {
      const glm::dmat4 T = T_cam_world * p.T_table_obj;
      objects.push_back({static_cast<uint32_t>(kRoomMeshes + p.model), glm::mat4(T)});
      v.gt.push_back(ObjectGt{set_[p.model].obj_id, T, {}, {}, 0, 0, 0, 0});
    }
    // After the objects, so that object k keeps label kRoomMeshes + k + 1; a prop's pixels carry
    // its own label, so it occludes in mask_visib like any other surface.
    for (size_t i = 0; i < lay.props.size(); ++i)
      objects.push_back({static_cast<uint32_t>(props0 + i), glm::mat4(T_cam_world)});
    const ColorImage img = renderer.render(K, objects, to_camera(lights, T_cam_world), ColorRenderOptions{});
    const DepthImage ideal{img.width, img.height, img.depth};
    const DepthImage depth = apply_sensor_model(ideal, K.cam, o.sensor, sensor_rng);

    const std::string im = bop_id6(view);
    write_png(dir / "rgb" / (im + ".png"), finish_rgb(img, o, rgb_rng));
    write_png(dir / "depth" / (im + ".png"), depth_png(depth, o.depth_scale));
    json gt_list = json::array(), info_list = json::array();
    for (size_t k = 0; k < v.gt.size(); ++k) {
      ObjectGt& g = v.gt[k];
      const Silhouette s = silhouette(scene_meshes_[kRoomMeshes + lay.placements[k].model], g.T_cam_obj, K);
      cv::Mat visib(K.height, K.width, CV_8U);
      const uint16_t label = static_cast<uint16_t>(kRoomMeshes + k + 1);
      for (int y = 0; y < K.height; ++y)
        for (int x = 0; x < K.width; ++x) {
          const size_t i = static_cast<size_t>(y) * static_cast<size_t>(K.width) + static_cast<size_t>(x);
          // Visible = labelled as the object and inside its own silhouette (the same rasterisation
          // rules, so the second test only guards against a renderer disagreeing at the rim).
          visib.at<uint8_t>(y, x) = img.label[i] == label && s.in_image.at<uint8_t>(y, x) ? 255 : 0;
          g.px_count_valid += s.in_image.at<uint8_t>(y, x) && depth.depth[i] > 0;
        }
      g.px_count_all = cv::countNonZero(s.in_image);
      g.px_count_visib = cv::countNonZero(visib);
      g.visib_fract = g.px_count_all > 0 ? static_cast<double>(g.px_count_visib) / g.px_count_all : 0.0;
      g.bbox_obj = s.bbox_obj;
      g.bbox_visib = bounding_box(visib);
      const std::string name = im + "_" + bop_id6(static_cast<int>(k)) + ".png";
      write_png(dir / "mask" / name, s.in_image);
      write_png(dir / "mask_visib" / name, visib);
      gt_list.push_back({{"cam_R_m2c", rotation_json(g.T_cam_obj)}, {"cam_t_m2c", translation_mm_json(g.T_cam_obj)},
                         {"obj_id", g.obj_id}});
      const auto box = [](glm::ivec4 b) { return json::array({b.x, b.y, b.z, b.w}); };
      info_list.push_back({{"bbox_obj", box(g.bbox_obj)}, {"bbox_visib", box(g.bbox_visib)},
                           {"px_count_all", g.px_count_all}, {"px_count_valid", g.px_count_valid},
                           {"px_count_visib", g.px_count_visib}, {"visib_fract", g.visib_fract}});
    }
    const std::string key = std::to_string(view);
    cams[key] = {{"cam_K", camera_k_json(K)}, {"depth_scale", o.depth_scale}, {"cam_R_w2c", rotation_json(T_cam_world)},
                 {"cam_t_w2c", translation_mm_json(T_cam_world)}};
    gts[key] = gt_list;
    infos[key] = info_list;
    result.views.push_back(std::move(v));
  }
  write_json(dir / "scene_camera.json", cams);
  write_json(dir / "scene_gt.json", gts);
  write_json(dir / "scene_gt_info.json", infos);
  if (o.preset == Preset::hard) {
    json props = json::array(), rests = json::array();
    for (const Primitive& p : lay.props) props.push_back(primitive_json(p));
    for (const Rest& r : lay.rests) {
      // "prop": index into "props"; "gt": index of the supporting object in scene_gt.json's lists.
      json j = {{"rest", to_string(r.kind)}, {"height_m", r.height}, {"level", r.level}};
      if (r.kind == Rest::Kind::on_primitive || r.kind == Rest::Kind::leaning) j["prop"] = r.support;
      if (r.kind == Rest::Kind::on_object || r.kind == Rest::Kind::leaning_on_object) j["gt"] = r.support;
      rests.push_back(j);
    }
    write_json(dir / "scene_props.json", {{"frame", "world (table): z up, metres; R_p2w: prop -> world rotation, "
                                                    "row-major; t_p2w_m: its base centre"},
                                          {"view_direction_deg", {lay.view_azimuth * 180 / 3.14159265358979323846,
                                                                  lay.view_elevation * 180 / 3.14159265358979323846}},
                                          {"props", props}, {"rests", rests}});
  }
  return result;
}

void SceneGenerator::finish(const fs::path& out, std::span<const SceneResult> scenes) const {
  json targets = json::array();
  for (const SceneResult& s : scenes)
    for (const ViewResult& v : s.views) {
      std::vector<int> ids;
      for (const ObjectGt& g : v.gt) ids.push_back(g.obj_id);
      std::sort(ids.begin(), ids.end());
      for (size_t i = 0; i < ids.size(); ++i)
        if (i == 0 || ids[i] != ids[i - 1])
          targets.push_back({{"im_id", v.im_id}, {"inst_count", std::count(ids.begin(), ids.end(), ids[i])},
                             {"obj_id", ids[i]}, {"scene_id", s.scene_id}});
    }
  write_json(out / "test_targets_bop19.json", targets);
}

}  // namespace sand::synth
