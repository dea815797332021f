#include "sand/verify.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <string>

#include "sand/engine/color_renderer.hpp"
#include "sand/engine/error.hpp"

namespace sand {

namespace {

// Brightness as the largest channel: luminance would call a saturated red dark (the foam brick's
// red has a luminance of 0.2 x its red channel).
double brightness(const glm::vec3& c) { return std::max({c.r, c.g, c.b}); }

std::string fmt(double v, int digits) {
  char s[32];
  std::snprintf(s, sizeof s, "%.*f", digits, v);
  return s;
}

// Per item: its depth-inlier pixels (indices into the image).
struct Render {
  std::vector<uint32_t> inliers;
};

}  // namespace

double explanation_score(const Verification& v) {
  const unsigned seen = v.inliers + v.violations;
  const double support = seen ? static_cast<double>(v.inliers) / seen : 0.0;
  return support * (v.colour_agreement < 0 ? 0.5 : v.colour_agreement);
}

double colour_angle_deg(const glm::vec3& a, const glm::vec3& b) {
  const double na = std::sqrt(double(a.r) * a.r + double(a.g) * a.g + double(a.b) * a.b);
  const double nb = std::sqrt(double(b.r) * b.r + double(b.g) * b.g + double(b.b) * b.b);
  if (na == 0 && nb == 0) return 0;
  if (na == 0 || nb == 0) return 90;
  const double c = (double(a.r) * b.r + double(a.g) * b.g + double(a.b) * b.b) / (na * nb);
  return std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / M_PI;
}

std::vector<Verification> verify_estimates(const DepthImage& depth, const cv::Mat& bgr, const Intrinsics& K,
                                           std::span<const VerifyItem> items, const VerifyParams& params) {
  if (depth.width != K.width || depth.height != K.height ||
      depth.depth.size() != static_cast<size_t>(K.width) * static_cast<size_t>(K.height))
    throw Error("verify: depth is " + std::to_string(depth.width) + "x" + std::to_string(depth.height) +
                ", the camera is " + std::to_string(K.width) + "x" + std::to_string(K.height));
  if (!bgr.empty() && (bgr.type() != CV_8UC3 || bgr.cols != K.width || bgr.rows != K.height))
    throw Error("verify: the colour image must be 8-bit BGR of the camera's size " + std::to_string(K.width) + "x" +
                std::to_string(K.height));
  const bool colour = params.colour && !bgr.empty();
  const double max_angle = params.colour_angle_deg;

  // The observed colour image in linear RGB, once.
  std::vector<glm::vec3> observed;
  std::vector<uint8_t> clipped;  // a channel at 255
  if (colour) {
    float lut[256];
    for (int v = 0; v < 256; ++v) lut[v] = srgb_to_linear(static_cast<float>(v) / 255.0f);
    observed.resize(static_cast<size_t>(K.width) * K.height);
    clipped.assign(observed.size(), 0);
    for (int y = 0; y < K.height; ++y) {
      const uint8_t* row = bgr.ptr<uint8_t>(y);
      for (int x = 0; x < K.width; ++x) {
        const size_t p = static_cast<size_t>(y) * K.width + x;
        observed[p] = {lut[row[3 * x + 2]], lut[row[3 * x + 1]], lut[row[3 * x]]};
        clipped[p] = row[3 * x] == 255 || row[3 * x + 1] == 255 || row[3 * x + 2] == 255;
      }
    }
  }

  Lighting albedo_only;
  albedo_only.ambient = glm::vec3(1.0f);
  std::vector<Verification> out(items.size());
  std::vector<Render> renders(items.size());
  for (size_t i = 0; i < items.size(); ++i) {
    const VerifyItem& it = items[i];
    Verification& v = out[i];
    if (!it.present) {
      v.reason = "not verified: already absent";
      continue;
    }
    if (!it.mesh) throw Error("verify: object " + std::to_string(it.obj_id) + " has no mesh");
    v.checked = true;
    const SceneObject so{0, it.T_cam_obj};
    const ColorImage img = cpu_render_color(std::span<const Mesh>(it.mesh, 1), K, std::span(&so, 1), albedo_only);
    const glm::vec4 f = it.mesh->base_color_factor;
    const bool has_colours = it.mesh->base_color_texture.has_value() || !it.mesh->colors.empty() ||
                             f.r != f.g || f.g != f.b;  // a uniform grey or white model has no hue to compare
    unsigned agree = 0;
    for (size_t p = 0; p < img.depth.size(); ++p) {
      const float dr = img.depth[p];
      if (dr <= 0) continue;
      ++v.footprint;
      const float d = depth.depth[p];
      if (d <= 0) continue;
      if (d <= dr - params.epsilon) {  // something in front of the model: hidden, no evidence
        ++v.occluded;
        continue;
      }
      if (d >= dr + params.epsilon) {  // seen through where the model would be: contradicts it
        ++v.violations;
        continue;
      }
      ++v.inliers;
      renders[i].inliers.push_back(static_cast<uint32_t>(p));
      if (!colour || !has_colours) continue;
      const glm::vec3 model(srgb_to_linear(img.rgb[3 * p] / 255.0f), srgb_to_linear(img.rgb[3 * p + 1] / 255.0f),
                            srgb_to_linear(img.rgb[3 * p + 2] / 255.0f));
      const glm::vec3& obs = observed[p];
      // The albedo is exact, the observation noisy: a dark model colour still has a hue (the foam
      // brick's texture is linear (0.03, 0.005, 0.004)), a dark observed pixel has none to trust,
      // and a clipped channel (255) has lost its hue.
      if (brightness(obs) < params.dark || brightness(model) < params.dark / 10 || clipped[p]) continue;
      ++v.colour_pixels;
      if (colour_angle_deg(obs, model) < max_angle) ++agree;
    }
    v.present = true;
    if (v.inliers == 0) {
      v.present = false;
      v.reason = "verify: no observed depth within epsilon of the estimate's " + std::to_string(v.footprint) + " pixels";
      continue;
    }
    if (v.colour_pixels >= params.min_colour_pixels) {
      v.colour_agreement = static_cast<double>(agree) / v.colour_pixels;
      if (v.colour_agreement < params.min_colour_agreement) {
        v.present = false;
        v.reason = "verify: colour agrees on " + fmt(100 * v.colour_agreement, 0) + "% of " +
                   std::to_string(v.colour_pixels) + " pixels (needs " + fmt(100 * params.min_colour_agreement, 0) + "%)";
      }
    }
  }
  if (!params.exclusive) return out;

  // Claims in order of explanation score, ties by item order; each estimate loses the inliers an
  // earlier (accepted) one claimed. Not by a per-pixel contest nor by the mean residual over the
  // shared pixels: for two surfaces fitted to one, residuals are at noise level (on real frame 1
  // a wrong mug pose out-scored the right foam brick on their common pixels), while the wrong pose
  // shows in the rest of its footprint: the scene is seen through it (free-space violations).
  std::vector<size_t> order;
  for (size_t i = 0; i < items.size(); ++i)
    if (out[i].present) order.push_back(i);
  const auto score = [&](size_t i) { return explanation_score(out[i]); };
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return score(a) > score(b); });
  std::vector<int32_t> owner(depth.depth.size(), -1);
  for (size_t i : order) {
    Verification& v = out[i];
    std::map<int32_t, unsigned> by_owner;
    for (uint32_t p : renders[i].inliers)
      if (owner[p] >= 0) ++by_owner[owner[p]];
    unsigned claimed = 0, most = 0;
    size_t most_owner = 0;
    for (const auto& [o, n] : by_owner) {
      claimed += n;
      if (n > most) {
        most = n;
        most_owner = static_cast<size_t>(o);
        v.shared_with = items[most_owner].obj_id;
      }
    }
    v.shared = static_cast<double>(claimed) / static_cast<double>(v.inliers);
    if (v.shared > params.max_shared) {
      v.present = false;
      v.reason = "verify: " + fmt(100 * v.shared, 0) + "% of its inlier pixels are explained by object " +
                 std::to_string(v.shared_with) + " (explanation score " + fmt(score(i), 2) + " vs " +
                 fmt(score(most_owner), 2) + ")";
      continue;
    }
    for (uint32_t p : renders[i].inliers)
      if (owner[p] < 0) owner[p] = static_cast<int32_t>(i);
  }
  return out;
}

}  // namespace sand
