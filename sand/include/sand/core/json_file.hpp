#pragma once
// Reading (and writing) a JSON file with errors that name it: the one way sand opens BOP JSON, box
// lists, results and camera files.
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "sand/engine/error.hpp"

namespace sand {

// Throws sand::Error "<file>: cannot open file" or "<file>: malformed JSON (...)".
inline nlohmann::json read_json_file(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw Error(file.string() + ": cannot open file");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw Error(file.string() + ": malformed JSON (" + e.what() + ")");
  }
}

// Writes `j` pretty-printed (indent 1). Throws sand::Error "<file>: cannot write file".
inline void write_json_file(const std::filesystem::path& file, const nlohmann::json& j) {
  std::ofstream out(file);
  if (!out) throw Error(file.string() + ": cannot write file");
  out << j.dump(1) << "\n";
  if (!out) throw Error(file.string() + ": write failed");
}

}  // namespace sand
