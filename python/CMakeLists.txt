# The Python module (import kerb): pybind11 and numpy from Debian. The package is assembled in
# <build>/python/kerb (the compiled _kerb beside __init__.py); PYTHONPATH=<build>/python imports it.
# Debian's packages belong to /usr/bin/python3 (a python3 earlier on PATH, e.g. pyenv's, lacks them).
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG REQUIRED)
pybind11_add_module(kerb_python MODULE src/module.cpp)
# env.render() draws with kerb_render (OSMesa), the renderer of kerb render's videos.
target_link_libraries(kerb_python PRIVATE kerb_training kerb_tasks kerb_algorithms kerb_render kerb_warnings)
set_target_properties(kerb_python PROPERTIES OUTPUT_NAME _kerb LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python/kerb)
add_custom_command(TARGET kerb_python POST_BUILD
  COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/kerb/__init__.py
          ${CMAKE_BINARY_DIR}/python/kerb/__init__.py)
