#pragma once
// `sand make-scenes`: synthetic cluttered-tabletop scenes written as a BOP dataset.
//
// Output (BOP layout, as the BOP toolkit reads it):
//   models/obj_XXXXXX.{ply,glb} + models_info.json, models_eval/ (object_set.hpp)
//   camera.json                       the dataset's camera (cx, cy, fx, fy, width, height,
//                                     depth_scale)
//   generator.json                    every option, the sensor parameters and the object mapping
//   test_targets_bop19.json           one target per (scene, image, object)
//   test/<scene>/rgb/<im>.png         8-bit sRGB
//   test/<scene>/depth/<im>.png       uint16, depth_scale 0.1 (mm per unit), 0 = no measurement
//   test/<scene>/mask/<im>_<gt>.png   the object's whole silhouette (255), occluders ignored
//   test/<scene>/mask_visib/...       its visible part
//   test/<scene>/scene_camera.json    cam_K, depth_scale, cam_R_w2c, cam_t_w2c (mm; world =
//                                     table frame)
//   test/<scene>/scene_gt.json        cam_R_m2c (row-major), cam_t_m2c (mm), obj_id
//   test/<scene>/scene_gt_info.json   bbox_obj (of the whole projection, may reach outside the
//                                     image), bbox_visib ([x, y, w, h]; [-1, -1, -1, -1] when not
//                                     visible), px_count_all (silhouette pixels in the image),
//                                     px_count_valid (of those, with depth), px_count_visib,
//                                     visib_fract = px_count_visib / px_count_all (0 if none)
// Scene ids are 0, 1, ...; image ids 0 .. views-1 per scene. Scene k depends only on (seed, k),
// view j of it only on (seed, k, j): --scenes and --views extend a dataset, they do not change
// what is already there.
//
// A scene: n objects (uniform in [min_objects, max_objects], distinct, uniform from the set)
// resting in stable poses without interpenetrating (placement.hpp), a room with a table
// (tabletop.hpp), lights fixed per scene; per view a camera (tabletop.hpp), colour + ideal depth +
// labels rendered together (color_renderer.hpp), the depth passed through the structured-light
// sensor model (sensor_model.hpp), the colour through a Gaussian blur (rgb_blur_px) and additive
// Gaussian noise (rgb_noise, 8-bit units).
//
// Presets (GeneratorOptions::preset, recorded in generator.json as "preset"):
//   default  the scenes above; its output is byte-identical to the generator before presets
//            existed (generator.json aside, which gains the "preset" key), so old figures stay
//            comparable.
//   hard     the same objects arranged as hard_layout.hpp does it: stacked on objects and boxes
//            (up to 3 levels), leaning against each other and against boxes, among free
//            distractor props, behind occluders that the cameras look past
//            (sample_hard_camera). Props (distractors.hpp) are rendered into rgb, depth
//            and the label image, so they occlude in mask_visib and visib_fract, but they are not
//            in scene_gt.json / scene_gt_info.json / test_targets; each scene's props and how
//            every ground-truth object rests are in test/<scene>/scene_props.json (not BOP).
#include <filesystem>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/color_renderer.hpp"
#include "sand/engine/context.hpp"
#include "sand/engine/mesh.hpp"
#include "sand/synth/distractors.hpp"
#include "sand/synth/hard_layout.hpp"
#include "sand/synth/object_set.hpp"
#include "sand/synth/placement.hpp"
#include "sand/synth/sensor_model.hpp"
#include "sand/synth/tabletop.hpp"

namespace sand::synth {

enum class Preset { standard, hard };  // "default", "hard"
const char* preset_name(Preset p);
// "default" or "hard"; throws sand::Error naming the choices otherwise.
Preset parse_preset(const std::string& name);

struct GeneratorOptions {
  Preset preset = Preset::standard;
  HardOptions hard;                   // used by the hard preset only
  uint64_t seed = 1;
  int scenes = 30, views = 1;
  int min_objects = 3, max_objects = 8;
  int width = 640, height = 480;      // intrinsics: kinect_intrinsics(width, height)
  CameraOptions camera;
  SensorModelParams sensor;
  PlacementOptions placement;
  double rgb_noise = 2.0;             // std-dev, 8-bit units
  double rgb_blur_px = 0.6;           // Gaussian std-dev, pixels (0 = off)
  int texture_size = 1024;            // table texture texels
  double depth_scale = 0.1;           // mm per depth unit
};

// How colour + depth + labels are rendered: the GPU ColorRenderer or the CPU reference.
class SceneRenderer {
 public:
  virtual ~SceneRenderer() = default;
  // The meshes of the renders that follow (the span must stay alive until the next call).
  virtual void set_meshes(std::span<const Mesh> meshes) = 0;
  virtual ColorImage render(const Intrinsics& K, std::span<const SceneObject> objects, const Lighting& lighting,
                            const ColorRenderOptions& options) = 0;
};
std::unique_ptr<SceneRenderer> cpu_scene_renderer();
std::unique_ptr<SceneRenderer> gpu_scene_renderer(const Context& ctx, int max_width, int max_height);

struct ObjectGt {
  int obj_id = 0;
  glm::dmat4 T_cam_obj{1.0};
  glm::ivec4 bbox_obj{-1}, bbox_visib{-1};  // x, y, w, h
  int px_count_all = 0, px_count_valid = 0, px_count_visib = 0;
  double visib_fract = 0;
};

struct ViewResult {
  int im_id = 0;
  std::vector<ObjectGt> gt;
};

struct SceneResult {
  int scene_id = 0;
  std::vector<ViewResult> views;
};

class SceneGenerator {
 public:
  // Loads the meshes and finds their stable poses. Throws sand::Error for bad options (naming
  // them) or unreadable models.
  SceneGenerator(std::vector<ObjectSpec> set, GeneratorOptions options);

  // Creates `out` and writes models/, models_eval/, camera.json, generator.json. Throws
  // sand::Error if `out` cannot be created or written.
  void begin(const std::filesystem::path& out) const;
  // Generates and writes scene `scene` (all its views) into out/test/<scene>.
  SceneResult write_scene(int scene, const std::filesystem::path& out, SceneRenderer& renderer);
  // test_targets_bop19.json from the scenes written.
  void finish(const std::filesystem::path& out, std::span<const SceneResult> scenes) const;

  const GeneratorOptions& options() const { return options_; }
  const std::vector<ObjectSpec>& objects() const { return set_; }
  const std::vector<std::vector<StablePose>>& stable_poses() const { return poses_; }
  // The object meshes, per object of the set.
  std::span<const Mesh> meshes() const { return std::span(scene_meshes_).subspan(kRoomMeshes, set_.size()); }

  // The scene's placements in the table frame (for tests: the same draw as write_scene).
  struct Layout {
    std::vector<size_t> models;          // indices into objects()
    std::vector<Placement> placements;
    glm::dvec2 centre{0.0};
    double radius = 0;
    // The hard preset's (empty / all on the table for the default one): per placement how it
    // rests, the props and the view direction (hard_layout.hpp).
    std::vector<Rest> rests;
    std::vector<Primitive> props;
    double view_azimuth = 0, view_elevation = 0;
  };
  Layout layout(int scene) const;

 private:
  std::vector<ObjectSpec> set_;
  GeneratorOptions options_;
  static constexpr size_t kRoomMeshes = 3;     // table, floor, walls (tabletop.hpp)
  std::vector<std::vector<StablePose>> poses_;  // per object of the set
  std::vector<Mesh> scene_meshes_;              // the room's meshes, every object's, the scene's props
};

}  // namespace sand::synth
