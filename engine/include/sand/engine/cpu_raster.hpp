#pragma once
// Plain CPU reference rasterizer: the depth of a mesh at a pose, the ground truth that the GPU
// tile renderer is tested against. Single-threaded, scalar, no tricks.
//
// Semantics (identical to the GPU renderer): triangles are clipped in camera space against the
// near plane z = z_near and the far plane z = z_far, both faces are drawn, a sample is covered
// when its centre is inside the triangle (top-left fill rule for samples exactly on an edge; in
// the y-down grid, as Vulkan's framebuffer), depth is the camera-frame z (metres) of the
// surface at the sample, interpolated perspective-correctly, nearest surface wins; 0 = empty.
// Vertices are transformed to the camera in float (as a vertex shader does); clipping, projection
// and edge functions are in double. Two triangles sharing an edge never both cover a sample on it.
// Bad arguments (output size != width * height, an index out of range, not 0 < z_near < z_far,
// T <= 0 or an empty window for tiles) throw std::invalid_argument.
#include <span>
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/camera.hpp"
#include "sand/engine/mesh.hpp"

namespace sand {

struct DepthImage {
  int width = 0, height = 0;
  std::vector<float> depth;  // row-major, metres, 0 = empty
  float at(int x, int y) const { return depth[static_cast<size_t>(y) * width + x]; }
};

struct RasterOptions {
  float z_near = 0.05f;  // metres; geometry closer than this is clipped
  float z_far = 20.0f;   // metres; geometry beyond is clipped
};

// Renders `mesh` at pose T_cam_obj with camera `cam` (pixel centres at integer coordinates of the
// output grid) into `out` (width * height floats, row-major), keeping the nearer of what is
// already there and the new surface (0 counts as empty). Clear `out` to 0 first for a fresh image.
// `ids` (empty, or width * height): where a sample takes the new surface, 1 + the index of the
// triangle in the mesh (what gl_PrimitiveID + 1 gives on the GPU; a tie keeps the earlier one).
void cpu_render_depth(const Mesh& mesh, const glm::mat4& T_cam_obj, const PinholeCamera& cam,
                      int width, int height, std::span<float> out, const RasterOptions& opt = {},
                      std::span<uint32_t> ids = {});

// Full-resolution depth image of one mesh (and its triangle ids into *ids when given).
DepthImage cpu_render_image(const Mesh& mesh, const glm::mat4& T_cam_obj, const Intrinsics& K,
                            const RasterOptions& opt = {}, std::vector<uint32_t>* ids = nullptr);

// One T x T tile over `win` (see camera.hpp), T*T floats row-major (and its triangle ids).
std::vector<float> cpu_render_tile(const Mesh& mesh, const glm::mat4& T_cam_obj,
                                   const Intrinsics& K, const Window& win, int T,
                                   const RasterOptions& opt = {}, std::vector<uint32_t>* ids = nullptr);

}  // namespace sand
