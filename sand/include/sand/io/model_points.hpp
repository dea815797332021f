#pragma once
// The points a pose error (sand/eval/pose_error.hpp) averages over, read from a model file.
#include <filesystem>
#include <vector>

#include <glm/glm.hpp>

#include "sand/io/bop.hpp"

namespace sand {

// Model points for the metrics (metres, model frame): a .xyz text file (x y z per line in
// metres, further columns ignored, as BOP models_eval ships for YCB-V) or any mesh load_mesh
// reads (PLY in mm, glTF in m), its vertices. Throws sand::Error naming the file (and line).
std::vector<glm::vec3> load_model_points(const std::filesystem::path& file);
// The dataset's models_eval points of obj_id if present, else the vertices of its model.
std::vector<glm::vec3> model_points(const BopDataset& dataset, int obj_id);

}  // namespace sand
