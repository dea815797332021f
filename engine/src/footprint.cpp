#include "sand/engine/footprint.hpp"

#include <algorithm>

namespace sand {

namespace {
// Bounds of x/z over a sphere with centre coordinate x and depth z (z - r >= z_near > 0):
// numerator and denominator are bounded separately, picking the denominator by sign.
double upper_ratio(double x, double z, double r) {
  const double num = x + r;
  return num / (num >= 0 ? z - r : z + r);
}
double lower_ratio(double x, double z, double r) {
  const double num = x - r;
  return num / (num <= 0 ? z - r : z + r);
}
}  // namespace

std::optional<Window> sphere_window(const PinholeCamera& cam, const glm::mat4& T_cam_obj,
                                    const BoundingSphere& sphere, double margin, double z_near) {
  const glm::dvec3 c = glm::dvec3(T_cam_obj * glm::vec4(sphere.centre, 1.0f));
  const double r = sphere.radius;
  if (c.z - r < z_near) return std::nullopt;
  const double u_lo = cam.fx * lower_ratio(c.x, c.z, r) + cam.cx;
  const double u_hi = cam.fx * upper_ratio(c.x, c.z, r) + cam.cx;
  const double v_lo = cam.fy * lower_ratio(c.y, c.z, r) + cam.cy;
  const double v_hi = cam.fy * upper_ratio(c.y, c.z, r) + cam.cy;
  const double w = u_hi - u_lo, h = v_hi - v_lo;
  return Window{u_lo - margin * w, v_lo - margin * h, w * (1 + 2 * margin), h * (1 + 2 * margin)};
}

Window square_window(const Window& win) {
  const double side = std::max(win.w, win.h);
  return Window{win.u0 + 0.5 * (win.w - side), win.v0 + 0.5 * (win.h - side), side, side};
}

}  // namespace sand
