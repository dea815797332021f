#pragma once
// Triangle meshes of object models, loading (glTF/GLB and BOP PLY) and the simplified level of
// detail used for particle rendering.
//
// Units: every Mesh is in METRES in the object's model frame. glTF is metres by its spec; BOP
// PLY models are millimetres and are scaled by 1/1000 on load. Failures (missing, empty or
// corrupt file, zero triangles, unknown extension) throw sand::Error naming the file.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <glm/glm.hpp>

namespace sand {

struct Texture {
  int width = 0, height = 0;
  std::vector<uint8_t> rgba;  // width * height * 4, row-major, sRGB as stored in the file
};

struct Mesh {
  std::string name;                 // file stem, e.g. "obj_000008"
  std::vector<glm::vec3> positions; // metres, model frame
  std::vector<glm::vec3> normals;   // per vertex, unit length; empty if the file had none
  std::vector<glm::vec4> colors;    // per vertex RGBA in [0, 1]; empty if the file had none
  std::vector<glm::vec2> uvs;       // per vertex texture coordinates; empty if none
  std::vector<uint32_t> indices;    // 3 per triangle, counter-clockwise seen from outside
  std::optional<Texture> base_color_texture;  // glTF base-colour texture, if any
  glm::vec4 base_color_factor{1.0f};          // glTF base-colour factor (RGBA)

  size_t triangle_count() const { return indices.size() / 3; }
  size_t vertex_count() const { return positions.size(); }
};

enum class LengthUnit { automatic, metres, millimetres };

// Loads .glb / .gltf (tinygltf; all mesh primitives of the default scene with their node
// transforms, triangles only) or .ply (ASCII or binary little-endian; x y z, optional nx ny nz,
// red green blue [alpha], texture_u/texture_v or s/t; faces as vertex_indices or vertex_index
// lists, polygons fanned into triangles). `automatic` means metres for glTF and millimetres for
// PLY (the BOP convention). glTF: the default scene's nodes with their transforms (a mirroring
// transform keeps triangles counter-clockwise); colours or uvs missing from some primitives are
// padded (white, 0), normals are kept only if every primitive has them; the texture and factor
// are those of the first textured material (else the first material). Uvs are as stored.
// Throws sand::Error naming the file for a missing, empty, truncated or corrupt file, an index
// out of range, a NaN or infinite position, zero triangles or an unknown extension.
Mesh load_mesh(const std::filesystem::path& path, LengthUnit unit = LengthUnit::automatic);

// Largest distance between two vertices (metres). Exact: O(n^2) up to 4096 vertices, otherwise
// over the only vertices that can be an endpoint (found from extreme projections along ~1700
// directions). 0 for an empty mesh.
double mesh_diameter(const Mesh& mesh);

// Centre and radius (metres) of a sphere containing every vertex (Ritter's or the bounding
// box's, whichever is smaller; not necessarily the smallest sphere).
struct BoundingSphere {
  glm::vec3 centre{0.0f};
  float radius = 0.0f;
};
BoundingSphere bounding_sphere(const Mesh& mesh);

struct LodOptions {
  size_t target_triangles = 1000;  // triangle budget of the simplified mesh
  float max_error = 0.05f;         // meshoptimizer relative error bound (fraction of mesh extent)
};

// A simplified copy for particle rendering (positions and indices only, welded by position,
// named "<name>_lod") with at most `target_triangles`. meshoptimizer's edge collapse runs within
// `max_error`; if that stops above the budget it continues past the bound (the budget is what
// bounds the render cost; collapses still go cheapest first), and vertex clustering
// (meshopt_simplifySloppy) is the last resort for meshes whose topology blocks collapses. On the
// 14 real models at 1000 triangles the silhouette IoU against the full mesh is >= 0.98. A mesh
// already under the budget keeps its triangles (welded). Triangles come out in vertex-cache order.
Mesh simplify_mesh(const Mesh& mesh, const LodOptions& options = {});

// The albedo of each triangle of `lod` (a simplified copy of `full`, e.g. simplify_mesh's), for the
// filter's colour comparison: linear RGB (texture x base-colour factor x vertex colour, as
// color_renderer.hpp defines albedo), the area-weighted mean over the full mesh's triangles whose
// centroid is nearest to this LOD triangle's (each full triangle's albedo is the mean at its
// corners and centroid), so a LOD triangle carries the mean colour of the surface it stands for.
// w = 1 where the triangle's colour can be compared; 0 for every triangle of a model without
// colours (no texture, no vertex colours, a grey factor) and where the largest channel is under 0.01.
std::vector<glm::vec4> triangle_albedo(const Mesh& full, const Mesh& lod);

// True when the mesh is closed and consistently oriented by index (every directed edge is used
// as often as its opposite): then back faces never show and may be culled. Weld first
// (simplify_mesh output is welded) or seams make a closed surface look open.
bool is_closed(const Mesh& mesh);

}  // namespace sand
