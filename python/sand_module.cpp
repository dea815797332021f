// The Python module `sand` (pybind11): frames from a BOP dataset or numpy arrays, the models of
// a run, stage 1 (Detector), stage 2 (Estimator) and both (Pipeline), evaluation. The library's
// sand::Error becomes sand.Error (a RuntimeError) with the same message. Units as in the C++
// headers: metres, pixels, poses as 4 x 4 camera-from-object matrices.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <opencv2/imgproc.hpp>

#include "sand/engine/context.hpp"
#include "sand/engine/error.hpp"
#include "sand/estimate_config.hpp"
#include "sand/estimator.hpp"
#include "sand/eval/eval.hpp"
#include "sand/io/bop.hpp"
#include "sand/io/boxes.hpp"
#include "sand/io/frame_files.hpp"
#include "sand/io/results.hpp"
#include "sand/pipeline.hpp"

namespace py = pybind11;
namespace fs = std::filesystem;

namespace {

using F32 = py::array_t<float, py::array::c_style | py::array::forcecast>;
using U8 = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>;

// glm is column-major: numpy [r, c] = T[c][r].
py::array_t<double> mat4_to_numpy(const glm::mat4& T) {
  py::array_t<double> a({4, 4});
  auto m = a.mutable_unchecked<2>();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = T[c][r];
  return a;
}

py::array_t<double> box_to_numpy(const sand::Box& b) {
  py::array_t<double> a(5);
  auto m = a.mutable_unchecked<1>();
  m(0) = b.xmin, m(1) = b.ymin, m(2) = b.xmax, m(3) = b.ymax, m(4) = b.c;
  return a;
}

// {obj_id: N x 5 array (xmin, ymin, xmax, ymax, c) or a list of such rows}, c optional (1).
sand::BoxMap boxes_from_python(const py::dict& d) {
  sand::BoxMap out;
  for (const auto& [key, value] : d) {
    const int id = py::cast<int>(key);
    auto a = py::cast<py::array_t<double, py::array::c_style | py::array::forcecast>>(value);
    if (a.ndim() == 1 && a.size() == 0) {
      out[id];
      continue;
    }
    if (a.ndim() != 2 || (a.shape(1) != 4 && a.shape(1) != 5))
      throw sand::Error("boxes of object " + std::to_string(id) + ": need an N x 4 or N x 5 array (xmin, ymin, xmax, ymax[, c])");
    auto m = a.unchecked<2>();
    auto& list = out[id];
    for (py::ssize_t i = 0; i < a.shape(0); ++i) {
      sand::Box b{m(i, 0), m(i, 1), m(i, 2), m(i, 3), a.shape(1) == 5 ? m(i, 4) : 1.0};
      if (!(b.xmin < b.xmax) || !(b.ymin < b.ymax))
        throw sand::Error("object " + std::to_string(id) + " box " + std::to_string(i) + " needs xmin < xmax and ymin < ymax");
      list.push_back(b);
    }
  }
  return out;
}

py::dict boxes_to_python(const sand::BoxMap& boxes) {
  py::dict d;
  for (const auto& [id, list] : boxes) {
    py::array_t<double> a({static_cast<py::ssize_t>(list.size()), py::ssize_t{5}});
    auto m = a.mutable_unchecked<2>();
    for (size_t i = 0; i < list.size(); ++i) {
      const sand::Box& b = list[i];
      const py::ssize_t r = static_cast<py::ssize_t>(i);
      m(r, 0) = b.xmin, m(r, 1) = b.ymin, m(r, 2) = b.xmax, m(r, 3) = b.ymax, m(r, 4) = b.c;
    }
    d[py::int_(id)] = a;
  }
  return d;
}

// A path argument: str, pathlib.Path (os.PathLike) or None; None and "" give an empty path.
fs::path path_arg(const py::object& o) {
  if (o.is_none()) return {};
  return fs::path(py::cast<std::string>(py::module_::import("os").attr("fspath")(o)));
}

sand::ContextOptions device_options(const std::string& device, bool validation) {
  sand::ContextOptions o;
  o.device = sand::resolve_device_request(device);
  o.validation = sand::resolve_validation_request(validation);
  return o;
}

sand::WeightKind weight_kind(const std::string& s) {
  if (s == "sand") return sand::WeightKind::sand;
  if (s == "paper") return sand::WeightKind::paper;
  throw sand::Error("weight must be \"sand\" or \"paper\", got \"" + s + "\"");
}

sand::SearchKind search_kind(const std::string& s) {
  if (s == "sand") return sand::SearchKind::sand;
  if (s == "paper") return sand::SearchKind::paper;
  throw sand::Error("search must be \"sand\" or \"paper\", got \"" + s + "\"");
}

// A configuration: the preset, then a dict of the JSON's keys (sand/estimate_config.hpp).
sand::EstimateConfig make_config(const std::string& weight, const std::string& search, bool detector_boxes,
                                 const py::object& overrides) {
  sand::EstimateConfig c = sand::preset_config(weight_kind(weight), search_kind(search), detector_boxes);
  if (!overrides.is_none()) {
    const std::string text = py::cast<std::string>(py::module_::import("json").attr("dumps")(overrides));
    sand::apply_config_json(text, "config", c);
  }
  sand::validate(c);
  return c;
}

py::object config_to_python(const sand::EstimateConfig& c) {
  return py::module_::import("json").attr("loads")(sand::config_json(c));
}

sand::ProgressFn progress_fn(const py::object& fn) {
  if (fn.is_none()) return {};
  return [fn](const sand::Progress& p) {
    py::gil_scoped_acquire gil;
    fn(p.iteration, p.max_iterations, p.active_objects, p.best_mean_weight);
  };
}

sand::EstimateOptions estimate_options(const std::vector<int>& objects, bool score_gt, const py::object& progress) {
  sand::EstimateOptions o;
  o.objects = objects;
  o.score_gt = score_gt;
  o.progress = progress_fn(progress);
  return o;
}

py::dict summary_to_python(const sand::Summary& s) {
  py::dict d;
  d["obj_id"] = s.obj_id, d["name"] = s.name, d["metric"] = s.metric, d["diameter_m"] = s.diameter_m;
  d["instances"] = s.instances, d["estimated"] = s.estimated, d["auc"] = s.auc;
  d["accuracy_at"] = s.accuracy_at, d["recall_diameter"] = s.recall_diameter;
  d["mean_error_m"] = s.mean_error_m, d["median_error_m"] = s.median_error_m;
  d["tp"] = s.tp, d["fp"] = s.fp, d["fn"] = s.fn, d["precision"] = s.precision, d["recall"] = s.recall;
  d["mean_iou"] = s.mean_iou;
  return d;
}

}  // namespace

