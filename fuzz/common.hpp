#pragma once
// What every harness shares: the readers take file names, so each input is written to a file in a
// private folder (under $TMPDIR) and the reader is run on it, as `sand` runs it on a user's file.
//
// The property checked beyond "no crash, no sanitizer report": a reader either returns or throws
// sand::Error with ONE line that names the file it read (sand/engine/error.hpp). Any other
// exception (std::bad_alloc, std::out_of_range, a nlohmann exception, ...) escapes to libFuzzer,
// which reports it as a crash; a message without the file or with a line break aborts.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "sand/engine/error.hpp"

namespace fs = std::filesystem;

namespace fuzz {

inline const fs::path& work_dir() {
  static const fs::path dir = [] {
    const char* t = std::getenv("TMPDIR");
    std::string tmpl = std::string(t && *t ? t : "/tmp") + "/sand_fuzz_XXXXXX";
    if (!mkdtemp(tmpl.data())) {
      std::perror("mkdtemp");
      std::abort();
    }
    return fs::path(tmpl);
  }();
  return dir;
}

inline void write_file(const fs::path& p, const uint8_t* data, size_t size) {
  fs::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  if (!out) {
    std::fprintf(stderr, "fuzz: cannot write %s\n", p.c_str());
    std::abort();
  }
}

inline void write_file(const fs::path& p, const std::string& text) {
  write_file(p, reinterpret_cast<const uint8_t*>(text.data()), text.size());
}

// Runs `read`; a sand::Error must be one line naming a file of the harness (its folder).
template <class F>
void expect_clear_error(const char* what, F&& read) {
  try {
    read();
  } catch (const sand::Error& e) {
    const std::string m = e.what();
    if (m.find(work_dir().string()) == std::string::npos || m.find('\n') != std::string::npos) {
      std::fprintf(stderr, "fuzz: %s: sand::Error that does not name the file in one line: \"%s\"\n", what,
                   m.c_str());
      std::abort();
    }
  }
}

}  // namespace fuzz
