#pragma once
// Image files as every sand reader decodes them (depth, colour, masks; BOP datasets and explicit
// files): PNG, JPEG, TIFF or OpenEXR, told apart by their first bytes as OpenCV does (not by the
// extension). The size is read from the file's header before anything is decoded, and an image
// wider or taller than kMaxImageSide or with more than kMaxImagePixels pixels is refused: a
// corrupt or hostile header would otherwise make the decoder allocate gigabytes for a few bytes
// of data. Every error is a sand::Error naming the file.
#include <filesystem>
#include <string>

#include <opencv2/core.hpp>

namespace sand {

inline constexpr int kMaxImageSide = 16384;         // pixels, either side
inline constexpr long long kMaxImagePixels = 1LL << 24;  // 4096 x 4096; RGB-D cameras give <= 4096 x 3072

struct ImageHeader {
  std::string format;  // "PNG", "JPEG", "TIFF" or "OpenEXR"
  int width = 0;       // pixels, as stored (before any EXIF rotation)
  int height = 0;
};

// The format and size of an image held in memory (`name` only for messages). Throws for another
// format, a header too short or inconsistent to give a size, or a size over the limits.
ImageHeader image_header(const unsigned char* data, size_t size, const std::string& name);

// The image in `file`, decoded with cv::imdecode's `flags` (cv::IMREAD_*) after image_header has
// accepted it. Throws for a missing file, a refused header, or data the decoder cannot decode.
cv::Mat read_image(const std::filesystem::path& file, int flags);

}  // namespace sand
