#version 460
// Tiled instanced depth pass with triangle ids (TileRendererOptions::primitive_ids): the vertex
// stage of include/render_tile.glsl, and each vertex's triangle id passed on flat. The renderer
// uploads the meshes so that every triangle's first (provoking) vertex is its own
// (provoking_layout in tile_renderer.hpp) and carries 1 + the triangle's index in its mesh, so the
// flat value of a fragment is its triangle's id, without gl_PrimitiveID: on lavapipe that builtin
// sends every draw through the draw module's primitive assembler, about a fifth of an iteration.
#extension GL_GOOGLE_include_directive : require
#include "render_tile.glsl"

layout(location = 1) in uint in_triangle_id;  // 1 + triangle index on its provoking vertex
layout(location = 0) flat out uint v_triangle_id;

void main() {
  tile_vertex();
  v_triangle_id = in_triangle_id;
}
