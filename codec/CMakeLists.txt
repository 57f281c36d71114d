fadelink_add_layer(codec SHARED
  src/wire_format.cc
  src/index_coding.cc
  src/quantize.cc
  src/selection.cc
  src/rate_control.cc
  src/encoder.cc
  src/decoder.cc
  src/payload.cc
  src/object_list.cc
  src/point_cloud.cc
)
target_link_libraries(fadelink_codec
  PUBLIC fadelink::core
  PRIVATE zstd::libzstd_shared xxHash::xxhash)
