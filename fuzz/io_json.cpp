// sand's own JSON inputs, the same bytes through each: a detector boxes file (--boxes FILE:
// read_boxes_json), a camera file (--camera: read_camera_file, with and without the colour
// image's size to fall back on) and a results JSON (sand eval --results: read_results_file).
#include "common.hpp"
#include "sand/eval/eval.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/frame_files.hpp"
#include "sand/io/results.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using fuzz::expect_clear_error;
  const fs::path file = fuzz::work_dir() / "input.json";
  fuzz::write_file(file, data, size);
  expect_clear_error("read_boxes_json", [&] { (void)sand::read_boxes_json(file); });
  expect_clear_error("read_boxes_json(ids)", [&] { (void)sand::read_boxes_json(file, {1, 8}); });
  double scale = 0;
  expect_clear_error("read_camera_file", [&] { (void)sand::read_camera_file(file, scale); });
  expect_clear_error("read_camera_file(fallback)", [&] { (void)sand::read_camera_file(file, scale, {640, 480}); });
  expect_clear_error("read_results_file(json)", [&] { (void)sand::read_results_file(file); });
  return 0;
}
