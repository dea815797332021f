#pragma once
// Pieces of the colour renderer shared by the CPU reference and the GPU path (internal).
#include <cstddef>
#include <span>

#include <glm/glm.hpp>

#include "sand/engine/color_renderer.hpp"

namespace sand {

// The argument checks both renderers make (std::invalid_argument, see color_renderer.hpp): the
// image size, light count and clip planes; the mesh index of every object (and their count, which
// 16-bit labels bound).
void check_color_frame(const Intrinsics& K, const Lighting& lighting, const ColorRenderOptions& options);
void check_color_objects(size_t mesh_count, std::span<const SceneObject> objects);

// Unit normal of a triangle in the model frame (counter-clockwise = outside), zero if degenerate.
// Used when a mesh has no vertex normals.
glm::vec3 face_normal(const Mesh& mesh, size_t triangle);

// Linear radiance of a surface point p (camera frame) with albedo and (unnormalised) normal n:
// the lighting model of color_renderer.hpp. A zero normal gets the ambient term only.
glm::vec3 shade(const glm::vec3& albedo, glm::vec3 n, const glm::vec3& p, const Lighting& lighting);

}  // namespace sand
