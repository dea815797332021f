#pragma once
// The support: the largest plane of the observed depth (the table a tabletop scene stands on),
// found by RANSAC. Its pixels are explained by the scene, not by any object, so the filter
// counts a hypothesis's samples there as occluded, not as inliers (FilterParams::explain_support):
// a model sunk into the table, with one face in the table's plane and the rest hidden below it,
// is then confirmed nowhere (docs/benchmarks.md, "The support explains its pixels").
//
// Assumption: the largest plane of the frame is not an object of the set. A frame that an object's
// face fills more than the table would lose that face's support; `min_fraction` keeps frames
// without a dominant plane unclaimed.
//
// Units: metres; the plane is n . X + d = 0 in camera coordinates with |n| = 1 and d >= 0 (d is the
// camera's distance to the plane, n points from the plane towards the camera).
#include <cstdint>
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/camera.hpp"
#include "sand/engine/cpu_raster.hpp"

namespace sand {

struct SupportParams {
  double distance = 0.01;     // metres: a point within this of the plane is on it (the filter's epsilon)
  double min_fraction = 0.2;  // the plane must hold at least this fraction of the valid depth pixels
  // RANSAC draws of three points: a plane of 20 % of the sample is drawn at least once with
  // probability 1 - (1 - 0.2^3)^1024 > 0.9997.
  uint32_t iterations = 1024;
  uint32_t stride = 4;        // pixels: the RANSAC sample is every stride-th pixel of every stride-th row
  uint64_t seed = 1;          // the draws' seed (Philox): the same frame gives the same plane
};

struct SupportPlane {
  bool found = false;         // false: no plane holds min_fraction of the valid depth
  glm::dvec3 normal{0, 0, 1};
  double offset = 0;          // d of n . X + d = 0, metres (>= 0)
  double fraction = 0;        // of the valid depth pixels (full resolution) within `distance`
  uint32_t pixels = 0;        // how many pixels that is
};

// The largest plane: the three-point RANSAC plane with the most sampled points within `distance`,
// refitted by least squares to those points (twice). Deterministic for a given frame and params.
// Throws sand::Error when the depth image does not match the intrinsics' size.
SupportPlane find_support_plane(const DepthImage& depth, const Intrinsics& K, const SupportParams& params = {});

// Whether a sphere (centre in camera coordinates, radius; metres) lies entirely on the far side of
// a found plane, i.e. under the table: n . c + d + radius < 0. An object of a tabletop scene stands
// on the support or on other objects, so a place under it is the floor or a table leg seen past the
// table's edge (FilterParams::explain_support). False when the plane was not found.
bool below_support(const SupportPlane& plane, const glm::dvec3& centre, double radius);

// Per pixel (row-major, the depth image's size): 1 where the depth is valid and its back-projected
// point lies within `distance` of the plane; all 0 when the plane was not found.
std::vector<uint8_t> support_mask(const DepthImage& depth, const Intrinsics& K, const SupportPlane& plane, double distance);

}  // namespace sand
