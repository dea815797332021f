// The hard preset of the scene generator (sand make-scenes --preset hard, sand/synth/hard_layout.hpp):
// the default preset's output is what it was before the preset existed, nothing interpenetrates,
// stacked and leaning objects touch their supports, props occlude in depth and in visib_fract but
// are not ground truth, and the preset is deterministic by seed.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>

#include <glm/gtc/matrix_transform.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "sand/engine/cpu_raster.hpp"
#include "sand/io/bop.hpp"
#include "sand/synth/distractors.hpp"
#include "sand/synth/hard_layout.hpp"
#include "sand/synth/scene_writer.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using namespace sand;
using namespace sand::synth;
using nlohmann::json;

namespace {

std::string bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), {}};
}

// FNV-1a 64, continued from h.
uint64_t fnv1a(const std::string& data, uint64_t h = 0xcbf29ce484222325ull) {
  for (unsigned char c : data) {
    h ^= c;
    h *= 0x100000001b3ull;
  }
  return h;
}

// Every file of out/test/ (sorted relative paths): FNV-1a over "path\0bytes" of each in turn.
uint64_t tree_hash(const fs::path& out, size_t& files) {
  std::vector<std::string> rel;
  for (const auto& e : fs::recursive_directory_iterator(out / "test"))
    if (e.is_regular_file()) rel.push_back(fs::relative(e.path(), out).string());
  std::sort(rel.begin(), rel.end());
  uint64_t h = 0xcbf29ce484222325ull;
  for (const std::string& r : rel) h = fnv1a(r + std::string(1, '\0') + bytes(out / r), h);
  files = rel.size();
  return h;
}

GeneratorOptions hard_options() {
  GeneratorOptions o;
  o.preset = Preset::hard;
  o.width = 160;
  o.height = 120;
  o.scenes = 1;
  o.texture_size = 128;
  return o;
}

std::vector<ObjectSpec> small_set() { return select_objects(default_object_set(test::assets()), {101, 108, 8, 14, 5, 21}); }

std::vector<glm::dvec3> world_vertices(const Mesh& m, const glm::dmat4& T) {
  std::vector<glm::dvec3> v;
  for (const glm::vec3& p : m.positions) v.emplace_back(T * glm::dvec4(glm::dvec3(p), 1.0));
  return v;
}

std::vector<glm::dvec3> primitive_corners(const Primitive& p) {
  std::vector<glm::dvec3> out;
  for (const glm::dvec2& q : primitive_footprint(p)) {  // a cylinder's circumscribed 32-gon: contains it
    out.emplace_back(q, p.T_table_prim[3][2]);
    out.emplace_back(q, primitive_top(p));
  }
  return out;
}

// A point set's convex hull seen from above and its height range.
struct Hull {
  Polygon xy;
  double zlo = 1e9, zhi = -1e9;
};
Hull hull_of(const std::vector<glm::dvec3>& v) {
  Hull h;
  std::vector<glm::dvec2> f;
  for (const glm::dvec3& p : v) f.emplace_back(p.x, p.y), h.zlo = std::min(h.zlo, p.z), h.zhi = std::max(h.zhi, p.z);
  h.xy = convex_hull_2d(std::move(f));
  return h;
}

// The convex hulls of two point sets are disjoint (up to `tol`) when some axis separates them:
// world z, or an edge normal of either's footprint (the separating-axis theorem for the prisms
// over their footprints, which contain the hulls: conservative).
bool separated(const Hull& a, const Hull& b, double tol) {
  if (std::max(b.zlo - a.zhi, a.zlo - b.zhi) >= -tol) return true;
  return polygon_separation(a.xy, b.xy) >= -tol;
}

// Generalised winding number of the closed triangle mesh (vertices V, triangles of m) about q:
// the triangles' signed solid angles (Van Oosterom and Strackee 1983) over 4 pi; about 1 inside,
// 0 outside (and robust to small holes of a scan).
double winding_number(const std::vector<glm::dvec3>& V, const Mesh& m, const glm::dvec3& q) {
  double sum = 0;
  for (size_t t = 0; t + 2 < m.indices.size(); t += 3) {
    const glm::dvec3 a = V[m.indices[t]] - q, b = V[m.indices[t + 1]] - q, c = V[m.indices[t + 2]] - q;
    const double la = glm::length(a), lb = glm::length(b), lc = glm::length(c);
    const double num = glm::dot(a, glm::cross(b, c));
    const double den = la * lb * lc + glm::dot(a, b) * lc + glm::dot(a, c) * lb + glm::dot(b, c) * la;
    sum += 2 * std::atan2(num, den);
  }
  return sum / (4 * 3.14159265358979323846);
}

