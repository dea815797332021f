# The Python module `sand` (pybind11): build/python/sand*.so, importable with
# PYTHONPATH=build/python. Built against Debian's python3 (/usr/bin/python3) when it exists, so
# that a Python of another installation on PATH does not pick the ABI.
if(NOT DEFINED PYTHON_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(PYTHON_EXECUTABLE /usr/bin/python3)
endif()
find_package(pybind11 CONFIG REQUIRED)  # Debian: pybind11-dev (tools/deps.sh)
pybind11_add_module(sand_python sand_module.cpp)
set_target_properties(sand_python PROPERTIES OUTPUT_NAME sand LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_link_libraries(sand_python PRIVATE sand::pipeline sand::eval sand::warnings)
set(SAND_PYTHON_EXECUTABLE ${PYTHON_EXECUTABLE} PARENT_SCOPE)
