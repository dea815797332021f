// The BOP JSON files: every input is written as models_info.json, scene_camera.json, scene_gt.json
// and scene_gt_info.json at once, and each reader of them runs (one corpus of all four kinds):
//   scene 0: all four files are the input (read_models_info, frames, scene_gt, scene_gt_info,
//            read_gt_info_boxes, load_frame);
//   scene 1: scene_camera.json is the input, no ground truth: load_frame of its frames;
//   scene 2: a valid camera, scene_gt.json is the input: load_frame (ground truth and masks);
//   scene 3: valid camera and ground truth, scene_gt_info.json is the input: gt_boxes.
#include "dataset.hpp"
#include "sand/io/boxes.hpp"

namespace {

void load_frames(const sand::BopDataset& ds, int scene) {
  int n = 0;
  for (int im : ds.frames(scene)) {
    if (++n > 4) break;
    (void)ds.load_frame(scene, im);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using fuzz::expect_clear_error;
  static const bool once = [] {
    const fs::path& root = fuzz::dataset_root();
    for (int s = 0; s < 4; ++s) fuzz::valid_scene(root, s);
    const fs::path s2 = root / "test" / "000002", s3 = root / "test" / "000003";
    fuzz::write_file(s2 / "scene_camera.json", fuzz::camera_json());
    fuzz::write_file(s3 / "scene_camera.json", fuzz::camera_json());
    fuzz::write_file(s3 / "scene_gt.json", fuzz::gt_json());
    return true;
  }();
  (void)once;
  const fs::path& root = fuzz::dataset_root();
  const fs::path s0 = root / "test" / "000000", s1 = root / "test" / "000001";
  const fs::path s2 = root / "test" / "000002", s3 = root / "test" / "000003";
  const fs::path info = fuzz::work_dir() / "models_info.json";
  for (const fs::path& p : {info, s0 / "scene_camera.json", s0 / "scene_gt.json", s0 / "scene_gt_info.json",
                            s1 / "scene_camera.json", s2 / "scene_gt.json", s3 / "scene_gt_info.json"})
    fuzz::write_file(p, data, size);

  expect_clear_error("read_models_info", [&] { (void)sand::read_models_info(info); });
  const sand::BopDataset ds(root);
  expect_clear_error("frames", [&] { (void)ds.frames(0); });
  expect_clear_error("scene_gt", [&] { (void)ds.scene_gt(0); });
  expect_clear_error("scene_gt_info", [&] { (void)ds.scene_gt_info(0); });
  for (int im : {0, 1}) {
    expect_clear_error("read_gt_info_boxes", [&] { (void)sand::read_gt_info_boxes(s0 / "scene_gt_info.json", im); });
  }
  expect_clear_error("load_frame(0)", [&] { load_frames(ds, 0); });
  expect_clear_error("load_frame(1)", [&] { load_frames(ds, 1); });
  expect_clear_error("load_frame(2)", [&] { (void)ds.load_frame(2, 1); });
  expect_clear_error("gt_boxes(3)", [&] { (void)sand::gt_boxes(ds, ds.load_frame(3, 1)); });
  return 0;
}
