#pragma once
// The object models of a run, by BOP object id: where each mesh file is, what models_info.json
// says about it, and each mesh and point set loaded once and kept for the following frames.
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <glm/glm.hpp>

#include "sand/engine/mesh.hpp"
#include "sand/io/bop.hpp"

namespace sand {

class ModelLibrary {
 public:
  // A folder of obj_XXXXXX.{glb,gltf,ply} (metres or millimetres, sand/engine/mesh.hpp), with
  // models_info.json when it has one. The ids are those of the files found. Throws sand::Error
  // when `folder` is not a folder.
  explicit ModelLibrary(const std::filesystem::path& folder);
  // A BOP dataset's models/: the ids are those of its models_info.json; ADD / ADD-S use
  // models_eval/obj_XXXXXX.{xyz,ply} where present, else the mesh's vertices.
  explicit ModelLibrary(const BopDataset& dataset);

  const std::filesystem::path& folder() const { return folder_; }
  const std::set<int>& ids() const { return ids_; }
  bool has(int obj_id) const { return ids_.count(obj_id) > 0; }
  // models_info.json's entry (name, diameter in metres, symmetry), null when there is none.
  const ModelInfo* info(int obj_id) const;
  std::string name(int obj_id) const;  // models_info "name", "" when unknown

  // The mesh file; throws sand::Error naming the folder for an id without one.
  std::filesystem::path path(int obj_id) const;
  // The mesh, loaded on first use (throws as load_mesh does).
  const Mesh& mesh(int obj_id);
  // The points ADD / ADD-S average over (metres), loaded on first use.
  const std::vector<glm::vec3>& eval_points(int obj_id);

 private:
  std::filesystem::path folder_;
  std::optional<BopDataset> dataset_;
  std::map<int, ModelInfo> info_;
  std::set<int> ids_;
  std::map<int, Mesh> meshes_;
  std::map<int, std::vector<glm::vec3>> points_;
};

}  // namespace sand
