#version 460
// The compute back end of the tiled depth renderer: one workgroup per hypothesis, one invocation
// per row of its T x T tile. Each invocation keeps its row's depth (and triangle id) in private
// memory, so no sample is written by two invocations and no atomics are needed (on lavapipe a
// shared or buffer atomic is a per-lane scalar loop). The triangles are set up in chunks of
// k_chunk (every invocation a share: transform to the camera, cull, clip test, projection, bounds)
// into shared memory; then every invocation walks the chunk's triangles that cross its row.
//
// Semantics are those of cpu_raster.hpp (the reference), evaluated in float: sample centres at
// integer coordinates of the tile's crop camera, the top-left rule, perspective-correct depth as
// 1/z affine in screen space, nearest surface wins, both faces unless the mesh is closed and
// culling is on. Triangles crossing z_near or z_far are clipped in camera space (a fan of up to 3
// triangles, as the reference does). Output as linearize_depth.comp's: tiles[k * T * T + b * T + a]
// is sample (a, b) of tile k in metres, 0 = empty; ids[...] = 1 + the triangle's index in its mesh.
// CPU reference: cpu_render_tile (engine/src/cpu_raster.cpp), tested in test_tile_renderer.
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_vote : require
#include "render_interface.h"

layout(constant_id = 0) const uint k_T = 64;        // tile side = workgroup size
layout(constant_id = 1) const uint k_chunk = 128;   // triangles set up per pass (x 3 fan slots)
layout(constant_id = 2) const uint k_ids = 0;       // 1: also write the triangle ids
layout(local_size_x_id = 0) in;

layout(std430, set = 0, binding = SAND_BINDING_INSTANCES) readonly buffer Instances { InstanceData instances[]; };
layout(std430, set = 0, binding = SAND_BINDING_TILES_OUT) writeonly buffer Tiles { float tiles[]; };
layout(std430, set = 0, binding = SAND_BINDING_RASTER_VERTICES) readonly buffer Vertices { float positions[]; };
layout(std430, set = 0, binding = SAND_BINDING_RASTER_INDICES) readonly buffer Indices { uint indices[]; };
layout(std430, set = 0, binding = SAND_BINDING_RASTER_MESHES) readonly buffer Meshes { uvec4 meshes[]; };
layout(std430, set = 0, binding = SAND_BINDING_RASTER_IDS) writeonly buffer Ids { uint ids[]; };

layout(push_constant) uniform Push { RenderPush pc; };

const uint k_slots = 3u * k_chunk;  // a clipped triangle becomes a fan of at most 3
shared vec4 s_p01[k_slots];   // screen corners 0 and 1 (x, y), front-face order
shared vec4 s_p2[k_slots];    // corner 2 (x, y), area, triangle id (as float bits)
shared vec4 s_iz[k_slots];    // 1/z at the corners, top-left flags (bits as float)
shared ivec4 s_box[k_slots];  // sample bounds x0, x1, y0, y1 (empty when y0 > y1)
shared uint s_count;

