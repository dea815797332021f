#pragma once
// Training images for the stage-1 network, rendered by the engine's colour renderer
// (color_renderer.hpp): S x S crops with one object each (a positive of its class) or none placed
// as a detection window expects (background), in the layout detector/train/train.py reads:
//
//   DIR/dataset.json  {"generator", "size", "seed", "classes": [{"index", "obj_id", "name",
//                      "model"}], "aspect_log2_centres", "fill": [min, max], "centre_jitter",
//                      "per_class", "background", "images"}
//   DIR/labels.csv    file,class,obj_id,aspect_bin,xmin,ymin,xmax,ymax,visib_fract,fill,source,scene
//                     (class 0 = background, then obj_id = 0, aspect_bin = -1, box = -1; the box
//                     is the main object's VISIBLE box in the box convention of sand/core/box.hpp,
//                     pixel i inside when xmin <= i < xmax; fill = long side / S (of a
//                     background: of its largest near-miss object, 0 if none); source = render
//                     or scene, see `scenes` below; scene = the scene id a scene crop
//                     was cut from, -1 for a rendered one: train.py holds out whole scenes)
//   DIR/images/NNNNNN.png  8-bit sRGB colour
//
// A positive: the object at a uniform random rotation, 0.5-1.5 m away, the camera's focal length
// and principal point set so that its projected box has its long side f x S, f ~ U[fill_min,
// fill_max], centred on the crop centre within +- centre_jitter x S; random ambient and 1-2
// directional lights of random colour, the object's colours scaled by U[0.8, 1.2] per channel,
// Blinn-Phong highlights (from the rendered depth's normals) on half of them; 0-3 other objects as
// clutter behind it and, with probability 0.35 each, in front of it partly occluding it; with
// probability patch_fraction an elliptic patch of photograph (or procedural texture) occluding
// it (the main object keeps at least min_visib of its pixels either way); where nothing is drawn,
// a crop of a photograph (TrainDataOptions::photos, probability photo_fraction) or a procedural
// background (value noise, stripes, tiles, gradients, flat colour), darkened by the objects'
// blurred, offset silhouette (a cast shadow) in 60 % of the images. Then what a camera does:
// exposure x0.6-1.5, white balance, defocus / motion / Gaussian blur, a gamma 0.75-1.35 and
// contrast response curve, shot and read noise, 8 bits, and JPEG at quality 30-95 for half of
// them. A background image: the same backgrounds and patches, and in kNearMissShare of them 1-3
// objects that a window must NOT fire on (kNearMiss* below: too small; centred too far off the centre; or
// so large that the crop shows only a part of it); its `fill` is the largest one's long side / S
// (0 when none). Optionally (TrainDataOptions::scenes) a fraction of both are crops of synthetic
// scenes instead (with the same camera effects).
//
// The near-miss bounds follow from the decoder (geometry.hpp: a cell's box is box_fill of its
// window, which train.py sets to the middle of the positives' fill range, 0.725 for 0.55-0.9 and
// 0.7 for the earlier 0.4-1.0; windows a quarter of S apart at input 128 / stride 32, pyramid
// levels sqrt(2) apart): every object has a level and a cell where its long side is 0.61-0.86 of
// the window (box_fill / 2^0.25 to box_fill x 2^0.25) and its centre within 1/8 of S, the range
// the positives cover (train_detector.sh: fill 0.55-0.9, jitter 0.125). A window 1/4 of S off
// the object gives a box of IoU < 0.5 with it, and so does a window whose object is smaller than
// 1/4 of it or larger than itself: those are the negatives. The
// gap between (fill 0.9-1.6, offset 0.125-0.25) is left unlabelled. Without the parts (before
// 2026-12-23) the shipped model fired hardest on windows a half to a third of the real objects'
// size (docs/benchmarks.md, "Stage 1 on real images").
//
// Deterministic: image i depends only on (seed, i) (std::mt19937_64 with our own uniform draws,
// cv::RNG for noise images) and the models. Images are numbered class by class: per_class images
// of class 1, then class 2, ..., then the background images.
#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "sand/engine/mesh.hpp"

