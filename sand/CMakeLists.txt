add_library(sand_core STATIC
  src/bop.cpp)
add_library(sand::core ALIAS sand_core)
target_include_directories(sand_core PUBLIC include)
target_link_libraries(sand_core
  PUBLIC sand::engine opencv_core opencv_imgcodecs opencv_imgproc
  PRIVATE nlohmann_json::nlohmann_json sand::warnings)

add_executable(sand
  app/main.cpp)
target_link_libraries(sand PRIVATE sand::core sand::engine CLI11::CLI11 nlohmann_json::nlohmann_json sand::warnings)
