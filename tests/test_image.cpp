// sand/io/image.hpp: the header sizes against OpenCV's own decoder on files OpenCV writes, hand-made
// headers of both TIFF byte orders, the size limits at and past their bounds, other formats and
// truncated headers as one error naming the file.
#include <doctest/doctest.h>

#include <cstring>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "sand/io/image.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using sand::test::error_of;

namespace {

sand::ImageHeader header_of(const std::string& bytes) {
  return sand::image_header(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(), "x");
}

std::string header_error(const std::string& bytes) {
  return error_of([&] { (void)header_of(bytes); });
}

std::string encoded(const std::string& ext, const cv::Mat& m) {
  std::vector<unsigned char> buf;
  REQUIRE(cv::imencode(ext, m, buf));
  return std::string(buf.begin(), buf.end());
}

void put_be32(std::string& s, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) s[at + size_t(i)] = char((v >> (24 - 8 * i)) & 0xFF);
}

}  // namespace

TEST_CASE("image: the header's format and size are those OpenCV decodes, for every format sand reads") {
  // 37 x 23: not square, so a width read as a height shows.
  const struct { const char* ext; int type; const char* format; } cases[] = {
      {".png", CV_8UC3, "PNG"}, {".png", CV_16UC1, "PNG"}, {".jpg", CV_8UC3, "JPEG"},
      {".jpg", CV_8UC1, "JPEG"}, {".tiff", CV_32FC1, "TIFF"}, {".tiff", CV_8UC3, "TIFF"},
      {".exr", CV_32FC1, "OpenEXR"}};
  const fs::path dir = sand::test::temp_dir("image");
  for (const auto& c : cases) {
    CAPTURE(c.ext);
    CAPTURE(c.type);
    const cv::Mat m(23, 37, c.type, cv::Scalar::all(100));
    const std::string bytes = encoded(c.ext, m);
    const sand::ImageHeader h = header_of(bytes);
    CHECK(h.format == c.format);
    const cv::Mat back = cv::imdecode(std::vector<unsigned char>(bytes.begin(), bytes.end()), cv::IMREAD_UNCHANGED);
    CHECK(h.width == back.cols);
    CHECK(h.height == back.rows);
    // read_image decodes what imread decodes.
    const fs::path f = dir / (std::string("a") + c.ext);
    sand::test::write_file(f, bytes);
    const cv::Mat r = sand::read_image(f, cv::IMREAD_UNCHANGED);
    CHECK(r.size() == back.size());
    CHECK(r.type() == back.type());
    CHECK(cv::norm(r, back, cv::NORM_INF) == 0);
  }
}

TEST_CASE("image: TIFF headers of both byte orders, sizes as SHORT or LONG") {
  // A classic TIFF header and a first directory of two entries (width, height) at byte 8.
  const auto tiff = [](bool little, uint16_t wtype, uint32_t w, uint16_t htype, uint32_t h) {
    std::string s(8 + 2 + 24 + 4, '\0');
    const auto put = [&](size_t at, uint32_t v, int len) {
      for (int i = 0; i < len; ++i)
        s[at + size_t(i)] = char(little ? (v >> (8 * i)) & 0xFF : (v >> (8 * (len - 1 - i))) & 0xFF);
    };
    s[0] = s[1] = little ? 'I' : 'M';
    put(2, 42, 2);
    put(4, 8, 4);
    put(8, 2, 2);
    const auto entry = [&](size_t at, uint16_t tag, uint16_t type, uint32_t v) {
      put(at, tag, 2);
      put(at + 2, type, 2);
      put(at + 4, 1, 4);
      put(at + 8, v, type == 3 ? 2 : 4);
    };
    entry(10, 256, wtype, w);
    entry(22, 257, htype, h);
    return s;
  };
  for (const bool little : {true, false}) {
    CAPTURE(little);
    const sand::ImageHeader a = header_of(tiff(little, 3, 300, 4, 200));
    CHECK(a.format == "TIFF");
    CHECK(a.width == 300);
    CHECK(a.height == 200);
    const sand::ImageHeader b = header_of(tiff(little, 4, 700, 3, 513));
    CHECK(b.width == 700);
    CHECK(b.height == 513);
    CHECK(header_error(tiff(little, 4, 70000, 4, 70000)).find("TIFF image of 70000 x 70000 pixels is larger") !=
          std::string::npos);
  }
  std::string no_ifd = tiff(true, 3, 1, 3, 1);
  no_ifd[4] = char(200);  // the directory's offset past the end
  CHECK(header_error(no_ifd).find("TIFF header points past the end of the file") != std::string::npos);
  std::string big = tiff(true, 3, 1, 3, 1);
  big[2] = 43;
  CHECK(header_error(big).find("BigTIFF") != std::string::npos);
}

