#include "sand/io/model_points.hpp"

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "sand/engine/error.hpp"
#include "sand/engine/mesh.hpp"

namespace sand {
namespace fs = std::filesystem;

std::vector<glm::vec3> load_model_points(const fs::path& file) {
  if (file.extension() != ".xyz") return load_mesh(file).positions;
  std::ifstream in(file);
  if (!in) throw Error(file.string() + ": cannot open file");
  std::vector<glm::vec3> points;
  std::string line;
  for (size_t n = 1; std::getline(in, line); ++n) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::istringstream ls(line);
    double x = 0, y = 0, z = 0;
    constexpr double kMax = std::numeric_limits<float>::max();  // points are single precision
    if (!(ls >> x >> y >> z) || !(std::abs(x) <= kMax) || !(std::abs(y) <= kMax) || !(std::abs(z) <= kMax))
      throw Error(file.string() + ": line " + std::to_string(n) + " is not three finite numbers x y z");
    points.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
  }
  if (points.empty()) throw Error(file.string() + ": no points");
  return points;
}

std::vector<glm::vec3> model_points(const BopDataset& dataset, int obj_id) {
  const auto eval = dataset.model_eval_path(obj_id);
  return load_model_points(eval ? *eval : dataset.model_path(obj_id));
}

}  // namespace sand
