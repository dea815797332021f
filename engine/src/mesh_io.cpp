// Model loading: BOP PLY (ASCII / binary little-endian) and glTF 2.0 (tinygltf). Every malformed
// input ends in sand::Error naming the file; nothing here trusts a count, offset or index read
// from the file. (mesh_diameter and bounding_sphere live in mesh_lod.cpp with the other
// geometry derived from a loaded mesh.)
#include <algorithm>
#include <array>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <tiny_gltf.h>

#include "sand/engine/error.hpp"
#include "sand/engine/mesh.hpp"

namespace sand {
namespace {

namespace fs = std::filesystem;

[[noreturn]] void fail(const fs::path& path, const std::string& why) {
  throw Error(path.string() + ": " + why);
}

std::vector<char> read_bytes(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) fail(path, "no such file");
  if (!fs::is_regular_file(path, ec)) fail(path, "not a regular file");
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot be opened");
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.empty()) fail(path, "is empty");
  return bytes;
}

// Checked after any source: a NaN vertex poisons every depth comparison downstream.
void check_finite_and_indices(const Mesh& mesh, const fs::path& path) {
  for (const glm::vec3& p : mesh.positions)
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      fail(path, "has a NaN or infinite vertex position");
  for (uint32_t i : mesh.indices)
    if (i >= mesh.positions.size())
      fail(path, "vertex index " + std::to_string(i) + " out of range (" +
                     std::to_string(mesh.positions.size()) + " vertices)");
  if (mesh.indices.empty()) fail(path, "has no triangles");
}

glm::vec3 unit_or_zero(glm::vec3 n) {
  const float len = glm::length(n);
  return len > 0.0f && std::isfinite(len) ? n / len : glm::vec3(0.0f);
}

// ---------------------------------------------------------------------------------------- PLY

enum class PlyType { i8, u8, i16, u16, i32, u32, f32, f64 };

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::f32;
  bool is_list = false;
  PlyType count_type = PlyType::u8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

struct PlyHeader {
  bool binary = false;
  std::vector<PlyElement> elements;
  size_t data_offset = 0;
};

PlyType parse_ply_type(const std::string& s, const fs::path& path) {
  static const std::array<std::pair<const char*, PlyType>, 16> names = {{
      {"char", PlyType::i8},    {"int8", PlyType::i8},     {"uchar", PlyType::u8},
      {"uint8", PlyType::u8},   {"short", PlyType::i16},   {"int16", PlyType::i16},
      {"ushort", PlyType::u16}, {"uint16", PlyType::u16},  {"int", PlyType::i32},
      {"int32", PlyType::i32},  {"uint", PlyType::u32},    {"uint32", PlyType::u32},
      {"float", PlyType::f32},  {"float32", PlyType::f32}, {"double", PlyType::f64},
      {"float64", PlyType::f64}}};
  for (const auto& [name, type] : names)
    if (s == name) return type;
  fail(path, "corrupt PLY header: unknown property type '" + s + "'");
}

void parse_ply_line(const std::string& line, PlyHeader& h, const fs::path& path) {
  std::istringstream in(line);
  std::string key;
  in >> key;
  if (key.empty() || key == "comment" || key == "obj_info") return;
  if (key == "format") {
    std::string format;
    in >> format;
    if (format == "binary_big_endian") fail(path, "big-endian binary PLY is not supported");
    if (format != "ascii" && format != "binary_little_endian")
      fail(path, "corrupt PLY header: unknown format '" + format + "'");
    h.binary = format == "binary_little_endian";
  } else if (key == "element") {
    PlyElement el;
    if (!(in >> el.name >> el.count)) fail(path, "corrupt PLY header: bad element line");
    h.elements.push_back(el);
  } else if (key == "property") {
    if (h.elements.empty()) fail(path, "corrupt PLY header: property before any element");
    PlyProperty prop;
    std::string type, count_type;
    if (!(in >> type)) fail(path, "corrupt PLY header: bad property line");
    prop.is_list = type == "list";
    if (prop.is_list && !(in >> count_type >> type)) fail(path, "corrupt PLY header: bad list");
    if (!(in >> prop.name)) fail(path, "corrupt PLY header: property without a name");
    prop.type = parse_ply_type(type, path);
    if (prop.is_list) prop.count_type = parse_ply_type(count_type, path);
    h.elements.back().properties.push_back(prop);
  } else {
    fail(path, "corrupt PLY header: unexpected '" + key + "'");
  }
}

