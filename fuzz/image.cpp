// Images, decoded as sand decodes them (OpenCV imread behind its readers): each input is
//   a depth file (read_depth_png, the BOP reader; read_depth_file, --depth: 16-bit or float);
//   the colour image of explicit files (load_frame_files with a valid depth and camera);
//   in a BOP scene with otherwise valid files: the RGB image (scene 0), the depth (scene 1) and
//   the mask_visib of the one ground-truth object (scene 2).
#include "dataset.hpp"
#include "sand/io/frame_files.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using fuzz::expect_clear_error;
  const fs::path& root = fuzz::dataset_root();
  const fs::path s0 = root / "test" / "000000", s1 = root / "test" / "000001", s2 = root / "test" / "000002";
  const fs::path depth = fuzz::work_dir() / "depth.png", rgb = fuzz::work_dir() / "rgb.png";
  const fs::path good_depth = fuzz::work_dir() / "good_depth.png", camera = fuzz::work_dir() / "camera.json";
  static const bool once = [&] {
    for (int s = 0; s < 3; ++s) {
      fuzz::valid_scene(root, s);
      fuzz::write_file(root / "test" / sand::bop_id6(s) / "scene_camera.json", fuzz::camera_json());
    }
    fuzz::write_file(s2 / "scene_gt.json", fuzz::gt_json());
    fuzz::write_png(good_depth, cv::Mat(fuzz::kSize, fuzz::kSize, CV_16UC1, cv::Scalar(5000)));
    fuzz::write_file(camera, std::string(R"({"cam_K": [4, 0, 2, 0, 4, 2, 0, 0, 1], "width": 4, "height": 4})"));
    return true;
  }();
  (void)once;
  for (const fs::path& p : {depth, rgb, s0 / "rgb" / "000001.png", s1 / "depth" / "000001.png",
                            s2 / "mask_visib" / "000001_000000.png"})
    fuzz::write_file(p, data, size);

  expect_clear_error("read_depth_png", [&] { (void)sand::read_depth_png(depth, 0.1); });
  expect_clear_error("read_depth_file", [&] { (void)sand::read_depth_file(depth, 0.1); });
  expect_clear_error("load_frame_files(rgb)", [&] { (void)sand::load_frame_files(good_depth, camera, rgb); });
  const sand::BopDataset ds(root);
  for (int s = 0; s < 3; ++s) expect_clear_error("load_frame", [&] { (void)ds.load_frame(s, 1); });
  return 0;
}
