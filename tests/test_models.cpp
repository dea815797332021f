// Model loading (glTF/GLB, ASCII and binary PLY), its failure messages, diameters against the
// BOP models_info.json, and the level of detail's silhouette against the full mesh.
#include <doctest/doctest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <random>
#include <string>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <nlohmann/json.hpp>

#include "sand/engine/cpu_raster.hpp"
#include "sand/engine/error.hpp"
#include "sand/engine/mesh.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using namespace sand;

namespace {

struct RealModel {
  fs::path file;
  double diameter_m = 0.0;       // models_info.json, converted from mm
  glm::dvec3 min_m{}, size_m{};  // its bounding box, metres
};

std::vector<RealModel> models_in(const fs::path& folder, const char* ext) {
  std::ifstream in(folder / "models_info.json");
  REQUIRE(in);
  const nlohmann::json info = nlohmann::json::parse(in);
  std::vector<RealModel> out;
  for (const auto& [id, entry] : info.items()) {
    char name[32];
    std::snprintf(name, sizeof(name), "obj_%06d%s", std::stoi(id), ext);
    const auto mm = [&](const char* key) { return entry.at(key).get<double>() / 1000.0; };
    out.push_back({folder / name, mm("diameter"), {mm("min_x"), mm("min_y"), mm("min_z")},
                   {mm("size_x"), mm("size_y"), mm("size_z")}});
  }
  return out;
}

// The 14 real models of assets/: 6 YCB-Video GLB (metres) and 8 LM-O ASCII PLY (mm).
const std::vector<RealModel>& real_models() {
  static const std::vector<RealModel> all = [] {
    auto v = models_in(test::assets() / "ycbv-real/models", ".glb");
    for (auto& m : models_in(test::assets() / "lmo-models/models", ".ply")) v.push_back(m);
    return v;
  }();
  return all;
}

// Loaded once per process: the LOD tests reuse the meshes of the loading test.
const Mesh& loaded(const fs::path& file) {
  static std::map<fs::path, Mesh> cache;
  auto it = cache.find(file);
  if (it == cache.end()) it = cache.emplace(file, load_mesh(file)).first;
  return it->second;
}

// A scratch folder for the files the PLY and glTF tests write; removed at exit.
struct TempDir {
  fs::path path = fs::temp_directory_path() / ("sand_test_models_" + std::to_string(getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  fs::path write(const std::string& name, const std::string& bytes) const {
    std::ofstream(path / name, std::ios::binary) << bytes;
    return path / name;
  }
};

const TempDir& temp() {
  static const TempDir dir;
  return dir;
}

// Little-endian raw bytes, for binary PLY bodies.
struct Bytes {
  std::string s;
  template <typename T>
  Bytes& put(T v) {
    char raw[sizeof(T)];
    std::memcpy(raw, &v, sizeof(T));
    s.append(raw, sizeof(T));
    return *this;
  }
};

// The message of the sand::Error that loading `file` throws ("" if it loads).
std::string load_error(const fs::path& file) {
  try {
    load_mesh(file);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// |a - b| / |b|. (doctest::Approx adds its epsilon to 1 + |b|: far too loose for metres.)
double rel_error(double a, double b) { return std::abs(a - b) / std::abs(b); }

// The figures of the LOD tests are printed only when SAND_TEST_REPORT is set, for the record.
bool report() { return std::getenv("SAND_TEST_REPORT") != nullptr; }

std::string base64(const std::string& in) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (size_t i = 0; i < in.size(); i += 3) {
    const size_t n = std::min<size_t>(3, in.size() - i);
    uint32_t v = 0;
    for (size_t k = 0; k < 3; ++k) v = v << 8 | (k < n ? static_cast<uint8_t>(in[i + k]) : 0u);
    for (size_t k = 0; k < 4; ++k) out += k <= n ? table[(v >> (18 - 6 * k)) & 63] : '=';
  }
  return out;
}

// The YCB-Video camera: 640 x 480, fx = fy ~ 1066 px.
Intrinsics ycbv_camera() { return {{1066.778, 1067.487, 312.9869, 241.3109}, 640, 480}; }

// Object 0.5 to 1.0 m in front of the camera, near the optical axis, uniformly random rotation
// about its bounding-sphere centre; fixed seed.
std::vector<glm::mat4> typical_poses(const Mesh& mesh, int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> gauss;
  std::uniform_real_distribution<float> depth(0.5f, 1.0f), offset(-0.04f, 0.04f);
  const glm::vec3 centre = bounding_sphere(mesh).centre;
  std::vector<glm::mat4> poses;
  for (int i = 0; i < count; ++i) {
    const glm::quat q = glm::normalize(glm::quat(gauss(rng), gauss(rng), gauss(rng), gauss(rng)));
    const float z = depth(rng);
    const glm::vec3 t(offset(rng) * z, offset(rng) * z, z);
    poses.push_back(glm::translate(glm::mat4(1.0f), t) * glm::mat4_cast(q) *
                    glm::translate(glm::mat4(1.0f), -centre));
  }
  return poses;
}

double silhouette_iou(const Mesh& a, const Mesh& b, const glm::mat4& T_cam_obj) {
  const DepthImage da = cpu_render_image(a, T_cam_obj, ycbv_camera());
  const DepthImage db = cpu_render_image(b, T_cam_obj, ycbv_camera());
  size_t both = 0, either = 0;
  for (size_t i = 0; i < da.depth.size(); ++i) {
    both += da.depth[i] > 0.0f && db.depth[i] > 0.0f;
    either += da.depth[i] > 0.0f || db.depth[i] > 0.0f;
  }
  return either == 0 ? 1.0 : static_cast<double>(both) / static_cast<double>(either);
}

}  // namespace

// The LM-O models_info.json was computed from these very meshes: diameters agree exactly. The
// YCB-Video one was computed from the 2621-point evaluation sets (models_eval/*.xyz), which
// undersample corners: the meshes (from other YCB releases, same frame to about 1 mm) have a
// diameter up to 1.2% larger (foam brick), never smaller.
TEST_CASE("mesh_io: the 14 real models load with their BOP diameters and extents") {
  REQUIRE(real_models().size() == 14);
  for (const RealModel& m : real_models()) {
    CAPTURE(m.file.filename().string());
    const bool ycbv = m.file.extension() == ".glb";
    const Mesh& mesh = loaded(m.file);
    CHECK(mesh.name == m.file.stem().string());
    CHECK(mesh.triangle_count() > 0);
    CHECK(mesh.normals.size() == mesh.vertex_count());
    const double diameter = mesh_diameter(mesh);
    CAPTURE(diameter);
    CHECK(rel_error(diameter, m.diameter_m) <= (ycbv ? 0.015 : 1e-4));
    CHECK(diameter >= m.diameter_m * (1.0 - 1e-4));
    glm::dvec3 lo(1e9), hi(-1e9);
    for (const glm::vec3& p : mesh.positions) {
      lo = glm::min(lo, glm::dvec3(p));
      hi = glm::max(hi, glm::dvec3(p));
    }
    const double tolerance = ycbv ? 1.5e-3 : 1e-5;  // metres
    CHECK(glm::all(glm::lessThanEqual(glm::abs(lo - m.min_m), glm::dvec3(tolerance))));
    CHECK(glm::all(glm::lessThanEqual(glm::abs(hi - lo - m.size_m), glm::dvec3(tolerance))));
  }
}

TEST_CASE("mesh_io: bounding spheres of the real models contain every vertex") {
  for (const RealModel& m : real_models()) {
    CAPTURE(m.file.filename().string());
    const Mesh& mesh = loaded(m.file);
    const BoundingSphere s = bounding_sphere(mesh);
    const auto outside = [&](glm::vec3 p) { return glm::distance(p, s.centre) > s.radius; };
    CHECK(std::none_of(mesh.positions.begin(), mesh.positions.end(), outside));
    const double diameter = mesh_diameter(mesh);
    CHECK(s.radius >= 0.5 * diameter);
    CHECK(s.radius <= 0.62 * diameter);  // Jung's bound for the smallest sphere is 0.612 D
  }
}

TEST_CASE("mesh_io: the binary models_eval PLYs agree with the ASCII models") {
  for (const RealModel& m : models_in(test::assets() / "lmo-models/models", ".ply")) {
    const fs::path eval = m.file.parent_path().parent_path() / "models_eval" / m.file.filename();
    CAPTURE(eval.string());
    const Mesh mesh = load_mesh(eval);
    CHECK(mesh.triangle_count() > 0);
    CHECK(rel_error(mesh_diameter(mesh), m.diameter_m) <= 0.01);
  }
}

TEST_CASE("mesh_io: glTF materials and PLY colours") {
  const Mesh& brick = loaded(test::assets() / "ycbv-real/models/obj_000021.glb");
  REQUIRE(brick.base_color_texture.has_value());
  const Texture& tex = *brick.base_color_texture;
  CHECK(tex.width > 0);
  CHECK(tex.rgba.size() == static_cast<size_t>(tex.width) * tex.height * 4);
  CHECK(brick.uvs.size() == brick.vertex_count());
  const Mesh& mustard = loaded(test::assets() / "ycbv-real/models/obj_000005.glb");
  CHECK_FALSE(mustard.base_color_texture.has_value());
  CHECK(mustard.base_color_factor.x == doctest::Approx(0.93));
  const Mesh& ape = loaded(test::assets() / "lmo-models/models/obj_000001.ply");
  REQUIRE(ape.colors.size() == ape.vertex_count());
  const auto in_range = [](glm::vec4 c) {
    return glm::all(glm::greaterThanEqual(c, glm::vec4(0))) &&
           glm::all(glm::lessThanEqual(c, glm::vec4(1)));
  };
  CHECK(std::all_of(ape.colors.begin(), ape.colors.end(), in_range));
}

TEST_CASE("mesh_io: PLY parsing") {
  const std::string ascii_header =
      "ply\nformat ascii 1.0\ncomment made by the test\n"
      "element material 1\nproperty list uchar float coefficients\n"
      "element vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty float confidence\n"
      "element face 1\nproperty list uchar int vertex_indices\n"
      "element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n";
  const std::string ascii_body = "3 0.5 0.25 1\n0 0 0 255 0 0 0.5\n1000 0 0 0 255 0 0.5\n"
                                 "1000 1000 0 0 0 255 0.5\n0 1000 0 255 255 255 0.5\n"
                                 "4 0 1 2 3\n0 1\n";
  SUBCASE("ascii quad fanned, colours, extra property and elements skipped") {
    const Mesh m = load_mesh(temp().write("quad.ply", ascii_header + ascii_body));
    REQUIRE(m.vertex_count() == 4);
    CHECK(m.indices == std::vector<uint32_t>{0, 1, 2, 0, 2, 3});
    CHECK(m.positions[2] == glm::vec3(1.0f, 1.0f, 0.0f));  // mm -> m
    CHECK(m.colors[0] == glm::vec4(1, 0, 0, 1));
    CHECK(m.colors[1] == glm::vec4(0, 1, 0, 1));
    CHECK(m.normals.empty());
    CHECK(m.name == "quad");
  }
  SUBCASE("ascii with CRLF line ends, metres on request") {
    std::string crlf;
    for (char c : ascii_header + ascii_body) {
      if (c == '\n') crlf += '\r';
      crlf += c;
    }
    const Mesh m = load_mesh(temp().write("crlf.ply", crlf), LengthUnit::metres);
    CHECK(m.triangle_count() == 2);
    CHECK(m.positions[2] == glm::vec3(1000.0f, 1000.0f, 0.0f));
  }
  SUBCASE("binary: doubles, uint16 list counts, unknown list and scalar properties") {
    Bytes body;
    const double xyz[5][3] = {{0, 0, 0}, {10, 0, 0}, {10, 10, 0}, {0, 10, 0}, {5, 5, 5}};
    for (int i = 0; i < 5; ++i) {
      body.put(xyz[i][0]).put(xyz[i][1]).put(xyz[i][2]);
      body.put(uint8_t{2}).put(int32_t{7}).put(int32_t{8});  // list property "junk"
      body.put(uint8_t(51 * i)).put(uint8_t{0}).put(uint8_t{255}).put(uint16_t{999});
    }
    body.put(uint8_t{1}).put(uint16_t{4}).put(0u).put(1u).put(2u).put(3u);  // quad
    body.put(uint8_t{0}).put(uint16_t{3}).put(0u).put(2u).put(4u);          // triangle
    body.put(uint8_t{1}).put(1.5f);                                          // element "extra"
    const std::string header =
        "ply\nformat binary_little_endian 1.0\nelement vertex 5\n"
        "property float64 x\nproperty double y\nproperty double z\n"
        "property list uchar int junk\nproperty uint8 red\nproperty uchar green\n"
        "property uchar blue\nproperty uint16 quality\nelement face 2\nproperty char flags\n"
        "property list uint16 uint32 vertex_index\nelement extra 1\n"
        "property list uint8 float32 values\nend_header\n";
    const Mesh m = load_mesh(temp().write("binary.ply", header + body.s));
    REQUIRE(m.vertex_count() == 5);
    CHECK(m.indices == std::vector<uint32_t>{0, 1, 2, 0, 2, 3, 0, 2, 4});
    CHECK(m.positions[4].z == doctest::Approx(0.005f));
    CHECK(m.colors[1].r == doctest::Approx(0.2f));
    CHECK(m.colors[1].b == 1.0f);
  }
}

TEST_CASE("mesh_io: bad files throw sand::Error naming the file") {
  const std::string tri_header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                 "property float y\nproperty float z\nelement face 1\n"
                                 "property list uchar int vertex_indices\nend_header\n";
  const std::string verts = "0 0 0\n1 0 0\n0 1 0\n";
  const auto expect = [](const fs::path& file, const std::string& why) {
    const std::string msg = load_error(file);
    CAPTURE(msg);
    CHECK(contains(msg, file.filename().string()));
    CHECK(contains(msg, why));
  };
  const auto bad = [&](const std::string& name, const std::string& bytes, const std::string& why) {
    expect(temp().write(name, bytes), why);
  };
  SUBCASE("missing") { expect(temp().path / "does_not_exist.ply", "no such file"); }
  SUBCASE("missing with unknown extension") { expect(temp().path / "nothere.obj", "no such file"); }
  SUBCASE("empty") { bad("empty.ply", "", "is empty"); }
  SUBCASE("empty glb") { bad("empty.glb", "", "is empty"); }
  SUBCASE("not a ply") { bad("magic.ply", "solid cube\n", "not a PLY"); }
  SUBCASE("bad header") {
    bad("header.ply", "ply\nformat ascii 1.0\nelement vertex four\nend_header\n", "header");
  }
  SUBCASE("no end_header") { bad("noend.ply", "ply\nformat ascii 1.0\n", "end_header"); }
  SUBCASE("big-endian") {
    bad("big.ply", "ply\nformat binary_big_endian 1.0\nend_header\n", "big-endian");
  }
  SUBCASE("truncated binary") {
    const std::string header = "ply\nformat binary_little_endian 1.0\nelement vertex 4\n"
                               "property float x\nproperty float y\nproperty float z\nend_header\n";
    bad("truncated.ply", header + std::string(20, '\0'), "truncated");
  }
  SUBCASE("truncated ascii") { bad("short.ply", tri_header + "0 0 0\n1 0", "truncated"); }
  SUBCASE("huge element count") {
    const std::string header = "ply\nformat ascii 1.0\nelement vertex 99999999999999\n"
                               "property float x\nproperty float y\nproperty float z\nend_header\n";
    bad("huge.ply", header + "0 0 0\n", "truncated");
  }
  SUBCASE("not a number") { bad("nan_text.ply", tri_header + "0 zero 0\n", "corrupt"); }
  SUBCASE("index out of range") {
    bad("range.ply", tri_header + verts + "3 0 1 7\n", "out of range");
  }
  SUBCASE("negative index") {
    bad("negative.ply", tri_header + verts + "3 0 1 -1\n", "out of range");
  }
  SUBCASE("NaN position") {
    bad("nan.ply", tri_header + "0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n", "NaN");
  }
  SUBCASE("zero faces") {
    const std::string header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                               "property float y\nproperty float z\nelement face 0\n"
                               "property list uchar int vertex_indices\nend_header\n";
    bad("nofaces.ply", header + verts, "has no triangles");
  }
  SUBCASE("unknown extension") { bad("model.obj", "v 0 0 0\n", "unknown model extension"); }
  SUBCASE("corrupt glb") {
    std::mt19937 rng(7);
    std::string junk(4096, '\0');
    for (char& c : junk) c = static_cast<char>(rng());
    bad("junk.glb", junk, "corrupt glTF");
  }
  SUBCASE("glb magic, then garbage") {
    Bytes b;
    b.put(0x46546C67u).put(2u).put(1000u).put(500u).put(0x4E4F534Au);
    bad("garbage.glb", b.s + "{ not json", "corrupt glTF");
  }
  SUBCASE("broken gltf json") { bad("broken.gltf", "{\"asset\": ", "corrupt glTF"); }
  SUBCASE("a corrupt embedded texture") {
    // The real banana (obj_000010.glb) with the first 64 bytes of its embedded PNG overwritten.
    std::ifstream in(test::assets() / "ycbv-real/models/obj_000010.glb", std::ios::binary);
    std::string glb((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    uint32_t json_len = 0;
    std::memcpy(&json_len, glb.data() + 12, 4);
    const nlohmann::json j = nlohmann::json::parse(glb.substr(20, json_len));
    const auto& view = j.at("bufferViews").at(j.at("images").at(0).at("bufferView").get<size_t>());
    const size_t image = 20 + json_len + 8 + view.at("byteOffset").get<size_t>();
    REQUIRE(glb.compare(image + 1, 3, "PNG") == 0);
    glb.replace(image, 64, std::string(64, '\xab'));
    bad("corrupt_texture.glb", glb, "corrupt glTF");
  }
}

namespace {

// A glTF with a node hierarchy (TRS parent, scaled child; a matrix node; a node outside the
// scene), ubyte indices, normalised ubyte colours, a non-indexed primitive and a line primitive.
std::string small_gltf(size_t position_count) {
  Bytes buf;
  for (float v : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) buf.put(v);
  buf.put(uint8_t{0}).put(uint8_t{1}).put(uint8_t{2}).put(uint8_t{0});
  for (int i = 0; i < 3; ++i)
    buf.put(uint8_t{255}).put(uint8_t{0}).put(uint8_t{51}).put(uint8_t{255});
  nlohmann::json j = {
      {"asset", {{"version", "2.0"}}},
      {"buffers", {{{"byteLength", buf.s.size()},
                    {"uri", "data:application/octet-stream;base64," + base64(buf.s)}}}},
      {"bufferViews", {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 36}},
                       {{"buffer", 0}, {"byteOffset", 36}, {"byteLength", 3}},
                       {{"buffer", 0}, {"byteOffset", 40}, {"byteLength", 12}}}},
      {"accessors", {{{"bufferView", 0}, {"componentType", 5126}, {"count", position_count},
                      {"type", "VEC3"}},
                     {{"bufferView", 1}, {"componentType", 5121}, {"count", 3}, {"type", "SCALAR"}},
                     {{"bufferView", 2}, {"componentType", 5121}, {"normalized", true},
                      {"count", 3}, {"type", "VEC4"}}}},
      {"materials", {{{"pbrMetallicRoughness", {{"baseColorFactor", {0.5, 0.25, 1.0, 1.0}}}}}}},
      {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}, {"COLOR_0", 2}}},
                                    {"indices", 1}, {"material", 0}}}}},
                  {{"primitives", {{{"attributes", {{"POSITION", 0}}}, {"mode", 4}},
                                   {{"attributes", {{"POSITION", 0}}}, {"mode", 1}}}}}}},
      {"nodes", {{{"translation", {1, 2, 3}}, {"rotation", {0, 0, 0.70710678, 0.70710678}},
                  {"children", {1}}},
                 {{"scale", {2, 2, 2}}, {"mesh", 0}},
                 {{"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 5, 1}}, {"mesh", 1}},
                 {{"mesh", 0}}}},
      {"scenes", {{{"nodes", {0, 2}}}}},
      {"scene", 0}};
  return j.dump();
}

