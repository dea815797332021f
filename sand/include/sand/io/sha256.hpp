#pragma once
// SHA-256 (FIPS 180-4), our own, no dependency: the content hash the detector's configuration
// records per class (detector/include/sand/detector/class_binding.hpp binds classes to a
// dataset's models by it). Digests are written as 64 lowercase hex digits, as `sha256sum` and
// Python's hashlib.sha256(...).hexdigest() write them.
#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>

namespace sand {

class Sha256 {
 public:
  Sha256();
  // Appends bytes to the message; any number of calls, of any lengths.
  void update(std::span<const std::uint8_t> bytes);
  void update(std::string_view bytes);
  // The digest of everything appended. The object is then spent: update() or final() again
  // throws sand::Error.
  std::array<std::uint8_t, 32> final();

 private:
  void block(const std::uint8_t* p);
  std::array<std::uint32_t, 8> h_;
  std::array<std::uint8_t, 64> buf_{};
  std::size_t used_ = 0;      // bytes in buf_
  std::uint64_t length_ = 0;  // message bytes so far
  bool done_ = false;
};

std::string to_hex(std::span<const std::uint8_t> bytes);  // lowercase, two digits a byte
std::string sha256_hex(std::string_view bytes);
// The digest of a file's bytes, read in chunks. Throws sand::Error naming the file when it
// cannot be opened or read.
std::string sha256_file_hex(const std::filesystem::path& file);

}  // namespace sand
