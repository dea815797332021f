sand_add_shaders(TARGET sand_shaders SOURCES
  render_depth.vert
  linearize_depth.comp)
add_library(sand::shaders ALIAS sand_shaders)
target_link_libraries(sand_shaders PUBLIC glm::glm)