namespace sand::detector {

// Near-miss objects of the background images, as fractions of S: long side of a small one, long
// side and centre offset (the larger of |dx|, |dy|) of an off-centre one, long side of one seen in
// part (centred anywhere in the crop; the long side is approximated by the bounding sphere's
// projected diameter, an upper bound, hence 1.6 rather than 1). Scene backgrounds: a fraction
// kScenePartFraction are windows centred inside an instance's visible box that long side /
// kNearMissPart wide (at least kScenePartMinSide pixels), and a scene background holds no other
// instance of long side kNearMissSmall[1]-kNearMissPart[0] x its side within
// kNearMissOffCentre[0] x its side of its centre.
inline constexpr std::array<double, 2> kNearMissSmall{0.08, 0.25};
inline constexpr std::array<double, 2> kNearMissOff{0.4, 1.0};
inline constexpr std::array<double, 2> kNearMissOffCentre{0.25, 0.75};
inline constexpr std::array<double, 2> kNearMissPart{1.6, 4.0};
// The share of rendered backgrounds with near misses (1-3 each), and of near misses seen in part
// (the rest small or off-centre, half each): the parts were 1/6 of the backgrounds at first
// (1/2 with near misses, 1/3 of them parts), and the model trained so still fired hardest on
// parts of the real objects; now about half of the rendered backgrounds hold one.
inline constexpr double kNearMissShare = 2.0 / 3;
inline constexpr double kNearMissPartShare = 0.5;
inline constexpr double kScenePartFraction = 0.5;
inline constexpr double kScenePartMinSide = 48;  // pixels of the scene image

struct TrainObject {
  int obj_id = 0;
  std::string name;
  std::filesystem::path model;
};

struct TrainDataOptions {
  std::vector<TrainObject> objects;  // the classes, index 1..K in this order
  int per_class = 100;               // positives per class
  int background = 100;              // background images
  int size = 224;                    // S (pixels)
  uint64_t seed = 1;
  double fill_min = 0.55, fill_max = 0.9;  // see the near-miss bounds above (0.4-1.0 before 2026-12-23)
  double centre_jitter = 0.125;      // fraction of S (0.08 before 2026-12-23)
  int clutter_max = 3;
  double min_visib = 0.6;            // fraction of the main object's unoccluded pixels kept
  // Crops of whole scenes (a `sand make-scenes` BOP dataset: rgb/, scene_gt.json,
  // scene_gt_info.json): with probability scene_fraction a positive of class k is a square crop
  // around a random instance of obj_id k with bbox_visib long side >= 16 px (fill and centre drawn
  // as for rendered positives; the crop resized to S x S, reflected where it leaves the image),
  // and a background is a random square of side 80-480 px (log-uniform), or a part of an
  // instance (kScenePartFraction), that holds no other instance a window fires on (kNearMiss*
  // above; 20 tries, else rendered).
  // Both get the rendered crops' brightness, contrast, blur and noise jitter. Classes without
  // instances in the dataset stay rendered. Empty = rendered crops only (and the same images as
  // before this option existed).
  std::filesystem::path scenes;
  double scene_fraction = 0.5;
  // Photographs (.jpg, .jpeg, .png, GIMP .pat; find_photos) as backgrounds and occluder textures:
  // a random square of side 15-100 % of the short side, or a small texture tiled; mirrored,
  // turned, colour-jittered (photo_crop in train_data.cpp). Read once, long side <= 1024 px.
  std::vector<std::filesystem::path> photos;
  double photo_fraction = 0.7;  // of the backgrounds, when there are photos
  double patch_fraction = 0.3;  // of the images, an occluding textured patch
};

// The photographs at each place in turn: an image file itself, or every .jpg, .jpeg, .png and
// .pat file under a folder (recursively, sorted). Throws sand::Error for a missing place, a file
// of another kind, or a folder without images.
std::vector<std::filesystem::path> find_photos(const std::vector<std::filesystem::path>& places);

// The object set: every obj_XXXXXX.{glb,gltf,ply} in each folder, the id offset of that folder
// added to the file's id, names from its models_info.json ("name") or "<folder>/obj_XXXXXX".
// Throws sand::Error for a missing folder, a folder without models, or a repeated id.
std::vector<TrainObject> find_train_objects(const std::vector<std::filesystem::path>& folders,
                                            const std::vector<int>& id_offsets);

struct TrainDataProgress {
  int done = 0, total = 0;
};

// Writes DIR (created if missing; it must not already hold a dataset.json). Throws sand::Error
// for bad options (sizes not positive, fill range outside (0, 1], no objects), unreadable models
// or an unwritable folder.
void make_train_data(const TrainDataOptions& options, const std::filesystem::path& out,
                     const std::function<void(const TrainDataProgress&)>& progress = {});

}  // namespace sand::detector
