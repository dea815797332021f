#include "sand/verify.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <string>

#include "sand/engine/error.hpp"

namespace sand {

namespace {

std::string fmt(double v, int digits) {
  char s[32];
  std::snprintf(s, sizeof s, "%.*f", digits, v);
  return s;
}

}  // namespace

double explanation_score(const Verification& v) {
  const unsigned seen = v.inliers + v.violations;
  const double support = seen ? static_cast<double>(v.inliers) / seen : 0.0;
  return support * (v.colour_agreement < 0 ? 0.5 : v.colour_agreement);
}

std::vector<Verification> verify_estimates(const DepthImage& depth, const cv::Mat& bgr, const Intrinsics& K,
                                           std::span<const VerifyItem> items, const VerifyParams& params) {
  const ObservedFrame frame = observe(depth, bgr, K, params.colour, "verify");
  const EvidenceParams ep{params.epsilon, params.colour_angle_deg, params.dark};
  std::vector<Verification> out(items.size());
  std::vector<std::vector<uint32_t>> inliers(items.size());  // per item: its depth-inlier pixels
  for (size_t i = 0; i < items.size(); ++i) {
    const VerifyItem& it = items[i];
    Verification& v = out[i];
    if (!it.present) {
      v.reason = "not verified: already absent";
      continue;
    }
    if (!it.mesh) throw Error("verify: object " + std::to_string(it.obj_id) + " has no mesh");
    v.checked = true;
    PoseEvidence e = measure_pose(frame, *it.mesh, it.T_cam_obj, ep, params.exclusive);
    v.footprint = e.footprint;
    v.inliers = e.inliers;
    v.occluded = e.occluded;
    v.violations = e.violations;
    v.colour_pixels = e.colour_pixels;
    inliers[i] = std::move(e.inlier_pixels);
    v.present = true;
    if (v.inliers == 0) {
      v.present = false;
      v.reason = "verify: no observed depth within epsilon of the estimate's " + std::to_string(v.footprint) + " pixels";
      continue;
    }
    v.colour_agreement = e.colour_agreement(params.min_colour_pixels);
    if (v.colour_agreement >= 0) {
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
    for (uint32_t p : inliers[i])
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
    for (uint32_t p : inliers[i])
      if (owner[p] < 0) owner[p] = static_cast<int32_t>(i);
  }
  return out;
}

}  // namespace sand
