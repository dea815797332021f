#pragma once
// Procedural scene props of the hard preset (scene_writer.hpp, hard_layout.hpp): boxes and upright
// cylinders with procedural textures that are NOT objects of the dataset. They are rendered into
// the colour, depth and label images (so they occlude objects and lower visib_fract) but never
// written to scene_gt.json.
//
// Frames: a primitive's frame has its origin at the centre of its base, z up; T_table_prim is
// primitive -> table (world, z up, table top at z = 0, metres). Primitives only stand upright
// (a rotation about z), so the base is horizontal and the top face is the plane z = top(p).
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/mesh.hpp"
#include "sand/synth/placement.hpp"
#include "sand/synth/random.hpp"

namespace sand::synth {

struct Primitive {
  enum class Shape { box, cylinder };
  // What it is there for: a free distractor among the objects, a box an object rests on, a box
  // an object leans against, or an occluder between the cameras and the objects.
  enum class Role { distractor, support, wall, occluder };
  Shape shape = Shape::box;
  Role role = Role::distractor;
  // box: full extents along its own x, y, z; cylinder: diameter, diameter, height (metres).
  glm::dvec3 size{0.1};
  glm::dmat4 T_table_prim{1.0};
};

const char* to_string(Primitive::Shape s);
const char* to_string(Primitive::Role r);

// Height of the top face above the table (metres): the base's z plus size.z.
double primitive_top(const Primitive& p);

// The table-plane footprint (counter-clockwise). A cylinder's is the 32-gon circumscribed about
// its circle, so it contains the true footprint (conservative for separation tests).
Polygon primitive_footprint(const Primitive& p);

// Signed distance of the table-frame point q to the primitive's solid (metres; < 0 inside).
// Exact for boxes and cylinders.
double primitive_signed_distance(const Primitive& p, const glm::dvec3& q);

// The primitive's triangles in the table (world) frame, outward faces, with uvs and a procedural
// tiling texture (cardboard, stripes, checks, printed-label blocks or plain paint; texels drawn
// from `rng`, `texture_size` x `texture_size`). Cylinders use 32 side segments (the rendered
// surface lies inside the exact cylinder, within 0.5% of its radius).
Mesh primitive_mesh(const Primitive& p, Rng& rng, int texture_size = 256);

}  // namespace sand::synth
