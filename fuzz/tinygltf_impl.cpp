// tinygltf and stb_image compiled here, with the sanitizers and the fuzzer's coverage, from the same
// Debian headers (libtinygltf-dev, libstb-dev) the project's libtinygltf.so is built from; so the
// glTF parser and the embedded-texture decoder are fuzzed too, not only sand's code around them.
#define TINYGLTF_IMPLEMENTATION
#define STB_IMAGE_IMPLEMENTATION
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <tiny_gltf.h>
