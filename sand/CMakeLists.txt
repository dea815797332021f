# The library, one target per folder; each depends only on those above it:
#   sand::engine (engine/: device, meshes, cameras, errors)
#   sand::core      include/sand/core/      Box, Frame, ObjectEstimate, JSON files (headers only)
#   sand::io        include/sand/io/        BOP datasets, box lists, results files, camera files, models
#   sand::symmetry  include/sand/symmetry/  a mesh's near-symmetries
#   sand::stage2    include/sand/stage2/    the particle filter, its CPU reference, observed colour, the support plane
#   sand::eval      include/sand/eval/      ADD / ADD-S, BOP-style evaluation, box recall
#   sand::synth     include/sand/synth/     the synthetic scene generator
#   sand::detector  (detector/: stage 1; uses core, and io to read training scenes)
#   sand::estimator include/sand/estimator.hpp, estimate_config.hpp: stage 2 as one call
#   sand::pipeline  include/sand/pipeline.hpp: stage 1 in front of the estimator
#   sand::baseline  include/sand/baseline/  the paper's baselines (Open3D ICP, FPFH) in place of stage 2
add_library(sand_core INTERFACE)
add_library(sand::core ALIAS sand_core)
target_include_directories(sand_core INTERFACE include)
target_link_libraries(sand_core INTERFACE sand::engine opencv_core nlohmann_json::nlohmann_json)

add_library(sand_io STATIC
  src/io/bop.cpp
  src/io/boxes.cpp
  src/io/results.cpp
  src/io/frame_files.cpp
  src/io/image.cpp
  src/io/model_library.cpp
  src/io/model_points.cpp
  src/io/sha256.cpp)
add_library(sand::io ALIAS sand_io)
target_link_libraries(sand_io PUBLIC sand::core PRIVATE opencv_imgcodecs opencv_imgproc sand::warnings)

add_library(sand_symmetry STATIC src/symmetry/near_symmetry.cpp)
add_library(sand::symmetry ALIAS sand_symmetry)
target_link_libraries(sand_symmetry PUBLIC sand::core PRIVATE sand::warnings)

add_library(sand_stage2 STATIC
  src/stage2/filter_init.cpp
  src/stage2/particle_filter.cpp
  src/stage2/filter_search.cpp
  src/stage2/filter_reference.cpp
  src/stage2/observed_colour.cpp
  src/stage2/pose_scan.cpp
  src/stage2/support.cpp)
add_library(sand::stage2 ALIAS sand_stage2)
target_link_libraries(sand_stage2 PUBLIC sand::core PRIVATE sand::symmetry opencv_imgproc sand::warnings)

add_library(sand_eval STATIC
  src/eval/eval.cpp
  src/eval/eval_boxes.cpp
  src/eval/pose_error.cpp)
add_library(sand::eval ALIAS sand_eval)
target_link_libraries(sand_eval PUBLIC sand::io PRIVATE sand::warnings)

add_library(sand_synth STATIC
  src/synth/object_set.cpp
  src/synth/rendered_symmetry.cpp
  src/synth/placement.cpp
  src/synth/distractors.cpp
  src/synth/hard_layout.cpp
  src/synth/sensor_model.cpp
  src/synth/tabletop.cpp
  src/synth/scene_writer.cpp)
add_library(sand::synth ALIAS sand_synth)
target_link_libraries(sand_synth PUBLIC sand::io sand::symmetry PRIVATE opencv_imgcodecs opencv_imgproc sand::warnings)

# The paper's baselines: Open3D registration in place of the particle filter (so3_grid from stage 2).
add_library(sand_baseline STATIC src/baseline/baseline.cpp)
add_library(sand::baseline ALIAS sand_baseline)
target_link_libraries(sand_baseline PUBLIC sand::io PRIVATE sand::eval sand::stage2 Open3D::Open3D OpenMP::OpenMP_CXX sand::warnings)

add_library(sand_estimator STATIC
  src/estimate_config.cpp
  src/estimator.cpp)
add_library(sand::estimator ALIAS sand_estimator)
target_link_libraries(sand_estimator PUBLIC sand::stage2 sand::io PRIVATE sand::eval sand::baseline sand::warnings)

# Both stages: stage 1 (sand::detector) in front of stage 2 (sand::estimator).
add_library(sand_pipeline STATIC src/pipeline.cpp)
add_library(sand::pipeline ALIAS sand_pipeline)
target_link_libraries(sand_pipeline PUBLIC sand::estimator sand::detector PRIVATE sand::warnings)
target_compile_definitions(sand_pipeline PRIVATE SAND_ASSETS_DIR="${PROJECT_SOURCE_DIR}/assets")

add_executable(sand
  app/main.cpp
  app/cmd_info.cpp
  app/cmd_render.cpp
  app/cmd_bench.cpp
  app/bench_filter.cpp
  app/cmd_estimate.cpp
  app/estimate_report.cpp
  app/cmd_scan_turns.cpp
  app/overlay.cpp
  app/cmd_make_train_data.cpp
  app/cmd_detect.cpp
  app/cmd_make_scenes.cpp
  app/cmd_eval.cpp
  app/cmd_baseline.cpp
  app/eval_plot.cpp)
target_link_libraries(sand PRIVATE sand::pipeline sand::baseline sand::eval sand::synth CLI11::CLI11 nlohmann_json::nlohmann_json sand::warnings)
# The bundled real data the defaults of `sand bench` and the demo point at.
target_compile_definitions(sand PRIVATE SAND_ASSETS_DIR="${PROJECT_SOURCE_DIR}/assets")
