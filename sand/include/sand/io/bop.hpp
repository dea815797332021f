#pragma once
// Reading datasets in the BOP layout: models/ (obj_XXXXXX.{ply,glb}, models_info.json),
// optional models_eval/, test/<scene>/{rgb,depth,mask_visib}/, scene_camera.json, scene_gt.json,
// optional scene_gt_info.json. Units on the way out: metres and pixels; BOP stores t in mm,
// depth as uint16 * depth_scale mm. Missing or malformed files throw sand::Error naming the file
// (and the key or value that is wrong): cam_K must be [fx, 0, cx, 0, fy, cy, 0, 0, 1], cam_R_m2c a
// rotation (R^T R = I within 1e-2), cam_t_m2c within single precision, obj_id a whole number >= 0,
// depth a 16-bit single-channel PNG of the RGB image's size (3 or 4 channels are refused, not
// made grey), every image decodable; a missing mask_visib file is an empty mask (no box).
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <glm/glm.hpp>
#include <opencv2/core.hpp>

#include "sand/core/frame.hpp"

namespace sand {

struct ModelInfo {
  int obj_id = 0;
  std::string name;           // "name" key if present (e.g. "009_gelatin_box"), else ""
  double diameter = 0;        // metres
  glm::dvec3 min{0.0}, size{0.0};  // bounding box (metres)
  bool symmetric = false;     // "symmetric": true, or any symmetries_discrete/continuous entry
};

// One entry of scene_gt_info.json (BOP): boxes [x, y, w, h] in pixels (w or h <= 0 when the
// object is not visible; BOP writes [-1, -1, -1, -1]), the visible fraction of its silhouette.
struct GtInfo {
  glm::dvec4 bbox_obj{-1.0}, bbox_visib{-1.0};
  double visib_fract = 0;
  bool bbox_visib_valid() const { return bbox_visib[2] > 0 && bbox_visib[3] > 0; }
};

// An id as BOP spells it in file and folder names: six digits, zero-padded (8 -> "000008").
std::string bop_id6(int id);

// The mesh file of obj_id in `folder`: obj_XXXXXX.glb, .gltf or .ply, the first that exists
// (in that order); nullopt when there is none.
std::optional<std::filesystem::path> find_model_file(const std::filesystem::path& folder, int obj_id);

class BopDataset {
 public:
  // Opens `root` (must contain models/ with models_info.json). Throws sand::Error otherwise.
  explicit BopDataset(std::filesystem::path root);

  const std::filesystem::path& root() const { return root_; }
  const std::map<int, ModelInfo>& models() const { return models_; }
  const ModelInfo& model_info(int obj_id) const;  // throws for an unknown id
  std::filesystem::path model_path(int obj_id) const;  // models/obj_%06d.{glb,gltf,ply}
  // models_eval/obj_%06d.{xyz,ply} if present.
  std::optional<std::filesystem::path> model_eval_path(int obj_id) const;
  std::filesystem::path scene_dir(int scene) const;  // test/%06d
  std::vector<int> scenes() const;
  std::vector<int> frames(int scene) const;  // image ids listed in scene_camera.json

  Frame load_frame(int scene, int im_id) const;

  // Every frame of test/<scene>/scene_gt.json: im_id -> its ground truth, in file order (the
  // index of an entry is its BOP gt id). Throws naming the file if it is missing or malformed.
  std::map<int, std::vector<GtPose>> scene_gt(int scene) const;
  // Every frame of test/<scene>/scene_gt_info.json; nullopt when the file does not exist.
  std::optional<std::map<int, std::vector<GtInfo>>> scene_gt_info(int scene) const;

 private:
  std::filesystem::path root_;
  std::map<int, ModelInfo> models_;
};

// Reads a BOP depth image: 16-bit PNG, value x depth_scale = millimetres; returns metres (0 stays
// invalid). Throws sand::Error naming the file if it is missing or not 16-bit single-channel.
DepthImage read_depth_png(const std::filesystem::path& file, double depth_scale);

// The conversion read_depth_png applies, on a decoded CV_16UC1 image (value x depth_scale = mm).
DepthImage depth_from_u16(const cv::Mat& raw, double depth_scale);

// A BOP pose (R row-major, t in mm) as T_cam_obj in metres. Throws sand::Error "<what_t> <value>
// mm is out of range" for a translation a float cannot hold in metres, and "<what_R> is not a
// rotation" when R^T R differs from I by more than 1e-2 (a corrupt or misread value, not noise).
glm::mat4 bop_pose(const std::vector<double>& R_row_major, const std::vector<double>& t_mm,
                   const std::string& what_R, const std::string& what_t);

// Reads models_info.json (diameters and extents in mm -> metres).
std::map<int, ModelInfo> read_models_info(const std::filesystem::path& file);

}  // namespace sand
