#include "sand/io/image.hpp"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <optional>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "sand/engine/error.hpp"

namespace sand {

namespace fs = std::filesystem;

namespace {

struct Bytes {
  const unsigned char* p;
  size_t n;
  bool has(size_t at, size_t len) const { return at <= n && len <= n - at; }
  uint32_t be(size_t at, int len) const {
    uint32_t v = 0;
    for (int i = 0; i < len; ++i) v = (v << 8) | p[at + size_t(i)];
    return v;
  }
  uint32_t le(size_t at, int len) const {
    uint32_t v = 0;
    for (int i = len - 1; i >= 0; --i) v = (v << 8) | p[at + size_t(i)];
    return v;
  }
};

// Text from the file, for a message: printable ASCII, others as '?', at most 32 characters.
std::string printable(const std::string& s) {
  std::string out;
  for (const char c : s.substr(0, 32)) out += c >= 32 && c < 127 ? c : '?';
  return s.size() > 32 ? out + "..." : out;
}

// A size from a header, as an int (a larger one is refused by the limits anyway).
int to_int(long long v) { return static_cast<int>(std::clamp<long long>(v, -1, 0x7fffffff)); }

[[noreturn]] void bad(const std::string& name, const std::string& format, const std::string& why) {
  throw Error(name + ": " + format + " header " + why);
}

// PNG: the 8-byte signature, then the IHDR chunk (length, "IHDR", width, height: big-endian).
ImageHeader png(const Bytes& b, const std::string& name) {
  if (!b.has(8, 16) || std::memcmp(b.p + 12, "IHDR", 4) != 0) bad(name, "PNG", "has no IHDR chunk");
  return {"PNG", to_int(b.be(16, 4)), to_int(b.be(20, 4))};
}

// JPEG: the segments after SOI up to the first start-of-frame marker (SOF0-SOF15 except DHT,
// JPG and DAC), whose payload holds precision, height, width (big-endian 16-bit).
ImageHeader jpeg(const Bytes& b, const std::string& name) {
  size_t at = 2;
  while (b.has(at, 4)) {
    if (b.p[at] != 0xFF) bad(name, "JPEG", "has no marker at byte " + std::to_string(at));
    const unsigned m = b.p[at + 1];
    if (m == 0xFF) { ++at; continue; }  // fill byte
    if (m == 0x01 || (m >= 0xD0 && m <= 0xD7)) { at += 2; continue; }  // no payload
    if (m == 0xD9 || m == 0xDA) break;  // end of image, start of scan: no frame header before it
    const size_t len = b.be(at + 2, 2);
    if (len < 2) bad(name, "JPEG", "has a segment of length " + std::to_string(len));
    if (m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC) {
      if (!b.has(at + 4, 5)) break;
      return {"JPEG", int(b.be(at + 7, 2)), int(b.be(at + 5, 2))};
    }
    at += 2 + len;
  }
  bad(name, "JPEG", "has no frame header (SOF) before the image data");
}

// The 16-bit number after the byte-order mark: 42 classic TIFF, 43 BigTIFF.
uint32_t tiff_version(const Bytes& b) { return b.p[0] == 'I' ? b.le(2, 2) : b.be(2, 2); }

// TIFF (classic, either byte order): the first IFD's ImageWidth (256) and ImageLength (257),
// SHORT or LONG, each given once. BigTIFF is refused.
ImageHeader tiff(const Bytes& b, const std::string& name) {
  const bool little = b.p[0] == 'I';
  const auto u = [&](size_t at, int len) { return little ? b.le(at, len) : b.be(at, len); };
  if (tiff_version(b) == 43) bad(name, "TIFF", "is BigTIFF, which sand does not read");
  const size_t ifd = u(4, 4);
  if (!b.has(ifd, 2)) bad(name, "TIFF", "points past the end of the file for its first directory");
  const size_t count = u(ifd, 2);
  long long w = -1, h = -1;
  for (size_t i = 0; i < count; ++i) {
    const size_t e = ifd + 2 + 12 * i;
    if (!b.has(e, 12)) bad(name, "TIFF", "has a directory that runs past the end of the file");
    const uint32_t tag = u(e, 2), type = u(e + 2, 2);
    if (tag != 256 && tag != 257) continue;
    if (u(e + 4, 4) != 1 || (type != 3 && type != 4)) bad(name, "TIFF", "has an image size that is not one SHORT or LONG");
    // libtiff keeps the first of a repeated tag and ignores the rest: a second ImageLength of 1
    // would pass the size check here while the decoder allocates for the first.
    long long& v = tag == 256 ? w : h;
    if (v >= 0) bad(name, "TIFF", std::string("gives ") + (tag == 256 ? "ImageWidth" : "ImageLength") + " twice");
    v = type == 3 ? u(e + 8, 2) : u(e + 8, 4);
  }
  if (w < 0 || h < 0) bad(name, "TIFF", "has no ImageWidth or ImageLength");
  return {"TIFF", to_int(w), to_int(h)};
}

// OpenEXR: after magic and version, attributes (name\0 type\0 size value) up to an empty name;
// "dataWindow" (box2i: xMin, yMin, xMax, yMax, little-endian int32), given once, gives the size.
// Every attribute is read: OpenEXR keeps the last of a repeated attribute, so a second
// dataWindow would be the size the decoder allocates for (as a repeated TIFF tag, above).
ImageHeader exr(const Bytes& b, const std::string& name) {
  size_t at = 8;
  const auto cstr = [&](size_t& pos) {
    const size_t start = pos;
    while (pos < b.n && b.p[pos] != 0) ++pos;
    if (pos >= b.n) bad(name, "OpenEXR", "ends inside an attribute name");
    return std::string(reinterpret_cast<const char*>(b.p + start), pos++ - start);
  };
  std::optional<ImageHeader> found;
  while (true) {
    const std::string attr = cstr(at);
    if (attr.empty()) break;
    const std::string type = cstr(at);
    if (!b.has(at, 4)) bad(name, "OpenEXR", "ends inside attribute \"" + printable(attr) + "\"");
    const size_t size = b.le(at, 4);
    at += 4;
    if (!b.has(at, size)) bad(name, "OpenEXR", "attribute \"" + printable(attr) + "\" runs past the end of the file");
    if (attr == "dataWindow") {
      if (found) bad(name, "OpenEXR", "gives dataWindow twice");
      if (type != "box2i" || size != 16) bad(name, "OpenEXR", "dataWindow is not a box2i");
      const auto i32 = [&](size_t k) { return static_cast<long long>(static_cast<int32_t>(b.le(at + 4 * k, 4))); };
      const long long w = i32(2) - i32(0) + 1, h = i32(3) - i32(1) + 1;
      if (w < 1 || h < 1) bad(name, "OpenEXR", "dataWindow is empty");
      found = ImageHeader{"OpenEXR", to_int(w), to_int(h)};
    }
    at += size;
  }
  if (!found) bad(name, "OpenEXR", "has no dataWindow");
  return *found;
}

}  // namespace

ImageHeader image_header(const unsigned char* data, size_t size, const std::string& name) {
  const Bytes b{data, size};
  const auto starts = [&](const char* sig, size_t len) { return b.has(0, len) && std::memcmp(data, sig, len) == 0; };
  ImageHeader h;
  if (starts("\x89PNG\r\n\x1a\n", 8)) h = png(b, name);
  else if (starts("\xFF\xD8\xFF", 3)) h = jpeg(b, name);
  else if (b.has(0, 8) && (starts("II", 2) || starts("MM", 2)) && tiff_version(b) >= 42 && tiff_version(b) <= 43)
    h = tiff(b, name);
  else if (starts("\x76\x2f\x31\x01", 4) && b.has(0, 8)) h = exr(b, name);
  else throw Error(name + ": not a PNG, JPEG, TIFF or OpenEXR image");
  if (h.width < 1 || h.height < 1)
    throw Error(name + ": " + h.format + " header gives a size of " + std::to_string(h.width) + " x " + std::to_string(h.height));
  if (h.width > kMaxImageSide || h.height > kMaxImageSide || static_cast<long long>(h.width) * h.height > kMaxImagePixels)
    throw Error(name + ": " + h.format + " image of " + std::to_string(h.width) + " x " + std::to_string(h.height) +
                " pixels is larger than sand reads (" + std::to_string(kMaxImageSide) + " per side, " +
                std::to_string(kMaxImagePixels) + " pixels in all)");
  return h;
}

cv::Mat read_image(const fs::path& file, int flags) {
  if (!fs::exists(file)) throw Error(file.string() + ": no such file");
  if (fs::is_directory(file)) throw Error(file.string() + ": is a folder, not an image");
  std::ifstream in(file, std::ios::binary);
  if (!in) throw Error(file.string() + ": cannot open");
  const std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  (void)image_header(bytes.data(), bytes.size(), file.string());
  cv::Mat img;
  try {
    img = cv::imdecode(bytes, flags);
  } catch (const cv::Exception& e) {
    throw Error(file.string() + ": cannot decode image (" + e.err + ")");
  }
  if (img.empty()) throw Error(file.string() + ": cannot decode image");
  return img;
}

}  // namespace sand
