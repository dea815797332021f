# Run by sand_add_shaders for one file: glslangValidator with a depfile; any warning fails.
execute_process(
  COMMAND ${GLSLANG} -V --target-env vulkan1.2 -I${INC} --depfile ${DEP} -o ${OUT} ${SRC}
  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
string(STRIP "${out}${err}" log)
# glslangValidator echoes the file name on success; anything else is a diagnostic.
string(REPLACE "${SRC}" "" rest "${log}")
string(STRIP "${rest}" rest)
if(NOT rc EQUAL 0 OR log MATCHES "WARNING|ERROR|warning|error")
  file(REMOVE ${OUT})
  message(FATAL_ERROR "shader ${SRC} failed (warnings count as errors):\n${log}")
endif()
