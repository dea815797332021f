#include "sand/io/model_library.hpp"

#include <regex>

#include "sand/engine/error.hpp"
#include "sand/io/model_points.hpp"
#include "sand/io/results.hpp"

namespace sand {

namespace fs = std::filesystem;

ModelLibrary::ModelLibrary(const fs::path& folder) : folder_(folder) {
  if (!fs::is_directory(folder_)) throw Error(folder_.string() + ": not a folder");
  if (fs::exists(folder_ / "models_info.json")) info_ = read_models_info(folder_ / "models_info.json");
  const std::regex name(R"(obj_(\d{6})\.(glb|gltf|ply))");
  for (const auto& e : fs::directory_iterator(folder_)) {
    std::smatch m;
    const std::string file = e.path().filename().string();
    if (std::regex_match(file, m, name)) ids_.insert(std::stoi(m[1]));
  }
}

ModelLibrary::ModelLibrary(const BopDataset& dataset)
    : folder_(dataset.root() / "models"), dataset_(dataset), info_(dataset.models()) {
  for (const auto& [id, info] : info_) ids_.insert(id);
}

const ModelInfo* ModelLibrary::info(int obj_id) const {
  const auto it = info_.find(obj_id);
  return it == info_.end() ? nullptr : &it->second;
}

std::string ModelLibrary::name(int obj_id) const {
  const ModelInfo* i = info(obj_id);
  return i ? i->name : "";
}

fs::path ModelLibrary::path(int obj_id) const {
  if (dataset_) return dataset_->model_path(obj_id);
  if (auto p = find_model_file(folder_, obj_id)) return *p;
  throw Error(folder_.string() + ": no model obj_" + bop_id6(obj_id) + ".{glb,gltf,ply}");
}

const Mesh& ModelLibrary::mesh(int obj_id) {
  auto it = meshes_.find(obj_id);
  if (it == meshes_.end()) it = meshes_.emplace(obj_id, load_mesh(path(obj_id))).first;
  return it->second;
}

const std::vector<glm::vec3>& ModelLibrary::eval_points(int obj_id) {
  auto it = points_.find(obj_id);
  if (it == points_.end()) {
    const std::optional<fs::path> eval = dataset_ ? dataset_->model_eval_path(obj_id) : std::nullopt;
    it = points_.emplace(obj_id, load_model_points(eval ? *eval : path(obj_id))).first;
  }
  return it->second;
}

}  // namespace sand
