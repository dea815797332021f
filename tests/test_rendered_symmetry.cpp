// Symmetries as rendered (sand/synth/object_set.hpp): models_info.json of a generated dataset
// gets BOP symmetries_discrete for untextured models whose surface maps onto itself, and
// `sand eval` scores them with ADD-S. The written transforms are checked against the model's own
// geometry (the box's faces, the real models' triangles), not against the code's numbers.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <numbers>
#include <sstream>

#include <glm/gtc/matrix_transform.hpp>
#include <nlohmann/json.hpp>

#include "sand/core/json_file.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/results.hpp"
#include "sand/synth/object_set.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace sand;
using namespace sand::synth;

namespace {

// The test box, in mm: half extents 40 x 25 x 15 (three different sides: exactly three half
// turns), centred off the origin so that its symmetries have translations.
const glm::dvec3 kHalf(40, 25, 15), kCentre(12, -7, 30);

// An ASCII BOP PLY (mm) of the test box; with `colours` every corner has its own vertex colour.
void write_box_ply(const fs::path& file, bool colours) {
  const Mesh m = test::box_mesh(glm::vec3(kHalf));
  std::ostringstream s;
  s << "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\n";
  if (colours) s << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  s << "element face 12\nproperty list uchar int vertex_indices\nend_header\n";
  for (size_t i = 0; i < 8; ++i) {
    const glm::dvec3 p = glm::dvec3(m.positions[i]) + kCentre;
    s << p.x << " " << p.y << " " << p.z;
    if (colours) s << " " << 30 * i << " " << 255 - 30 * i << " " << (i % 2 ? 200 : 20);
    s << "\n";
  }
  for (size_t t = 0; t < 12; ++t) s << "3 " << m.indices[3 * t] << " " << m.indices[3 * t + 1] << " " << m.indices[3 * t + 2] << "\n";
  test::write_file(file, s.str());
}

json box_entry() {
  const double d = 2 * glm::length(kHalf);
  return {{"diameter", d}, {"min_x", kCentre.x - kHalf.x}, {"min_y", kCentre.y - kHalf.y}, {"min_z", kCentre.z - kHalf.z},
          {"size_x", 2 * kHalf.x}, {"size_y", 2 * kHalf.y}, {"size_z", 2 * kHalf.z}};
}

// A models folder: 1 the untextured box, 2 the coloured box, 3 and 4 untextured boxes whose
// entries already say they are symmetric ("symmetric": true; a symmetries_discrete of their own).
json make_models(const fs::path& dir, bool all = true) {
  fs::create_directories(dir);
  write_box_ply(dir / "obj_000001.ply", false);
  write_box_ply(dir / "obj_000002.ply", true);
  json info = {{"1", box_entry()}, {"2", box_entry()}};
  if (all) {
    write_box_ply(dir / "obj_000003.ply", false);
    write_box_ply(dir / "obj_000004.ply", false);
    info["3"] = box_entry();
    info["3"]["symmetric"] = true;
    info["4"] = box_entry();
    info["4"]["symmetries_discrete"] = json::array({json::array({1, 0, 0, 0, 0, -1, 0, -14, 0, 0, -1, 60, 0, 0, 0, 1})});
  }
  test::write_file(dir / "models_info.json", info.dump(1));
  return info;
}

// A row-major 4x4 of symmetries_discrete, translation as written (mm).
glm::dmat4 from_bop(const json& m) {
  REQUIRE(m.is_array());
  REQUIRE(m.size() == 16);
  glm::dmat4 S(1.0);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) S[c][r] = m[size_t(r * 4 + c)].get<double>();
  return S;
}

// Distance (mm) from p to the surface of the test box.
double box_surface_distance(const glm::dvec3& p) {
  const glm::dvec3 q = glm::abs(p - kCentre) - kHalf;
  const double outside = glm::length(glm::max(q, 0.0)), inside = std::max({q.x, q.y, q.z});
  return inside > 0 ? outside : -inside;
}

