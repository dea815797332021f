#include "sand/stage2/observed_colour.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "sand/engine/color_renderer.hpp"
#include "sand/engine/error.hpp"

namespace sand {

namespace {
constexpr double k_max_gain = 1.4;  // largest grey-world correction of a channel (and 1 / it the smallest)
}  // namespace

std::vector<glm::vec4> observed_colour(const cv::Mat& bgr, const DepthImage& depth, float dark) {
  if (bgr.empty()) return {};
  if (bgr.type() != CV_8UC3 || bgr.cols != depth.width || bgr.rows != depth.height)
    throw Error("the colour image must be 8-bit BGR of the depth image's size " + std::to_string(depth.width) + "x" +
                std::to_string(depth.height));
  float lut[256];
  for (int v = 0; v < 256; ++v) lut[v] = srgb_to_linear(static_cast<float>(v) / 255.0f);
  std::vector<glm::vec4> out(static_cast<size_t>(depth.width) * static_cast<size_t>(depth.height));
  glm::dvec3 sum(0.0);
  for (int y = 0; y < depth.height; ++y) {
    const uint8_t* row = bgr.ptr<uint8_t>(y);
    for (int x = 0; x < depth.width; ++x) {
      const size_t p = static_cast<size_t>(y) * static_cast<size_t>(depth.width) + static_cast<size_t>(x);
      const uint8_t b = row[3 * x], g = row[3 * x + 1], r = row[3 * x + 2];
      const glm::vec3 lin(lut[r], lut[g], lut[b]);
      const bool usable = r < 255 && g < 255 && b < 255 && std::max({lin.r, lin.g, lin.b}) >= dark;
      out[p] = glm::vec4(lin, usable ? 1.0f : 0.0f);
      const float d = depth.depth[p];
      if (usable && d > 0 && std::isfinite(d)) sum += glm::dvec3(lin);
    }
  }
  glm::vec3 gain(1.0f);
  if (sum.r > 0 && sum.g > 0 && sum.b > 0) {
    const double lum = 0.2126 * sum.r + 0.7152 * sum.g + 0.0722 * sum.b;
    // A scene dominated by one colour is not grey on average: the gains are bounded to what a
    // camera's white balance is off by, so that a red wall stays red.
    const auto bounded = [&](double c) { return static_cast<float>(std::clamp(lum / c, 1.0 / k_max_gain, k_max_gain)); };
    gain = glm::vec3(bounded(sum.r), bounded(sum.g), bounded(sum.b));
  }
  for (glm::vec4& o : out) o = glm::vec4(glm::vec3(o) * gain, o.w);
  return out;
}

}  // namespace sand
