#pragma once
// Image-space footprints of posed objects: the window a hypothesis' tile must cover.
#include <optional>

#include <glm/glm.hpp>

#include "sand/engine/camera.hpp"
#include "sand/engine/mesh.hpp"

namespace sand {

// A window (pixels) that contains the projection of `sphere` (object frame) at pose T_cam_obj,
// grown on each side by `margin` times its size. Conservative: it bounds x/z and y/z over the
// sphere from its extreme x, y and z, so it may be a little larger than the exact footprint.
// Returns nullopt when part of the sphere is closer than `z_near` (metres) or behind the
// camera, where no finite window bounds it.
std::optional<Window> sphere_window(const PinholeCamera& cam, const glm::mat4& T_cam_obj,
                                    const BoundingSphere& sphere, double margin = 0.0,
                                    double z_near = 0.05);

// The smallest square window, centred on `win`, that contains it (tiles are T x T, so a square
// window samples both axes at the same pitch).
Window square_window(const Window& win);

}  // namespace sand