PlyHeader parse_ply_header(const std::vector<char>& bytes, const fs::path& path) {
  PlyHeader h;
  size_t pos = 0;
  bool first = true, has_format = false;
  while (pos < bytes.size()) {
    const auto nl = std::find(bytes.begin() + static_cast<std::ptrdiff_t>(pos), bytes.end(), '\n');
    std::string line(bytes.begin() + static_cast<std::ptrdiff_t>(pos), nl);
    pos = static_cast<size_t>(nl - bytes.begin()) + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (first && line != "ply") fail(path, "not a PLY file (no 'ply' magic line)");
    first = false;
    if (line == "ply") continue;
    if (line == "end_header") {
      if (!has_format) fail(path, "corrupt PLY header: no format line");
      h.data_offset = std::min(pos, bytes.size());
      return h;
    }
    has_format = has_format || line.rfind("format", 0) == 0;
    parse_ply_line(line, h, path);
  }
  fail(path, "corrupt PLY header: no end_header");
}

// Reads scalar values from the PLY body, ASCII tokens or little-endian binary alike.
class PlyCursor {
 public:
  PlyCursor(const std::vector<char>& bytes, size_t offset, bool binary, const fs::path& path)
      : data_(bytes.data()), end_(bytes.size()), pos_(offset), binary_(binary), path_(path) {}

  double read(PlyType type) { return binary_ ? read_binary(type) : read_ascii(); }
  size_t remaining() const { return end_ - pos_; }

  // A list length: each item takes at least one byte, so a longer list means truncation.
  uint64_t read_list_size(PlyType type) {
    const double v = read(type);
    if (!(v >= 0.0) || v != std::floor(v)) fail(path_, "corrupt PLY data: bad list size");
    if (v > static_cast<double>(remaining())) truncated();
    return static_cast<uint64_t>(v);
  }

  uint32_t read_index(PlyType type) {
    const double v = read(type);
    if (!(v >= 0.0 && v < 4294967296.0) || v != std::floor(v))
      fail(path_, "vertex index " + (std::ostringstream() << v).str() + " out of range");
    return static_cast<uint32_t>(v);
  }

  [[noreturn]] void truncated() const { fail(path_, "truncated PLY data (file ends early)"); }

 private:
  double read_ascii() {
    while (pos_ < end_ && std::isspace(static_cast<unsigned char>(data_[pos_]))) ++pos_;
    if (pos_ == end_) truncated();
    double v = 0.0;
    const auto [next, ec] = std::from_chars(data_ + pos_, data_ + end_, v);
    if (ec != std::errc()) fail(path_, "corrupt PLY data: not a number near byte " +
                                           std::to_string(pos_));
    pos_ = static_cast<size_t>(next - data_);
    return v;
  }

  template <typename T>
  double take() {
    static_assert(std::endian::native == std::endian::little, "binary PLY assumes a LE host");
    if (end_ - pos_ < sizeof(T)) truncated();
    T v;
    std::memcpy(&v, data_ + pos_, sizeof(T));
    pos_ += sizeof(T);
    return static_cast<double>(v);
  }

  double read_binary(PlyType type) {
    switch (type) {
      case PlyType::i8: return take<int8_t>();
      case PlyType::u8: return take<uint8_t>();
      case PlyType::i16: return take<int16_t>();
      case PlyType::u16: return take<uint16_t>();
      case PlyType::i32: return take<int32_t>();
      case PlyType::u32: return take<uint32_t>();
      case PlyType::f32: return take<float>();
      case PlyType::f64: return take<double>();
    }
    return 0.0;
  }

