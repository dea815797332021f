#pragma once
// The hard preset's arrangement (`sand make-scenes --preset hard`): objects stacked on objects
// (up to max_stack_level levels) and on boxes, objects leaning against boxes and against each
// other, free distractor props (boxes, cylinders, small clutter) among them, and tall occluders
// between the cameras and the objects. Props are distractors.hpp primitives: rendered, never
// ground truth.
//
// Frames and units as placement.hpp: table frame z up, table top z = 0, metres, T_table_obj.
//
// What "physically resting" means here (quasi-static rigid bodies, gravity along -z; every test
// below is exact on the vertices, so it is conservative for the true surfaces):
//  * on the table: a stable pose of placement.hpp (centre of mass above the contact polygon),
//    lowest vertex at z = 0.
//  * on a box (Rest::on_primitive): the same stable pose with its lowest vertex at the box's top
//    height h and its whole footprint inside the top face shrunk by a margin (>= 5 mm), so it is
//    supported exactly as on the table. No interpenetration: the plane z = h separates them.
//  * on an object (Rest::on_object): the upper object in a stable pose with its lowest vertex at
//    H = the lower object's highest vertex. The plane z = H separates them (no interpenetration).
//    Contacts are taken as the lower's vertices within contact_tolerance of H that lie under the
//    upper's near-plane vertices' hull, and the upper's vertices within contact_tolerance of H over
//    the lower's near-plane hull; the upper's centre of mass must project inside the hull of those
//    contacts by support_margin (static equilibrium on a flat patch). Simplification: a scanned
//    surface within contact_tolerance (1 mm) of the plane counts as touching it.
//    The lower is an object on the table, on a box or on another object, whose group holds no
//    leaning object and which carries nothing yet, as long as the upper's level stays within
//    max_stack_level (Rest::level: the table's objects are level 1, a box counts as a level, so
//    an object on a box is level 2, on an object one above the lower; 3 by default: an object on
//    an object on an object, or on an object on a box). Each object carries at most one other;
//    the plane z = H of each level lies above everything below it, so a stack never
//    interpenetrates itself.
//  * leaning against a box (Rest::leaning): a stable pose turned so that one edge of its
//    contact polygon faces a wall-like box, tilted about that edge towards the box by an angle
//    past its tipping angle (tilt_draw: 1-20 degrees past it, at most 85), then moved until
//    its lowest vertex is at z = 0 and its most box-ward vertex touches the box's face plane
//    (every vertex on the object's side of it, so no interpenetration). Equilibrium of the
//    planar problem with a frictionless wall and friction `friction` at the foot: the foot is
//    the band of vertices within contact_tolerance of the table (a line contact, < 1 cm across
//    as scanned edges are rounded, >= 1 cm along the face); the centre of mass lies beyond
//    every foot point towards the wall by > 3 mm (gravity turns it into the wall), and its
//    distance d from the farthest foot point satisfies d <= friction x (height of the lowest
//    wall contact) (the foot does not slide); the foot spans the centre of mass and the wall
//    contacts' mean position along the face, and the wall contact is on the face, >= 1 cm
//    below the box's top edge.
//  * leaning against an object (Rest::leaning_on_object): the same tilted draw (tilt_draw), and a
//    table-standing object B (in its stable pose, a random yaw, centred along the face within the
//    middle half of the foot) set apart on the side it leans towards, then moved horizontally
//    towards it until the meshes first touch (sweep_contact: exact on the two triangle meshes,
//    vertex-face both ways and edge-edge), stopped 0.02 mm short of the contact, so the two
//    never interpenetrate. Contacts: every sweep hit within 0.05 mm of the first (the surfaces
//    that touch; within contact_tolerance a curved scan's whole patch would count), each with
//    the contact normal of its face (edge-edge: the edges' common normal). Kept
//    only in equilibrium, for every contact alone (the planar problem of the box, with the
//    contact's own normal: frictionless contact force along it, friction `friction` at the foot):
//    the normal within lean_contact_max_angle_deg (15) of horizontal and of the push direction, the
//    contact >= 1 cm above the table, the same foot (a line >= 1 cm spanning the centre of mass
//    and the contacts' mean position along the face, the centre of mass > 3 mm beyond it), a
//    positive contact force, a non-negative foot force, and the foot's friction bound
//    |horizontal force| <= friction x (normal force) at both ends of the foot band. For a
//    horizontal normal this is d <= friction x (contact height), the box's rule. B itself is
//    assumed not to tip or slide under the push (masses are not modelled; see docs/synthetic.md).
//    Which support: with probability lean_on_object_share a leaning object tries the
//    table-standing objects that nothing rests on or leans against yet (uniformly among them,
//    40 draws), and falls back to a box when none is in equilibrium; otherwise (and after that
//    fallback) it leans on a box as before; when no box draw works either it stands on the table.
//  * props stand upright on the table (boxes on a face, cylinders on a cap), except the occluder
//    bars, which hang (their mount is outside the scene).
// The layout also draws the scene's view direction (uniform azimuth, elevation uniform in the
// camera's limits); every view of the scene looks from near it (sample_hard_camera), so the
// occluders placed across it stay between the cameras and the objects in a static scene.
// Between separate groups (an object or stack with its supports) footprints are apart by min_gap,
// as in placement.hpp; so are occluders from everything.
#include <span>
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/mesh.hpp"
#include "sand/synth/distractors.hpp"
#include "sand/synth/placement.hpp"
#include "sand/synth/random.hpp"
#include "sand/synth/tabletop.hpp"

