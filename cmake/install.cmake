# What `cmake --install <build> --prefix <prefix>` installs: the libraries (static) with their headers
# and an exported package, so that an outside project's find_package(kerb) gives kerb::sim,
# kerb::agents, kerb::algorithms, kerb::studies, kerb::tasks, kerb::training and kerb::render; the kerb
# CLI with its render module (<prefix>/lib/kerb); the shipped assets (<prefix>/share/kerb/assets, where
# an installed kerb finds them once the source tree is gone); and, when built, the Python package
# (<prefix>/lib/python3/dist-packages/kerb).
include(CMakePackageConfigHelpers)

set(KERB_LIBRARIES kerb_sim kerb_agents kerb_algorithms kerb_studies kerb_tasks kerb_training kerb_render)
foreach(lib IN LISTS KERB_LIBRARIES)
  string(REPLACE "kerb_" "" short ${lib})
  set_target_properties(${lib} PROPERTIES EXPORT_NAME ${short})
endforeach()
install(TARGETS ${KERB_LIBRARIES} EXPORT kerbTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
foreach(folder sim agents algorithms studies tasks training render)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${folder}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endforeach()
install(TARGETS kerb RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS kerb_render_module LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/kerb)  # cli/render_module.hpp
install(DIRECTORY ${PROJECT_SOURCE_DIR}/assets/ DESTINATION ${CMAKE_INSTALL_DATADIR}/kerb/assets)

set(KERB_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/kerb)
install(EXPORT kerbTargets NAMESPACE kerb:: DESTINATION ${KERB_CMAKE_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/kerbConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/kerbConfig.cmake INSTALL_DESTINATION ${KERB_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/kerbConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/kerbConfig.cmake ${PROJECT_BINARY_DIR}/kerbConfigVersion.cmake
        DESTINATION ${KERB_CMAKE_DIR})

if(TARGET kerb_python)
  install(TARGETS kerb_python LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/python3/dist-packages/kerb)
  install(FILES ${PROJECT_SOURCE_DIR}/python/kerb/__init__.py DESTINATION ${CMAKE_INSTALL_LIBDIR}/python3/dist-packages/kerb)
endif()

# The instruction set is part of the libraries' ABI (Eigen's alignment): consumers compile with it too.
if(KERB_ARCH_FLAG)
  set_property(TARGET kerb_sim APPEND PROPERTY INTERFACE_COMPILE_OPTIONS $<INSTALL_INTERFACE:${KERB_ARCH_FLAG}>)
endif()