  const char* data_;
  size_t end_, pos_;
  bool binary_;
  const fs::path& path_;
};

void skip_property(PlyCursor& cur, const PlyProperty& prop) {
  const uint64_t n = prop.is_list ? cur.read_list_size(prop.count_type) : 1;
  for (uint64_t i = 0; i < n; ++i) cur.read(prop.type);
}

// Vertex property slots: x y z nx ny nz red green blue alpha u v.
int vertex_slot(const std::string& name) {
  static const std::array<std::pair<const char*, int>, 16> slots = {{
      {"x", 0}, {"y", 1}, {"z", 2}, {"nx", 3}, {"ny", 4}, {"nz", 5}, {"red", 6}, {"green", 7},
      {"blue", 8}, {"alpha", 9}, {"texture_u", 10}, {"texture_v", 11}, {"s", 10}, {"t", 11},
      {"u", 10}, {"v", 11}}};
  for (const auto& [n, slot] : slots)
    if (name == n) return slot;
  return -1;
}

// Colours stored as integers are normalised by their type's maximum; floats are taken as is.
double colour_scale(PlyType type) {
  switch (type) {
    case PlyType::u8: case PlyType::i8: return 1.0 / 255.0;
    case PlyType::u16: case PlyType::i16: return 1.0 / 65535.0;
    case PlyType::u32: case PlyType::i32: return 1.0 / 4294967295.0;
    default: return 1.0;
  }
}

void read_ply_vertices(PlyCursor& cur, const PlyElement& el, Mesh& mesh, const fs::path& path) {
  std::array<bool, 12> has{};
  for (const auto& p : el.properties)
    if (const int slot = vertex_slot(p.name); !p.is_list && slot >= 0) has[size_t(slot)] = true;
  if (!has[0] || !has[1] || !has[2]) fail(path, "PLY vertices lack x, y or z");
  const bool normals = has[3] && has[4] && has[5], colours = has[6] && has[7] && has[8];
  const bool uvs = has[10] && has[11];
  mesh.positions.reserve(el.count);  // bounded by the file size in load_ply
  for (uint64_t i = 0; i < el.count; ++i) {
    std::array<double, 12> v{0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 0, 0};
    for (const auto& p : el.properties) {
      const int slot = p.is_list ? -1 : vertex_slot(p.name);
      if (slot < 0) { skip_property(cur, p); continue; }
      const bool colour = slot >= 6 && slot <= 9;
      v[size_t(slot)] = cur.read(p.type) * (colour ? colour_scale(p.type) : 1.0);
    }
    mesh.positions.emplace_back(v[0], v[1], v[2]);
    if (normals) mesh.normals.push_back(unit_or_zero(glm::vec3(v[3], v[4], v[5])));
    if (colours) mesh.colors.emplace_back(v[6], v[7], v[8], v[9]);
    if (uvs) mesh.uvs.emplace_back(v[10], v[11]);
  }
}

void read_ply_faces(PlyCursor& cur, const PlyElement& el, Mesh& mesh, const fs::path& path) {
  const auto list = std::find_if(el.properties.begin(), el.properties.end(), [](const auto& p) {
    return p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index");
  });
  if (list == el.properties.end()) fail(path, "PLY faces have no vertex_indices list");
  std::vector<uint32_t> polygon;
  for (uint64_t f = 0; f < el.count; ++f) {
    for (const auto& p : el.properties) {
      if (&p != &*list) { skip_property(cur, p); continue; }
      polygon.resize(cur.read_list_size(p.count_type));
      for (auto& i : polygon) i = cur.read_index(p.type);
      // Fan triangulation: exact for the convex polygons scanners and BOP tools write.
      for (size_t k = 2; k < polygon.size(); ++k)
        mesh.indices.insert(mesh.indices.end(), {polygon[0], polygon[k - 1], polygon[k]});
    }
  }
}

