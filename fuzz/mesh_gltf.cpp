// glTF models: binary .glb (inputs that start with the "glTF" magic) or JSON .gltf (the others),
// through load_mesh, embedded textures included.
#include <cstring>

#include "common.hpp"
#include "sand/engine/mesh.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const bool glb = size >= 4 && std::memcmp(data, "glTF", 4) == 0;
  const auto file = fuzz::work_dir() / (glb ? "obj_000001.glb" : "obj_000001.gltf");
  fuzz::write_file(file, data, size);
  fuzz::expect_clear_error("load_mesh(gltf)", [&] { (void)sand::load_mesh(file); });
  return 0;
}
