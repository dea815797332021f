#pragma once
// Pinhole cameras, image windows and the tile grid.
//
// Conventions (the same as OpenCV and BOP):
// - Camera frame: x right, y down, z forward (metres). Poses are T_cam_obj (object -> camera).
// - Image coordinates are continuous; the centre of pixel (i, j) is at (i, j), so pixel i covers
//   [i - 0.5, i + 0.5). A point (x, y, z) projects to u = fx x / z + cx, v = fy y / z + cy.
// - A Window is an axis-aligned rectangle of the image, [u0, u0 + w) x [v0, v0 + h), in those
//   coordinates. A T x T tile samples it at the centres of a regular T x T grid: sample (a, b)
//   sits at u = u0 + (a + 0.5) w / T, v = v0 + (b + 0.5) h / T.
#include <glm/glm.hpp>

namespace sand {

struct PinholeCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;  // pixels
};

// Camera intrinsics with the image size they belong to.
struct Intrinsics {
  PinholeCamera cam;
  int width = 0, height = 0;  // pixels
};

struct Window {
  double u0 = 0, v0 = 0, w = 0, h = 0;  // image coordinates (pixels), see above
};

// The whole image as a window: [-0.5, W - 0.5) x [-0.5, H - 0.5). Throws std::invalid_argument
// for a non-positive image size.
Window full_window(const Intrinsics& K);

// The pinhole camera of a T x T tile over `win`: a point projects to tile sample coordinates
// (a, b) with the tile's sample (a, b) centred at integer (a, b). Throws std::invalid_argument
// for an empty window or T == 0.
PinholeCamera crop_camera(const PinholeCamera& K, const Window& win, int T);

// Projects a camera-frame point (metres) to image coordinates (pixels). Throws
// std::invalid_argument unless z > 0.
glm::dvec2 project(const PinholeCamera& K, const glm::dvec3& p_cam);

}  // namespace sand