// Points on the test box's faces (mm): a 7 x 7 grid on each of the six.
std::vector<glm::dvec3> box_face_points() {
  std::vector<glm::dvec3> out;
  for (int axis = 0; axis < 3; ++axis)
    for (int side : {-1, 1})
      for (int i = 0; i < 7; ++i)
        for (int j = 0; j < 7; ++j) {
          glm::dvec3 u(0.0);
          u[axis] = side;
          u[(axis + 1) % 3] = (i - 3) / 3.5;
          u[(axis + 2) % 3] = (j - 3) / 3.5;
          out.push_back(kCentre + u * kHalf);
        }
  return out;
}

// Distance from p to triangle abc by projection onto its plane, else onto its edges.
double triangle_distance(const glm::dvec3& p, const glm::dvec3& a, const glm::dvec3& b, const glm::dvec3& c) {
  const glm::dvec3 n = glm::cross(b - a, c - a);
  const double nn = glm::dot(n, n);
  if (nn > 0) {
    const glm::dvec3 x = p - n * (glm::dot(p - a, n) / nn);
    const bool in = glm::dot(glm::cross(b - a, x - a), n) >= 0 && glm::dot(glm::cross(c - b, x - b), n) >= 0 &&
                    glm::dot(glm::cross(a - c, x - c), n) >= 0;
    if (in) return glm::length(p - x);
  }
  const auto segment = [&](const glm::dvec3& u, const glm::dvec3& v) {
    const double l = glm::dot(v - u, v - u);
    const double t = l > 0 ? std::clamp(glm::dot(p - u, v - u) / l, 0.0, 1.0) : 0.0;
    return glm::length(p - (u + t * (v - u)));
  };
  return std::min({segment(a, b), segment(b, c), segment(c, a)});
}

// Distances (metres) of the mesh's vertices (every `stride`-th), moved by M, to its triangles.
std::vector<double> moved_vertex_distances(const Mesh& m, const glm::dmat4& M, size_t stride) {
  std::vector<double> d;
  for (size_t i = 0; i < m.positions.size(); i += stride) {
    const glm::dvec3 q = glm::dvec3(M * glm::dvec4(glm::dvec3(m.positions[i]), 1.0));
    double best = 1e9;
    for (size_t t = 0; t < m.triangle_count(); ++t)
      best = std::min(best, triangle_distance(q, m.positions[m.indices[3 * t]], m.positions[m.indices[3 * t + 1]],
                                              m.positions[m.indices[3 * t + 2]]));
    d.push_back(best);
  }
  std::sort(d.begin(), d.end());
  return d;
}

}  // namespace

