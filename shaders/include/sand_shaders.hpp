#pragma once
// Access to the SPIR-V modules compiled from shaders/*.{vert,frag,comp} at build time.
#include <cstdint>
#include <span>
#include <string_view>

namespace sand {
// Words of the embedded module compiled from shaders/<name> (e.g. "render_depth.vert").
// Throws std::runtime_error for an unknown name.
std::span<const uint32_t> shader_spirv(std::string_view name);
}  // namespace sand