// Distance from p to the triangle abc (Ericson, Real-Time Collision Detection, 5.1.5).
double point_triangle_distance(const glm::dvec3& p, const glm::dvec3& a, const glm::dvec3& b, const glm::dvec3& c) {
  const glm::dvec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = glm::dot(ab, ap), d2 = glm::dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) return glm::length(p - a);
  const glm::dvec3 bp = p - b;
  const double d3 = glm::dot(ab, bp), d4 = glm::dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) return glm::length(p - b);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return glm::length(p - (a + d1 / (d1 - d3) * ab));
  const glm::dvec3 cp = p - c;
  const double d5 = glm::dot(ab, cp), d6 = glm::dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) return glm::length(p - c);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return glm::length(p - (a + d2 / (d2 - d6) * ac));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) return glm::length(p - (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b)));
  const double den = 1 / (va + vb + vc);
  return glm::length(p - (a + ab * (vb * den) + ac * (vc * den)));
}

// The vertices of `a` inside the bounding box of `b` (only these can be inside b's closed mesh),
// every k-th of them so that at most `cap` remain.
std::vector<glm::dvec3> inside_box_of(const std::vector<glm::dvec3>& a, const std::vector<glm::dvec3>& b, size_t cap) {
  glm::dvec3 lo(1e9), hi(-1e9);
  for (const glm::dvec3& p : b) lo = glm::min(lo, p), hi = glm::max(hi, p);
  std::vector<glm::dvec3> in;
  for (const glm::dvec3& p : a)
    if (glm::all(glm::greaterThanEqual(p, lo)) && glm::all(glm::lessThanEqual(p, hi))) in.push_back(p);
  if (in.size() <= cap) return in;
  std::vector<glm::dvec3> out;
  const size_t step = (in.size() + cap - 1) / cap;
  for (size_t k = 0; k < in.size(); k += step) out.push_back(in[k]);
  return out;
}

// The least distance of a's vertices near b (within 5 mm of its box, at most 1500) to b's
// triangles near them.
double near_distance(const std::vector<glm::dvec3>& a, const std::vector<glm::dvec3>& b, const Mesh& mb) {
  glm::dvec3 lo(1e9), hi(-1e9);
  for (const glm::dvec3& p : b) lo = glm::min(lo, p), hi = glm::max(hi, p);
  std::vector<glm::dvec3> near;
  for (const glm::dvec3& p : a)
    if (glm::all(glm::greaterThanEqual(p, lo - 0.005)) && glm::all(glm::lessThanEqual(p, hi + 0.005))) near.push_back(p);
  if (near.empty()) return 1e9;
  glm::dvec3 nlo(1e9), nhi(-1e9);
  for (const glm::dvec3& p : near) nlo = glm::min(nlo, p), nhi = glm::max(nhi, p);
  const size_t step = (near.size() + 1499) / 1500;
  double best = 1e9;
  for (size_t t = 0; t + 2 < mb.indices.size(); t += 3) {
    const glm::dvec3 &x = b[mb.indices[t]], &y = b[mb.indices[t + 1]], &z = b[mb.indices[t + 2]];
    const glm::dvec3 tlo = glm::min(x, glm::min(y, z)), thi = glm::max(x, glm::max(y, z));
    if (glm::any(glm::lessThan(thi, nlo - 0.005)) || glm::any(glm::greaterThan(tlo, nhi + 0.005))) continue;
    for (size_t k = 0; k < near.size(); k += step) best = std::min(best, point_triangle_distance(near[k], x, y, z));
  }
  return best;
}

// T_cam_world from scene_camera.json's cam_R_w2c (row-major) and cam_t_w2c (mm).
glm::dmat4 camera_pose(const json& cam) {
  glm::dmat4 T(1.0);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) T[c][r] = cam.at("cam_R_w2c")[static_cast<size_t>(3 * r + c)].get<double>();
    T[3][r] = cam.at("cam_t_w2c")[static_cast<size_t>(r)].get<double>() / 1000;
  }
  return T;
}

}  // namespace

