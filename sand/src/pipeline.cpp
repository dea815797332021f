#include "sand/pipeline.hpp"

#include <set>

#include "sand/engine/error.hpp"

namespace sand {

std::filesystem::path default_detector_model() { return std::filesystem::path(SAND_ASSETS_DIR) / "detector/sand_fcn.onnx"; }

Pipeline::Pipeline(EstimateConfig config, const std::filesystem::path& detector_model, const ContextOptions& device)
    : estimator_(std::move(config), device),
      detector_(std::make_unique<detector::Detector>(detector_model)),
      class_map_(detector::parse_class_map(estimator_.config().detector.class_map)) {}

void Pipeline::set_class_map(std::vector<detector::ClassMapEntry> class_map) {
  class_map_ = std::move(class_map);
  binding_.reset();
}

const detector::ClassBinding& Pipeline::bind(const ModelLibrary& models) {
  if (!binding_ || bound_folder_ != models.folder() || bound_ids_ != models.ids()) {
    binding_.reset();
    binding_ = detector::bind_classes(detector_->config(), models.folder(), detector::model_files(models.folder(), models.ids()),
                                      class_map_);
    bound_folder_ = models.folder();
    bound_ids_ = models.ids();
  }
  return *binding_;
}

Stage1 Pipeline::detect(const Frame& frame, const ModelLibrary& models, const std::vector<int>& objects) {
  if (frame.rgb.empty()) throw Error("stage 1 needs the frame's colour image, and this frame has none");
  const DetectorBoxOptions& cfg = estimator_.config().detector;
  const detector::ClassBinding& binding = bind(models);
  detector::DetectOptions opt;
  opt.min_box = cfg.min_box;
  opt.decode.top_k = cfg.top_k;
  Stage1 s;
  for (int id : objects)
    if (!models.has(id)) throw Error("object " + std::to_string(id) + " has no model in " + models.folder().string());
  opt.decode.obj_ids = binding.classes_to_decode(objects);
  s.classes = objects.empty() ? binding.obj_ids() : objects;
  if (objects.empty()) {
    opt.min_peak = cfg.min_peak;
    s.thresholded = true;
  }
  const detector::Detection d = detector::detect(*detector_, frame.rgb, opt);
  s.boxes = binding.to_dataset_ids(d.boxes);
  s.levels = d.pyramid.levels.size();
  s.seconds = (d.network_ms + d.decode_ms) / 1000.0;
  return s;
}

FrameEstimate Pipeline::estimate(const Frame& frame, ModelLibrary& models, const EstimateOptions& options) {
  const Stage1 s = detect(frame, models, options.objects);
  FrameEstimate e = estimator_.estimate(frame, s.boxes, models, options);
  e.result.time_s += s.seconds;
  return e;
}

}  // namespace sand