Mesh load_ply(const fs::path& path) {
  const std::vector<char> bytes = read_bytes(path);
  const PlyHeader header = parse_ply_header(bytes, path);
  PlyCursor cur(bytes, header.data_offset, header.binary, path);
  Mesh mesh;
  bool has_vertices = false;
  for (const PlyElement& el : header.elements) {
    // Every row of an element with properties takes at least a byte (or an ASCII digit).
    if (el.properties.empty()) continue;
    if (el.count > cur.remaining()) cur.truncated();
    if (el.name == "vertex") {
      read_ply_vertices(cur, el, mesh, path);
      has_vertices = true;
    } else if (el.name == "face") {
      read_ply_faces(cur, el, mesh, path);
    } else {
      for (uint64_t i = 0; i < el.count; ++i)
        for (const auto& p : el.properties) skip_property(cur, p);
    }
  }
  if (!has_vertices) fail(path, "PLY has no vertex element");
  return mesh;
}

// --------------------------------------------------------------------------------------- glTF

// The element `i` of a glTF array, or a failure: indices in the file are never trusted.
template <typename T>
const T& item(const std::vector<T>& v, int i, const fs::path& path, const char* what) {
  if (i < 0 || static_cast<size_t>(i) >= v.size()) fail(path, std::string("bad glTF ") + what);
  return v[static_cast<size_t>(i)];
}

// A bounds-checked view of one accessor's elements.
struct AccessorView {
  const unsigned char* base = nullptr;
  size_t stride = 0, count = 0;
  int component_type = 0, components = 0;
  bool normalized = false;
};

// Whether `count` elements of `elem` bytes, `stride` apart from `start`, fit in `n` bytes.
// Offsets and counts are 64-bit values from the JSON: divide before multiplying.
bool span_fits(size_t start, size_t count, size_t stride, size_t elem, size_t n) {
  if (start > n) return false;
  if (count == 0) return true;
  return count - 1 <= (n - start) / stride && (count - 1) * stride + elem <= n - start;
}

AccessorView view_accessor(const tinygltf::Model& m, int index, const fs::path& path) {
  const tinygltf::Accessor& a = item(m.accessors, index, path, "accessor index");
  if (a.sparse.isSparse) fail(path, "sparse glTF accessors are not supported");
  const tinygltf::BufferView& bv = item(m.bufferViews, a.bufferView, path, "bufferView index");
  const std::vector<unsigned char>& data = item(m.buffers, bv.buffer, path, "buffer index").data;
  const int stride = a.ByteStride(bv);
  const int size = tinygltf::GetComponentSizeInBytes(static_cast<uint32_t>(a.componentType));
  const int comps = tinygltf::GetNumComponentsInType(static_cast<uint32_t>(a.type));
  if (stride <= 0 || size <= 0 || comps <= 0) fail(path, "glTF accessor with a bad type or stride");
  const size_t n = data.size(), st = size_t(stride), elem = size_t(size * comps);
  if (bv.byteOffset > n || a.byteOffset > n ||  // so that their sum cannot wrap
      !span_fits(bv.byteOffset + a.byteOffset, a.count, st, elem, n) ||
      !span_fits(a.byteOffset, a.count, st, elem, bv.byteLength))
    fail(path, "glTF accessor runs past the end of its buffer (truncated data)");
  return {data.data() + bv.byteOffset + a.byteOffset, st, a.count, a.componentType, comps,
          a.normalized};
}

// One component as float, normalising integer types where the accessor says so (colours, uvs).
float component(const AccessorView& v, size_t i, int c) {
  const unsigned char* p = v.base + i * v.stride;
  auto get = [&](auto zero, double max) {
    decltype(zero) x;
    std::memcpy(&x, p + static_cast<size_t>(c) * sizeof(x), sizeof(x));
    return static_cast<float>(v.normalized ? std::max(static_cast<double>(x) / max, -1.0) : x);
  };
  switch (v.component_type) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return get(0.0f, 1.0);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return get(uint8_t{}, 255.0);
    case TINYGLTF_COMPONENT_TYPE_BYTE: return get(int8_t{}, 127.0);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return get(uint16_t{}, 65535.0);
    case TINYGLTF_COMPONENT_TYPE_SHORT: return get(int16_t{}, 32767.0);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: return get(uint32_t{}, 4294967295.0);
    default: return 0.0f;
  }
}

