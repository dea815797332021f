// End-to-end conventions check on real data: the GPU renderer, fed the real YCB-Video frame's
// intrinsics and ground-truth poses, must reproduce the real depth of each visible object.
// This pins model frames, units (mm vs m), intrinsics, pixel centres and pose conventions.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>

#include "sand/engine/footprint.hpp"
#include "sand/engine/tile_renderer.hpp"
#include "sand/io/bop.hpp"
#include "test_support.hpp"

using namespace sand;

TEST_CASE("real data: GPU depth at ground-truth poses matches the real YCB-Video depth") {
  const BopDataset ds(test::assets() / "ycbv-real");
  const Frame frame = ds.load_frame(0, 1);
  REQUIRE(frame.gt.size() == 3);
  std::vector<Mesh> meshes;
  for (const auto& gt : frame.gt) meshes.push_back(load_mesh(ds.model_path(gt.obj_id)));

  // Full resolution: a pixel-aligned square window of S pixels rendered at T = S, so tile
  // sample (a, b) is exactly image pixel (u0 + 0.5 + a, v0 + 0.5 + b).
  const uint32_t S = 320;
  std::vector<Hypothesis> hyps;
  for (uint32_t i = 0; i < meshes.size(); ++i) {
    const auto win = sphere_window(frame.K.cam, frame.gt[i].T_cam_obj, bounding_sphere(meshes[i]));
    REQUIRE(win.has_value());
    REQUIRE(win->w <= S);
    REQUIRE(win->h <= S);
    const double cu = std::floor(win->u0 + win->w / 2), cv = std::floor(win->v0 + win->h / 2);
    hyps.push_back({i, frame.gt[i].T_cam_obj, Window{cu - S / 2 - 0.5, cv - S / 2 - 0.5, S, S}});
  }
  TileRendererOptions opt;
  opt.tile_size = S;
  opt.max_tiles = 3;
  TileRenderer renderer(test::gpu(), meshes, opt);
  renderer.render(frame.K.cam, hyps);

  for (uint32_t i = 0; i < meshes.size(); ++i) {
    const auto tile = renderer.tile(i);
    const cv::Mat& mask = frame.mask_visib.at(i);
    REQUIRE(!mask.empty());
    std::vector<double> diffs;
    size_t within_1cm = 0;
    const int u0 = static_cast<int>(hyps[i].window.u0 + 0.5), v0 = static_cast<int>(hyps[i].window.v0 + 0.5);
    for (uint32_t b = 0; b < S; ++b)
      for (uint32_t a = 0; a < S; ++a) {
        const int u = u0 + static_cast<int>(a), v = v0 + static_cast<int>(b);
        if (u < 0 || v < 0 || u >= frame.K.width || v >= frame.K.height) continue;
        const float rendered = tile[b * S + a];
        const float observed = frame.depth.at(u, v);
        if (rendered <= 0 || observed <= 0 || mask.at<uint8_t>(v, u) == 0) continue;
        const double d = std::abs(static_cast<double>(rendered) - observed);
        diffs.push_back(d);
        within_1cm += d < 0.01;
      }
    REQUIRE(diffs.size() > 1000);
    std::nth_element(diffs.begin(), diffs.begin() + static_cast<long>(diffs.size() / 2), diffs.end());
    const double median = diffs[diffs.size() / 2];
    MESSAGE("object ", frame.gt[i].obj_id, ": ", diffs.size(), " pixels, median |rendered - real| = ",
            median * 1000, " mm, within 1 cm: ", 100.0 * static_cast<double>(within_1cm) / static_cast<double>(diffs.size()), "%");
    CHECK(median < 0.01);
  }
  CHECK(test::gpu().validation_errors() == 0);
}