TEST_CASE("hard preset: the default preset writes what it wrote before the preset existed") {
  // Recorded with the sand binary built from commit 86f23dd (before any of the hard preset's code):
  //   sand make-scenes --seed 1 --scenes 2 --width 160 --height 120 --objects 101,108,8,14
  //        --renderer cpu --quiet --out DIR
  // and FNV-1a 64 of DIR/test/ as tree_hash computes it (a Python script, not this code).
  const fs::path out = test::temp_dir("hard_default") / "ds";
  std::string log;
  REQUIRE(test::run_sand("make-scenes --seed 1 --scenes 2 --width 160 --height 120 --objects 101,108,8,14 "
                         "--renderer cpu --quiet --out " + out.string(), log) == 0);
  INFO(log);
  const std::map<std::string, uint64_t> recorded = {
      {"test/000000/depth/000000.png", 0xd25cfc0cac3fab25ull}, {"test/000000/rgb/000000.png", 0xad140e7ff6ee764eull},
      {"test/000000/scene_camera.json", 0x65186dd81f13f209ull}, {"test/000000/scene_gt.json", 0x9714e40318592aa2ull},
      {"test/000000/scene_gt_info.json", 0xa5d97db527b5aa8eull}, {"test/000001/depth/000000.png", 0x847ba5859e394311ull},
      {"test/000001/rgb/000000.png", 0x99b4c77fcd65e37bull}, {"test/000001/scene_camera.json", 0xfca589899ed1219eull},
      {"test/000001/scene_gt.json", 0xa3c3977ae6c5acc2ull}, {"test/000001/scene_gt_info.json", 0xa90d84bb911d44c5ull},
  };
  for (const auto& [rel, h] : recorded) {
    CAPTURE(rel);
    CHECK(fnv1a(bytes(out / rel)) == h);
  }
  size_t files = 0;
  CHECK(tree_hash(out, files) == 0xa0648b48d99d0a03ull);  // every file of test/, masks included
  CHECK(files == 24u);
  const json gen = json::parse(bytes(out / "generator.json"));
  CHECK(gen.at("preset") == "default");
}

