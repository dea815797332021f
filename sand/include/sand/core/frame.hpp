#pragma once
// An observed RGB-D frame with its camera, and its ground truth where a dataset has one: what
// both stages read. Units: metres and pixels.
#include <vector>

#include <glm/glm.hpp>
#include <opencv2/core.hpp>

#include "sand/engine/camera.hpp"
#include "sand/engine/cpu_raster.hpp"

namespace sand {

struct GtPose {
  int obj_id = 0;
  glm::mat4 T_cam_obj{1.0f};  // metres
};

struct Frame {
  int scene = 0, im_id = 0;
  Intrinsics K;
  double depth_scale = 1.0;          // mm per depth unit, as in scene_camera.json (1 if absent)
  DepthImage depth;                  // metres, 0 = invalid
  cv::Mat rgb;                       // CV_8UC3, BGR (OpenCV order)
  std::vector<GtPose> gt;            // from scene_gt.json, empty if the scene has none (a frame
                                     // missing from an existing scene_gt.json throws)
  std::vector<cv::Mat> mask_visib;   // CV_8U per gt entry if mask_visib/ has it, else empty Mat
};

}  // namespace sand