void check_near(const glm::vec3& a, const glm::vec3& b) {
  CHECK(glm::distance(a, b) == doctest::Approx(0.0).epsilon(1e-5));
}

}  // namespace

TEST_CASE("mesh_io: glTF node transforms, attributes and materials") {
  SUBCASE("hierarchy") {
    const Mesh m = load_mesh(temp().write("nodes.gltf", small_gltf(3)));
    REQUIRE(m.triangle_count() == 2);
    REQUIRE(m.vertex_count() == 6);
    // Parent T * R(90 deg about z) * child S(2): (1,0,0) -> (2,0,0) -> (0,2,0) -> (1,4,3).
    check_near(m.positions[m.indices[0]], {1, 2, 3});
    check_near(m.positions[m.indices[1]], {1, 4, 3});
    check_near(m.positions[m.indices[2]], {-1, 2, 3});
    check_near(m.positions[m.indices[4]], {1, 0, 5});  // matrix node, non-indexed
    REQUIRE(m.colors.size() == 6);
    CHECK(m.colors[0].b == doctest::Approx(0.2f));
    CHECK(m.colors[5] == glm::vec4(1.0f));  // the primitive without COLOR_0 is white
    CHECK(m.base_color_factor == glm::vec4(0.5f, 0.25f, 1.0f, 1.0f));
    CHECK_FALSE(m.base_color_texture.has_value());
  }
  SUBCASE("millimetres on request") {
    const Mesh m = load_mesh(temp().write("nodes_mm.gltf", small_gltf(3)), LengthUnit::millimetres);
    check_near(m.positions[m.indices[0]], {0.001f, 0.002f, 0.003f});
  }
  SUBCASE("accessor past the end of its buffer, or so long its size overflows") {
    for (const size_t count : {size_t{100}, size_t{1} << 62}) {
      const std::string msg = load_error(temp().write("overrun.gltf", small_gltf(count)));
      CAPTURE(msg);
      CHECK(contains(msg, "overrun.gltf"));
      CHECK(contains(msg, "truncated"));
    }
  }
}