TEST_CASE("hard preset: nothing interpenetrates, stacked and leaning objects touch their supports") {
  // Loaded once: the whole set (its stable poses take a few seconds).
  static const SceneGenerator gen(default_object_set(test::assets()), [] {
    GeneratorOptions o;
    o.preset = Preset::hard;
    return o;
  }());
  std::map<Rest::Kind, int> kinds;
  size_t props = 0, occluders = 0;
  for (int s = 0; s < 20; ++s) {
    CAPTURE(s);
    const SceneGenerator::Layout l = gen.layout(s);
    REQUIRE(l.rests.size() == l.placements.size());
    std::vector<std::vector<glm::dvec3>> obj;
    std::vector<Hull> obj_hull, prim;
    for (const Placement& p : l.placements) {
      obj.push_back(world_vertices(gen.meshes()[p.model], p.T_table_obj));
      obj_hull.push_back(hull_of(obj.back()));
    }
    for (const Primitive& p : l.props) prim.push_back(hull_of(primitive_corners(p)));
    props += l.props.size();
    for (size_t i = 0; i < obj.size(); ++i) {
      CAPTURE(i);
      const double lo = obj_hull[i].zlo;
      CHECK(lo > -1e-6);  // nothing below the table
      for (size_t j = 0; j < i; ++j) {
        // An object leaning on another touches it where their hulls overlap: the exact mesh test
        // is in "objects lean on objects" below.
        const auto leans_on = [&](size_t a, size_t b) {
          return l.rests[a].kind == Rest::Kind::leaning_on_object && l.rests[a].support == b;
        };
        if (!leans_on(i, j) && !leans_on(j, i)) CHECK(separated(obj_hull[i], obj_hull[j], 1e-6));
      }
      for (size_t k = 0; k < prim.size(); ++k) {
        CAPTURE(k);
        CHECK(separated(obj_hull[i], prim[k], 1e-6));
        if (polygon_separation(obj_hull[i].xy, prim[k].xy) > 0.01) continue;  // far apart
        double inside = 0;  // the deepest vertex inside the prop's exact solid
        for (const glm::dvec3& v : obj[i]) inside = std::min(inside, primitive_signed_distance(l.props[k], v));
        CHECK(inside > -1e-6);
      }
      const Rest& r = l.rests[i];
      ++kinds[r.kind];
      const glm::dvec4 com = l.placements[i].T_table_obj * glm::dvec4(centre_of_mass(gen.meshes()[l.placements[i].model]), 1.0);
      switch (r.kind) {
        case Rest::Kind::table: CHECK(lo < 1e-3); CHECK(r.level == 1); break;
        case Rest::Kind::on_primitive: {
          REQUIRE(r.support < l.props.size());
          const Primitive& box = l.props[r.support];
          CHECK(box.role == Primitive::Role::support);
          CHECK(std::abs(lo - primitive_top(box)) < 1e-3);  // touches the top face
          const Polygon top = primitive_footprint(box);
          double out = -1e9;  // footprint inside the top face
          for (const glm::dvec2& q : l.placements[i].footprint) out = std::max(out, polygon_separation(top, Polygon{q}));
          CHECK(out <= 0);
          CHECK(r.level == 2);  // the box is the first level
          break;
        }
        case Rest::Kind::on_object: {
          REQUIRE(r.support < obj.size());
          double lower_top = -1e9;
          for (const glm::dvec3& v : obj[r.support]) lower_top = std::max(lower_top, v.z);
          CHECK(std::abs(lo - lower_top) < 1e-3);  // touches the lower object's top
          CHECK(polygon_separation(l.placements[r.support].footprint, Polygon{glm::dvec2(com)}) < 0);  // over it
          CHECK(r.level == l.rests[r.support].level + 1);
          CHECK(r.level <= HardOptions{}.max_stack_level);
          const Rest::Kind below = l.rests[r.support].kind;
          CHECK((below == Rest::Kind::table || below == Rest::Kind::on_primitive || below == Rest::Kind::on_object));
          break;
        }
        case Rest::Kind::leaning_on_object: {
          REQUIRE(r.support < obj.size());
          CHECK(r.support != i);
          CHECK(lo < 1e-3);  // stands on the table
          CHECK(l.rests[r.support].kind == Rest::Kind::table);
          CHECK(r.level == 1);
          break;
        }
        case Rest::Kind::leaning: {
          REQUIRE(r.support < l.props.size());
          const Primitive& wall = l.props[r.support];
          CHECK(wall.role == Primitive::Role::wall);
          CHECK(lo < 1e-3);  // stands on the table
          double touch = 1e9;
          for (const glm::dvec3& v : obj[i]) touch = std::min(touch, primitive_signed_distance(wall, v));
          CHECK(touch > -1e-6);
          CHECK(touch < 1e-3);  // touches the wall
          // Gravity turns it into the wall: its centre of mass is nearer the wall than its foot.
          const double mid = 0.5 * primitive_top(wall);
          double foot = 1e9;
          for (const glm::dvec3& v : obj[i])
            if (v.z < 1e-3) foot = std::min(foot, primitive_signed_distance(wall, {v.x, v.y, mid}));
          CHECK(primitive_signed_distance(wall, {com.x, com.y, mid}) < foot);
          CHECK(wall.size.z > 0.01);
          CHECK(r.level == 1);
          break;
        }
      }
    }
    for (size_t k = 0; k < prim.size(); ++k) {
      occluders += l.props[k].role == Primitive::Role::occluder;
      for (size_t j = 0; j < k; ++j) CHECK(separated(prim[k], prim[j], 1e-6));
    }
  }
  MESSAGE("20 scenes: ", kinds[Rest::Kind::table], " on the table, ", kinds[Rest::Kind::on_primitive], " on boxes, ",
          kinds[Rest::Kind::on_object], " on objects, ", kinds[Rest::Kind::leaning], " leaning on boxes, ",
          kinds[Rest::Kind::leaning_on_object], " on objects; ", props, " props (", occluders, " occluders)");
  CHECK(kinds[Rest::Kind::on_primitive] > 0);
  CHECK(kinds[Rest::Kind::on_object] > 0);
  CHECK(kinds[Rest::Kind::leaning] > 0);
  CHECK(occluders >= 20);
}

