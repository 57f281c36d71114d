# Installs the embeddable layers and exports fadelinkConfig.cmake so that find_package(fadelink)
# gives fadelink::core, fadelink::codec and fadelink::model to other projects. The model runtime
# is its own target: fadelink::codec links only fadelink::core, so a codec embedder neither
# links nor loads the learned modules.
include(CMakePackageConfigHelpers)
install(TARGETS fadelink_core fadelink_codec fadelink_model EXPORT fadelinkTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY core/include/ core/model/include/ codec/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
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
