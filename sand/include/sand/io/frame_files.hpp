#pragma once
// One RGB-D frame from files outside a BOP dataset, or from images already in memory.
#include <filesystem>

#include <opencv2/core.hpp>

#include "sand/io/bop.hpp"

namespace sand {

// A camera JSON: {"cam_K": [fx, 0, cx, 0, fy, cy, 0, 0, 1] (pixels), "depth_scale": mm per depth
// unit (default 1), "width", "height" (pixels)}. Width and height may be left out when
// `fallback` is non-empty (the colour image's size). Sets `depth_scale`. Throws sand::Error
// naming the file and the key: cam_K must be finite numbers with fx, fy > 0, width and height
// whole numbers of pixels > 0.
Intrinsics read_camera_file(const std::filesystem::path& file, double& depth_scale, cv::Size fallback = {});

// Depth: a 16-bit PNG in units of `depth_scale` mm (converted as the BOP reader does), or a
// 32-bit float image (TIFF, EXR) in metres; 0 = no measurement. Throws sand::Error naming the
// file for a missing or undecodable file, another format, a size over sand/io/image.hpp's limits,
// or a value that is not finite and >= 0.
DepthImage read_depth_file(const std::filesystem::path& file, double depth_scale);

// The frame of explicit files: depth and camera required, colour (8-bit PNG, JPEG, TIFF or
// OpenEXR; sand/io/image.hpp) optional (an empty path). Throws sand::Error when a size differs from the camera's.
Frame load_frame_files(const std::filesystem::path& depth, const std::filesystem::path& camera,
                       const std::filesystem::path& rgb = {});

// A frame from memory: depth in metres (0 = no measurement; NaN and +-Inf are errors), colour
// CV_8UC3 in BGR order or empty. Throws sand::Error for sizes that differ from K's.
Frame make_frame(DepthImage depth, const Intrinsics& K, cv::Mat rgb_bgr = {});

}  // namespace sand