TEST_CASE("hard preset: sweep_contact finds the first contact of two boxes exactly, edge against edge included") {
  const Mesh cube = test::box_mesh(glm::vec3(0.05f));  // 10 cm, centred at its origin (float: 1e-6 relative)
  const glm::dmat4 I(1.0);
  const double r = 0.05 * std::sqrt(2.0);  // a 45-degree-turned cube's half width
  // Face to face: 30 cm apart centre to centre, 20 cm between the faces.
  SweepResult s = sweep_contact(cube, I, cube, glm::translate(I, glm::dvec3(0.3, 0, 0)), {1, 0, 0}, 1e-4);
  REQUIRE(s.hit);
  CHECK(s.distance == doctest::Approx(0.2).epsilon(1e-6));
  REQUIRE(!s.contacts.empty());
  for (const SweepContact& c : s.contacts) {
    CHECK(c.normal.x == doctest::Approx(-1.0));  // the fixed one pushes back against the motion
    CHECK(c.point.x == doctest::Approx(0.25));    // on the fixed one's face
  }
  // Along a slant, the same pair: the faces meet after 0.2 / cos(a) when the offset across
  // stays within the faces (0.2 tan(a) < 0.1 here).
  const double a = 20 * 3.14159265358979323846 / 180;
  s = sweep_contact(cube, I, cube, glm::translate(I, glm::dvec3(0.3, 0, 0)), {std::cos(a), std::sin(a), 0}, 1e-4);
  REQUIRE(s.hit);
  CHECK(s.distance == doctest::Approx(0.2 / std::cos(a)).epsilon(1e-6));
  // Edge against edge: the moving cube turned 45 degrees about z leads with a vertical edge at
  // x = r, the fixed one turned 45 degrees about y at x = 0.4 leads with a horizontal edge at
  // x = 0.4 - r; they cross at (0.4 - r, 0, 0) after 0.4 - 2r. No vertex meets a face there:
  // testing vertices alone would give 0.4 - r - (r - 0.05) (a vertex on the other's side faces).
  const glm::dmat4 Ta = glm::rotate(I, 3.14159265358979323846 / 4, glm::dvec3(0, 0, 1));
  const glm::dmat4 Tb = glm::rotate(glm::translate(I, glm::dvec3(0.4, 0, 0)), 3.14159265358979323846 / 4, glm::dvec3(0, 1, 0));
  s = sweep_contact(cube, Ta, cube, Tb, {1, 0, 0}, 1e-4);
  REQUIRE(s.hit);
  CHECK(s.distance == doctest::Approx(0.4 - 2 * r).epsilon(1e-6));
  REQUIRE(!s.contacts.empty());
  for (const SweepContact& c : s.contacts) {
    CHECK(c.point.x == doctest::Approx(0.4 - r).epsilon(1e-6));
    CHECK(std::abs(c.point.y) < 1e-6);
    CHECK(std::abs(c.point.z) < 1e-6);
    CHECK(c.normal.x == doctest::Approx(-1.0));
  }
  // The same pair the other way round (the fixed one moving back along -x).
  s = sweep_contact(cube, Tb, cube, Ta, {-1, 0, 0}, 1e-4);
  REQUIRE(s.hit);
  CHECK(s.distance == doctest::Approx(0.4 - 2 * r).epsilon(1e-6));
  // Passing beside it: no contact.
  s = sweep_contact(cube, I, cube, glm::translate(I, glm::dvec3(0.3, 0.2, 0)), {1, 0, 0}, 1e-4);
  CHECK(!s.hit);
}

