#pragma once
// A structured-light depth sensor (Kinect v1 / Asus Xtion, both PrimeSense designs) applied to an
// ideal rendered depth image. Steps, in order, with each parameter's source:
//
// 1. Surface angle. theta = angle between the surface normal (from the ideal depth's
//    neighbours, one-sided across a depth jump) and the ray to the camera.
// 2. Invalid before noise (holes):
//    - out of range: z < min_range_m or z > max_range_m. 0.5 and 5.0 m: the operating range
//      reported by Khoshelham & Oude Elberink, "Accuracy and resolution of Kinect depth data for
//      indoor mapping applications", Sensors 12(2), 2012.
//    - projector shadow: the IR projector sits baseline_m to the right of the IR camera (+x;
//      7.5 cm, Khoshelham & Oude Elberink 2012); a surface point is invalid when the segment from
//      the projector to it is blocked. With a horizontal baseline the segment projects onto the
//      point's own image row, and in disparity d = fx b / z it is blocked exactly when some pixel
//      u' > u of the row has d(u') - u' > d(u) - u + shadow_tolerance_px (the projector column of
//      u, u - d, is then hidden behind a nearer surface). This gives the shadow band left of every
//      foreground object seen in real Kinect frames. No parameter beyond the geometry; the
//      tolerance (0.1 px) only absorbs rounding.
//    - grazing angle: theta > max_angle_deg (75). OUR CHOICE: Nguyen et al. (below) fit their
//      model up to about 70-80 degrees and report that measurements vanish beyond; 75 lies there.
//    - depth discontinuity: pixels closer than a band width w(u, v) to a jump larger than
//      edge_jump_rel x z (4%) (Chebyshev distance, on either side) are dropped: the block
//      matcher's correlation window straddles two surfaces there (Khoshelham & Oude Elberink 2012
//      describe the matching). w wanders smoothly along the edge, uniform in [0, edge_band_px]
//      (3 px) on a 6 px grid, bilinear, so edges lose blobs rather than speckle. The threshold,
//      width and grid are OUR CHOICE, from the real Xtion frames in assets/ycbv-real, whose edge
//      holes are 1-5 px wide.
// 3. Lateral noise: each pixel takes the ideal depth (and validity) of the pixel nearest to
//    (u, v) + N(0, sigma_L^2) per axis, sigma_L(theta) = 0.8 + 0.035 theta / (pi/2 - theta)
//    pixels (Nguyen, Izadi, Lovell, "Modeling Kinect sensor noise for improved 3D reconstruction
//    and tracking", 3DIMPVT 2012). Shifting the sampling position per pixel is the approach of
//    Handa, Whelan, McDonald, Davison, ICL-NUIM (ICRA 2014); we take the nearest pixel rather than
//    interpolating, so edges become ragged rather than smeared into flying pixels.
// 4. Axial noise: z += N(0, s^2) with s^2 = sigma_z(z, theta)^2 - q(z)^2 / 12, so that after
//    the quantisation of step 5 the total standard deviation is sigma_z (the model's sigma is
//    that of the quantised output it was fitted to). sigma_z(z, theta) = 0.0012 + 0.0019
//    (z - 0.4)^2 + 0.0001 / sqrt(z) theta^2 / (pi/2 - theta)^2 metres (Nguyen et al. 2012).
// 5. Quantisation: disparity is measured in 1/8 pixel steps (disparity_step_px; Konolige &
//    Mihelich, "Technical description of Kinect calibration", ROS wiki 2011; also Khoshelham &
//    Oude Elberink 2012), so z = fx b / (round(fx b / z / step) step); the depth step is
//    q(z) = z^2 step / (fx b): 2.9 mm at 1 m and 7 cm at 5 m for fx = 575.
// 6. Random dropouts: each valid pixel is lost with probability dropout_prob (0.002), and
//    dropout_blobs_per_mpx (30) discs of radius 1-3 px per megapixel are cleared (speckle
//    failures on dark or specular spots). OUR CHOICE (no published rate).
//
// The output is metres, 0 = invalid; writers store it as uint16 in 0.1 mm (YCB-V's depth_scale).
// Deterministic in the Rng: the pixels are visited in a fixed order.
#include <cstdint>
#include <vector>

#include "sand/engine/camera.hpp"
#include "sand/engine/cpu_raster.hpp"
#include "sand/synth/random.hpp"

namespace sand::synth {

struct SensorModelParams {
  double baseline_m = 0.075;          // projector at +x of the depth camera
  double disparity_step_px = 0.125;   // 1/8 px
  double min_range_m = 0.5, max_range_m = 5.0;
  double max_angle_deg = 75.0;        // grazing cut-off
  double shadow_tolerance_px = 0.1;
  double edge_jump_rel = 0.04;        // jump / z that counts as a discontinuity
  double edge_band_px = 3.0;          // most width of the hole band along a jump (0 = none)
  double axial_a = 0.0012, axial_b = 0.0019, axial_z0 = 0.4, axial_c = 0.0001;  // metres
  double lateral_a_px = 0.8, lateral_b_px = 0.035;
  double dropout_prob = 0.002;
  double dropout_blobs_per_mpx = 30.0;
  bool noise = true;                  // false: steps 3, 4 and 6 off (holes and quantisation kept)
};

// sigma_z of Nguyen et al. (metres) at depth z (metres) and surface angle theta (radians).
double axial_sigma(const SensorModelParams& p, double z, double theta);
// sigma_L of Nguyen et al. (pixels).
double lateral_sigma_px(const SensorModelParams& p, double theta);
// Depth step of the disparity quantisation at z (metres), for focal length fx (pixels).
double quantisation_step(const SensorModelParams& p, double fx, double z);

// Angle (radians) between surface normal and viewing ray per pixel; -1 where empty.
std::vector<float> surface_angles(const DepthImage& ideal, const PinholeCamera& cam);
// 1 where the projector does not see the surface (step 2, shadow), else 0.
std::vector<uint8_t> projector_shadow(const DepthImage& ideal, const PinholeCamera& cam,
                                      const SensorModelParams& p);

// Steps 1-6. Throws std::invalid_argument for a depth image whose size does not match.
DepthImage apply_sensor_model(const DepthImage& ideal, const PinholeCamera& cam,
                              const SensorModelParams& p, Rng& rng);

}  // namespace sand::synth
