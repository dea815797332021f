cmake_minimum_required(VERSION 3.25)
project(sand VERSION 0.1.0 LANGUAGES CXX)

# Everything comes from Debian 12 packages (see tools/deps.sh); nothing is fetched.
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(SAND_BUILD_TESTS "Build the test suite" ON)
option(SAND_WERROR "Treat compiler warnings as errors" ON)
option(SAND_BUILD_PYTHON "Build the Python module (pybind11) into build/python" ON)
# The libraries are static and also linked into the Python module, a shared object.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

find_package(Vulkan REQUIRED)
find_package(glm REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(meshoptimizer REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs dnn)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Open3D REQUIRED)
find_package(OpenMP REQUIRED)  # Open3D's runtime (libgomp): sand::baseline sets its thread count
find_program(GLSLANG_VALIDATOR glslangValidator REQUIRED)

# Warnings as an INTERFACE target, linked by every target of ours.
add_library(sand_warnings INTERFACE)
target_compile_options(sand_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
  -Wno-sign-conversion $<$<BOOL:${SAND_WERROR}>:-Werror>)
add_library(sand::warnings ALIAS sand_warnings)

include(cmake/shaders.cmake)

add_subdirectory(shaders)
add_subdirectory(engine)
add_subdirectory(sand)
add_subdirectory(detector)
if(SAND_BUILD_PYTHON)
  add_subdirectory(python)
endif()

if(SAND_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
