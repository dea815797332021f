// `sand make-train-data`: training crops for the stage-1 network, rendered from the object models
// (detector/include/sand/detector/train_data.hpp has the layout and the randomisation).
#include <chrono>
#include <cstdio>

#include <unistd.h>

#include "common.hpp"
#include "sand/detector/train_data.hpp"
#include "sand/engine/error.hpp"

namespace sand::app {

namespace {

struct MakeTrainDataArgs {
  std::string out;
  std::vector<std::string> models;
  std::vector<int> id_offsets;
  std::vector<std::string> photos;
  detector::TrainDataOptions options;
  bool quiet = false;
};

void run_make_train_data(MakeTrainDataArgs& a) {
  if (a.models.empty()) {
    a.models = {std::string(SAND_ASSETS_DIR) + "/ycbv-real/models", std::string(SAND_ASSETS_DIR) + "/lmo-models/models"};
    if (a.id_offsets.empty()) a.id_offsets = {0, 100};
  }
  std::vector<std::filesystem::path> folders(a.models.begin(), a.models.end());
  a.options.objects = detector::find_train_objects(folders, a.id_offsets);
  if (!a.photos.empty()) {
    a.options.photos = detector::find_photos({a.photos.begin(), a.photos.end()});
    std::fprintf(stderr, "make-train-data: %zu photographs from %zu folder(s)\n", a.options.photos.size(), a.photos.size());
  }
  const auto t0 = std::chrono::steady_clock::now();
  const bool tty = isatty(fileno(stderr)) != 0;
  detector::make_train_data(a.options, a.out, [&](const detector::TrainDataProgress& p) {
    if (a.quiet) return;
    const int step = std::max(1, p.total / 20);
    if (!tty && p.done % step != 0 && p.done != p.total) return;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::fprintf(stderr, "%s  make-train-data: %d/%d images  %.1f s  %s", tty ? "\r" : "", p.done, p.total, s,
                 tty && p.done != p.total ? "" : "\n");
    std::fflush(stderr);
  });
  std::printf("wrote %d images of %zu classes + background to %s (labels.csv, dataset.json)\n",
              static_cast<int>(a.options.objects.size()) * a.options.per_class + a.options.background,
              a.options.objects.size(), a.out.c_str());
  for (size_t k = 0; k < a.options.objects.size(); ++k)
    std::printf("  class %2zu  obj_id %4d  %s\n", k + 1, a.options.objects[k].obj_id, a.options.objects[k].name.c_str());
}

}  // namespace

void register_make_train_data(CLI::App& app) {
  auto* cmd = app.add_subcommand("make-train-data",
      "Render training crops for the stage-1 detector: S x S images of one object each at a random pose, scale "
      "(long side of its box --fill-min to --fill-max of the crop, centred within --jitter), lights, highlights, colours, clutter, occluding patches, "
      "a procedural or photographed background (--photos) with a cast shadow, and a camera's exposure, white balance, "
      "blur, response curve, noise and JPEG, plus background-only images (with objects too small, too far off centre or seen only in part, which a window must not fire on); deterministic by --seed. Writes "
      "DIR/images/*.png, labels.csv, dataset.json");
  auto a = std::make_shared<MakeTrainDataArgs>();
  cmd->add_option("--out", a->out, "Output folder (created; must not hold a dataset already)")->required();
  cmd->add_option("--models", a->models,
                  "Folder(s) of obj_XXXXXX.{glb,gltf,ply} models, one class per model (repeatable). Default: "
                  "assets/ycbv-real/models and assets/lmo-models/models (the 14 real models)");
  cmd->add_option("--id-offsets", a->id_offsets,
                  "Per --models folder, added to its file ids (default with the default folders: 0 100, since "
                  "YCB-V and LM-O ids overlap)");
  cmd->add_option("--per-class", a->options.per_class, "Images per object class")->capture_default_str();
  cmd->add_option("--background", a->options.background, "Background-only images")->capture_default_str();
  cmd->add_option("--size", a->options.size, "Crop size S in pixels (the network's input size)")->capture_default_str();
  cmd->add_option("--seed", a->options.seed, "Random seed; image i depends only on (seed, i)")->capture_default_str();
  cmd->add_option("--fill-min", a->options.fill_min, "Smallest long side of the object's box / S")->capture_default_str();
  cmd->add_option("--fill-max", a->options.fill_max, "Largest long side of the object's box / S")->capture_default_str();
  cmd->add_option("--jitter", a->options.centre_jitter, "Box centre offset from the crop centre, +- this x S")->capture_default_str();
  cmd->add_option("--clutter", a->options.clutter_max, "At most this many other objects per image")->capture_default_str();
  cmd->add_option("--scenes", a->options.scenes, "A `sand make-scenes` dataset: a fraction of the positives are crops around its instances, of the backgrounds crops with no centred object (use another --seed than the benchmark's)");
  cmd->add_option("--scene-fraction", a->options.scene_fraction, "With --scenes: the fraction of each class's positives and of the backgrounds cropped from it (classes without instances stay rendered)")->capture_default_str();
  cmd->add_option("--photos", a->photos, "Photographs (image files, or folders searched recursively for .jpg .jpeg .png and GIMP .pat textures) for backgrounds and occluding patches, e.g. /usr/share/backgrounds/mate (repeatable; default none: procedural backgrounds only)");
  cmd->add_option("--photo-fraction", a->options.photo_fraction, "With --photos: the fraction of backgrounds that are photograph crops (the rest procedural)")->capture_default_str();
  cmd->add_option("--patch-fraction", a->options.patch_fraction, "The fraction of images with an elliptic textured patch occluding the object (or the background image); the object keeps 60 % of its pixels")->capture_default_str();
  cmd->add_flag("--quiet", a->quiet, "No progress line on stderr");
  cmd->callback([a] { run_make_train_data(*a); });
}

}  // namespace sand::app
