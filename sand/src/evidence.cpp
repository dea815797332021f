#include "sand/evidence.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include <opencv2/imgproc.hpp>

#include "sand/engine/color_renderer.hpp"
#include "sand/engine/error.hpp"

namespace sand {

namespace {

// Brightness as the largest channel: luminance would call a saturated red dark (the foam brick's
// red has a luminance of 0.2 x its red channel).
double brightness(const glm::vec3& c) { return std::max({c.r, c.g, c.b}); }

// ln of linear Rec. 709 luminance, offset so that black stays finite.
double log_luminance(const glm::vec3& c) { return std::log(0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b + 1e-3); }

// The texture correlation (PoseEvidence::texture_r): the albedo's ln-luminance on the compared
// pixels minus its mean over the compared pixels of the texture_window neighbourhood, against
// the observed ln-luminance minus its local mean over all pixels of the same neighbourhood; the
// local means remove the shading (smooth over a face). The pattern of a pose a few millimetres off
// sits a few pixels off (at the exact pose the pattern correlates by 0.6-0.9 on the synthetic
// benchmark, at the filter's estimates by about 0.1), so the correlation is the largest over
// shifts of the observation by up to texture_shift pixels in x and y.
void texture_correlation_of(PoseEvidence& e, const ObservedFrame& frame, const glm::ivec4& box,
                            const std::vector<uint32_t>& compared, const std::vector<float>& ly,
                            const EvidenceParams& params) {
  const int width = frame.K.width, S = std::max(0, params.texture_shift);
  const cv::Rect region = cv::Rect(box.x - S, box.y - S, box.z - box.x + 2 * S, box.w - box.y + 2 * S) &
                          cv::Rect(0, 0, frame.K.width, frame.K.height);
  cv::Mat O(region.size(), CV_32F), Y(region.size(), CV_32F, cv::Scalar(0)), M(region.size(), CV_32F, cv::Scalar(0));
  for (int y = 0; y < region.height; ++y)
    for (int x = 0; x < region.width; ++x)
      O.at<float>(y, x) = static_cast<float>(log_luminance(frame.linear[static_cast<size_t>(y + region.y) * width + x + region.x]));
  const auto at = [&](uint32_t p) {
    return cv::Point(static_cast<int>(p % static_cast<uint32_t>(width)) - region.x,
                     static_cast<int>(p / static_cast<uint32_t>(width)) - region.y);
  };
  for (uint32_t p : compared) {
    Y.at<float>(at(p)) = ly[p];
    M.at<float>(at(p)) = 1.0f;
  }
  const cv::Size k(params.texture_window, params.texture_window);
  cv::Mat BO, BY, BM;
  cv::boxFilter(O, BO, CV_32F, k, cv::Point(-1, -1), true, cv::BORDER_REFLECT);
  cv::boxFilter(Y, BY, CV_32F, k, cv::Point(-1, -1), false, cv::BORDER_CONSTANT);
  cv::boxFilter(M, BM, CV_32F, k, cv::Point(-1, -1), false, cv::BORDER_CONSTANT);
  const cv::Mat HO = O - BO;
  std::vector<cv::Point> q(compared.size());
  std::vector<double> hy(compared.size());
  double sy = 0, syy = 0;
  for (size_t i = 0; i < compared.size(); ++i) {
    q[i] = at(compared[i]);
    hy[i] = Y.at<float>(q[i]) - BY.at<float>(q[i]) / BM.at<float>(q[i]);  // BM >= 1: the pixel itself
    sy += hy[i];
    syy += hy[i] * hy[i];
  }
  const double n = static_cast<double>(compared.size());
  const double vy = syy / n - (sy / n) * (sy / n);
  e.texture_albedo_std = std::sqrt(std::max(0.0, vy));
  if (!(vy > 0)) return;
  double best = -2;
  for (int dy = -S; dy <= S; ++dy)
    for (int dx = -S; dx <= S; ++dx) {
      double m = 0, sx = 0, sxx = 0, sxy = 0, syk = 0, syyk = 0;
      for (size_t i = 0; i < q.size(); ++i) {
        const int x = q[i].x + dx, y = q[i].y + dy;
        if (x < 0 || y < 0 || x >= region.width || y >= region.height) continue;
        const double o = HO.at<float>(y, x);
        m += 1;
        sx += o;
        sxx += o * o;
        sxy += o * hy[i];
        syk += hy[i];
        syyk += hy[i] * hy[i];
      }
      if (m < 2) continue;
      const double vx = sxx / m - (sx / m) * (sx / m), v = syyk / m - (syk / m) * (syk / m);
      if (!(vx > 0) || !(v > 0)) continue;
      best = std::max(best, (sxy / m - (sx / m) * (syk / m)) / std::sqrt(vx * v));
    }
  e.texture_r = best < -1 ? -2 : std::clamp(best, -1.0, 1.0);
}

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

double PoseEvidence::texture_correlation(unsigned min_pixels, double min_texture_std) const {
  if (texture_r < -1 || colour_pixels < min_pixels || !(texture_albedo_std >= min_texture_std)) return -2;
  return texture_r;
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
  const bool texture = colour && params.texture_window > 0;
  std::vector<uint32_t> compared;  // with texture: the pixels whose colours were compared
  std::vector<float> ly;           // and their albedo's ln-luminance
  if (texture) ly.assign(img.depth.size(), 0.0f);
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
    if (!texture) continue;
    compared.push_back(static_cast<uint32_t>(p));
    ly[p] = static_cast<float>(log_luminance(model));
  }
  if (e.footprint) e.bbox = box;
  if (texture && compared.size() >= 2) texture_correlation_of(e, frame, box, compared, ly, params);
  return e;
}

}  // namespace sand
