# Stage 1: the FCN pyramid detector (inference with cv::dnn, box geometry) and its training-data
# generator. The network and its training live in train/ (python, PyTorch).
add_library(sand_detector STATIC
  src/geometry.cpp
  src/detector.cpp
  src/class_binding.cpp
  src/train_data.cpp)
add_library(sand::detector ALIAS sand_detector)
target_include_directories(sand_detector PUBLIC include)
target_link_libraries(sand_detector
  PUBLIC sand::core opencv_core opencv_imgproc opencv_dnn
  PRIVATE sand::io opencv_imgcodecs nlohmann_json::nlohmann_json sand::warnings)
