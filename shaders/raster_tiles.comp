#version 460
// The compute back end of the tile renderer (TileRendererOptions::raster = compute): one workgroup
// of 8 invocations per tile, no graphics pipeline, no atomics. The 8 lanes walk the mesh's
// triangles together (one triangle at a time: its corners are uniform loads from a uniform
// buffer, its setup is done once for all lanes) and split its samples: lane l owns the tile's
// columns x = l mod 8 and keeps their nearest depth and triangle id in private arrays. Written
// for lavapipe, where storage-buffer and shared-memory accesses with per-lane addresses become
// per-lane scalar loops and both sides of a divergent branch run masked: the per-sample work here
// touches no memory, and the rare clipping path runs in a loop of its own, only when needed.
//
// Per triangle: corners to the camera in float (as render_depth.vert), projection to the tile's
// grid (sample centres at integers), corners snapped to 1/256 of a sample (Vulkan's
// subPixelPrecisionBits on lavapipe), edge functions of the snapped integers (exact in double) with
// the top-left rule, perspective-correct depth from 1/z, nearest surface wins and a tie keeps the
// earlier triangle (as the CPU reference's draw order). Triangles that leave [z_near, z_far] or a guard band
// around the tile are clipped in camera space first (Sutherland-Hodgman). Back faces are culled
// for meshes flagged closed. Reference: engine/include/sand/engine/cpu_raster.hpp (edge functions
// of the unsnapped corners in double); tests/test_tile_renderer.cpp compares the two.
#extension GL_GOOGLE_include_directive : require
#include "render_interface.h"

layout(constant_id = 0) const uint k_tile = 64;  // T
const uint k_lanes = 8;
const uint k_groups = (k_tile + k_lanes - 1u) / k_lanes;  // column groups of 8 per row
layout(local_size_x = 8) in;

layout(std430, set = 0, binding = SAND_RASTER_INSTANCES) readonly buffer Instances { InstanceData instances[]; };
// The mesh's triangles, three corners each (xyz model frame, metres), bound at the mesh's offset.
layout(std140, set = 0, binding = SAND_RASTER_CORNERS) uniform Corners { vec4 corners[SAND_RASTER_MAX_CORNERS]; };
layout(std430, set = 0, binding = SAND_RASTER_TILES) writeonly buffer Tiles { float tiles[]; };
layout(std430, set = 0, binding = SAND_RASTER_IDS) writeonly buffer Ids { uint ids[]; };
layout(push_constant) uniform Push { RenderPush pc; };

const float k_subpixel = float(1 << SAND_RASTER_SUBPIXEL_BITS);
// Corners may lie this many samples beyond the tile before the triangle is clipped: snapped
// coordinates stay below 2^21 (in 1/256 of a sample), so edge functions are integers below 2^45
// and exact in double (whose adds, compares and conversions are native where int64's are not).
const float k_guard = 4096.0;

vec4 cam;   // the tile's crop camera: fx, fy, cx, cy in the tile's grid (sample centres at integers)
bool cull;  // the mesh is closed: back faces are hidden anyway
uint lane;
float zd[k_tile * k_groups];  // 1 / depth of the nearest surface of sample (x = g * 8 + lane, y) at [y * k_groups + g], 0 = none
uint zi[k_tile * k_groups];   // its triangle index + 1

vec2 project(vec3 p) {
  precise float sx = cam.x * p.x / p.z + cam.z;
  precise float sy = cam.y * p.y / p.z + cam.w;
  return vec2(sx, sy);
}

ivec2 snap(vec2 s) { return ivec2(floor(s * k_subpixel + 0.5)); }

bool inside_guard(vec2 s) {
  float T = float(k_tile);
  return s.x >= -k_guard && s.y >= -k_guard && s.x <= T + k_guard && s.y <= T + k_guard;
}

// The CPU reference's top-left rule for a triangle of positive edge-function area (y-down grid).
bool is_top_left(ivec2 a, ivec2 b) { return (a.y == b.y && b.x > a.x) || b.y < a.y; }

double edge_at(ivec2 a, ivec2 b, ivec2 s) {
  return double(b.x - a.x) * double(s.y - a.y) - double(b.y - a.y) * double(s.x - a.x);
}

