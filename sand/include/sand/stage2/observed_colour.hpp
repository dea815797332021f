#pragma once
// The observed colour image as the filter's colour comparison reads it (SPEC 3b).
//
// Per pixel: linear RGB (sRGB decoded) times a per-channel grey-world gain, so that a colour cast
// of the light or the camera's white balance does not turn every hue: gain_c = mean luminance /
// mean of channel c over the usable pixels with valid depth, bounded to [1 / 1.4, 1.4] so that a
// scene dominated by one colour keeps it (exposure and shading scale all
// channels alike, which the angle test of filter_reference.hpp ignores). w = 1 where the pixel is
// usable: no channel clipped at 255 and the largest linear channel at least `dark`; 0 elsewhere.
#include <vector>

#include <glm/glm.hpp>
#include <opencv2/core.hpp>

#include "sand/engine/cpu_raster.hpp"

namespace sand {

// `bgr`: CV_8UC3 of the depth image's size; empty gives an empty result (no colour). Throws
// sand::Error for another type or size.
std::vector<glm::vec4> observed_colour(const cv::Mat& bgr, const DepthImage& depth, float dark = 0.02f);

}  // namespace sand
