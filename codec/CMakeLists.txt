add_library(fadelink_codec SHARED
  src/wire_format.cc
  src/index_coding.cc
  src/quantize.cc
  src/selection.cc
  src/rate_control.cc
  src/encoder.cc
  src/decoder.cc
)
add_library(fadelink::codec ALIAS fadelink_codec)
set_target_properties(fadelink_codec PROPERTIES OUTPUT_NAME fadelink_codec EXPORT_NAME codec)
target_include_directories(fadelink_codec PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(fadelink_codec
  PUBLIC fadelink::core
  PRIVATE zstd::libzstd_shared xxHash::xxhash fadelink::options)