namespace sand::synth {

struct HardOptions {
  // Free props among the objects, uniform in [min, max]: 45% boxes (4-14 cm wide, 3-14 cm tall),
  // 35% cylinders (4-10 cm across, 5-15 cm tall), 20% small clutter (2-5 cm). A box that carries
  // an object is 2-8 cm tall, 0.5-4 cm wider than the object's footprint on every side.
  int min_distractors = 4, max_distractors = 8;
  double stack_probability = 0.2;  // an object rests on another object (if one fits) or on a box
  double lean_probability = 0.2;   // an object leans against an object or a box (if its shape allows)
  double lean_on_object_share = 0.5;  // of the leaning ones: try an object as the support first
  int max_stack_level = 3;         // highest Rest::level of a stacked object (2: one object on another)
  // Occluders across the scene's line of sight (HardLayout::view_azimuth, view_elevation): upright
  // poles (cylinders) and boards (thin boxes) standing on the table, or horizontal bars hanging
  // across the view (a shelf edge, a rail: their mount is not modelled), between min_gap and
  // max_gap (metres) in front of the objects' and props' footprints, shifted sideways by up to
  // 0.6 x the clutter's extent. Their top (a bar's middle) is `reach` (metres, uniform in
  // [min, max]; negative: below) above the central line of sight to the clutter's centre where
  // they stand, so they cover the near part of the clutter in the image, but no higher than
  // occluder_max_height. Width: pole diameter, board width, bar thickness (metres). Bars are
  // bar_probability of them, poles and boards share the rest equally.
  // The defaults give --seed 1 --scenes 30 a median visib_fract of about 0.7 with about a quarter
  // under 0.5 (docs/synthetic.md).
  int min_occluders = 3, max_occluders = 4;
  double occluder_min_reach = -0.10, occluder_max_reach = 0.10, occluder_max_height = 0.5;
  double occluder_min_width = 0.01, occluder_max_width = 0.03;
  double occluder_min_gap = 0.02, occluder_max_gap = 0.12;
  double bar_probability = 0.5;
  double bar_min_length = 0.25, bar_max_length = 0.6;
  // Cameras (CameraOptions for distance, elevation limits, roll) look from within these of the
  // scene's view direction (degrees in azimuth and elevation).
  double view_spread_deg = 20, view_elevation_spread_deg = 8;
  // Scatter disc area / the groups' footprint area sum (PlacementOptions::spread for this preset).
  double spread = 0.8;
  double camera_clearance = 0.1;   // metres from the eye to any prop (else the view is redrawn)
  double friction = 0.5;           // foot friction coefficient of the leaning test
  double contact_tolerance = 0.001;  // metres: a surface this close to a contact plane touches it
  double support_margin = 0.002;   // metres the centre of mass lies inside a support polygon
  double lean_contact_max_angle_deg = 15;  // a leaning object's contact normal from horizontal
};

struct Rest {
  enum class Kind { table, on_primitive, on_object, leaning, leaning_on_object };
  Kind kind = Kind::table;
  // on_primitive, leaning: index into primitives; on_object, leaning_on_object: into placements
  size_t support = 0;
  double height = 0;   // z of the plane it rests on (0 for the table and leaning)
  int level = 1;       // stack level: 1 on the table (standing or leaning), 2 on a box, lower's + 1 on an object
};
// "table", "on_box", "on_object", "leans_on_box", "leans_on_object" (scene_props.json).
const char* to_string(Rest::Kind k);

// How far the mesh `moving` (at T_moving, table frame) can move along the unit direction `dir`
// before it first touches `fixed` (at T_fixed), exactly on the two triangle meshes: the least of
// every vertex of `moving` cast along dir against the triangles of `fixed`, every vertex of
// `fixed` cast against -dir on the triangles of `moving`, and every edge of one swept against
// every edge of the other (the three ways two polyhedra first meet). Candidates are found in a
// uniform grid over the plane across dir. The two are assumed apart at the start (distance >= 0).
struct SweepContact {
  glm::dvec3 point{0.0};   // table frame, with `moving` moved by SweepResult::distance
  glm::dvec3 normal{0.0};  // unit; the frictionless force `fixed` exerts on `moving` (dot(normal, dir) <= 0)
  double distance = 0;     // of this contact's hit (>= SweepResult::distance)
};
struct SweepResult {
  bool hit = false;        // false: `moving` passes `fixed` without touching it
  double distance = 0;     // metres along dir to the first contact
  std::vector<SweepContact> contacts;  // every hit within `tolerance` of the first
};
SweepResult sweep_contact(const Mesh& moving, const glm::dmat4& T_moving, const Mesh& fixed, const glm::dmat4& T_fixed,
                          glm::dvec3 dir, double tolerance);

struct HardLayout {
  std::vector<Placement> placements;  // one per model, in the models' order
  std::vector<Rest> rests;            // per placement
  std::vector<Primitive> primitives;  // supports, walls, distractors and occluders
  double view_azimuth = 0, view_elevation = 0;  // radians: the scene's view direction, from centre
  glm::dvec2 centre{0.0};             // centroid of the objects' footprints
  double radius = 0;                  // of every footprint (objects and props) about centre
};

// Places one object per entry of `models` (indices into `meshes`, in that order) and the props.
// Deterministic in `rng`. Throws std::invalid_argument for a model index out of range.
HardLayout place_hard(std::span<const Mesh> meshes, std::span<const std::vector<StablePose>> poses,
                      std::span<const size_t> models, Rng& rng, const PlacementOptions& placement,
                      const CameraOptions& camera, const HardOptions& options);

// T_cam_world of a camera as sample_camera (roll, target jitter from `camera`) but from within
// view_spread_deg in azimuth and view_elevation_spread_deg in elevation (clamped to the camera's
// limits) of the scene's view direction, its distance uniform from the least that puts the eye
// horizontally camera_clearance beyond every occluder (at least min_distance, at most
// max_distance) to max_distance; redrawn (up to 100 times) while the eye is closer than
// camera_clearance to one of `props`.
glm::dmat4 sample_hard_camera(Rng& rng, std::span<const Primitive> props, double view_azimuth, double view_elevation,
                              glm::dvec3 target, const CameraOptions& camera, const HardOptions& options);

}  // namespace sand::synth