// The accessor `index` as N-vectors (missing components 1, so RGB colours get alpha 1).
template <int N>
std::vector<glm::vec<N, float>> read_vectors(const tinygltf::Model& m, int index,
                                             int min_components, const fs::path& path) {
  const AccessorView v = view_accessor(m, index, path);
  if (v.components < min_components || v.components > 4) fail(path, "glTF accessor wrong type");
  std::vector<glm::vec<N, float>> out(v.count, glm::vec<N, float>(1.0f));
  for (size_t i = 0; i < v.count; ++i)
    for (int c = 0; c < std::min(N, v.components); ++c) out[i][c] = component(v, i, c);
  return out;
}

uint32_t index_at(const AccessorView& v, size_t i) {
  const unsigned char* p = v.base + i * v.stride;
  uint8_t u8 = 0;
  uint16_t u16 = 0;
  uint32_t u32 = 0;
  switch (v.component_type) {
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: std::memcpy(&u8, p, 1); return u8;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: std::memcpy(&u16, p, 2); return u16;
    default: std::memcpy(&u32, p, 4); return u32;
  }
}

// Triangle-list indices of a primitive, checked against its vertex count.
std::vector<uint32_t> read_indices(const tinygltf::Model& m, const tinygltf::Primitive& prim,
                                   size_t vertex_count, const fs::path& path) {
  std::vector<uint32_t> out;
  if (prim.indices < 0) {  // non-indexed: consecutive vertex triples
    out.resize(vertex_count - vertex_count % 3);
    for (size_t i = 0; i < out.size(); ++i) out[i] = static_cast<uint32_t>(i);
    return out;
  }
  const AccessorView v = view_accessor(m, prim.indices, path);
  const int t = v.component_type;
  if (v.components != 1 || (t != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
                            t != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
                            t != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT))
    fail(path, "glTF index accessor is not unsigned integer scalars");
  out.resize(v.count - v.count % 3);
  for (size_t i = 0; i < out.size(); ++i) {
    out[i] = index_at(v, i);
    if (out[i] >= vertex_count)
      fail(path, "vertex index " + std::to_string(out[i]) + " out of range");
  }
  return out;
}

struct GltfState {
  const tinygltf::Model& model;
  const fs::path& path;
  Mesh mesh;
  size_t primitives = 0, with_normals = 0;
  int first_material = -1, textured_material = -1;
};

int attribute(const tinygltf::Primitive& prim, const char* name) {
  const auto it = prim.attributes.find(name);
  return it == prim.attributes.end() ? -1 : it->second;
}

// Normals, colours and uvs of one primitive whose positions start at `base`. A primitive that
// lacks colours or uvs is padded (white, zero) so the arrays stay parallel to the positions;
// normals are dropped at the end unless every primitive had them.
void append_attributes(GltfState& s, const tinygltf::Primitive& prim, const glm::mat4& M,
                       size_t base) {
  Mesh& mesh = s.mesh;
  const size_t end = mesh.positions.size();
  const auto checked = [&](auto values) {
    if (values.size() != end - base) fail(s.path, "glTF attribute count differs from POSITION's");
    return values;
  };
  mesh.normals.resize(base, glm::vec3(0.0f));
  if (const int a = attribute(prim, "NORMAL"); a >= 0) {
    ++s.with_normals;
    const glm::mat3 normal_matrix = glm::transpose(glm::inverse(glm::mat3(M)));
    for (const auto& n : checked(read_vectors<3>(s.model, a, 3, s.path)))
      mesh.normals.push_back(unit_or_zero(normal_matrix * n));
  }
  if (const int a = attribute(prim, "COLOR_0"); a >= 0 || !mesh.colors.empty()) {
    mesh.colors.resize(base, glm::vec4(1.0f));
    if (a >= 0)
      for (const auto& c : checked(read_vectors<4>(s.model, a, 3, s.path)))
        mesh.colors.push_back(c);
  }
  if (const int a = attribute(prim, "TEXCOORD_0"); a >= 0 || !mesh.uvs.empty()) {
    mesh.uvs.resize(base, glm::vec2(0.0f));
    if (a >= 0)
      for (const auto& uv : checked(read_vectors<2>(s.model, a, 2, s.path)))
        mesh.uvs.push_back(uv);
  }
  mesh.normals.resize(end, glm::vec3(0.0f));
  if (!mesh.colors.empty()) mesh.colors.resize(end, glm::vec4(1.0f));
  if (!mesh.uvs.empty()) mesh.uvs.resize(end, glm::vec2(0.0f));
}

