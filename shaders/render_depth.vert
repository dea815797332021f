#version 460
// Tiled instanced depth pass (depth only): the vertex stage of include/render_tile.glsl.
#extension GL_GOOGLE_include_directive : require
#include "render_tile.glsl"

void main() { tile_vertex(); }