TEST_CASE("rendered symmetries: an untextured box gets its half turns as BOP symmetries_discrete in mm, a coloured one and "
          "entries with symmetries keep theirs") {
  const fs::path dir = test::temp_dir("rsym_models") / "models", out = test::temp_dir("rsym_out");
  const json source = make_models(dir);
  write_models(object_set_from_models(dir), out);
  const json info = read_json_file(out / "models" / "models_info.json");

  // 1, untextured: its three half turns, about axes through the box's centre along x, y and z.
  const json& e1 = info["1"];
  CHECK(e1["diameter"] == source["1"]["diameter"]);
  REQUIRE(e1.contains("symmetries_discrete"));
  REQUIRE(e1["symmetries_discrete"].size() == 3);
  bool about[3] = {false, false, false};
  const std::vector<glm::dvec3> face_points = box_face_points();
  for (const json& m : e1["symmetries_discrete"]) {
    const glm::dmat4 S = from_bop(m);
    CAPTURE(m.dump());
    CHECK(S[0][3] == 0.0);  // last row 0 0 0 1
    CHECK(S[1][3] == 0.0);
    CHECK(S[2][3] == 0.0);
    CHECK(S[3][3] == 1.0);
    const glm::dmat3 R(S);
    const glm::dmat3 RtR = glm::transpose(R) * R;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) CHECK(RtR[c][r] == doctest::Approx(r == c ? 1.0 : 0.0).epsilon(1e-5));
    CHECK(glm::determinant(R) == doctest::Approx(1.0).epsilon(1e-5));
    CHECK(R[0][0] + R[1][1] + R[2][2] == doctest::Approx(-1.0).epsilon(1e-4));  // a half turn
    for (int a = 0; a < 3; ++a) about[a] = about[a] || R[a][a] > 0.9999;          // its axis: the entry that stays +1
    // In mm: the centre stays where it is (a translation in metres would move it by ~2 cm).
    const glm::dvec3 c = glm::dvec3(S * glm::dvec4(kCentre, 1.0));
    CHECK(glm::length(c - kCentre) < 0.1);
    // The box goes onto itself: its face points onto its faces, its corners onto its corners.
    double worst = 0;
    for (const glm::dvec3& p : face_points) worst = std::max(worst, box_surface_distance(glm::dvec3(S * glm::dvec4(p, 1.0))));
    CHECK(worst < 0.1);
    for (int i = 0; i < 8; ++i) {
      const glm::dvec3 corner = kCentre + glm::dvec3(i & 1 ? 1 : -1, i & 2 ? 1 : -1, i & 4 ? 1 : -1) * kHalf;
      const glm::dvec3 q = glm::dvec3(S * glm::dvec4(corner, 1.0));
      double nearest = 1e9;
      for (int j = 0; j < 8; ++j)
        nearest = std::min(nearest, glm::length(q - (kCentre + glm::dvec3(j & 1 ? 1 : -1, j & 2 ? 1 : -1, j & 4 ? 1 : -1) * kHalf)));
      CHECK(nearest < 0.1);
      CHECK(glm::length(q - corner) > 20);  // and moves them
    }
  }
  CHECK(about[0]);
  CHECK(about[1]);
  CHECK(about[2]);
  // BopDataset reads the written file as symmetric.
  CHECK(read_models_info(out / "models" / "models_info.json").at(1).symmetric);

  // 2, coloured corners: a half turn changes the colours, so the entry is the source's.
  CHECK(info["2"] == source["2"]);
  CHECK_FALSE(read_models_info(out / "models" / "models_info.json").at(2).symmetric);
  // 3 and 4 already have symmetries: kept as they are, nothing added.
  CHECK(info["3"] == source["3"]);
  CHECK(info["4"] == source["4"]);
}

TEST_CASE("rendered symmetries: the uniformly coloured gelatin box and mustard bottle get theirs, textured and vertex-coloured models none") {
  const std::vector<ObjectSpec> set = select_objects(default_object_set(test::assets()), {5, 8, 14, 101, 110});
  const fs::path out = test::temp_dir("rsym_default");
  write_models(set, out);
  const json info = read_json_file(out / "models" / "models_info.json");
  const json src_110 = set[4].info;  // the egg box: BOP's own symmetries_discrete, kept
  CHECK(info["110"] == src_110);
  CHECK_FALSE(info["14"].contains("symmetries_discrete"));   // the textured mug
  CHECK_FALSE(info["101"].contains("symmetries_discrete"));  // the vertex-coloured ape
  REQUIRE(info["8"].contains("symmetries_discrete"));
  REQUIRE(info["5"].contains("symmetries_discrete"));
  CHECK(info["8"]["symmetries_discrete"].size() == 3);  // the box's three half turns
  CHECK(info["5"]["symmetries_discrete"].size() == 1);  // the bottle's about its long axis

  // Each written transform maps the model's surface onto itself: its vertices, moved, lie on
  // its triangles (the scans are symmetric to about a millimetre); turned 10 degrees further
  // about the same axis they do not.
  for (const int id : {5, 8}) {
    const Mesh m = load_mesh(id == 5 ? set[0].mesh_file : set[1].mesh_file);
    CHECK((m.base_color_factor.r != m.base_color_factor.g || m.base_color_factor.g != m.base_color_factor.b));  // a hue ...
    CHECK_FALSE(colours_tell_poses_apart(m));  // ... that is the same everywhere
    for (const json& e : info[std::to_string(id)]["symmetries_discrete"]) {
      glm::dmat4 S = from_bop(e);
      S[3] = glm::dvec4(glm::dvec3(S[3]) / 1000.0, 1.0);  // mm -> the mesh's metres
      const glm::dmat3 R(S);
      CHECK(R[0][0] + R[1][1] + R[2][2] == doctest::Approx(-1.0).epsilon(1e-3));
      const std::vector<double> d = moved_vertex_distances(m, S, 40);
      CAPTURE(id);
      CAPTURE(d[d.size() / 2]);
      CAPTURE(d[d.size() * 9 / 10]);
      CHECK(d[d.size() / 2] < 0.0005);
      CHECK(d[d.size() * 9 / 10] < 0.0015);
      // The axis: the eigenvector of R with eigenvalue 1 (R + I's largest column, for a half turn).
      const glm::dmat3 P = R + glm::dmat3(1.0);
      glm::dvec3 axis = P[0];
      for (int c = 1; c < 3; ++c)
        if (glm::length(P[c]) > glm::length(axis)) axis = P[c];
      const glm::dmat4 further = S * glm::dmat4(glm::rotate(glm::mat4(1.0f), glm::radians(10.0f), glm::vec3(glm::normalize(axis))));
      const std::vector<double> f = moved_vertex_distances(m, further, 40);
      CHECK(f[f.size() * 9 / 10] > 0.003);
    }
  }
}

