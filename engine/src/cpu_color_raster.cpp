// CPU reference of the colour renderer (color_renderer.hpp): the shared scalar rasterizer
// (raster_core.hpp) finds the nearest surface per pixel over all objects, then each pixel is
// shaded once from the winning triangle's perspective-correct barycentrics.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "color_common.hpp"
#include "raster_core.hpp"

namespace sand {

float srgb_to_linear(float s) {
  return s <= 0.04045f ? s / 12.92f : std::pow((s + 0.055f) / 1.055f, 2.4f);
}

float linear_to_srgb(float l) {
  l = std::clamp(l, 0.0f, 1.0f);
  return l <= 0.0031308f ? 12.92f * l : 1.055f * std::pow(l, 1.0f / 2.4f) - 0.055f;
}

uint8_t quantize_srgb(float linear) {
  // NaN (e.g. from a degenerate normal upstream) becomes black rather than undefined.
  if (!(linear > 0.0f)) return 0;
  return static_cast<uint8_t>(std::floor(linear_to_srgb(linear) * 255.0f + 0.5f));
}

glm::vec3 sample_texture_linear(const Texture& tex, glm::vec2 uv) {
  // Vulkan's bilinear filter with repeat wrapping on an unnormalised coordinate u * W - 1/2,
  // applied to the decoded (linear) texels as the GPU does for an _SRGB format.
  const double x = static_cast<double>(uv.x) * tex.width - 0.5;
  const double y = static_cast<double>(uv.y) * tex.height - 0.5;
  const double fx = std::floor(x), fy = std::floor(y);
  const auto ax = static_cast<float>(x - fx), ay = static_cast<float>(y - fy);
  const auto wrap = [](double i, int n) {
    const double m = std::fmod(i, static_cast<double>(n));
    return static_cast<size_t>(m < 0 ? m + n : m);
  };
  const size_t x0 = wrap(fx, tex.width), x1 = wrap(fx + 1, tex.width);
  const size_t y0 = wrap(fy, tex.height), y1 = wrap(fy + 1, tex.height);
  static const std::array<float, 256> lut = [] {
    std::array<float, 256> t{};
    for (size_t i = 0; i < 256; ++i) t[i] = srgb_to_linear(static_cast<float>(i) / 255.0f);
    return t;
  }();
  const auto texel = [&](size_t tx, size_t ty) {
    const uint8_t* p = &tex.rgba[(ty * static_cast<size_t>(tex.width) + tx) * 4];
    return glm::vec3(lut[p[0]], lut[p[1]], lut[p[2]]);
  };
  const glm::vec3 top = glm::mix(texel(x0, y0), texel(x1, y0), ax);
  const glm::vec3 bottom = glm::mix(texel(x0, y1), texel(x1, y1), ax);
  return glm::mix(top, bottom, ay);
}

namespace {

void check_mesh(const Mesh& mesh, size_t index) {
  const std::string what = "cpu_render_color: mesh " + std::to_string(index) + " ('" + mesh.name + "') ";
  if (mesh.indices.size() % 3 != 0) throw std::invalid_argument(what + "index count is not a multiple of 3");
  for (const uint32_t i : mesh.indices)
    if (i >= mesh.positions.size()) throw std::invalid_argument(what + "index " + std::to_string(i) + " out of range");
  const size_t n = mesh.positions.size();
  if ((!mesh.normals.empty() && mesh.normals.size() != n) || (!mesh.colors.empty() && mesh.colors.size() != n) ||
      (!mesh.uvs.empty() && mesh.uvs.size() != n))
    throw std::invalid_argument(what + "has normals, colours or uvs not parallel to its positions");
  if (const auto& t = mesh.base_color_texture;
      t && (t->width <= 0 || t->height <= 0 || t->rgba.size() != static_cast<size_t>(t->width) * t->height * 4))
    throw std::invalid_argument(what + "has a texture whose size does not match its pixels");
}

}  // namespace

void check_color_frame(const Intrinsics& K, const Lighting& lighting, const ColorRenderOptions& options) {
  if (K.width <= 0 || K.height <= 0) throw std::invalid_argument("colour render: non-positive image size");
  if (lighting.lights.size() > Lighting::kMaxLights)
    throw std::invalid_argument("colour render: " + std::to_string(lighting.lights.size()) +
                                " lights, at most " + std::to_string(Lighting::kMaxLights));
  if (!(options.z_near > 0.0f) || !(options.z_far > options.z_near))
    throw std::invalid_argument("colour render: need 0 < z_near < z_far");
}

void check_color_objects(size_t mesh_count, std::span<const SceneObject> objects) {
  if (objects.size() >= 65535)
    throw std::invalid_argument("colour render: at most 65534 objects (16-bit labels)");
  for (size_t i = 0; i < objects.size(); ++i)
    if (objects[i].mesh >= mesh_count)
      throw std::invalid_argument("colour render: object " + std::to_string(i) + " names mesh " +
                                  std::to_string(objects[i].mesh) + ", but there are " +
                                  std::to_string(mesh_count) + " mesh(es)");
}

glm::vec3 shade(const glm::vec3& albedo, glm::vec3 n, const glm::vec3& p, const Lighting& lighting) {
  glm::vec3 irradiance = lighting.ambient;
  const float len = glm::length(n);
  if (!(len > 1e-6f)) return albedo * irradiance;  // no usable normal: ambient only
  n /= len;
  if (glm::dot(n, p) > 0.0f) n = -n;  // two-sided: face the camera (p is the view ray)
  for (const Light& light : lighting.lights) {
    const glm::vec3 l = light.type == Light::Type::directional ? -light.vector : light.vector - p;
    const float ll = glm::length(l);
    if (!(ll > 0.0f)) continue;
    irradiance += std::max(0.0f, glm::dot(n, l / ll)) * light.color;
  }
  return albedo * irradiance;
}

namespace {

// The nearest surface seen so far at a pixel: which object and triangle, and where in it.
struct Hit {
  float depth = 0.0f;  // metres, 0 = empty
  uint32_t object = 0, triangle = 0;
  glm::dvec3 bary{0.0};
};

// Per object, what shading needs: camera-frame positions and normals (vertex or face normals).
struct Posed {
  std::vector<glm::vec3> p_cam, n_cam;
};

Posed pose_object(const Mesh& mesh, const glm::mat4& T) {
  Posed o;
  const glm::mat3 R(T);
  o.p_cam.reserve(mesh.positions.size());
  // Float, as the vertex shader computes them.
  for (const glm::vec3& p : mesh.positions) o.p_cam.push_back(glm::vec3(T * glm::vec4(p, 1.0f)));
  if (!mesh.normals.empty()) {
    for (const glm::vec3& n : mesh.normals) o.n_cam.push_back(R * n);
  } else {
    for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3)
      o.n_cam.push_back(R * face_normal(mesh, t / 3));
  }
  return o;
}

void raster_object(const Mesh& mesh, const Posed& posed, uint32_t object, const Intrinsics& K,
                   const ColorRenderOptions& options, std::vector<Hit>& hits) {
  const auto W = static_cast<size_t>(K.width);
  for (size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
    raster::raster_clipped(glm::dvec3(posed.p_cam[mesh.indices[t]]), glm::dvec3(posed.p_cam[mesh.indices[t + 1]]),
                           glm::dvec3(posed.p_cam[mesh.indices[t + 2]]), K.cam, K.width, K.height,
                           options.z_near, options.z_far, [&](const raster::Sample& s) {
                             const auto d = static_cast<float>(1.0 / s.inv_z());
                             Hit& h = hits[static_cast<size_t>(s.y) * W + static_cast<size_t>(s.x)];
                             if (h.depth != 0.0f && !(d < h.depth)) return;
                             h = Hit{d, object, static_cast<uint32_t>(t / 3), s.bary()};
                           });
  }
}

glm::vec3 surface_albedo(const Mesh& mesh, const std::array<uint32_t, 3>& v, const glm::dvec3& b) {
  glm::vec3 albedo = glm::vec3(mesh.base_color_factor);
  if (!mesh.colors.empty()) {
    const glm::dvec4 c = b.x * glm::dvec4(mesh.colors[v[0]]) + b.y * glm::dvec4(mesh.colors[v[1]]) +
                         b.z * glm::dvec4(mesh.colors[v[2]]);
    albedo *= glm::vec3(c);
  }
  if (mesh.base_color_texture && !mesh.uvs.empty()) {
    const glm::dvec2 uv = b.x * glm::dvec2(mesh.uvs[v[0]]) + b.y * glm::dvec2(mesh.uvs[v[1]]) +
                          b.z * glm::dvec2(mesh.uvs[v[2]]);
    albedo *= sample_texture_linear(*mesh.base_color_texture, glm::vec2(uv));
  }
  return albedo;
}

}  // namespace

