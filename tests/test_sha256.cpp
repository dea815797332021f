// SHA-256 (sand/io/sha256.hpp) on the FIPS 180-2 / NIST example messages, messages whose padding
// falls on either side of a block boundary (digests from coreutils sha256sum), any split of a
// message into update() calls, and files (the digests hashlib wrote into the shipped detector
// configuration for the bundled models).
#include <doctest/doctest.h>

#include <string>

#include "sand/core/json_file.hpp"
#include "sand/engine/error.hpp"
#include "sand/io/sha256.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;

TEST_CASE("sha256: the FIPS 180 example messages") {
  CHECK(sand::sha256_hex("abc") == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  CHECK(sand::sha256_hex("") == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  // The 448-bit message: two blocks after padding.
  CHECK(sand::sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq") ==
        "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  // One million 'a', in one call and in 1000 calls.
  const std::string a1000(1000, 'a');
  CHECK(sand::sha256_hex(std::string(1000000, 'a')) == "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  sand::Sha256 h;
  for (int i = 0; i < 1000; ++i) h.update(a1000);
  CHECK(sand::to_hex(h.final()) == "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  CHECK_THROWS_AS(h.update("x"), sand::Error);
  CHECK_THROWS_AS((void)h.final(), sand::Error);
}

TEST_CASE("sha256: padding at the block boundaries, and any split into update() calls") {
  // 55 bytes: the length fits the same block; 56 and 63: padding needs a second block; 64: exact.
  const std::pair<size_t, const char*> cases[] = {
      {55, "9f4390f8d30c2dd92ec9f095b65e2b9ae9b0a925a5258e241c9f1e910f734318"},
      {56, "b35439a4ac6f0948b6d6f9e3c6af0f5f590ce20f1bde7090ef7970686ec6738a"},
      {63, "7d3e74a05d7db15bce4ad9ec0658ea98e3f06eeecf16b4c6fff2da457ddc2f34"},
      {64, "ffe054fe7ae0cb6dc65c3af9b61d5209f439851db43d0ba5997337df154668eb"},
      {119, "31eba51c313a5c08226adf18d4a359cfdfd8d2e816b13f4af952f7ea6584dcfb"}};
  for (const auto& [n, hex] : cases) {
    CAPTURE(n);
    const std::string m(n, 'a');
    CHECK(sand::sha256_hex(m) == hex);
    for (size_t cut : {size_t{1}, size_t{7}, size_t{63}, size_t{64}, size_t{65}}) {
      CAPTURE(cut);
      sand::Sha256 h;
      for (size_t i = 0; i < n; i += cut) h.update(std::string_view(m).substr(i, cut));
      CHECK(sand::to_hex(h.final()) == hex);
    }
  }
}

TEST_CASE("sha256: a file's digest is hashlib's, and a missing file is a clear error") {
  const nlohmann::json cfg = sand::read_json_file(sand::test::assets() / "detector" / "sand_fcn.json");
  int checked = 0;
  for (const auto& c : cfg["classes"]) {
    const std::string model = c["model"].get<std::string>();
    const fs::path dir = sand::test::assets() / (c["obj_id"].get<int>() > 100 ? "lmo-models" : "ycbv-real") / "models";
    CAPTURE(model);
    CHECK(sand::sha256_file_hex(dir / model) == c["sha256"].get<std::string>());
    ++checked;
  }
  CHECK(checked == 14);
  const fs::path dir = sand::test::temp_dir("sha256");
  sand::test::write_file(dir / "abc.txt", "abc");
  CHECK(sand::sha256_file_hex(dir / "abc.txt") == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  CHECK(sand::test::error_of([&] { (void)sand::sha256_file_hex(dir / "none.ply"); }) == (dir / "none.ply").string() + ": cannot open to hash");
}
