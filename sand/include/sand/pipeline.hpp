#pragma once
// Both stages on one RGB-D frame: stage 1 (the detector over the colour image's pyramid) gives
// boxes of graded confidence, stage 2 (sand/estimator.hpp) turns them into poses and decides
// presence. Use the configuration preset for detector boxes:
//   sand::Pipeline p(sand::preset_config(WeightKind::sand, SearchKind::sand, true));
#include <filesystem>
#include <memory>
#include <vector>

#include "sand/detector/detector.hpp"
#include "sand/estimator.hpp"

namespace sand {

// The detector the project trains and ships (assets/detector/sand_fcn.onnx of the source tree).
std::filesystem::path default_detector_model();

struct Stage1 {
  BoxMap boxes;                 // per looked-for class, best first (top_k of config.detector)
  std::vector<int> classes;     // the classes stage 1 was asked for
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

  // Stage 1. `objects` empty: every detector class with a model in `models` whose best box
  // confidence reaches config.detector.min_peak (none reaching it is a result, not an error);
  // else exactly those objects, whatever their confidence. Throws sand::Error when the frame
  // has no colour image, when an object has no model or is not a class of the detector.
  Stage1 detect(const Frame& frame, const ModelLibrary& models, const std::vector<int>& objects = {});

  // Stage 1 then stage 2 on its boxes; result.time_s is the time of both.
  FrameEstimate estimate(const Frame& frame, ModelLibrary& models, const EstimateOptions& options = {});

 private:
  Estimator estimator_;
  std::unique_ptr<detector::Detector> detector_;
  std::filesystem::path model_;
};

}  // namespace sand