TEST_CASE("hard preset: objects lean on objects without interpenetrating, and stacks reach three levels") {
  // More leaning (all of it on objects first) and stacking than the defaults, so that a few
  // scenes hold both cases; seed 1 as the default.
  static const SceneGenerator gen(default_object_set(test::assets()), [] {
    GeneratorOptions o;
    o.preset = Preset::hard;
    o.hard.lean_probability = 0.35;
    o.hard.stack_probability = 0.35;
    o.hard.lean_on_object_share = 1.0;
    return o;
  }());
  int leans = 0, level3 = 0;
  size_t inside_tested = 0;
  for (int s = 0; s < 40 && (leans < 4 || level3 < 2); ++s) {
    CAPTURE(s);
    const SceneGenerator::Layout l = gen.layout(s);
    std::vector<std::vector<glm::dvec3>> obj;
    for (const Placement& p : l.placements) obj.push_back(world_vertices(gen.meshes()[p.model], p.T_table_obj));
    const auto zlo = [&](size_t i) {
      double z = 1e9;
      for (const glm::dvec3& v : obj[i]) z = std::min(z, v.z);
      return z;
    };
    const auto zhi = [&](size_t i) {
      double z = -1e9;
      for (const glm::dvec3& v : obj[i]) z = std::max(z, v.z);
      return z;
    };
    // The stack level from the chain of supports down to the table (a box counts as a level).
    const std::function<int(size_t)> level_of = [&](size_t i) -> int {
      const Rest& r = l.rests[i];
      if (r.kind == Rest::Kind::on_primitive) return 2;
      if (r.kind == Rest::Kind::on_object) return r.support < obj.size() && r.support != i ? level_of(r.support) + 1 : -100;
      return 1;
    };
    for (size_t i = 0; i < obj.size(); ++i) {
      CAPTURE(i);
      const Rest& r = l.rests[i];
      CHECK(r.level == level_of(i));
      CHECK(r.level <= 3);
      if (r.kind == Rest::Kind::leaning_on_object) {
        REQUIRE(r.support < obj.size());
        const size_t j = r.support;
        const Mesh &mi = gen.meshes()[l.placements[i].model], &mj = gen.meshes()[l.placements[j].model];
        ++leans;
        CHECK(std::abs(zlo(i)) < 1e-3);  // its foot on the table
        CHECK(std::abs(zlo(j)) < 1e-3);  // and the support's
        // No vertex of either inside the other's closed mesh.
        for (const glm::dvec3& p : inside_box_of(obj[i], obj[j], 300)) {
          CHECK(std::abs(winding_number(obj[j], mj, p)) < 0.5);
          ++inside_tested;
        }
        for (const glm::dvec3& p : inside_box_of(obj[j], obj[i], 300)) {
          CHECK(std::abs(winding_number(obj[i], mi, p)) < 0.5);
          ++inside_tested;
        }
        // They touch: some vertex of one within 2 mm of the other's surface (mesh edges are a
        // few mm; an edge-edge contact leaves the nearest vertex up to about half an edge away).
        CHECK(std::min(near_distance(obj[i], obj[j], mj), near_distance(obj[j], obj[i], mi)) < 2e-3);
      }
      if (level_of(i) == 3) {
        ++level3;
        // Each level's lowest vertex at the top of the one below.
        REQUIRE(r.kind == Rest::Kind::on_object);
        const size_t j = r.support;
        CHECK(std::abs(zlo(i) - zhi(j)) < 1e-3);
        const Rest& rj = l.rests[j];
        if (rj.kind == Rest::Kind::on_object) {
          const size_t k = rj.support;
          CHECK(std::abs(zlo(j) - zhi(k)) < 1e-3);
          CHECK(l.rests[k].kind == Rest::Kind::table);
          CHECK(std::abs(zlo(k)) < 1e-3);
          CHECK(zlo(i) >= zhi(k) - 1e-6);  // the top one clears the bottom one
        } else {
          REQUIRE(rj.kind == Rest::Kind::on_primitive);
          REQUIRE(rj.support < l.props.size());
          CHECK(std::abs(zlo(j) - primitive_top(l.props[rj.support])) < 1e-3);
        }
      }
    }
  }
  MESSAGE(leans, " objects leaning on objects (", inside_tested, " vertices tested inside the other), ", level3,
          " at stack level 3");
  CHECK(leans > 0);
  CHECK(inside_tested > 0);
  CHECK(level3 > 0);
}

