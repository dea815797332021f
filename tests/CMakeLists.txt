find_package(doctest REQUIRED)
include(doctest)

add_executable(sand_tests
  main.cpp
  test_support.cpp
  test_camera.cpp
  test_models.cpp
  test_cpu_raster.cpp
  test_bop.cpp
  test_context.cpp
  test_tile_renderer.cpp
  test_real_depth.cpp
  test_cli.cpp
  test_detector.cpp
  test_sha256.cpp
  test_class_binding.cpp
  test_estimate.cpp
  test_estimate_config.cpp
  test_estimator.cpp
  test_eval.cpp
  test_fuzz_regressions.cpp
  test_image.cpp
  test_filter_reference.cpp
  test_sand_weight.cpp
  test_support_plane.cpp
  test_filter_gpu.cpp
  test_filter_e2e.cpp
  test_synth.cpp
  test_hard_preset.cpp
  test_color_render.cpp
  test_near_symmetry.cpp
  test_rendered_symmetry.cpp
  test_baseline.cpp
  ${PROJECT_SOURCE_DIR}/sand/app/eval_plot.cpp)
target_link_libraries(sand_tests PRIVATE
  sand::pipeline sand::baseline sand::eval sand::synth doctest::doctest nlohmann_json::nlohmann_json
  OpenMP::OpenMP_CXX sand::warnings)  # OpenMP: test_baseline sets the thread count
target_include_directories(sand_tests PRIVATE ${PROJECT_SOURCE_DIR}/sand/app)
target_compile_definitions(sand_tests PRIVATE
  SAND_ASSETS_DIR="${PROJECT_SOURCE_DIR}/assets"
  SAND_BINARY="$<TARGET_FILE:sand>")
add_dependencies(sand_tests sand)

# Every test runs on lavapipe with the validation layer on (tests/main.cpp fails a test process
# that saw any validation error; SAND_VALIDATION=1 turns it on in every `sand` the tests start,
# and run_sand fails the test on a validation error in their output). The loader is pointed at
# the lavapipe ICD alone.
set(SAND_TEST_ENV
  "SAND_DEVICE=cpu"
  "SAND_VALIDATION=1"
  "VK_ICD_FILENAMES=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"
  "GLIBC_TUNABLES=glibc.malloc.trim_threshold=2147483647:glibc.malloc.mmap_threshold=33554432")
doctest_discover_tests(sand_tests
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
  PROPERTIES ENVIRONMENT "${SAND_TEST_ENV}" TIMEOUT 600)

# The Python module (python/): pytest against the command line, on lavapipe with validation on.
if(SAND_BUILD_PYTHON)
  add_test(NAME "python: the module's configuration, frames, estimates and evaluation equal the command line's"
    COMMAND ${SAND_PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/python
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties("python: the module's configuration, frames, estimates and evaluation equal the command line's"
    PROPERTIES TIMEOUT 600 ENVIRONMENT
    "${SAND_TEST_ENV};PYTHONPATH=${CMAKE_BINARY_DIR}/python;SAND_BINARY=$<TARGET_FILE:sand>;PYTHONDONTWRITEBYTECODE=1")
endif()
