add_library(sand_engine STATIC
  src/camera.cpp
  src/mesh_io.cpp
  src/mesh_lod.cpp
  src/albedo.cpp
  src/cpu_raster.cpp
  src/cpu_color_raster.cpp
  src/color_renderer.cpp
  src/context.cpp
  src/gpu_resources.cpp
  src/footprint.cpp
  src/tile_renderer.cpp)
add_library(sand::engine ALIAS sand_engine)
target_include_directories(sand_engine PUBLIC include)
target_compile_definitions(sand_engine PUBLIC GLM_FORCE_DEPTH_ZERO_TO_ONE)
target_link_libraries(sand_engine
  PUBLIC Vulkan::Vulkan glm::glm
  PUBLIC sand::shaders
  PRIVATE TinyGLTF::TinyGLTF meshoptimizer::meshoptimizer sand::warnings)