TEST_CASE("hard preset: props are in the depth image and hide objects in mask_visib, but are not ground truth") {
  const fs::path out = test::temp_dir("hard_props") / "ds";
  GeneratorOptions o = hard_options();
  SceneGenerator gen(small_set(), o);
  gen.begin(out);
  auto renderer = cpu_scene_renderer();
  const Intrinsics K = kinect_intrinsics(o.width, o.height);
  const SensorModelParams sensor;
  size_t prop_px = 0, prop_agree = 0, hidden_objects = 0;
  for (int s = 0; s < 3; ++s) {
    CAPTURE(s);
    const SceneResult r = gen.write_scene(s, out, *renderer);
    const SceneGenerator::Layout l = gen.layout(s);
    const fs::path dir = out / "test" / bop_id6(s);
    const json gt = json::parse(bytes(dir / "scene_gt.json")).at("0");
    const json info = json::parse(bytes(dir / "scene_gt_info.json")).at("0");
    const json props = json::parse(bytes(dir / "scene_props.json"));
    REQUIRE(gt.size() == l.placements.size());  // objects only
    REQUIRE(props.at("props").size() == l.props.size());
    REQUIRE(!l.props.empty());
    for (size_t k = 0; k < gt.size(); ++k) CHECK(gt[k].at("obj_id").get<int>() == gen.objects()[l.placements[k].model].obj_id);
    const glm::dmat4 T_cam_world = camera_pose(json::parse(bytes(dir / "scene_camera.json")).at("0"));
    // The props alone (nearest surface of any), rendered by the reference rasteriser.
    std::vector<float> prop_depth(static_cast<size_t>(K.width * K.height), 0.0f);
    for (const Primitive& p : l.props) {
      Rng any(1);
      const DepthImage d = cpu_render_image(primitive_mesh(p, any, 4), glm::mat4(T_cam_world), K);
      for (size_t i = 0; i < prop_depth.size(); ++i)
        if (d.depth[i] > 0 && (prop_depth[i] == 0 || d.depth[i] < prop_depth[i])) prop_depth[i] = d.depth[i];
    }
    std::vector<float> obj_depth(prop_depth.size(), 0.0f);
    std::vector<DepthImage> alone;
    for (const Placement& p : l.placements) {
      alone.push_back(cpu_render_image(gen.meshes()[p.model], glm::mat4(T_cam_world * p.T_table_obj), K));
      for (size_t i = 0; i < obj_depth.size(); ++i) {
        const float z = alone.back().depth[i];
        if (z > 0 && (obj_depth[i] == 0 || z < obj_depth[i])) obj_depth[i] = z;
      }
    }
    const cv::Mat depth = cv::imread((dir / "depth" / "000000.png").string(), cv::IMREAD_UNCHANGED);
    REQUIRE(depth.type() == CV_16UC1);
    for (int y = 0; y < K.height; ++y)
      for (int x = 0; x < K.width; ++x) {
        const size_t i = static_cast<size_t>(y * K.width + x);
        const float zp = prop_depth[i], measured = depth.at<uint16_t>(y, x) * 1e-4f;
        if (zp <= 0 || (obj_depth[i] > 0 && obj_depth[i] < zp) || measured <= 0) continue;
        ++prop_px;
        prop_agree += std::abs(measured - zp) < 3 * axial_sigma(sensor, zp, 0) + quantisation_step(sensor, K.cam.fx, zp);
      }
    for (size_t k = 0; k < gt.size(); ++k) {
      CAPTURE(k);
      const std::string name = "000000_" + bop_id6(static_cast<int>(k)) + ".png";
      const cv::Mat mask = cv::imread((dir / "mask" / name).string(), cv::IMREAD_GRAYSCALE);
      const cv::Mat visib = cv::imread((dir / "mask_visib" / name).string(), cv::IMREAD_GRAYSCALE);
      REQUIRE(!mask.empty());
      int behind_prop = 0, shown_behind_prop = 0;
      for (int y = 0; y < K.height; ++y)
        for (int x = 0; x < K.width; ++x) {
          const size_t i = static_cast<size_t>(y * K.width + x);
          const float z = alone[k].depth[i], zp = prop_depth[i];
          if (!mask.at<uint8_t>(y, x) || z <= 0 || zp <= 0 || zp > z - 0.002f) continue;
          ++behind_prop;  // a prop is in front of the object here
          shown_behind_prop += visib.at<uint8_t>(y, x) != 0;
        }
      CHECK(shown_behind_prop == 0);
      const int all = info[k].at("px_count_all").get<int>();
      if (all > 0) CHECK(info[k].at("visib_fract").get<double>() <= 1.0 - static_cast<double>(behind_prop) / all + 1e-9);
      hidden_objects += all > 0 && behind_prop > all / 5;
    }
    CHECK(r.views.at(0).gt.size() == gt.size());
  }
  MESSAGE(prop_px, " pixels of props in front, ", prop_agree, " with their depth; ", hidden_objects,
          " objects over a fifth behind props");
  CHECK(prop_px > 300);
  CHECK(static_cast<double>(prop_agree) / static_cast<double>(prop_px) > 0.85);
  CHECK(hidden_objects >= 1);
}

