#pragma once
// Both stages on one RGB-D frame: stage 1 (the detector over the colour image's pyramid) gives
// boxes of graded confidence, stage 2 (sand/estimator.hpp) turns them into poses and decides
// presence. Use the configuration preset for detector boxes:
//   sand::Pipeline p(sand::preset_config(WeightKind::sand, SearchKind::sand, true));
#include <filesystem>
#include <memory>
#include <optional>
#include <set>
#include <vector>

#include "sand/detector/class_binding.hpp"
#include "sand/detector/detector.hpp"
#include "sand/estimator.hpp"

namespace sand {

// The detector the project trains and ships (assets/detector/sand_fcn.onnx of the source tree).
std::filesystem::path default_detector_model();

struct Stage1 {
  BoxMap boxes;                 // per looked-for class, best first (top_k of config.detector), keyed by the models' ids
  std::vector<int> classes;     // the classes stage 1 was asked for (the models' ids they are bound to)
  bool thresholded = false;     // classes left out under config.detector.min_peak
  size_t levels = 0;            // pyramid levels run
  double seconds = 0;           // network and decoding
};

class Pipeline {
 public:
  // Loads the detector (NAME.onnx with NAME.json beside it) and opens the device; throws
  // sand::Error as Estimator and detector::Detector do.
  explicit Pipeline(EstimateConfig config, const std::filesystem::path& detector_model = default_detector_model(),
                    const ContextOptions& device = {});

  Estimator& estimator() { return estimator_; }
  const detector::Detector& detector() const { return *detector_; }

  // The detector's classes bound to the models of `models` (sand/detector/class_binding.hpp: by
  // each model file's SHA-256, the class map first, a configuration without hashes by obj_id).
  // Computed on first use per models folder and kept; detect() and estimate() use it. Throws
  // sand::Error as bind_classes() does.
  const detector::ClassBinding& bind(const ModelLibrary& models);
  // Explicit bindings applied over the hashes from then on, in place of config.detector.class_map
  // (which the constructor parses; a malformed map throws sand::Error there).
  void set_class_map(std::vector<detector::ClassMapEntry> class_map);

  // Stage 1. `objects` empty: every detector class bound to a model of `models` whose best box
  // confidence reaches config.detector.min_peak (none reaching it is a result, not an error);
  // else exactly those objects (ids of `models`), whatever their confidence. Boxes are keyed by
  // the ids of `models`. Throws sand::Error when the frame has no colour image, when an object
  // has no model or no class is bound to it, and as bind() does.
  Stage1 detect(const Frame& frame, const ModelLibrary& models, const std::vector<int>& objects = {});

  // Stage 1 then stage 2 on its boxes; result.time_s is the time of both.
  FrameEstimate estimate(const Frame& frame, ModelLibrary& models, const EstimateOptions& options = {});

 private:
  Estimator estimator_;
  std::unique_ptr<detector::Detector> detector_;
  std::vector<detector::ClassMapEntry> class_map_;
  std::optional<detector::ClassBinding> binding_;  // of bound_folder_ with bound_ids_
  std::filesystem::path bound_folder_;
  std::set<int> bound_ids_;
};

}  // namespace sand
