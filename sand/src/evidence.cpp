#include "sand/evidence.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "sand/engine/color_renderer.hpp"
#include "sand/engine/error.hpp"

namespace sand {

namespace {

// Brightness as the largest channel: luminance would call a saturated red dark (the foam brick's
// red has a luminance of 0.2 x its red channel).
double brightness(const glm::vec3& c) { return std::max({c.r, c.g, c.b}); }

}  // namespace

ObservedFrame observe(const DepthImage& depth, const cv::Mat& bgr, const Intrinsics& K, bool colour, const char* who) {
  if (depth.width != K.width || depth.height != K.height ||
      depth.depth.size() != static_cast<size_t>(K.width) * static_cast<size_t>(K.height))
    throw Error(std::string(who) + ": depth is " + std::to_string(depth.width) + "x" + std::to_string(depth.height) +
                ", the camera is " + std::to_string(K.width) + "x" + std::to_string(K.height));
  if (!bgr.empty() && (bgr.type() != CV_8UC3 || bgr.cols != K.width || bgr.rows != K.height))
    throw Error(std::string(who) + ": the colour image must be 8-bit BGR of the camera's size " +
                std::to_string(K.width) + "x" + std::to_string(K.height));
  ObservedFrame f;
  f.depth = &depth;
  f.K = K;
  if (!colour || bgr.empty()) return f;
  float lut[256];
  for (int v = 0; v < 256; ++v) lut[v] = srgb_to_linear(static_cast<float>(v) / 255.0f);
  f.linear.resize(static_cast<size_t>(K.width) * K.height);
  f.clipped.assign(f.linear.size(), 0);
  for (int y = 0; y < K.height; ++y) {
    const uint8_t* row = bgr.ptr<uint8_t>(y);
    for (int x = 0; x < K.width; ++x) {
      const size_t p = static_cast<size_t>(y) * K.width + x;
      f.linear[p] = {lut[row[3 * x + 2]], lut[row[3 * x + 1]], lut[row[3 * x]]};
      f.clipped[p] = row[3 * x] == 255 || row[3 * x + 1] == 255 || row[3 * x + 2] == 255;
    }
  }
  return f;
}

double PoseEvidence::support() const {
  const unsigned seen = inliers + violations;
  return seen ? static_cast<double>(inliers) / seen : 0.0;
}

double PoseEvidence::colour_agreement(unsigned min_pixels) const {
  if (colour_pixels == 0 || colour_pixels < min_pixels) return -1;
  return static_cast<double>(colour_agree) / colour_pixels;
}

bool has_colours(const Mesh& mesh) {
  const glm::vec4 f = mesh.base_color_factor;
  return mesh.base_color_texture.has_value() || !mesh.colors.empty() || f.r != f.g || f.g != f.b;
}

double colour_angle_deg(const glm::vec3& a, const glm::vec3& b) {
  const double na = std::sqrt(double(a.r) * a.r + double(a.g) * a.g + double(a.b) * a.b);
  const double nb = std::sqrt(double(b.r) * b.r + double(b.g) * b.g + double(b.b) * b.b);
  if (na == 0 && nb == 0) return 0;
  if (na == 0 || nb == 0) return 90;
  const double c = (double(a.r) * b.r + double(a.g) * b.g + double(a.b) * b.b) / (na * nb);
  return std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / M_PI;
}

PoseEvidence measure_pose(const ObservedFrame& frame, const Mesh& mesh, const glm::mat4& T_cam_obj,
                          const EvidenceParams& params, bool keep_inlier_pixels) {
  if (!frame.depth) throw Error("measure_pose: no depth image");
  const DepthImage& depth = *frame.depth;
  Lighting albedo_only;
  albedo_only.ambient = glm::vec3(1.0f);
  const SceneObject so{0, T_cam_obj};
  const ColorImage img = cpu_render_color(std::span<const Mesh>(&mesh, 1), frame.K, std::span(&so, 1), albedo_only);
  const bool colour = frame.has_colour() && has_colours(mesh);
  PoseEvidence e;
  glm::ivec4 box(img.width, img.height, -1, -1);
  for (size_t p = 0; p < img.depth.size(); ++p) {
    const float dr = img.depth[p];
    if (dr <= 0) continue;
    ++e.footprint;
    const int x = static_cast<int>(p % img.width), y = static_cast<int>(p / img.width);
    box = glm::ivec4(std::min(box.x, x), std::min(box.y, y), std::max(box.z, x + 1), std::max(box.w, y + 1));
    const float d = depth.depth[p];
    if (d <= 0) continue;
    if (d <= dr - params.epsilon) {  // something in front of the model: hidden, no evidence
      ++e.occluded;
      continue;
    }
    if (d >= dr + params.epsilon) {  // seen through where the model would be: contradicts it
      ++e.violations;
      continue;
    }
    ++e.inliers;
    if (keep_inlier_pixels) e.inlier_pixels.push_back(static_cast<uint32_t>(p));
    if (!colour) continue;
    const glm::vec3 model(srgb_to_linear(img.rgb[3 * p] / 255.0f), srgb_to_linear(img.rgb[3 * p + 1] / 255.0f),
                          srgb_to_linear(img.rgb[3 * p + 2] / 255.0f));
    const glm::vec3& obs = frame.linear[p];
    // The albedo is exact, the observation noisy: a dark model colour still has a hue (the foam
    // brick's texture is linear (0.03, 0.005, 0.004)), a dark observed pixel has none to trust,
    // and a clipped channel (255) has lost its hue.
    if (brightness(obs) < params.dark || brightness(model) < params.dark / 10 || frame.clipped[p]) continue;
    ++e.colour_pixels;
    if (colour_angle_deg(obs, model) < params.colour_angle_deg) ++e.colour_agree;
  }
  if (e.footprint) e.bbox = box;
  return e;
}

}  // namespace sand