void append_primitive(GltfState& s, const tinygltf::Primitive& prim, const glm::mat4& M) {
  // Only triangle lists (mode 4; tinygltf's -1 is "unset", which glTF defines as 4).
  const bool triangles = prim.mode == TINYGLTF_MODE_TRIANGLES || prim.mode == -1;
  if (!triangles || attribute(prim, "POSITION") < 0) return;
  const auto pos = read_vectors<3>(s.model, attribute(prim, "POSITION"), 3, s.path);
  const std::vector<uint32_t> idx = read_indices(s.model, prim, pos.size(), s.path);
  Mesh& mesh = s.mesh;
  const size_t base = mesh.positions.size();
  const auto b = static_cast<uint32_t>(base);
  const bool mirrored = glm::determinant(glm::mat3(M)) < 0.0f;  // keep outside faces CCW
  for (size_t t = 0; t + 2 < idx.size(); t += 3)
    mesh.indices.insert(mesh.indices.end(), {b + idx[t], b + idx[t + (mirrored ? 2 : 1)],
                                             b + idx[t + (mirrored ? 1 : 2)]});
  for (const glm::vec3& p : pos) mesh.positions.emplace_back(M * glm::vec4(p, 1.0f));
  append_attributes(s, prim, M, base);
  ++s.primitives;
  if (prim.material < 0) return;
  const tinygltf::Material& mat = item(s.model.materials, prim.material, s.path, "material");
  if (s.first_material < 0) s.first_material = prim.material;
  if (s.textured_material < 0 && mat.pbrMetallicRoughness.baseColorTexture.index >= 0)
    s.textured_material = prim.material;
}

glm::mat4 node_transform(const tinygltf::Node& n) {
  if (n.matrix.size() == 16) return glm::mat4(glm::make_mat4(n.matrix.data()));  // column-major
  glm::dmat4 M(1.0);
  if (n.translation.size() == 3) M = glm::translate(M, glm::make_vec3(n.translation.data()));
  if (n.rotation.size() == 4)  // glTF stores x y z w; glm's constructor takes w first
    M *= glm::mat4_cast(glm::dquat(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]));
  if (n.scale.size() == 3) M = glm::scale(M, glm::make_vec3(n.scale.data()));
  return glm::mat4(M);
}

void visit_node(GltfState& s, int index, const glm::mat4& parent, size_t depth) {
  const tinygltf::Node& node = item(s.model.nodes, index, s.path, "node index");
  // Deeper than the node count means the "hierarchy" has a cycle.
  if (depth > s.model.nodes.size()) fail(s.path, "glTF node hierarchy has a cycle");
  const glm::mat4 M = parent * node_transform(node);
  if (node.mesh >= 0)
    for (const auto& prim : item(s.model.meshes, node.mesh, s.path, "mesh index").primitives)
      append_primitive(s, prim, M);
  for (int child : node.children) visit_node(s, child, M, depth + 1);
}

