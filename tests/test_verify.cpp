// Presence verification (sand/verify.hpp) on the bundled real YCB-Video frames: the ground-truth
// poses pass; another class's model at a real object's pose is rejected by colour or explained
// away; the edge cases; and `sand verify` on a results file.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <utility>

#include <nlohmann/json.hpp>

#include "sand/bop.hpp"
#include "sand/engine/error.hpp"
#include "sand/results.hpp"
#include "sand/verify.hpp"
#include "test_support.hpp"

using namespace sand;
using sand::test::ycbv;

namespace {

struct RealFrame {
  BopDataset ds{ycbv()};
  Frame frame;
  std::map<int, Mesh> meshes;
  explicit RealFrame(int im) : frame(ds.load_frame(0, im)) {
    for (int id : {5, 8, 9, 10, 14, 21}) meshes.emplace(id, load_mesh(ds.model_path(id)));
  }
  glm::mat4 gt(int obj_id) const {
    for (const GtPose& g : frame.gt)
      if (g.obj_id == obj_id) return g.T_cam_obj;
    FAIL("no ground truth for object " << obj_id);
    return {};
  }
  VerifyItem item(int obj_id, const glm::mat4& pose, double weight = 1.8) const {
    return {obj_id, &meshes.at(obj_id), pose, weight, true};
  }
  std::vector<Verification> verify(const std::vector<VerifyItem>& items, const VerifyParams& p = {}) const {
    return verify_estimates(frame.depth, frame.rgb, frame.K, items, p);
  }
  // {a's, b's} verification with the items given in order (a, b) and in order (b, a).
  std::vector<std::pair<Verification, Verification>> both_orders(const VerifyItem& a, const VerifyItem& b) const {
    const auto ab = verify({a, b}), ba = verify({b, a});
    return {{ab[0], ab[1]}, {ba[1], ba[0]}};
  }
};

}  // namespace

TEST_CASE("verify: colour_angle_deg") {
  CHECK(colour_angle_deg({0.2f, 0.1f, 0.05f}, {0.2f, 0.1f, 0.05f}) == doctest::Approx(0).epsilon(1e-6));
  CHECK(colour_angle_deg({0.2f, 0.1f, 0.05f}, {0.8f, 0.4f, 0.2f}) < 1e-3);  // shading scales all channels
  CHECK(colour_angle_deg({1, 0, 0}, {0, 1, 0}) == doctest::Approx(90));
  CHECK(colour_angle_deg({1, 1, 0}, {1, 0, 0}) == doctest::Approx(45));
  CHECK(colour_angle_deg({0, 0, 0}, {0, 0, 0}) == 0);
  CHECK(colour_angle_deg({0, 0, 0}, {1, 0, 0}) == 90);
}

TEST_CASE("verify: the ground-truth poses of both real frames pass, with their colours measured") {
  for (int im : {1, 2}) {
    CAPTURE(im);
    const RealFrame r(im);
    const auto v = r.verify({r.item(8, r.gt(8)), r.item(14, r.gt(14)), r.item(21, r.gt(21))});
    for (size_t i = 0; i < v.size(); ++i) {
      CAPTURE(i);
      CHECK(v[i].present);
      CHECK(v[i].reason.empty());
      // The models' alignment is +-1 mm (data README): few seen pixels contradict the pose. (Not
      // inliers / footprint: the mug is partly hidden.)
      CHECK(v[i].inliers > 0.85 * (v[i].inliers + v[i].violations));
      CHECK(v[i].colour_agreement >= 0.2);         // measured, and above the default threshold
      CHECK(v[i].shared < 0.05);                   // three objects, three surfaces
    }
    // The textured models agree closely; the gelatin box's model is one flat colour (no texture)
    // against a printed box, so only part of it agrees.
    CHECK(v[1].colour_agreement > 0.8);
    CHECK(v[2].colour_agreement > 0.8);
  }
}

TEST_CASE("verify: another class's model at a real object's pose") {
  const RealFrame r(1);
  SUBCASE("the yellow mustard bottle on the red mug or brick fails the colour check") {
    for (int target : {14, 21}) {
      CAPTURE(target);
      const auto v = r.verify({r.item(5, r.gt(target))});
      CHECK_FALSE(v[0].present);
      CHECK(v[0].colour_agreement >= 0);
      CHECK(v[0].colour_agreement < 0.2);
      CHECK(v[0].reason.find("colour agrees") != std::string::npos);
    }
  }
  SUBCASE("the mustard bottle on the gelatin box, next to the box's true estimate, is rejected") {
    // Alone it passes colour (30% of its pixels agree: the printed box is not all red); the box
    // explains the surface better. Whatever the order and the weights.
    for (const auto& [box, mustard] : r.both_orders(r.item(8, r.gt(8), 1.6), r.item(5, r.gt(8), 1.9))) {
      CHECK(box.present);
      CHECK_FALSE(mustard.present);
    }
  }
  SUBCASE("a red model on the red foam brick passes colour but is explained away by the brick") {
    // The gelatin box (red) at the brick's pose: colour cannot tell them apart, the depth can: the
    // box sticks out of the brick, so less of its footprint is supported. Either order of items.
    for (const auto& [brick, box] : r.both_orders(r.item(21, r.gt(21), 1.7), r.item(8, r.gt(21), 1.9))) {
      CHECK(brick.present);
      CHECK(box.colour_agreement >= 0.2);  // passed the colour check
      CHECK(explanation_score(box) < explanation_score(brick));
      CHECK_FALSE(box.present);
      CHECK(box.shared > 0.5);
      CHECK(box.shared_with == 21);
      CHECK(box.reason.find("explained by object 21") != std::string::npos);
    }
  }
  SUBCASE("with the exclusive check off, the same pair both stay present") {
    VerifyParams p;
    p.exclusive = false;
    const auto v = r.verify({r.item(21, r.gt(21)), r.item(8, r.gt(21))}, p);
    CHECK(v[0].present);
    CHECK(v[1].present);
  }
}