TEST_CASE("image: the size limits, at and past their bounds, refused before decoding") {
  const std::string png = encoded(".png", cv::Mat(2, 2, CV_8UC1, cv::Scalar(0)));
  const auto sized = [&](uint32_t w, uint32_t h) {
    std::string s = png;
    put_be32(s, 16, w);
    put_be32(s, 20, h);
    return s;
  };
  // At the bounds: accepted by the header (kMaxImageSide x 1024 = kMaxImagePixels).
  static_assert(static_cast<long long>(sand::kMaxImageSide) * 1024 == sand::kMaxImagePixels);
  CHECK(header_of(sized(sand::kMaxImageSide, 1024)).width == sand::kMaxImageSide);
  CHECK(header_of(sized(4096, 4096)).height == 4096);
  // Past them: one side, the pixel count, a zero side, a width that an int does not hold.
  const std::string larger = "is larger than sand reads";
  CHECK(header_error(sized(sand::kMaxImageSide + 1, 1)).find("16385 x 1 pixels " + larger) != std::string::npos);
  CHECK(header_error(sized(1, sand::kMaxImageSide + 1)).find(larger) != std::string::npos);
  CHECK(header_error(sized(4097, 4096)).find(larger) != std::string::npos);
  CHECK(header_error(sized(0, 5)).find("PNG header gives a size of 0 x 5") != std::string::npos);
  CHECK(header_error(sized(0xFFFFFFFFu, 5)).find(larger) != std::string::npos);
  // read_image refuses such a file with its name, before the decoder sees it.
  const fs::path f = sand::test::temp_dir("image_limits") / "huge.png";
  sand::test::write_file(f, sized(20000, 20000));
  const std::string e = error_of([&] { (void)sand::read_image(f, cv::IMREAD_UNCHANGED); });
  CHECK(e.find(f.string() + ": PNG image of 20000 x 20000 pixels " + larger) != std::string::npos);
}

TEST_CASE("image: other formats, truncated headers, missing files and folders are one error naming the file") {
  CHECK(header_error(encoded(".bmp", cv::Mat(4, 4, CV_8UC3))).find("x: not a PNG, JPEG, TIFF or OpenEXR image") !=
        std::string::npos);
  CHECK(header_error("GIF89a").find("not a PNG, JPEG, TIFF or OpenEXR image") != std::string::npos);
  CHECK(header_error("").find("not a PNG") != std::string::npos);
  CHECK(header_error("\x89PNG\r\n\x1a\n").find("PNG header has no IHDR chunk") != std::string::npos);
  CHECK(header_error("\xFF\xD8\xFF").find("JPEG header has no frame header") != std::string::npos);
  // A JPEG cut inside its first segments: every prefix is an error or a size, never a crash.
  const std::string jpg = encoded(".jpg", cv::Mat(23, 37, CV_8UC3, cv::Scalar::all(9)));
  for (size_t n = 0; n < 400 && n < jpg.size(); ++n) {
    const std::string cut = jpg.substr(0, n);
    const std::string e = header_error(cut);
    if (e.empty()) CHECK(header_of(cut).width == 37);
  }
  std::string exr = encoded(".exr", cv::Mat(23, 37, CV_32FC1, cv::Scalar::all(1)));
  CHECK(header_error(exr.substr(0, 12)).find("OpenEXR header ends inside") != std::string::npos);
  // A second dataWindow (OpenEXR keeps the last of a repeated attribute): refused, whatever the
  // first one says.
  {
    const std::string key("dataWindow\0box2i\0", 17);
    const size_t at = exr.find(key);
    REQUIRE(at != std::string::npos);
    std::string twice = exr;
    twice.insert(at + key.size() + 4 + 16, exr.substr(at, key.size() + 4 + 16));
    CHECK(header_of(exr).width == 37);
    CHECK(header_error(twice).find("OpenEXR header gives dataWindow twice") != std::string::npos);
  }
  const fs::path dir = sand::test::temp_dir("image_errors");
  CHECK(error_of([&] { (void)sand::read_image(dir / "none.png", cv::IMREAD_COLOR); }) == (dir / "none.png").string() + ": no such file");
  CHECK(error_of([&] { (void)sand::read_image(dir, cv::IMREAD_COLOR); }).find("is a folder, not an image") != std::string::npos);
  // A header that is fine over pixels that are not there: the decoder's failure, named.
  std::string cut = encoded(".png", cv::Mat(64, 64, CV_8UC3, cv::Scalar(1, 2, 3)));
  cut.resize(cut.size() / 3);
  sand::test::write_file(dir / "cut.png", cut);
  CHECK(error_of([&] { (void)sand::read_image(dir / "cut.png", cv::IMREAD_COLOR); }).find("cut.png: cannot decode image") !=
        std::string::npos);
}
