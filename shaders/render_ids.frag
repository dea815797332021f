#version 460
// The tile renderer's triangle ids (TileRendererOptions::primitive_ids): 1 + the index of the
// triangle within its mesh (gl_PrimitiveID counts the draw's triangles, culled or clipped ones
// included, and restarts with each instance), 0 where nothing is drawn (the clear value).
layout(early_fragment_tests) in;
layout(location = 0) out uint out_id;

void main() { out_id = uint(gl_PrimitiveID) + 1u; }