TEST_CASE("rendered symmetries: sand eval scores a half-turned estimate of the untextured box by ADD-S, of the coloured box by ADD") {
  const fs::path tmp = test::temp_dir("rsym_eval"), models = tmp / "models", ds = tmp / "ds";
  make_models(models, false);
  std::string log;
  REQUIRE_MESSAGE(test::run_sand("make-scenes --quiet --models " + models.string() + " --scenes 1 --min-objects 2 --max-objects 2 "
                                 "--width 160 --height 120 --renderer cpu --out " + ds.string(), log) == 0, log);
  const BopDataset dataset(ds);
  CHECK(dataset.model_info(1).symmetric);
  CHECK_FALSE(dataset.model_info(2).symmetric);
  const auto gt = dataset.scene_gt(0);
  REQUIRE(gt.count(0));
  REQUIRE(gt.at(0).size() == 2);

  // Both boxes estimated turned by half a turn about their vertical (z) axis through the centre:
  // the same rendered surface, the colours' corners swapped.
  glm::dmat4 half_turn = glm::translate(glm::dmat4(1.0), kCentre / 1000.0) *
                         glm::dmat4(glm::rotate(glm::mat4(1.0f), std::numbers::pi_v<float>, glm::vec3(0, 0, 1))) *
                         glm::translate(glm::dmat4(1.0), -kCentre / 1000.0);
  FrameResult frame{0, 0, 1.0, {}};
  for (const GtPose& g : gt.at(0)) {
    ObjectResult o = test::present_result(g.obj_id, glm::mat4(glm::dmat4(g.T_cam_obj) * half_turn), 0.9);
    frame.objects.push_back(o);
  }
  const fs::path csv = tmp / "turned.csv", out = tmp / "eval.json";
  write_bop_csv(csv, std::span(&frame, 1));
  REQUIRE_MESSAGE(test::run_sand("eval --dataset " + ds.string() + " --results " + csv.string() + " --out-json " + out.string(), log) == 0,
                  log);
  const json r = read_json_file(out);
  const json& run = r["evaluations"][0];
  std::map<int, std::string> metric;
  for (const json& o : run["objects"]) metric[o["obj_id"].get<int>()] = o["metric"].get<std::string>();
  CHECK(metric[1] == "ADD-S");
  CHECK(metric[2] == "ADD");
  REQUIRE(run["instances"].size() == 2);
  for (const json& i : run["instances"]) {
    CAPTURE(i.dump());
    REQUIRE(i["error_mm"].is_number());
    if (i["obj_id"] == 1) CHECK(i["error_mm"].get<double>() < 0.1);
    // ADD of a half turn about z moves every corner by 2 sqrt(40^2 + 25^2) = 94.3 mm.
    if (i["obj_id"] == 2) CHECK(i["error_mm"].get<double>() == doctest::Approx(2 * std::hypot(kHalf.x, kHalf.y)).epsilon(1e-3));
  }
}