namespace {

double brute_diameter(const std::vector<glm::vec3>& p) {
  double best = 0.0;
  for (size_t i = 0; i < p.size(); ++i)
    for (size_t j = i + 1; j < p.size(); ++j)
      best = std::max(best, glm::distance(glm::dvec3(p[i]), glm::dvec3(p[j])));
  return best;
}

}  // namespace

TEST_CASE("mesh_io: diameter and bounding sphere") {
  SUBCASE("unit cube corners") {
    Mesh cube;
    for (int i = 0; i < 8; ++i) cube.positions.emplace_back(i & 1, (i >> 1) & 1, (i >> 2) & 1);
    CHECK(mesh_diameter(cube) == doctest::Approx(std::sqrt(3.0)));
    const BoundingSphere s = bounding_sphere(cube);
    CHECK(s.radius == doctest::Approx(std::sqrt(3.0) / 2).epsilon(1e-4));
  }
  SUBCASE("large clouds are exact too (candidate pruning)") {
    std::mt19937 rng(3);
    std::normal_distribution<float> g;
    for (const glm::vec3 axes : {glm::vec3(1, 1, 1), glm::vec3(3, 1, 0.2f)}) {
      Mesh cloud;
      for (int i = 0; i < 6000; ++i)
        cloud.positions.push_back(glm::normalize(glm::vec3(g(rng), g(rng), g(rng))) * axes);
      CHECK(mesh_diameter(cloud) == brute_diameter(cloud.positions));
      const BoundingSphere s = bounding_sphere(cloud);
      CHECK(std::all_of(cloud.positions.begin(), cloud.positions.end(),
                        [&](glm::vec3 p) { return glm::distance(p, s.centre) <= s.radius; }));
    }
  }
  SUBCASE("empty mesh") {
    CHECK(mesh_diameter(Mesh{}) == 0.0);
    CHECK(bounding_sphere(Mesh{}).radius == 0.0f);
  }
}

