#include "sand/engine/cpu_raster.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

#include "raster_core.hpp"

namespace sand {
namespace {

void check_arguments(const Mesh& mesh, int width, int height, std::span<float> out,
                     const RasterOptions& opt) {
  if (width < 0 || height < 0) throw std::invalid_argument("cpu_render_depth: negative size");
  if (out.size() != static_cast<size_t>(width) * static_cast<size_t>(height)) {
    throw std::invalid_argument("cpu_render_depth: output holds " + std::to_string(out.size()) +
                                " floats, expected width * height = " +
                                std::to_string(static_cast<size_t>(width) * height));
  }
  if (!(opt.z_near > 0.0f) || !(opt.z_far > opt.z_near)) {
    throw std::invalid_argument("cpu_render_depth: need 0 < z_near < z_far");
  }
  if (mesh.indices.size() % 3 != 0) {
    throw std::invalid_argument("cpu_render_depth: mesh '" + mesh.name +
                                "' index count is not a multiple of 3");
  }
  for (const uint32_t i : mesh.indices) {
    if (i >= mesh.positions.size()) {
      throw std::invalid_argument("cpu_render_depth: mesh '" + mesh.name + "' index " +
                                  std::to_string(i) + " out of range");
    }
  }
}

}  // namespace

void cpu_render_depth(const Mesh& mesh, const glm::mat4& T_cam_obj, const PinholeCamera& cam,
                      int width, int height, std::span<float> out, const RasterOptions& opt,
                      std::span<uint32_t> ids) {
  check_arguments(mesh, width, height, out, opt);
  if (!ids.empty() && ids.size() != out.size()) throw std::invalid_argument("cpu_render_depth: ids must match the output");
  // The vertex transform is done in float, as the GPU's vertex shader does it; everything after
  // (clipping, projection, edge functions) in double so that the reference is the precise one.
  std::vector<glm::dvec3> cam_pts(mesh.positions.size());
  for (size_t i = 0; i < mesh.positions.size(); ++i) {
    cam_pts[i] = glm::dvec3(glm::vec3(T_cam_obj * glm::vec4(mesh.positions[i], 1.0f)));
  }
  const auto width_z = static_cast<size_t>(width);
  for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
    raster::raster_clipped(cam_pts[mesh.indices[t]], cam_pts[mesh.indices[t + 1]],
                           cam_pts[mesh.indices[t + 2]], cam, width, height, opt.z_near, opt.z_far,
                           [&](const raster::Sample& s) {
                             const auto d = static_cast<float>(1.0 / s.inv_z());
                             float& dst = out[static_cast<size_t>(s.y) * width_z +
                                              static_cast<size_t>(s.x)];
                             if (dst == 0.0f || d < dst) {
                               dst = d;
                               if (!ids.empty())
                                 ids[static_cast<size_t>(s.y) * width_z + static_cast<size_t>(s.x)] =
                                     static_cast<uint32_t>(t / 3 + 1);
                             }
                           });
  }
}

DepthImage cpu_render_image(const Mesh& mesh, const glm::mat4& T_cam_obj, const Intrinsics& K,
                            const RasterOptions& opt, std::vector<uint32_t>* ids) {
  DepthImage img;
  img.width = K.width;
  img.height = K.height;
  img.depth.assign(
      static_cast<size_t>(std::max(K.width, 0)) * static_cast<size_t>(std::max(K.height, 0)), 0.0f);
  if (ids) ids->assign(img.depth.size(), 0u);
  cpu_render_depth(mesh, T_cam_obj, K.cam, K.width, K.height, img.depth, opt, ids ? std::span<uint32_t>(*ids) : std::span<uint32_t>{});
  return img;
}

std::vector<float> cpu_render_tile(const Mesh& mesh, const glm::mat4& T_cam_obj,
                                   const Intrinsics& K, const Window& win, int T,
                                   const RasterOptions& opt, std::vector<uint32_t>* ids) {
  const PinholeCamera tile_cam = crop_camera(K.cam, win, T);  // validates win and T
  std::vector<float> tile(static_cast<size_t>(T) * static_cast<size_t>(T), 0.0f);
  if (ids) ids->assign(tile.size(), 0u);
  cpu_render_depth(mesh, T_cam_obj, tile_cam, T, T, tile, opt, ids ? std::span<uint32_t>(*ids) : std::span<uint32_t>{});
  return tile;
}

}  // namespace sand