// Rasterizes one triangle (the same in every lane) into the lanes' columns. Everything that
// decides whether there is work (degenerate, back face, off the tile) only empties the sample
// range, so that no lane runs a branch the others skip.
void raster(ivec2 p0, ivec2 p1, ivec2 p2, float z0, float z1, float z2, uint id) {
  double area = edge_at(p0, p1, p2);
  bool back = area > 0.0;
  if (area < 0.0) {
    // Front face (counter-clockwise in the y-down grid, the graphics pipeline's frontFace),
    // brought to positive area like the CPU reference, which draws both faces the same way.
    ivec2 tp = p1; p1 = p2; p2 = tp;
    float tz = z1; z1 = z2; z2 = tz;
    area = -area;
  }
  int T = int(k_tile);
  const int S = 1 << SAND_RASTER_SUBPIXEL_BITS;
  int xmin = max((min(p0.x, min(p1.x, p2.x)) + S - 1) >> SAND_RASTER_SUBPIXEL_BITS, 0);
  int xmax = min(max(p0.x, max(p1.x, p2.x)) >> SAND_RASTER_SUBPIXEL_BITS, T - 1);
  int ymin = max((min(p0.y, min(p1.y, p2.y)) + S - 1) >> SAND_RASTER_SUBPIXEL_BITS, 0);
  int ymax = min(max(p0.y, max(p1.y, p2.y)) >> SAND_RASTER_SUBPIXEL_BITS, T - 1);
  if (area == 0.0 || (back && cull) || xmin > xmax) ymax = ymin - 1;  // no samples
  double b0 = is_top_left(p1, p2) ? 0.0 : 1.0;
  double b1 = is_top_left(p2, p0) ? 0.0 : 1.0;
  double b2 = is_top_left(p0, p1) ? 0.0 : 1.0;
  int g0 = xmin / int(k_lanes), g1 = xmax / int(k_lanes);
  // Edge functions at this lane's sample of group g0 in row ymin, and their steps.
  ivec2 start = ivec2(g0 * int(k_lanes) + int(lane), ymin) * S;
  double r0 = edge_at(p1, p2, start), r1 = edge_at(p2, p0, start), r2 = edge_at(p0, p1, start);
  double dx0 = -double(p2.y - p1.y) * S, dy0 = double(p2.x - p1.x) * S;
  double dx1 = -double(p0.y - p2.y) * S, dy1 = double(p0.x - p2.x) * S;
  double dx2 = -double(p1.y - p0.y) * S, dy2 = double(p1.x - p0.x) * S;
  double gx0 = dx0 * double(k_lanes), gx1 = dx1 * double(k_lanes), gx2 = dx2 * double(k_lanes);
  // 1/z is affine in the grid: the nearest surface has the largest 1/z (depth = its inverse, once,
  // when the tile is written).
  precise float inv_area = 1.0 / float(area);
  precise float iz0 = inv_area / z0, iz1 = inv_area / z1, iz2 = inv_area / z2;
  for (int y = ymin; y <= ymax; ++y) {
    double e0 = r0, e1 = r1, e2 = r2;
    for (int g = g0; g <= g1; ++g) {
      int x = g * int(k_lanes) + int(lane);
      precise float inv_z = float(e0) * iz0 + float(e1) * iz1 + float(e2) * iz2;
      uint j = uint(y) * k_groups + uint(g);
      bool covered = e0 >= b0 && e1 >= b1 && e2 >= b2 && x >= xmin && x <= xmax;
      bool nearer = covered && inv_z > zd[j];
      zd[j] = nearer ? inv_z : zd[j];
      zi[j] = nearer ? id + 1u : zi[j];
      e0 += gx0; e1 += gx1; e2 += gx2;
    }
    r0 += dy0; r1 += dy1; r2 += dy2;
  }
}

// Sutherland-Hodgman against the half-space dot(plane.xyz, p) + plane.w >= 0; the crossing point
// is interpolated from the kept corner towards the dropped one (shared edges clip identically).
// `z_plane` >= 0: the plane is z = z_plane and new corners are put exactly on it.
int clip(inout vec3 poly[10], int n, vec4 plane, float z_plane) {
  vec3 out_poly[10];
  int m = 0;
  for (int i = 0; i < n; ++i) {
    vec3 a = poly[i], b = poly[(i + 1) % n];
    float da = dot(plane.xyz, a) + plane.w, db = dot(plane.xyz, b) + plane.w;
    bool ka = da >= 0.0, kb = db >= 0.0;
    if (ka) out_poly[m++] = a;
    if (ka != kb) {
      vec3 from = ka ? a : b, to = ka ? b : a;
      float df = ka ? da : db, dt = ka ? db : da;
      vec3 c = from + (df / (df - dt)) * (to - from);
      if (z_plane >= 0.0) c.z = z_plane;
      out_poly[m++] = c;
    }
  }
  for (int i = 0; i < m; ++i) poly[i] = out_poly[i];
  return m;
}