float edge_fn(vec2 a, vec2 b, vec2 p) {
  // The endpoints in a fixed order, so that two triangles sharing an edge get opposite values.
  if (a.x < b.x || (a.x == b.x && a.y < b.y)) return (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
  return -((a.x - b.x) * (p.y - b.y) - (a.y - b.y) * (p.x - b.x));
}

bool top_left(vec2 a, vec2 b) { return (a.y == b.y && b.x > a.x) || b.y < a.y; }

vec2 to_screen(vec4 cam, vec3 p) { return vec2(cam.x * p.x / p.z + cam.z, cam.y * p.y / p.z + cam.w); }

// Appends the screen triangle (a, b, c) with camera depths to the chunk's slots.
void emit(vec4 cam, vec3 a, vec3 b, vec3 c, uint id) {
  vec2 p0 = to_screen(cam, a), p1 = to_screen(cam, b), p2 = to_screen(cam, c);
  float za = a.z, zb = b.z, zc = c.z;
  float area = edge_fn(p0, p1, p2);
  if (!(abs(area) > 0.0) || isinf(area)) return;
  if (area < 0.0) {  // both faces: bring the back face to the front-face orientation
    vec2 tp = p1; p1 = p2; p2 = tp;
    float tz = zb; zb = zc; zc = tz;
    area = -area;
  }
  float T = float(k_T);
  vec2 lo = max(ceil(min(min(p0, p1), p2)), vec2(0.0));
  vec2 hi = min(floor(max(max(p0, p1), p2)), vec2(T - 1.0));
  if (lo.x > hi.x || lo.y > hi.y) return;
  uint flags = (top_left(p1, p2) ? 1u : 0u) | (top_left(p2, p0) ? 2u : 0u) | (top_left(p0, p1) ? 4u : 0u);
  uint s = atomicAdd(s_count, 1u);
  s_p01[s] = vec4(p0, p1);
  s_p2[s] = vec4(p2, area, uintBitsToFloat(id));
  s_iz[s] = vec4(1.0 / za, 1.0 / zb, 1.0 / zc, uintBitsToFloat(flags));
  s_box[s] = ivec4(int(lo.x), int(hi.x), int(lo.y), int(hi.y));
}

// Sutherland-Hodgman against z = plane (keep z >= plane when above, else z <= plane), as
// raster_core.hpp clip_z: the crossing interpolated from the kept corner, z set exactly.
int clip(inout vec3 poly[5], int n, float plane, bool above) {
  vec3 outp[5];
  int m = 0;
  for (int i = 0; i < n; ++i) {
    vec3 a = poly[i], b = poly[(i + 1) % n];
    bool ka = above ? a.z >= plane : a.z <= plane;
    bool kb = above ? b.z >= plane : b.z <= plane;
    if (ka && m < 5) outp[m++] = a;
    if (ka != kb && m < 5) {
      vec3 from = ka ? a : b, to = ka ? b : a;
      float t = (plane - from.z) / (to.z - from.z);
      vec3 c = from + t * (to - from);
      c.z = plane;
      outp[m++] = c;
    }
  }
  for (int i = 0; i < m; ++i) poly[i] = outp[i];
  return m;
}

void main() {
  uint k = gl_WorkGroupID.x;
  uint row = gl_LocalInvocationID.x;
  if (k >= pc.grid.w) return;  // uniform per workgroup
  InstanceData inst = instances[k];
  uvec4 mesh = meshes[inst.tile.z];  // first index, index count, vertex offset, cull back faces
  uint n_tri = mesh.y / 3u;
  float z_near = pc.fb.z, z_far = pc.fb.w;

  float depth[k_T];
  uint tid[k_T];
  for (uint x = 0u; x < k_T; ++x) { depth[x] = 0.0; tid[x] = 0u; }
  float y = float(row);

  for (uint base = 0u; base < n_tri; base += k_chunk) {
    if (row == 0u) s_count = 0u;
    barrier();
    for (uint j = row; j < k_chunk && base + j < n_tri; j += k_T) {
      uint t = base + j;
      vec3 v[3];
      for (int c = 0; c < 3; ++c) {
        uint vi = mesh.z + indices[mesh.x + 3u * t + uint(c)];
        vec3 p = vec3(positions[3u * vi], positions[3u * vi + 1u], positions[3u * vi + 2u]);
        v[c] = (inst.T_cam_obj * vec4(p, 1.0)).xyz;
      }
      if (mesh.w == 1u && dot(cross(v[1] - v[0], v[2] - v[0]), v[0]) >= 0.0) continue;  // back face
      bool inside = v[0].z >= z_near && v[1].z >= z_near && v[2].z >= z_near &&
                    v[0].z <= z_far && v[1].z <= z_far && v[2].z <= z_far;
      if (inside) {
        emit(inst.camera, v[0], v[1], v[2], t + 1u);
      } else {
        vec3 poly[5];
        poly[0] = v[0]; poly[1] = v[1]; poly[2] = v[2];
        int n = clip(poly, 3, z_near, true);
        if (n >= 3) n = clip(poly, n, z_far, false);
        for (int f = 2; f < n; ++f) emit(inst.camera, poly[0], poly[f - 1], poly[f], t + 1u);
      }
    }
    barrier();
    uint count = s_count;
    for (uint s = 0u; s < count; ++s) {
      ivec4 b = s_box[s];
      bool mine = int(row) >= b.z && int(row) <= b.w;
      // Uniform in the subgroup: on lavapipe a divergent branch runs both sides masked, so without
      // this every subgroup would walk every triangle's samples.
      if (!subgroupAny(mine)) continue;
      if (!mine) continue;
      vec4 p01 = s_p01[s], p2 = s_p2[s], iz = s_iz[s];
      vec2 a = p01.xy, bb = p01.zw, c = p2.xy;
      uint flags = floatBitsToUint(iz.w);
      for (int x = b.x; x <= b.y; ++x) {
        vec2 q = vec2(float(x), y);
        float e0 = edge_fn(bb, c, q), e1 = edge_fn(c, a, q), e2 = edge_fn(a, bb, q);
        bool in0 = e0 > 0.0 || (e0 == 0.0 && (flags & 1u) != 0u);
        bool in1 = e1 > 0.0 || (e1 == 0.0 && (flags & 2u) != 0u);
        bool in2 = e2 > 0.0 || (e2 == 0.0 && (flags & 4u) != 0u);
        if (!(in0 && in1 && in2)) continue;
        float d = p2.z / (e0 * iz.x + e1 * iz.y + e2 * iz.z);
        if (depth[x] == 0.0 || d < depth[x]) {
          depth[x] = d;
          tid[x] = floatBitsToUint(p2.w);
        }
      }
    }
    barrier();
  }
  uint out_base = k * k_T * k_T + row * k_T;
  for (uint x = 0u; x < k_T; ++x) tiles[out_base + x] = depth[x];
  if (k_ids == 1u)
    for (uint x = 0u; x < k_T; ++x) ids[out_base + x] = tid[x];
}