// The material's base-colour image as RGBA8 (16-bit channels keep their high byte).
std::optional<Texture> base_color_texture(const tinygltf::Model& m, int material,
                                          const fs::path& path) {
  if (material < 0) return std::nullopt;
  const int tex = m.materials[size_t(material)].pbrMetallicRoughness.baseColorTexture.index;
  const int source = item(m.textures, tex, path, "texture").source;
  if (source < 0) return std::nullopt;  // an image only an extension provides
  const tinygltf::Image& img = item(m.images, source, path, "image");
  const size_t bytes = img.bits == 16 ? 2 : 1, c = static_cast<size_t>(img.component);
  const size_t pixels = size_t(std::max(img.width, 0)) * size_t(std::max(img.height, 0));
  if (pixels == 0 || c < 1 || c > 4 || (img.bits != 8 && img.bits != 16) ||
      img.image.size() < pixels * c * bytes)
    fail(path, "base-colour texture image could not be decoded");
  Texture t{img.width, img.height, std::vector<uint8_t>(pixels * 4, 255)};
  for (size_t i = 0; i < pixels; ++i) {
    const auto channel = [&](size_t k) { return img.image[(i * c + k) * bytes + bytes - 1]; };
    uint8_t* out = &t.rgba[i * 4];
    if (c >= 3) {
      for (size_t k = 0; k < c; ++k) out[k] = channel(k);
    } else {  // grey [+ alpha]
      out[0] = out[1] = out[2] = channel(0);
      if (c == 2) out[3] = channel(1);
    }
  }
  return t;
}

tinygltf::Model read_gltf(const fs::path& path, bool binary) {
  read_bytes(path);  // missing / empty file errors in our wording
  tinygltf::TinyGLTF loader;
  tinygltf::Model model;
  std::string err, warn;
  const bool ok = binary ? loader.LoadBinaryFromFile(&model, &err, &warn, path.string())
                         : loader.LoadASCIIFromFile(&model, &err, &warn, path.string());
  if (!ok) {
    std::replace(err.begin(), err.end(), '\n', ' ');
    fail(path, "corrupt glTF: " + (err.empty() ? std::string("unreadable") : err));
  }
  return model;
}

Mesh load_gltf(const fs::path& path, bool binary) {
  const tinygltf::Model model = read_gltf(path, binary);
  GltfState s{model, path, {}};
  if (!model.scenes.empty()) {
    const int scene = std::max(model.defaultScene, 0);
    for (int root : item(model.scenes, scene, path, "default scene").nodes)
      visit_node(s, root, glm::mat4(1.0f), 0);
  } else {  // no scene: every mesh once, untransformed
    for (const auto& mesh : model.meshes)
      for (const auto& prim : mesh.primitives) append_primitive(s, prim, glm::mat4(1.0f));
  }
  if (s.with_normals < s.primitives) s.mesh.normals.clear();
  s.mesh.base_color_texture = base_color_texture(model, s.textured_material, path);
  if (const int mat = std::max(s.textured_material, s.first_material); mat >= 0) {
    const auto& f = model.materials[size_t(mat)].pbrMetallicRoughness.baseColorFactor;
    if (f.size() == 4) s.mesh.base_color_factor = glm::vec4(f[0], f[1], f[2], f[3]);
  }
  return std::move(s.mesh);
}

}  // namespace

Mesh load_mesh(const std::filesystem::path& path, LengthUnit unit) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  const bool ply = ext == ".ply";
  if (!ply && ext != ".glb" && ext != ".gltf") {
    read_bytes(path);  // a missing file is reported as missing, whatever its name
    fail(path, "unknown model extension '" + ext + "' (expected .glb, .gltf or .ply)");
  }
  Mesh mesh = ply ? load_ply(path) : load_gltf(path, ext == ".glb");
  mesh.name = path.stem().string();
  if (unit == LengthUnit::millimetres || (unit == LengthUnit::automatic && ply))
    for (glm::vec3& p : mesh.positions) p *= 0.001f;
  check_finite_and_indices(mesh, path);
  return mesh;
}

}  // namespace sand
