// Camera conventions: full_window, crop_camera (tile sample grid) and project.
#include <doctest/doctest.h>

#include <stdexcept>

#include "sand/engine/camera.hpp"

using namespace sand;

namespace {
const PinholeCamera kCam{1066.778, 1067.487, 312.9869, 241.3109};
}

TEST_CASE("full_window covers the image from pixel edge to pixel edge") {
  const Window w = full_window(Intrinsics{kCam, 640, 480});
  CHECK(w.u0 == -0.5);
  CHECK(w.v0 == -0.5);
  CHECK(w.w == 640.0);
  CHECK(w.h == 480.0);
  CHECK_THROWS_AS(full_window(Intrinsics{kCam, 0, 480}), std::invalid_argument);
}

TEST_CASE("project is the OpenCV pinhole model") {
  const glm::dvec2 uv = project(kCam, {0.1, -0.05, 0.5});
  CHECK(uv.x == doctest::Approx(kCam.fx * 0.2 + kCam.cx).epsilon(1e-12));
  CHECK(uv.y == doctest::Approx(kCam.fy * -0.1 + kCam.cy).epsilon(1e-12));
  CHECK_THROWS_AS(project(kCam, {0.0, 0.0, 0.0}), std::invalid_argument);
  CHECK_THROWS_AS(project(kCam, {0.0, 0.0, -1.0}), std::invalid_argument);
}

TEST_CASE("crop_camera maps image points to tile sample coordinates") {
  const Window win{201.25, 97.5, 150.0, 90.0};  // not square, not pixel-aligned
  const int T = 64;
  const PinholeCamera tile = crop_camera(kCam, win, T);
  for (const glm::dvec3 p :
       {glm::dvec3{0.0, 0.0, 0.7}, glm::dvec3{-0.08, 0.03, 0.6}, glm::dvec3{0.02, -0.11, 1.3}}) {
    const glm::dvec2 img = project(kCam, p);
    // Inverse of u = u0 + (a + 0.5) w / T.
    const double a = (img.x - win.u0) * T / win.w - 0.5;
    const double b = (img.y - win.v0) * T / win.h - 0.5;
    const glm::dvec2 t = project(tile, p);
    CHECK(t.x == doctest::Approx(a).epsilon(1e-12));
    CHECK(t.y == doctest::Approx(b).epsilon(1e-12));
  }
  SUBCASE("the window's corners are the outer edges of the corner samples") {
    // The image point (u0, v0) is half a sample before sample 0.
    const double z = 0.8;
    const glm::dvec3 corner{(win.u0 - kCam.cx) * z / kCam.fx, (win.v0 - kCam.cy) * z / kCam.fy, z};
    const glm::dvec2 t = project(tile, corner);
    CHECK(t.x == doctest::Approx(-0.5));
    CHECK(t.y == doctest::Approx(-0.5));
  }
  SUBCASE("a full-image window with T = width is the identity") {
    const PinholeCamera same = crop_camera(kCam, full_window(Intrinsics{kCam, 640, 640}), 640);
    CHECK(same.fx == doctest::Approx(kCam.fx));
    CHECK(same.cx == doctest::Approx(kCam.cx));
    CHECK(same.cy == doctest::Approx(kCam.cy));
  }
}

TEST_CASE("crop_camera rejects empty windows and tile sizes") {
  CHECK_THROWS_AS(crop_camera(kCam, Window{0, 0, 10, 10}, 0), std::invalid_argument);
  CHECK_THROWS_AS(crop_camera(kCam, Window{0, 0, 10, 10}, -4), std::invalid_argument);
  CHECK_THROWS_AS(crop_camera(kCam, Window{0, 0, 0, 10}, 8), std::invalid_argument);
  CHECK_THROWS_AS(crop_camera(kCam, Window{0, 0, 10, -1}, 8), std::invalid_argument);
}
