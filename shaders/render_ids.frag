#version 460
// The tile renderer's triangle ids (TileRendererOptions::primitive_ids): 1 + the index of the
// triangle within its mesh, flat from its provoking vertex (render_ids.vert), 0 where nothing is
// drawn (the clear value).
layout(early_fragment_tests) in;
layout(location = 0) flat in uint v_triangle_id;
layout(location = 0) out uint out_id;

void main() { out_id = v_triangle_id; }