namespace {

struct IouStats {
  double min = 1.0, mean = 0.0;
};

IouStats silhouette_stats(const Mesh& full, const Mesh& lod, int poses, uint32_t seed) {
  IouStats s;
  for (const glm::mat4& T : typical_poses(full, poses, seed)) {
    const double iou = silhouette_iou(full, lod, T);
    s.min = std::min(s.min, iou);
    s.mean += iou / poses;
  }
  return s;
}

// Positions and indices only, every vertex used, every index in range.
void check_lod_shape(const Mesh& full, const Mesh& lod) {
  CHECK(lod.name == full.name + "_lod");
  CHECK((lod.normals.empty() && lod.colors.empty() && lod.uvs.empty()));
  std::vector<bool> used(lod.vertex_count(), false);
  for (uint32_t i : lod.indices) {
    if (i >= lod.vertex_count()) FAIL("index " << i << " out of range");
    used[i] = true;
  }
  CHECK(std::count(used.begin(), used.end(), false) == 0);
}

}  // namespace

TEST_CASE("mesh_lod: the default budget keeps the silhouette of the 14 real models") {
  for (const RealModel& m : real_models()) {
    CAPTURE(m.file.filename().string());
    const Mesh& full = loaded(m.file);
    const Mesh lod = simplify_mesh(full);
    CHECK(lod.triangle_count() <= LodOptions{}.target_triangles);
    CHECK(lod.triangle_count() >= LodOptions{}.target_triangles / 2);
    check_lod_shape(full, lod);
    const IouStats iou = silhouette_stats(full, lod, 8, 11);
    CHECK(iou.min >= 0.95);
    if (report())
      MESSAGE(full.name << ": " << full.triangle_count() << " -> " << lod.triangle_count()
                        << " triangles, diameter " << mesh_diameter(full) * 1000.0
                        << " mm (BOP " << m.diameter_m * 1000.0 << "), silhouette IoU min "
                        << iou.min << " mean " << iou.mean);
  }
}

