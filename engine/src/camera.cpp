#include "sand/engine/camera.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace sand {

Window full_window(const Intrinsics& K) {
  if (K.width <= 0 || K.height <= 0) {
    throw std::invalid_argument("full_window: image size must be positive, got " +
                                std::to_string(K.width) + "x" + std::to_string(K.height));
  }
  // Pixel i covers [i - 0.5, i + 0.5), so the image starts half a pixel before pixel 0.
  return Window{-0.5, -0.5, static_cast<double>(K.width), static_cast<double>(K.height)};
}

PinholeCamera crop_camera(const PinholeCamera& K, const Window& win, int T) {
  if (T <= 0) throw std::invalid_argument("crop_camera: tile size must be positive");
  if (!(win.w > 0.0) || !(win.h > 0.0) || !std::isfinite(win.w) || !std::isfinite(win.h) ||
      !std::isfinite(win.u0) || !std::isfinite(win.v0)) {
    throw std::invalid_argument("crop_camera: window must be finite and non-empty");
  }
  // Sample a sits at u = u0 + (a + 0.5) w / T, i.e. a = (u - u0) T / w - 0.5. Substituting
  // u = fx x / z + cx gives a pinhole camera again, with these parameters.
  const double sx = T / win.w;
  const double sy = T / win.h;
  PinholeCamera out;
  out.fx = K.fx * sx;
  out.fy = K.fy * sy;
  out.cx = (K.cx - win.u0) * sx - 0.5;
  out.cy = (K.cy - win.v0) * sy - 0.5;
  return out;
}

glm::dvec2 project(const PinholeCamera& K, const glm::dvec3& p_cam) {
  if (!(p_cam.z > 0.0)) {
    throw std::invalid_argument("project: point must be in front of the camera (z > 0), got z = " +
                                std::to_string(p_cam.z));
  }
  return {K.fx * p_cam.x / p_cam.z + K.cx, K.fy * p_cam.y / p_cam.z + K.cy};
}

}  // namespace sand
