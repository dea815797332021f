#version 460
// Colour pass, fragment stage: the lighting model of engine/include/sand/engine/color_renderer.hpp
// (the CPU reference is cpu_render_color). The texture is R8G8B8A8_SRGB, so the sampler decodes
// to linear before the bilinear filter, as the reference does. Writes linear radiance (quantised
// to 8-bit sRGB on the host with the reference's own function), camera z and the object label.
#extension GL_GOOGLE_include_directive : require
#include "color_interface.h"

layout(location = 0) in vec3 v_position;
layout(location = 1) in vec3 v_normal;
layout(location = 2) in vec4 v_color;
layout(location = 3) in vec2 v_uv;

layout(location = SAND_COLOR_OUT_RADIANCE) out vec4 out_radiance;
layout(location = SAND_COLOR_OUT_DEPTH) out float out_depth;
layout(location = SAND_COLOR_OUT_LABEL) out uint out_label;

layout(std140, set = SAND_COLOR_SET, binding = SAND_COLOR_BINDING_LIGHTS) uniform Lights {
  ColorLights lights;
};
layout(set = SAND_COLOR_SET, binding = SAND_COLOR_BINDING_TEXTURE) uniform sampler2D base_color_tex;

layout(push_constant) uniform Push { ColorPush pc; };

void main() {
  vec3 albedo = texture(base_color_tex, v_uv).rgb * pc.base_color.rgb * v_color.rgb;
  vec3 irradiance = lights.ambient.rgb;
  float len = length(v_normal);
  if (len > 1e-6) {  // a zero normal gets the ambient term only
    vec3 n = v_normal / len;
    if (dot(n, v_position) > 0.0) n = -n;  // two-sided: face the camera
    for (uint i = 0; i < lights.count.x; ++i) {
      vec3 l = lights.vector[i].w == 0.0 ? -lights.vector[i].xyz : lights.vector[i].xyz - v_position;
      float ll = length(l);
      if (ll > 0.0) irradiance += max(0.0, dot(n, l / ll)) * lights.color[i].rgb;
    }
  }
  out_radiance = vec4(albedo * irradiance, 1.0);
  out_depth = v_position.z;
  out_label = pc.object.x;
}