TEST_CASE("verify: edge cases") {
  const RealFrame r(1);
  SUBCASE("an estimate far behind the scene has no inliers: absent with the reason") {
    glm::mat4 far = r.gt(14);
    far[3][2] += 1.0f;  // 1 m further away than the mug
    const auto v = r.verify({r.item(14, far)});
    CHECK_FALSE(v[0].present);
    CHECK(v[0].inliers == 0);
    CHECK(v[0].footprint > 0);
    CHECK(v[0].reason.find("no observed depth") != std::string::npos);
  }
  SUBCASE("an item already absent is passed through and claims nothing") {
    VerifyItem gone = r.item(21, r.gt(21), 5.0);
    gone.present = false;
    const auto v = r.verify({gone, r.item(8, r.gt(21), 1.0)});
    CHECK_FALSE(v[0].present);
    CHECK(v[0].footprint == 0);
    CHECK(v[1].shared == 0);  // the absent brick claimed no pixels
  }
  SUBCASE("without a colour image the colour is not measured and the exclusive check still runs") {
    const auto v = verify_estimates(r.frame.depth, cv::Mat(), r.frame.K,
                                    std::vector<VerifyItem>{r.item(21, r.gt(21)), r.item(5, r.gt(21))});
    CHECK(v[0].colour_agreement == -1);
    CHECK(v[1].colour_agreement == -1);
    CHECK(v[0].present != v[1].present);  // one of two models at one pose is explained away
  }
  SUBCASE("images of the wrong size and items without a mesh are errors") {
    DepthImage small = r.frame.depth;
    small.width = 320;
    CHECK_THROWS_AS(verify_estimates(small, r.frame.rgb, r.frame.K, std::vector<VerifyItem>{r.item(21, r.gt(21))}),
                    sand::Error);
    cv::Mat grey;
    cv::extractChannel(r.frame.rgb, grey, 0);
    CHECK_THROWS_AS(verify_estimates(r.frame.depth, grey, r.frame.K, std::vector<VerifyItem>{r.item(21, r.gt(21))}),
                    sand::Error);
    VerifyItem none = r.item(21, r.gt(21));
    none.mesh = nullptr;
    CHECK_THROWS_AS(verify_estimates(r.frame.depth, r.frame.rgb, r.frame.K, std::vector<VerifyItem>{none}), sand::Error);
  }
}

TEST_CASE("sand verify: re-decides a results file's presence and records why") {
  const RealFrame r(1);
  // A results file as sand estimate writes it: the three objects at their ground-truth poses and
  // the mustard bottle (not in the frame) on the gelatin box.
  FrameResult f{0, 1, 1.0, {}};
  for (auto [id, pose] : std::vector<std::pair<int, glm::mat4>>{{8, r.gt(8)}, {14, r.gt(14)}, {21, r.gt(21)}, {5, r.gt(8)}})
    f.objects.push_back(sand::test::present_result(id, pose, 1.8));
  const auto dir = sand::test::temp_dir("verify_cli");
  sand::write_results_json(dir / "in.json", std::span(&f, 1));
  std::string out;
  REQUIRE(sand::test::run_sand("verify --dataset " + ycbv() + " --results " + (dir / "in.json").string() + " --out-json " +
                                   (dir / "out.json").string() + " --out-csv " + (dir / "out.csv").string(),
                               out) == 0);
  INFO(out);
  CHECK(out.find("3 of 4 present claims kept") != std::string::npos);
  CHECK(out.find("objects in the frame kept 3, rejected 0") != std::string::npos);
  CHECK(out.find("objects not in the frame kept 0, rejected 1") != std::string::npos);
  const auto j = nlohmann::json::parse(sand::test::read_file(dir / "out.json"));
  const auto& objs = j["frames"][0]["objects"];
  REQUIRE(objs.size() == 4);
  for (size_t i = 0; i < 3; ++i) CHECK(objs[i]["present"] == true);
  CHECK(objs[3]["present"] == false);
  CHECK(objs[3]["reason"].get<std::string>().find("verify: ") == 0);
  CHECK(objs[3]["verify"]["shared_with"] == 8);  // explained by the gelatin box (see above)
  CHECK(j["verify_params"]["colour_angle_deg"] == 20.0);
  // The CSV holds the three objects still present.
  const std::string csv = sand::test::read_file(dir / "out.csv");
  CHECK(std::count(csv.begin(), csv.end(), '\n') == 4);  // header + 3 rows
  sand::test::expect_sand_error("verify --dataset " + ycbv() + " --results " + (dir / "missing.json").string(), "missing.json");
}
