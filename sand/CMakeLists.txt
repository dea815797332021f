add_library(sand_core STATIC
  src/bop.cpp
  src/filter_init.cpp
  src/particle_filter.cpp
  src/filter_search.cpp
  src/boxes.cpp
  src/results.cpp
  src/estimate_config.cpp
  src/estimator.cpp
  src/model_library.cpp
  src/frame_files.cpp
  src/eval.cpp
  src/eval_boxes.cpp
  src/observed_colour.cpp
  src/pose_scan.cpp
  src/near_symmetry.cpp
  src/filter_reference.cpp
  src/synth/object_set.cpp
  src/synth/rendered_symmetry.cpp
  src/synth/placement.cpp
  src/synth/sensor_model.cpp
  src/synth/tabletop.cpp
  src/synth/scene_writer.cpp)
add_library(sand::core ALIAS sand_core)
target_include_directories(sand_core PUBLIC include)
target_link_libraries(sand_core
  PUBLIC sand::engine opencv_core opencv_imgcodecs opencv_imgproc
  PRIVATE nlohmann_json::nlohmann_json sand::warnings)

# Both stages: stage 1 (sand::detector) in front of stage 2 (sand::core's Estimator).
add_library(sand_pipeline STATIC src/pipeline.cpp)
add_library(sand::pipeline ALIAS sand_pipeline)
target_include_directories(sand_pipeline PUBLIC include)
target_link_libraries(sand_pipeline PUBLIC sand::core sand::detector PRIVATE sand::warnings)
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
  app/eval_plot.cpp)
target_link_libraries(sand PRIVATE sand::pipeline sand::core sand::engine sand::detector CLI11::CLI11 nlohmann_json::nlohmann_json sand::warnings)
# The bundled real data the defaults of `sand bench` and the demo point at.
target_compile_definitions(sand PRIVATE SAND_ASSETS_DIR="${PROJECT_SOURCE_DIR}/assets")
