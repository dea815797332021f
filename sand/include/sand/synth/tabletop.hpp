#pragma once
// The static part of a synthetic tabletop scene and its cameras and lights: a table with a
// procedural wood or laminate top, legs, a floor and the walls of a room (so that a camera looking
// down at 20 degrees still sees surfaces above the table's far edge), a Kinect-like camera looking
// at the objects, and ambient plus one or two directional lights.
//
// Frames: world = table frame (z up, table top at z = 0, metres). Meshes are built directly in the
// world frame (their pose is the identity). Cameras are T_cam_world (world -> camera, OpenCV axes).
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/camera.hpp"
#include "sand/engine/color_renderer.hpp"
#include "sand/engine/mesh.hpp"
#include "sand/synth/random.hpp"

namespace sand::synth {

// The LINEMOD / LM-O Kinect's intrinsics (BOP lm camera.json: fx 572.4114, fy 573.57043,
// cx 325.2611, cy 242.04899 at 640x480; Hinterstoisser et al., ACCV 2012), scaled to width x
// height (focal lengths and principal point scale with the image).
Intrinsics kinect_intrinsics(int width = 640, int height = 480);

struct Room {
  std::vector<Mesh> meshes;  // table (top, edges, legs), floor, walls + ceiling; world frame
  glm::dvec2 table_min{0.0}, table_max{0.0};  // table top extent (metres)
};

// A room around a table whose top covers the disc of `objects_radius` (metres) around `centre`
// with a margin, textures drawn from `rng` (wood, laminate, plain tints; tiles or carpet floors;
// painted walls). Texture resolution `texture_size` texels for the table (1024 by default).
Room make_room(Rng& rng, glm::dvec2 centre, double objects_radius, int texture_size = 1024);

struct CameraOptions {
  double min_distance = 0.5, max_distance = 1.3;             // metres, camera to target
  double min_elevation_deg = 20, max_elevation_deg = 70;     // view ray below the horizontal
  double max_roll_deg = 5;                                   // uniform in [-max, max]
  double target_jitter = 0.02;                               // metres, N(0, s) on the target xy
};

// T_cam_world of a camera at a uniform distance, elevation and azimuth around `target`
// (jittered), looking at it, rolled a little.
glm::dmat4 sample_camera(Rng& rng, glm::dvec3 target, const CameraOptions& options = {});

// The camera that looks from `eye` at `target` with world z up in the image's upward direction,
// then rolled by `roll` radians about its optical axis.
glm::dmat4 look_at(glm::dvec3 eye, glm::dvec3 target, double roll = 0.0);

// Lights in the world frame: ambient plus 1-2 directional lights from above with random colour
// temperature and strength.
struct WorldLighting {
  glm::vec3 ambient{0.3f};
  std::vector<Light> lights;  // directional, vector = direction of travel in the world frame
};
WorldLighting sample_lighting(Rng& rng);
Lighting to_camera(const WorldLighting& world, const glm::dmat4& T_cam_world);

}  // namespace sand::synth
