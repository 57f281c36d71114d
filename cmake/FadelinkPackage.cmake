# Installs the embeddable layers (core, codec) and exports fadelinkConfig.cmake so that
# find_package(fadelink) gives fadelink::core and fadelink::codec to other projects.
include(CMakePackageConfigHelpers)
install(TARGETS fadelink_core fadelink_codec EXPORT fadelinkTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY core/include/ codec/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT fadelinkTargets NAMESPACE fadelink::
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/fadelink)
configure_package_config_file(cmake/fadelinkConfig.cmake.in
  "${CMAKE_CURRENT_BINARY_DIR}/fadelinkConfig.cmake"
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/fadelink)
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/fadelinkConfigVersion.cmake"
  COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/fadelinkConfig.cmake"
  "${CMAKE_CURRENT_BINARY_DIR}/fadelinkConfigVersion.cmake"
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/fadelink)
