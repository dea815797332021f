#pragma once
// Objects resting on a table: stable resting poses of a rigid model and a cluttered,
// non-interpenetrating arrangement of several models.
//
// Frames: the table frame has z up and the table top at z = 0 (metres). A placement's pose is
// T_table_obj (object -> table).
//
// Stable poses (quasi-static model; Goldberg, Mirtich, Zhuang, Craig, Carlisle, Canny, "Part pose
// statistics: estimators and experiments", IEEE T-RA 15(5), 1999): an object dropped gently
// rolls downhill on the height h(u) of its centre of mass c above its lowest point, as a function
// of the up direction u in the object frame: h(u) = c.u - min_v v.u over the vertices v (the
// convex hull's support function, so no hull is built). Stable poses are the local minima of h on the sphere; the probability of each is the
// share of directions whose steepest descent ends there (its basin). Directions are a Fibonacci
// lattice of `directions` points with 8 neighbours each; every minimum is then refined by a
// pattern search to about 0.01 degrees, so the object sits flat on a face (or rocks on an edge
// or vertex only where the model's hull has no face there).
// c is the volume centroid of the mesh (signed tetrahedra), the surface (area) centroid if the
// mesh is too open for a volume.
#include <span>
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/mesh.hpp"
#include "sand/synth/random.hpp"

namespace sand::synth {

struct StablePose {
  glm::dvec3 up{0, 0, 1};   // object-frame direction that points up (unit)
  double probability = 0;   // share of the quasi-static basins; the poses' sum is 1
  double height = 0;        // height of the centre of mass above the table (metres)
};

struct StablePoseOptions {
  int directions = 4000;            // Fibonacci lattice size
  double min_probability = 0.005;   // poses with a smaller basin are dropped (then renormalised)
};

glm::dvec3 centre_of_mass(const Mesh& mesh);

// One of `poses` (non-empty) drawn by probability: one uniform draw of `rng`.
const StablePose& draw_stable_pose(std::span<const StablePose> poses, Rng& rng);

// Sorted by decreasing probability. Throws std::invalid_argument for an empty mesh.
std::vector<StablePose> stable_poses(const Mesh& mesh, const StablePoseOptions& options = {});

// A convex polygon of the table plane (x, y metres, counter-clockwise).
using Polygon = std::vector<glm::dvec2>;

Polygon convex_hull_2d(std::vector<glm::dvec2> points);
// Signed-distance separation of two convex polygons (separating-axis test): > 0 is the gap
// between them along the best axis, <= 0 means they overlap.
double polygon_separation(const Polygon& a, const Polygon& b);
double polygon_area(const Polygon& p);
// The mean of the polygon's vertices (the origin for an empty one).
glm::dvec2 polygon_centroid(const Polygon& p);

// The pose on the table of `mesh` resting on `pose`, turned by `yaw` (radians, about table z) and
// moved to (x, y): the lowest vertex is exactly at z = 0.
glm::dmat4 resting_pose(const Mesh& mesh, const StablePose& pose, double yaw, glm::dvec2 xy);

// Footprint: the convex hull of the mesh's vertices projected onto the table at T_table_obj.
Polygon footprint(const Mesh& mesh, const glm::dmat4& T_table_obj);

struct PlacementOptions {
  double min_gap = 0.002;        // metres between footprints (conservative non-interpenetration)
  double spread = 0.8;           // scatter disc area = spread x the objects' footprint area sum
                                 // (< 1: the disc grows until they fit: tight clutter)
  int attempts = 300;            // per object before the disc grows by 10%
};

struct Placement {
  size_t model = 0;               // index into the models span
  glm::dmat4 T_table_obj{1.0};
  Polygon footprint;
};

// Places one object per entry of `models` (indices into `meshes`, in that order) resting in one of
// its stable poses (drawn by probability), uniform yaw, uniformly in a disc around the origin,
// rejected while its footprint comes closer than min_gap to an earlier one's. Footprints are
// convex, so disjoint footprints mean disjoint objects. Deterministic in `rng`.
std::vector<Placement> place_objects(std::span<const Mesh> meshes,
                                     std::span<const std::vector<StablePose>> poses,
                                     std::span<const size_t> models, Rng& rng,
                                     const PlacementOptions& options = {});

}  // namespace sand::synth
