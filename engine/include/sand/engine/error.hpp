#pragma once
// Expected failures (a missing or corrupt file, a device that is not there, a bad value from the
// user) are thrown as sand::Error with a one-line message that names the file or value. The CLI
// catches them, prints the message and exits non-zero. Programming errors use std::logic_error.
#include <stdexcept>
#include <string>

namespace sand {
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};
}  // namespace sand
