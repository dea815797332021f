#include "sand/pipeline.hpp"

#include <set>

#include "sand/engine/error.hpp"

namespace sand {

std::filesystem::path default_detector_model() { return std::filesystem::path(SAND_ASSETS_DIR) / "detector/sand_fcn.onnx"; }

Pipeline::Pipeline(EstimateConfig config, const std::filesystem::path& detector_model, const ContextOptions& device)
    : estimator_(std::move(config), device),
      detector_(std::make_unique<detector::Detector>(detector_model)),
      model_(detector_model) {}

Stage1 Pipeline::detect(const Frame& frame, const ModelLibrary& models, const std::vector<int>& objects) {
  if (frame.rgb.empty()) throw Error("stage 1 needs the frame's colour image, and this frame has none");
  const DetectorBoxOptions& cfg = estimator_.config().detector;
  detector::DetectOptions opt;
  opt.min_box = cfg.min_box;
  opt.decode.top_k = cfg.top_k;
  std::set<int> classes;
  for (const auto& c : detector_->config().classes) classes.insert(c.obj_id);
  Stage1 s;
  if (objects.empty()) {
    opt.decode.obj_ids = detector::classes_with_models(detector_->config(), models.ids());
    if (opt.decode.obj_ids.empty())
      throw Error(model_.string() + ": none of the detector's classes has a model in " + models.folder().string());
    opt.min_peak = cfg.min_peak;
    s.thresholded = true;
  } else {
    for (int id : objects) {
      if (!models.has(id)) throw Error("object " + std::to_string(id) + " has no model in " + models.folder().string());
      if (!classes.count(id))
        throw Error("object " + std::to_string(id) + " is not a class of the detector " + model_.string());
    }
    opt.decode.obj_ids = objects;
  }
  const detector::Detection d = detector::detect(*detector_, frame.rgb, opt);
  s.boxes = d.boxes;
  s.classes = opt.decode.obj_ids;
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