void clip_and_raster(vec3 a, vec3 b, vec3 c, uint id, float n, float f) {
  vec3 poly[10];
  poly[0] = a; poly[1] = b; poly[2] = c;
  int m = 3;
  float T = float(k_tile);
  m = clip(poly, m, vec4(0.0, 0.0, 1.0, -n), n);
  if (m >= 3) m = clip(poly, m, vec4(0.0, 0.0, -1.0, f), f);
  // Guard band (z > 0 from here): -guard <= projected x, y <= T + guard.
  if (m >= 3) m = clip(poly, m, vec4(cam.x, 0.0, cam.z + k_guard, 0.0), -1.0);
  if (m >= 3) m = clip(poly, m, vec4(-cam.x, 0.0, T + k_guard - cam.z, 0.0), -1.0);
  if (m >= 3) m = clip(poly, m, vec4(0.0, cam.y, cam.w + k_guard, 0.0), -1.0);
  if (m >= 3) m = clip(poly, m, vec4(0.0, -cam.y, T + k_guard - cam.w, 0.0), -1.0);
  // A fan over the convex polygon; m < 3 leaves the loop empty.
  ivec2 s0 = snap(clamp(project(poly[0]), -k_guard - 1.0, T + k_guard + 1.0));
  ivec2 prev = snap(clamp(project(poly[1]), -k_guard - 1.0, T + k_guard + 1.0));
  for (int i = 2; i < m; ++i) {
    ivec2 cur = snap(clamp(project(poly[i]), -k_guard - 1.0, T + k_guard + 1.0));
    raster(s0, prev, cur, poly[0].z, poly[i - 1].z, poly[i].z, id);
    prev = cur;
  }
}

vec3 corner(mat4 M, uint c) { return (M * vec4(corners[c].xyz, 1.0)).xyz; }

void main() {
  uint k = pc.grid.z + gl_WorkGroupID.x;  // instance index
  InstanceData inst = instances[k];
  if (inst.tile.w != 0u) return;  // not rendered (a frozen object's particle): the tile keeps its contents
  uint tile = inst.tile.y;        // one column of tiles (TileRenderer's compute layout)
  cam = inst.camera;
  lane = gl_LocalInvocationID.x;
  uint triangles = pc.grid.x & 0x7FFFFFFFu;
  cull = (pc.grid.x >> 31) != 0u;
  float n = pc.fb.z, f = pc.fb.w;
  mat4 M = inst.T_cam_obj;
  for (uint j = 0u; j < k_tile * k_groups; ++j) {
    zd[j] = 0.0;
    zi[j] = 0u;
  }
  bool any_clipped = false;
  for (uint t = 0u; t < triangles; ++t) {
    vec3 a = corner(M, 3u * t), b = corner(M, 3u * t + 1u), d = corner(M, 3u * t + 2u);
    vec2 sa = project(a), sb = project(b), sd = project(d);
    bool direct = min(a.z, min(b.z, d.z)) >= n && max(a.z, max(b.z, d.z)) <= f && inside_guard(sa) &&
                  inside_guard(sb) && inside_guard(sd);
    any_clipped = any_clipped || !direct;
    // A triangle that needs clipping is skipped here (collapsed to no samples) and drawn below.
    if (!direct) { sa = vec2(-2.0 * k_guard); sb = sa; sd = sa; }
    raster(snap(sa), snap(sb), snap(sd), a.z, b.z, d.z, t);
  }
  uint clip_end = any_clipped ? triangles : 0u;
  for (uint t = 0u; t < clip_end; ++t) {
    vec3 a = corner(M, 3u * t), b = corner(M, 3u * t + 1u), d = corner(M, 3u * t + 2u);
    bool direct = min(a.z, min(b.z, d.z)) >= n && max(a.z, max(b.z, d.z)) <= f && inside_guard(project(a)) &&
                  inside_guard(project(b)) && inside_guard(project(d));
    if (!direct) clip_and_raster(a, b, d, t, n, f);
  }
  uint base = tile * k_tile * k_tile;
  bool write_ids = pc.grid.y != 0u;
  for (uint j = 0u; j < k_tile * k_groups; ++j) {
    uint x = (j % k_groups) * k_lanes + lane, y = j / k_groups;
    if (x < k_tile) {
      bool hit = zd[j] > 0.0;
      tiles[base + y * k_tile + x] = hit ? 1.0 / zd[j] : 0.0;
      if (write_ids) ids[base + y * k_tile + x] = zi[j];
    }
  }
}
