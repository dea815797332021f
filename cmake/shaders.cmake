# sand_add_shaders(TARGET name SOURCES a.comp b.vert ...)
# Compiles each GLSL file to SPIR-V at build time with glslangValidator (depfiles track the
# #includes under shaders/include), fails the build on any warning, and embeds the words in a
# generated C++ file. The result is a static library exposing sand::shader_spirv(name).
set(SAND_SHADER_SCRIPT ${CMAKE_CURRENT_LIST_DIR}/compile_shader.cmake)
set(SAND_EMBED_SCRIPT ${CMAKE_CURRENT_LIST_DIR}/embed_shaders.cmake)

function(sand_add_shaders)
  cmake_parse_arguments(ARG "" "TARGET" "SOURCES" ${ARGN})
  set(outdir ${CMAKE_CURRENT_BINARY_DIR}/spirv)
  file(MAKE_DIRECTORY ${outdir})
  set(spv_files)
  set(names)
  foreach(src ${ARG_SOURCES})
    get_filename_component(abs ${src} ABSOLUTE)
    get_filename_component(fname ${src} NAME)
    set(spv ${outdir}/${fname}.spv)
    add_custom_command(
      OUTPUT ${spv}
      COMMAND ${CMAKE_COMMAND} -DGLSLANG=${GLSLANG_VALIDATOR} -DSRC=${abs} -DOUT=${spv}
              -DDEP=${spv}.d -DINC=${CMAKE_CURRENT_SOURCE_DIR}/include -P ${SAND_SHADER_SCRIPT}
      DEPENDS ${abs} ${SAND_SHADER_SCRIPT}
      DEPFILE ${spv}.d
      COMMENT "GLSL -> SPIR-V ${fname}"
      VERBATIM)
    list(APPEND spv_files ${spv})
    list(APPEND names ${fname})
  endforeach()
  set(gen ${CMAKE_CURRENT_BINARY_DIR}/shader_registry.cpp)
  add_custom_command(
    OUTPUT ${gen}
    COMMAND ${CMAKE_COMMAND} "-DFILES=${spv_files}" -DOUT=${gen} -P ${SAND_EMBED_SCRIPT}
    DEPENDS ${spv_files} ${SAND_EMBED_SCRIPT}
    COMMENT "Embedding SPIR-V"
    VERBATIM)
  add_library(${ARG_TARGET} STATIC ${gen})
  target_include_directories(${ARG_TARGET} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
endfunction()