glm::vec3 face_normal(const Mesh& mesh, size_t triangle) {
  const glm::vec3& a = mesh.positions[mesh.indices[3 * triangle]];
  const glm::vec3& b = mesh.positions[mesh.indices[3 * triangle + 1]];
  const glm::vec3& c = mesh.positions[mesh.indices[3 * triangle + 2]];
  const glm::vec3 n = glm::cross(b - a, c - a);
  const float len = glm::length(n);
  return len > 0.0f ? n / len : glm::vec3(0.0f);
}

ColorImage cpu_render_color(std::span<const Mesh> meshes, const Intrinsics& K,
                            std::span<const SceneObject> objects, const Lighting& lighting,
                            const ColorRenderOptions& options) {
  check_color_frame(K, lighting, options);
  check_color_objects(meshes.size(), objects);
  for (const SceneObject& o : objects) check_mesh(meshes[o.mesh], o.mesh);
  const size_t n_pixels = static_cast<size_t>(K.width) * static_cast<size_t>(K.height);
  std::vector<Hit> hits(n_pixels);
  std::vector<Posed> posed;
  posed.reserve(objects.size());
  for (uint32_t i = 0; i < objects.size(); ++i) {
    posed.push_back(pose_object(meshes[objects[i].mesh], objects[i].T_cam_obj));
    raster_object(meshes[objects[i].mesh], posed.back(), i, K, options, hits);
  }

  ColorImage img;
  img.width = K.width;
  img.height = K.height;
  img.rgb.resize(n_pixels * 3);
  img.depth.assign(n_pixels, 0.0f);
  img.label.assign(n_pixels, 0);
  for (size_t px = 0; px < n_pixels; ++px) {
    const Hit& h = hits[px];
    uint8_t* rgb = &img.rgb[px * 3];
    if (h.depth == 0.0f) {
      rgb[0] = options.background.r, rgb[1] = options.background.g, rgb[2] = options.background.b;
      continue;
    }
    const Mesh& mesh = meshes[objects[h.object].mesh];
    const Posed& o = posed[h.object];
    const std::array<uint32_t, 3> v{mesh.indices[3 * h.triangle], mesh.indices[3 * h.triangle + 1],
                                    mesh.indices[3 * h.triangle + 2]};
    const glm::dvec3& b = h.bary;
    const glm::vec3 p(b.x * glm::dvec3(o.p_cam[v[0]]) + b.y * glm::dvec3(o.p_cam[v[1]]) +
                      b.z * glm::dvec3(o.p_cam[v[2]]));
    const glm::vec3 n = mesh.normals.empty()
                            ? o.n_cam[h.triangle]
                            : glm::vec3(b.x * glm::dvec3(o.n_cam[v[0]]) + b.y * glm::dvec3(o.n_cam[v[1]]) +
                                        b.z * glm::dvec3(o.n_cam[v[2]]));
    const glm::vec3 radiance = shade(surface_albedo(mesh, v, b), n, p, lighting);
    for (int c = 0; c < 3; ++c) rgb[c] = quantize_srgb(radiance[c]);
    img.depth[px] = h.depth;
    img.label[px] = static_cast<uint16_t>(h.object + 1);
  }
  return img;
}

}  // namespace sand
