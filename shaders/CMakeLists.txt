sand_add_shaders(TARGET sand_shaders SOURCES
  render_depth.vert
  render_ids.vert
  render_color.vert
  render_color.frag
  render_ids.frag
  linearize_depth.comp
  make_instances.comp
  score_tiles.comp
  reduce_weights.comp
  resample_perturb.comp)
add_library(sand::shaders ALIAS sand_shaders)
target_link_libraries(sand_shaders PUBLIC glm::glm)