TEST_CASE("hard preset: an occluder lowers the visib_fract of the object behind it") {
  // The same scene with its occluders removed from the layout's prop list is not what the
  // generator writes, so compare instead the written visib_fract with the object's visible share
  // when nothing but objects occludes it (labels of the objects alone): the occluders must lower
  // it for some object, and never raise it.
  const fs::path out = test::temp_dir("hard_occluder") / "ds";
  GeneratorOptions o = hard_options();
  o.hard.min_distractors = o.hard.max_distractors = 0;  // only the occluders (and supports) are props
  o.hard.stack_probability = o.hard.lean_probability = 0;
  o.hard.min_occluders = o.hard.max_occluders = 3;
  SceneGenerator gen(small_set(), o);
  gen.begin(out);
  auto renderer = cpu_scene_renderer();
  const Intrinsics K = kinect_intrinsics(o.width, o.height);
  int lowered = 0;
  for (int s = 0; s < 4; ++s) {
    CAPTURE(s);
    gen.write_scene(s, out, *renderer);
    const SceneGenerator::Layout l = gen.layout(s);
    for (const Primitive& p : l.props) CHECK(p.role == Primitive::Role::occluder);
    const fs::path dir = out / "test" / bop_id6(s);
    const json info = json::parse(bytes(dir / "scene_gt_info.json")).at("0");
    const glm::dmat4 T_cam_world = camera_pose(json::parse(bytes(dir / "scene_camera.json")).at("0"));
    std::vector<DepthImage> alone;
    for (const Placement& p : l.placements)
      alone.push_back(cpu_render_image(gen.meshes()[p.model], glm::mat4(T_cam_world * p.T_table_obj), K));
    for (size_t k = 0; k < alone.size(); ++k) {
      int all = 0, front = 0;  // silhouette pixels; of those, not behind another object
      for (size_t i = 0; i < alone[k].depth.size(); ++i) {
        const float z = alone[k].depth[i];
        if (z <= 0) continue;
        ++all;
        bool hidden = false;
        for (size_t j = 0; j < alone.size(); ++j) hidden = hidden || (j != k && alone[j].depth[i] > 0 && alone[j].depth[i] < z);
        front += !hidden;
      }
      if (all < 20) continue;
      const double objects_only = static_cast<double>(front) / all, written = info[k].at("visib_fract").get<double>();
      CAPTURE(k);
      CHECK(written <= objects_only + 0.02);  // (rasterisation at shared rims)
      lowered += written < objects_only - 0.1;
    }
  }
  CHECK(lowered >= 2);
}

TEST_CASE("hard preset: deterministic by seed, scene k independent of --scenes") {
  const auto few = [] { return select_objects(default_object_set(test::assets()), {101, 8, 14, 21}); };
  const fs::path a = test::temp_dir("hard_a"), b = test::temp_dir("hard_b");
  for (const fs::path& out : {a, b}) {
    SceneGenerator gen(few(), hard_options());
    gen.begin(out);
    auto renderer = cpu_scene_renderer();
    const SceneResult r = gen.write_scene(1, out, *renderer);
    gen.finish(out, std::span(&r, 1));
  }
  CHECK(sand::test::check_same_files(a, b) > 15);
  CHECK(fs::exists(a / "test/000001/scene_props.json"));
  const json g = json::parse(bytes(a / "generator.json"));
  CHECK(g.at("preset") == "hard");
  CHECK(g.at("hard").at("friction").get<double>() == HardOptions{}.friction);

  GeneratorOptions o = hard_options();
  const SceneGenerator g1(few(), o);
  o.scenes = 40;
  o.views = 3;
  const SceneGenerator g2(few(), o);
  o.seed = 2;
  const SceneGenerator g3(few(), o);
  for (int s : {0, 5}) {
    const auto l1 = g1.layout(s), l2 = g2.layout(s), l3 = g3.layout(s);
    REQUIRE(l1.placements.size() == l2.placements.size());
    for (size_t k = 0; k < l1.placements.size(); ++k) CHECK(l1.placements[k].T_table_obj == l2.placements[k].T_table_obj);
    REQUIRE(l1.props.size() == l2.props.size());
    for (size_t k = 0; k < l1.props.size(); ++k) CHECK(l1.props[k].T_table_prim == l2.props[k].T_table_prim);
    CHECK(l1.placements[0].T_table_obj != l3.placements[0].T_table_obj);
  }
}

TEST_CASE("hard preset: the command line") {
  const fs::path out = test::temp_dir("hard_cli") / "ds";
  std::string log;
  REQUIRE(test::run_sand("make-scenes --preset hard --seed 4 --scenes 2 --width 160 --height 120 --objects 101,108,5,14,9 "
                         "--renderer gpu --validation --out " + out.string(), log) == 0);
  INFO(log);
  CHECK(log.find("preset: hard") != std::string::npos);
  CHECK(log.find("[vulkan]") == std::string::npos);
  CHECK(json::parse(bytes(out / "generator.json")).at("preset") == "hard");
  CHECK(fs::exists(out / "test/000001/scene_props.json"));
  std::string help;
  REQUIRE(test::run_sand("make-scenes --help", help) == 0);
  CHECK(help.find("--preset") != std::string::npos);
  CHECK(help.find("hard: a cluttered capture") != std::string::npos);
  CHECK(help.find("Hard preset") != std::string::npos);
  test::expect_sand_error("make-scenes --preset harder --out " + (out.parent_path() / "x").string(), "--preset");
  test::expect_sand_error("make-scenes --preset hard --min-distractors 3 --max-distractors 2 --out " +
                              (out.parent_path() / "y").string(), "distractors");
}
