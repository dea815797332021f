// The tiled instanced depth pass's vertex stage, shared by render_depth.vert (depth only) and
// render_ids.vert (depth and triangle ids): instance i draws the mesh at hypothesis i's pose into
// its own T x T tile of the atlas, through the tile's crop camera (see
// engine/include/sand/engine/camera.hpp). Depth is written as the standard perspective depth in
// [0, 1] (affine in 1/z across a triangle, so the rasterizer's interpolation is exact);
// linearize_depth.comp turns it back into metres.
#include "render_interface.h"

// 1: confine each instance to its tile with 4 clip distances (one instanced draw per mesh).
// 0: the caller confines with a scissor per draw; clip distances are left open.
layout(constant_id = 0) const uint k_clip_to_tile = 1;

layout(location = 0) in vec3 in_position;  // metres, model frame

layout(std430, set = SAND_RENDER_SET, binding = SAND_BINDING_INSTANCES) readonly buffer Instances {
  InstanceData instances[];
};

layout(push_constant) uniform Push { RenderPush pc; };

out gl_PerVertex {
  vec4 gl_Position;
  float gl_ClipDistance[4];
};

void tile_vertex() {
  InstanceData inst = instances[gl_InstanceIndex];
  vec3 p = (inst.T_cam_obj * vec4(in_position, 1.0)).xyz;  // camera frame, z forward
  float T = float(pc.grid.x);
  // Tile-local framebuffer coordinates times z: sample (a, b) of the tile is centred at
  // (a + 0.5, b + 0.5), i.e. at the framebuffer pixel centre of (tile origin + (a, b)).
  float xz = inst.camera.x * p.x + (inst.camera.z + 0.5) * p.z;
  float yz = inst.camera.y * p.y + (inst.camera.w + 0.5) * p.z;
  vec2 origin = vec2(inst.tile.xy) * T;
  float W = pc.fb.x, H = pc.fb.y, n = pc.fb.z, f = pc.fb.w;
  gl_Position = vec4(2.0 * (origin.x * p.z + xz) / W - p.z,
                     2.0 * (origin.y * p.z + yz) / H - p.z,
                     f / (f - n) * (p.z - n),
                     p.z);
  if (k_clip_to_tile == 1) {
    gl_ClipDistance[0] = xz;
    gl_ClipDistance[1] = T * p.z - xz;
    gl_ClipDistance[2] = yz;
    gl_ClipDistance[3] = T * p.z - yz;
  } else {
    gl_ClipDistance[0] = 1.0;
    gl_ClipDistance[1] = 1.0;
    gl_ClipDistance[2] = 1.0;
    gl_ClipDistance[3] = 1.0;
  }
}
