# libFuzzer harnesses for the readers of untrusted files (tools/fuzz.sh builds and runs them).
# Its own project, built with clang (-fsanitize=fuzzer,address,undefined) in its own folder; it
# compiles only the reader sources (no Vulkan, no shaders), with tinygltf and stb_image from
# source so they are instrumented too.
cmake_minimum_required(VERSION 3.25)
project(sand_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "the fuzz harnesses need clang (libFuzzer); tools/fuzz.sh sets CXX=clang++-14")
endif()

find_package(glm REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(nlohmann_json REQUIRED)

set(root ${CMAKE_CURRENT_SOURCE_DIR}/..)
# UBSan aborts (no recovery) so that libFuzzer sees every report as a crash.
set(sanitizers -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)

add_library(fuzz_readers STATIC
  tinygltf_impl.cpp
  ${root}/engine/src/mesh_io.cpp
  ${root}/sand/src/io/bop.cpp
  ${root}/sand/src/io/boxes.cpp
  ${root}/sand/src/io/results.cpp
  ${root}/sand/src/io/frame_files.cpp
  ${root}/sand/src/io/image.cpp
  ${root}/sand/src/io/model_points.cpp
  ${root}/sand/src/eval/eval.cpp
  ${root}/sand/src/eval/pose_error.cpp)
target_include_directories(fuzz_readers PUBLIC ${root}/engine/include ${root}/sand/include /usr/include/stb)
target_compile_definitions(fuzz_readers PUBLIC GLM_FORCE_DEPTH_ZERO_TO_ONE)
target_compile_options(fuzz_readers PUBLIC ${sanitizers} PRIVATE -fsanitize=fuzzer-no-link)
target_link_options(fuzz_readers PUBLIC ${sanitizers})
target_link_libraries(fuzz_readers PUBLIC glm::glm opencv_core opencv_imgproc opencv_imgcodecs
  nlohmann_json::nlohmann_json)

foreach(harness mesh_ply mesh_gltf bop_json io_json results_csv image)
  add_executable(fuzz_${harness} ${harness}.cpp)
  target_compile_options(fuzz_${harness} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${harness} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${harness} PRIVATE fuzz_readers)
endforeach()
