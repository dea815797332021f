// PLY models (models/obj_XXXXXX.ply, models_eval/*.ply: load_mesh) and models_eval .xyz point files
// (load_model_points): the same bytes through both.
#include "common.hpp"
#include "sand/engine/mesh.hpp"
#include "sand/io/model_points.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto ply = fuzz::work_dir() / "obj_000001.ply";
  fuzz::write_file(ply, data, size);
  fuzz::expect_clear_error("load_mesh(ply)", [&] { (void)sand::load_mesh(ply); });
  fuzz::expect_clear_error("load_model_points(ply)", [&] { (void)sand::load_model_points(ply); });
  const auto xyz = fuzz::work_dir() / "obj_000001.xyz";
  fuzz::write_file(xyz, data, size);
  fuzz::expect_clear_error("load_model_points(xyz)", [&] { (void)sand::load_model_points(xyz); });
  return 0;
}
