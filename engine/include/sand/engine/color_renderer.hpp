#pragma once
// Colour rendering of whole scenes: every object of a scene drawn once, full resolution, with its
// glTF base-colour texture or BOP vertex colours and simple lighting, writing colour, metric depth
// and a per-pixel object label together. Used by `sand make-scenes` (synthetic benchmark) and to
// make detector training images. `cpu_render_color` is the reference the GPU path is tested
// against (same semantics, same lighting model).
//
// Semantics
// - Geometry as cpu_raster.hpp: near/far clipping, pixel centres at integer coordinates, top-left
//   fill rule, nearest surface wins, depth = camera-frame z in metres (0 = empty). Both faces are
//   drawn (scene meshes need not be closed).
// - Albedo (linear RGB) = srgb_to_linear(texture(uv)) * base_color_factor.rgb * vertex colour.rgb,
//   each factor 1 when absent (no texture / no vertex colours). The texture is sampled bilinearly
//   with repeat wrapping, uv as stored in the mesh (glTF convention: v = 0 at the top row); vertex
//   colours in Mesh::colors are taken as linear.
// - Normal: the interpolated vertex normal if the mesh has normals, else the face normal; turned
//   to face the camera (two-sided lighting), normalised, in the camera frame. Normals are carried
//   to the camera by the linear part of T_cam_obj (poses are rigid). Where the interpolated normal
//   is zero (a mesh with zero normals, a degenerate face) the surface gets the ambient term only.
// - Radiance = albedo * (ambient + sum over lights of max(0, n . l) * light colour), where l is the
//   unit vector from the surface point towards the light (for a directional light, -direction; for
//   a point light, (position - p) / |position - p|, no fall-off). Output colour = linear_to_srgb
//   (clamped to [0, 1]) quantised to 8 bits per channel (round to nearest).
// - Label: 0 where empty, else 1 + the index of the SceneObject in the `objects` span that is
//   nearest at that pixel.
// - Empty pixels take `background` (sRGB 8-bit) in the colour image.
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/camera.hpp"
#include "sand/engine/context.hpp"
#include "sand/engine/mesh.hpp"

namespace sand {

struct Light {
  enum class Type { directional, point };
  Type type = Type::directional;
  glm::vec3 vector{0.0f, 0.0f, 1.0f};  // camera frame: direction of travel (directional) or
                                       // position in metres (point)
  glm::vec3 color{1.0f};               // linear RGB intensity
};

struct Lighting {
  glm::vec3 ambient{0.3f};   // linear RGB
  std::vector<Light> lights; // at most kMaxLights
  static constexpr size_t kMaxLights = 4;
};

struct SceneObject {
  uint32_t mesh = 0;          // index into the renderer's meshes
  glm::mat4 T_cam_obj{1.0f};  // object -> camera, metres
};

struct ColorImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;     // width * height * 3, row-major, sRGB, R G B order
  std::vector<float> depth;     // width * height, metres, 0 = empty
  std::vector<uint16_t> label;  // width * height, 0 = empty, else 1 + object index
};

struct ColorRenderOptions {
  float z_near = 0.05f;                 // metres
  float z_far = 20.0f;                  // metres
  glm::u8vec3 background{0, 0, 0};      // sRGB colour of empty pixels
};

// CPU reference. Throws std::invalid_argument for a mesh index out of range, a non-positive image
// size or more than Lighting::kMaxLights lights.
ColorImage cpu_render_color(std::span<const Mesh> meshes, const Intrinsics& K,
                            std::span<const SceneObject> objects, const Lighting& lighting,
                            const ColorRenderOptions& options = {});

// The sRGB transfer functions (IEC 61966-2-1) both renderers use; linear_to_srgb clamps to [0, 1].
// quantize_srgb: linear -> 8-bit sRGB, round to nearest (NaN and negatives -> 0).
float srgb_to_linear(float s);
float linear_to_srgb(float l);
uint8_t quantize_srgb(float linear);

// The reference texture lookup: bilinear, repeat wrapping, on texels decoded to linear first
// (what a GPU does for an _SRGB format), uv in glTF convention (v = 0 at the top row).
glm::vec3 sample_texture_linear(const Texture& tex, glm::vec2 uv);

// GPU path. Uploads the meshes (positions, normals, colours, uvs, indices, textures) once; each
// render() draws the given objects at the given intrinsics. Images up to max_width x max_height.
// Linear radiance is rendered to RGBA32F and quantised on the host with quantize_srgb, textures
// are R8G8B8A8_SRGB (decoded before filtering). Against cpu_render_color (tests/test_color_render
// .cpp): labels and depth agree except where a neighbouring pixel explains the difference (edges),
// depth within 1 mm, colour within 1 LSB on >= 99.5% of interior pixels and within 2 LSB of the
// reference pixel or a neighbour everywhere. Throws sand::Error for a mesh without triangles or
// with attributes not parallel to its positions, and for a size the device cannot hold.
struct ColorTimings {
  double render_ms = 0;    // the render pass (GPU timestamps; 0 where the device has none)
  double copy_ms = 0;      // attachments -> host-visible buffers (GPU timestamps)
  double host_ms = 0;      // host: reading back and quantising
  double wall_ms = 0;      // the whole render() call
};

class ColorRenderer {
 public:
  ColorRenderer(const Context& ctx, std::span<const Mesh> meshes, int max_width, int max_height);
  ~ColorRenderer();
  ColorRenderer(const ColorRenderer&) = delete;
  ColorRenderer& operator=(const ColorRenderer&) = delete;

  // Throws std::invalid_argument as cpu_render_color, and for an image larger than the maximum.
  ColorImage render(const Intrinsics& K, std::span<const SceneObject> objects,
                    const Lighting& lighting, const ColorRenderOptions& options = {});

  const ColorTimings& last_timings() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sand