PYBIND11_MODULE(sand, m) {
  m.doc() = "sand: two-stage object detection and 6-DoF pose estimation on RGB-D frames (Vulkan)";
  py::register_exception<sand::Error>(m, "Error", PyExc_RuntimeError);

  m.def(
      "devices",
      [](const std::string& device) {
        const sand::Context ctx(device_options(device, false));
        py::list out;
        for (const sand::DeviceReport& r : ctx.list_devices()) {
          py::dict d;
          d["index"] = r.index, d["name"] = r.name, d["type"] = r.type, d["driver"] = r.driver_name;
          d["api_version"] = r.api_version, d["suitable"] = r.suitable, d["reason"] = r.reason;
          d["chosen"] = r.index == ctx.chosen().index;
          out.append(d);
        }
        return out;
      },
      py::arg("device") = "",
      "The Vulkan devices the loader shows, each a dict (index, name, type, driver, api_version, suitable, "
      "reason, chosen). device: auto | cpu | gpu | N (default: $SAND_DEVICE, else auto)");

  py::class_<sand::Frame>(m, "Frame", "One RGB-D frame: depth in metres, colour, intrinsics, ground truth")
      .def(py::init([](F32 depth, py::array_t<double, py::array::c_style | py::array::forcecast> K, py::object rgb) {
             if (depth.ndim() != 2) throw sand::Error("depth: need an H x W array (metres)");
             if (K.size() != 9 && K.size() != 4) throw sand::Error("K: need a 3 x 3 matrix or (fx, fy, cx, cy)");
             const double* kp = K.data();
             sand::Intrinsics in;
             in.cam = K.size() == 9 ? sand::PinholeCamera{kp[0], kp[4], kp[2], kp[5]}
                                    : sand::PinholeCamera{kp[0], kp[1], kp[2], kp[3]};
             in.width = static_cast<int>(depth.shape(1));
             in.height = static_cast<int>(depth.shape(0));
             sand::DepthImage d{in.width, in.height, std::vector<float>(depth.data(), depth.data() + depth.size())};
             cv::Mat bgr;
             if (!rgb.is_none()) {
               const U8 c = py::cast<U8>(rgb);
               if (c.ndim() != 3 || c.shape(2) != 3) throw sand::Error("rgb: need an H x W x 3 uint8 array (RGB order)");
               const cv::Mat view(static_cast<int>(c.shape(0)), static_cast<int>(c.shape(1)), CV_8UC3,
                                  const_cast<uint8_t*>(c.data()));
               cv::cvtColor(view, bgr, cv::COLOR_RGB2BGR);
             }
             return sand::make_frame(std::move(d), in, bgr);
           }),
           py::arg("depth"), py::arg("K"), py::arg("rgb") = py::none(),
           "depth: H x W float (metres, 0 = no measurement); K: 3 x 3 intrinsics or (fx, fy, cx, cy) in pixels; "
           "rgb: H x W x 3 uint8 in RGB order, or None")
      .def_property_readonly("width", [](const sand::Frame& f) { return f.K.width; })
      .def_property_readonly("height", [](const sand::Frame& f) { return f.K.height; })
      .def_readonly("scene", &sand::Frame::scene)
      .def_readonly("im_id", &sand::Frame::im_id)
      .def_property_readonly("K",
                             [](const sand::Frame& f) {
                               py::array_t<double> a({3, 3});
                               auto k = a.mutable_unchecked<2>();
                               for (int r = 0; r < 3; ++r)
                                 for (int c = 0; c < 3; ++c) k(r, c) = 0;
                               k(0, 0) = f.K.cam.fx, k(1, 1) = f.K.cam.fy, k(0, 2) = f.K.cam.cx, k(1, 2) = f.K.cam.cy;
                               k(2, 2) = 1;
                               return a;
                             })
      .def_property_readonly("depth",
                             [](const sand::Frame& f) {
                               py::array_t<float> a({f.depth.height, f.depth.width});
                               std::copy(f.depth.depth.begin(), f.depth.depth.end(), a.mutable_data());
                               return a;
                             })
      .def_property_readonly("rgb",
                             [](const sand::Frame& f) -> py::object {
                               if (f.rgb.empty()) return py::none();
                               cv::Mat rgb;
                               cv::cvtColor(f.rgb, rgb, cv::COLOR_BGR2RGB);
                               py::array_t<uint8_t> a({rgb.rows, rgb.cols, 3});
                               std::copy(rgb.data, rgb.data + rgb.total() * 3, a.mutable_data());
                               return a;
                             })
      .def_property_readonly("gt", [](const sand::Frame& f) {
        py::list out;
        for (const sand::GtPose& g : f.gt) {
          py::dict d;
          d["obj_id"] = g.obj_id, d["T"] = mat4_to_numpy(g.T_cam_obj);
          out.append(d);
        }
        return out;
      });

  m.def(
      "load_frame",
      [](const fs::path& dataset, int scene, int im_id) { return sand::BopDataset(dataset).load_frame(scene, im_id); },
      py::arg("dataset"), py::arg("scene") = 0, py::arg("im_id") = 1, "A frame of a BOP dataset folder, with its ground truth");
  m.def(
      "load_frame_files",
      [](const fs::path& depth, const fs::path& camera, const py::object& rgb) {
        return sand::load_frame_files(depth, camera, path_arg(rgb));
      },
      py::arg("depth"), py::arg("camera"), py::arg("rgb") = py::none(),
      "A frame from files: depth (16-bit PNG in depth_scale mm, or 32-bit float metres), camera JSON "
      "{cam_K, depth_scale, width, height}, colour image (optional)");
  m.def(
      "gt_boxes",
      [](const fs::path& dataset, const sand::Frame& frame) {
        return boxes_to_python(sand::gt_boxes(sand::BopDataset(dataset), frame));
      },
      py::arg("dataset"), py::arg("frame"),
      "The ground-truth boxes of a frame (bbox_visib, or from mask_visib): {obj_id: N x 5 array}");
  m.def("read_boxes", [](const fs::path& file) { return boxes_to_python(sand::read_boxes_json(file)); }, py::arg("file"),
        "A boxes JSON {\"<obj_id>\": [{xmin, ymin, xmax, ymax, c}]} (sand detect writes one) as {obj_id: N x 5 array}");

  py::class_<sand::ModelLibrary>(m, "ModelLibrary", "The object models of a run; meshes are loaded once and kept")
      .def(py::init<const fs::path&>(), py::arg("folder"), "A folder of obj_XXXXXX.{glb,gltf,ply} (+ models_info.json)")
      .def_static(
          "from_dataset", [](const fs::path& dataset) { return sand::ModelLibrary(sand::BopDataset(dataset)); },
          py::arg("dataset"), "A BOP dataset's models/ (models_eval/ for ADD)")
      .def_property_readonly("ids", &sand::ModelLibrary::ids)
      .def("name", &sand::ModelLibrary::name, py::arg("obj_id"));

  m.def("preset_config", &make_config, py::arg("weight") = "sand", py::arg("search") = "sand",
        py::arg("detector_boxes") = false, py::arg("overrides") = py::none());
  m.def(
      "config",
      [](const std::string& weight, const std::string& search, bool detector_boxes, const py::object& overrides) {
        return config_to_python(make_config(weight, search, detector_boxes, overrides));
      },
      py::arg("weight") = "sand", py::arg("search") = "sand", py::arg("detector_boxes") = false,
      py::arg("overrides") = py::none(),
      "The configuration of a run as a dict (the keys of sand estimate --print-config): the preset of weight and "
      "search (and for detector boxes), with `overrides` (a dict of any subset of the keys) applied");

  py::class_<sand::GtScore>(m, "GtScore")
      .def_readonly("obj_id", &sand::GtScore::obj_id)
      .def_readonly("scored", &sand::GtScore::scored)
      .def_readonly("w_est", &sand::GtScore::w_est)
      .def_readonly("w_gt", &sand::GtScore::w_gt)
      .def_readonly("w_gt_best", &sand::GtScore::w_gt_best)
      .def_readonly("best_box", &sand::GtScore::best_box)
      .def_readonly("best_c", &sand::GtScore::best_c);

  py::class_<sand::ObjectResult>(m, "ObjectResult", "One looked-for object: its pose (metres), weights, presence")
      .def_property_readonly("obj_id", [](const sand::ObjectResult& r) { return r.estimate.obj_id; })
      .def_readonly("name", &sand::ObjectResult::name)
      .def_property_readonly("present", [](const sand::ObjectResult& r) { return r.estimate.present; })
      .def_property_readonly("T", [](const sand::ObjectResult& r) { return mat4_to_numpy(r.estimate.T_cam_obj); },
                             "4 x 4 camera-from-object pose, metres")
      .def_property_readonly("best_weight", [](const sand::ObjectResult& r) { return r.estimate.best_weight; })
      .def_property_readonly("mean_weight", [](const sand::ObjectResult& r) { return r.estimate.mean_weight; })
      .def_property_readonly("iterations", [](const sand::ObjectResult& r) { return r.estimate.iterations; })
      .def_property_readonly("converged", [](const sand::ObjectResult& r) { return r.estimate.converged; })
      .def_property_readonly("reason", [](const sand::ObjectResult& r) { return r.estimate.reason; })
      .def_property_readonly("refined_box", [](const sand::ObjectResult& r) { return box_to_numpy(r.estimate.refined_box); },
                             "the estimate's projected footprint (xmin, ymin, xmax, ymax, c = best weight), pixels")
      .def_property_readonly("box", [](const sand::ObjectResult& r) { return box_to_numpy(r.estimate.box); },
                             "the input box the estimate's particle carries")
      .def_property_readonly("box_index", [](const sand::ObjectResult& r) { return r.estimate.box_index; })
      .def_readonly("error_m", &sand::ObjectResult::error_m, "ADD or ADD-S against ground truth (metres), or None")
      .def_readonly("metric", &sand::ObjectResult::metric)
      .def_readonly("adds_m", &sand::ObjectResult::adds_m);

  py::class_<sand::FrameEstimate>(m, "FrameEstimate", "What stage 2 made of one frame")
      .def_property_readonly("objects", [](const sand::FrameEstimate& e) { return e.result.objects; })
      .def_property_readonly("time_s", [](const sand::FrameEstimate& e) { return e.result.time_s; })
      .def_readonly("setup_s", &sand::FrameEstimate::setup_s)
      .def_readonly("stage2_s", &sand::FrameEstimate::stage2_s)
      .def_readonly("device", &sand::FrameEstimate::device)
      .def_readonly("gt_scores", &sand::FrameEstimate::gt_scores)
      .def(
          "to_json",
          [](const sand::FrameEstimate& e, py::object config) {
            if (config.is_none()) return sand::results_json(std::span(&e.result, 1));
            const sand::EstimateConfig& c = py::cast<const sand::EstimateConfig&>(config);
            return sand::results_json(std::span(&e.result, 1), sand::filter_json(c.filter));
          },
          py::arg("config") = py::none(), "The JSON sand estimate --out-json writes for this frame")
      .def("to_csv", [](const sand::FrameEstimate& e) { return sand::bop_csv(std::span(&e.result, 1)); },
           "The BOP CSV sand estimate --out-csv writes for this frame");

  py::class_<sand::EstimateConfig>(m, "EstimateConfig", "A run's configuration (sand.config() gives it as a dict)")
      .def("to_dict", [](const sand::EstimateConfig& c) { return config_to_python(c); });

  py::class_<sand::Estimator>(m, "Estimator", "Stage 2: the particle filter on every looked-for object of a frame at once")
      .def(py::init([](py::object config, const std::string& device, bool validation) {
             sand::EstimateConfig c = config.is_none() ? make_config("sand", "sand", false, py::none())
                                      : py::isinstance<sand::EstimateConfig>(config)
                                          ? py::cast<sand::EstimateConfig>(config)
                                          : make_config("sand", "sand", false, config);
             return std::make_unique<sand::Estimator>(c, device_options(device, validation));
           }),
           py::arg("config") = py::none(), py::arg("device") = "", py::arg("validation") = false,
           "config: an EstimateConfig (sand.preset_config), a dict of keys over the sand preset, or None (the "
           "sand preset); device: auto | cpu | gpu | N (default $SAND_DEVICE, else auto); validation: the Vulkan "
           "validation layer on (an error then raises)")
      .def_property_readonly("config", [](const sand::Estimator& e) { return e.config(); })
      .def_property_readonly("device", [](const sand::Estimator& e) { return e.context().chosen().name; })
      .def(
          "estimate",
          [](sand::Estimator& e, const sand::Frame& frame, const py::dict& boxes, sand::ModelLibrary& models,
             const std::vector<int>& objects, bool score_gt, const py::object& progress) {
            const sand::BoxMap b = boxes_from_python(boxes);
            const sand::EstimateOptions o = estimate_options(objects, score_gt, progress);
            py::gil_scoped_release nogil;
            return e.estimate(frame, b, models, o);
          },
          py::arg("frame"), py::arg("boxes"), py::arg("models"), py::arg("objects") = std::vector<int>{},
          py::arg("score_gt") = false, py::arg("progress") = py::none(),
          "boxes: {obj_id: N x 5 array (xmin, ymin, xmax, ymax, c) in pixels}; objects: ids to look for (default: "
          "every id of boxes); progress: called as progress(iteration, max_iterations, active_objects, "
          "best_mean_weight)");


  py::class_<sand::detector::Detector>(m, "Detector", "Stage 1: the fully convolutional network over an image pyramid")
      .def(py::init([](const py::object& model) {
             const fs::path file = path_arg(model);
             return std::make_unique<sand::detector::Detector>(file.empty() ? sand::default_detector_model() : file);
           }),
           py::arg("model") = py::none(), "NAME.onnx with NAME.json beside it (default: the shipped model)")
      .def_property_readonly("classes",  // the configuration's obj_ids, in class order
                             [](const sand::detector::Detector& d) {
                               std::vector<int> ids;
                               for (const auto& c : d.config().classes) ids.push_back(c.obj_id);
                               return ids;
                             })
      .def(
          "detect",
          [](sand::detector::Detector& d, const sand::Frame& frame, const std::vector<int>& obj_ids, double min_box,
             size_t top_k, double min_peak) {
            if (frame.rgb.empty()) throw sand::Error("stage 1 needs the frame's colour image, and this frame has none");
            sand::detector::DetectOptions o;
            o.min_box = min_box;
            o.decode.top_k = top_k;
            o.decode.obj_ids = obj_ids;
            o.min_peak = min_peak;
            sand::detector::Detection r;
            {
              py::gil_scoped_release nogil;
              r = sand::detector::detect(d, frame.rgb, o);
            }
            return boxes_to_python(r.boxes);
          },
          py::arg("frame"), py::arg("obj_ids") = std::vector<int>{}, py::arg("min_box") = 40.0, py::arg("top_k") = 100,
          py::arg("min_peak") = 0.0,
          "Every heatmap cell's box per class, best first, cut to top_k (0 = all): {obj_id: N x 5 array}, keyed by "
          "the configuration's obj_ids (Detector.classes: the ids the model was trained under, not bound to a "
          "dataset; Pipeline.detect(frame, models) binds classes to a dataset's models by SHA-256 and keys by its "
          "ids). obj_ids: the classes (configuration ids; default all); min_box: the smallest box the pyramid "
          "covers (pixels); min_peak: leave out classes whose best confidence is under it");

  py::class_<sand::Pipeline>(m, "Pipeline", "Both stages: the detector's boxes, then the Estimator on them")
      .def(py::init([](py::object config, const py::object& detector, const std::string& device, bool validation) {
             sand::EstimateConfig c = config.is_none() ? make_config("sand", "sand", true, py::none())
                                      : py::isinstance<sand::EstimateConfig>(config)
                                          ? py::cast<sand::EstimateConfig>(config)
                                          : make_config("sand", "sand", true, config);
             return std::make_unique<sand::Pipeline>(c, path_arg(detector).empty() ? sand::default_detector_model() : path_arg(detector),
                                                     device_options(device, validation));
           }),
           py::arg("config") = py::none(), py::arg("detector") = py::none(), py::arg("device") = "",
           py::arg("validation") = false,
           "config as for Estimator (default: the sand preset for detector boxes); detector: NAME.onnx with NAME.json "
           "beside it (default: the shipped model)")
      .def_property_readonly("config", [](sand::Pipeline& p) { return p.estimator().config(); })
      .def(
          "detect",
          [](sand::Pipeline& p, const sand::Frame& frame, const sand::ModelLibrary& models, const std::vector<int>& objects) {
            sand::Stage1 s;
            {
              py::gil_scoped_release nogil;
              s = p.detect(frame, models, objects);
            }
            py::dict d;
            d["boxes"] = boxes_to_python(s.boxes), d["classes"] = s.classes, d["levels"] = s.levels, d["seconds"] = s.seconds;
            return d;
          },
          py::arg("frame"), py::arg("models"), py::arg("objects") = std::vector<int>{},
          "Stage 1: {boxes: {obj_id: N x 5}, classes, levels, seconds}, keyed by the ids of `models`: each detector "
          "class is bound to the model file with the SHA-256 its configuration records (sand/detector/class_binding.hpp). "
          "objects empty: the classes bound to a model whose best confidence reaches detector.min_peak")
      .def(
          "estimate",
          [](sand::Pipeline& p, const sand::Frame& frame, sand::ModelLibrary& models, const std::vector<int>& objects,
             bool score_gt, const py::object& progress) {
            const sand::EstimateOptions o = estimate_options(objects, score_gt, progress);
            py::gil_scoped_release nogil;
            return p.estimate(frame, models, o);
          },
          py::arg("frame"), py::arg("models"), py::arg("objects") = std::vector<int>{}, py::arg("score_gt") = false,
          py::arg("progress") = py::none(), "Stage 1 then stage 2 on its boxes (time_s counts both)");

  m.def(
      "evaluate",
      [](const fs::path& dataset, const std::vector<fs::path>& results, bool all_frames, double min_visib_fract) {
        sand::EvalOptions o;
        o.frames = all_frames ? sand::EvalOptions::Frames::all : sand::EvalOptions::Frames::results;
        o.min_visib_fract = min_visib_fract;
        const sand::EvalResult r = sand::evaluate(sand::BopDataset(dataset), sand::read_results_files(results), o);
        py::dict d;
        d["overall"] = summary_to_python(r.overall);
        py::list objects;
        for (const sand::Summary& s : r.objects) objects.append(summary_to_python(s));
        d["objects"] = objects;
        py::list inst;
        for (const sand::InstanceEval& i : r.instances) {
          py::dict x;
          x["scene_id"] = i.scene_id, x["im_id"] = i.im_id, x["obj_id"] = i.obj_id, x["gt_index"] = i.gt_index;
          x["error_m"] = i.error_m, x["score"] = i.score, x["iou"] = i.iou;
          inst.append(x);
        }
        d["instances"] = inst;
        d["thresholds_m"] = r.thresholds_m;
        return d;
      },
      py::arg("dataset"), py::arg("results"), py::arg("all_frames") = true, py::arg("min_visib_fract") = 0.0,
      "sand eval: ADD(-S) of results files (BOP CSV or sand JSON) against a BOP dataset's ground truth: {overall, "
      "objects (per obj_id: auc, accuracy_at (2 cm), recall_diameter (0.1 d), precision, recall, ...), instances}. "
      "all_frames: every frame of the dataset counts (False: only the frames the results cover)");
}