TEST_CASE("mesh_lod: other budgets") {
  for (const size_t budget : {size_t{300}, size_t{3000}}) {
    for (const RealModel& m : real_models()) {
      CAPTURE(budget);
      CAPTURE(m.file.filename().string());
      const Mesh& full = loaded(m.file);
      const Mesh lod = simplify_mesh(full, {budget, LodOptions{}.max_error});
      CHECK(lod.triangle_count() <= budget);
      check_lod_shape(full, lod);
      const IouStats iou = silhouette_stats(full, lod, 4, 23);
      CHECK(iou.min >= (budget < 1000 ? 0.90 : 0.97));
      if (report())
        MESSAGE(full.name << " budget " << budget << ": " << lod.triangle_count()
                          << " triangles, IoU min " << iou.min << " mean " << iou.mean);
    }
  }
}

TEST_CASE("mesh_lod: a mesh under the budget keeps its triangles, welded and in vertex-cache order") {
  // A cube with split vertices per face (24), as glTF exporters write it: 12 triangles.
  Mesh cube;
  cube.name = "cube";
  for (int axis = 0; axis < 3; ++axis)
    for (const float side : {0.0f, 1.0f}) {
      const auto base = static_cast<uint32_t>(cube.positions.size());
      for (int k = 0; k < 4; ++k) {
        glm::vec3 p(0.0f);
        p[axis] = side;
        p[(axis + 1) % 3] = static_cast<float>(k & 1);
        p[(axis + 2) % 3] = static_cast<float>(k >> 1);
        cube.positions.push_back(p);
        cube.normals.emplace_back(0.0f);
      }
      cube.indices.insert(cube.indices.end(), {base, base + 1, base + 3, base, base + 3, base + 2});
    }
  const Mesh lod = simplify_mesh(cube);
  CHECK(lod.vertex_count() == 8);
  REQUIRE(lod.triangle_count() == 12);
  // The same triangles (as position triples, in any order: the LOD is in vertex-cache order).
  auto triangles = [](const Mesh& m) {
    std::vector<std::array<float, 9>> t;
    for (size_t i = 0; i + 2 < m.indices.size(); i += 3) {
      std::array<std::array<float, 3>, 3> v;
      for (int k = 0; k < 3; ++k) v[k] = {m.positions[m.indices[i + k]].x, m.positions[m.indices[i + k]].y, m.positions[m.indices[i + k]].z};
      // Rotate the corners so the smallest comes first: same winding, canonical start.
      const size_t first = static_cast<size_t>(std::min_element(v.begin(), v.end()) - v.begin());
      std::array<float, 9> flat{};
      for (size_t k = 0; k < 3; ++k)
        for (size_t c = 0; c < 3; ++c) flat[3 * k + c] = v[(first + k) % 3][c];
      t.push_back(flat);
    }
    std::sort(t.begin(), t.end());
    return t;
  };
  CHECK(triangles(lod) == triangles(cube));
  check_lod_shape(cube, lod);
  CHECK(simplify_mesh(Mesh{}).triangle_count() == 0);
}

TEST_CASE("mesh_lod: the budget wins over a too-tight error bound") {
  SUBCASE("real model, error bound 1e-6") {
    const Mesh& full = loaded(test::assets() / "lmo-models/models/obj_000001.ply");
    const Mesh lod = simplify_mesh(full, {500, 1e-6f});
    CHECK(lod.triangle_count() <= 500);
    CHECK(silhouette_stats(full, lod, 2, 5).min >= 0.9);
  }
  SUBCASE("triangle soup (every vertex on a border)") {
    Mesh soup;
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> u(0.0f, 0.1f);
    for (uint32_t i = 0; i < 15000; ++i) {
      soup.positions.emplace_back(u(rng), u(rng), u(rng));
      soup.indices.push_back(i);
    }
    CHECK(simplify_mesh(soup, {1000, 1e-3f}).triangle_count() <= 1000);
  }
}
