add_library(fadelink_core SHARED
  src/status.cc
  src/bev_grid.cc
  src/half.cc
  src/file_io.cc
  src/safetensors.cc
  src/npy.cc
  src/ops.cc
  src/compressor.cc
  src/weights.cc
  src/confidence.cc
  src/fca.cc
  src/fusion.cc
  src/detection.cc
  src/evaluation.cc
)
add_library(fadelink::core ALIAS fadelink_core)
set_target_properties(fadelink_core PROPERTIES OUTPUT_NAME fadelink_core EXPORT_NAME core)
target_include_directories(fadelink_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(fadelink_core
  PUBLIC Eigen3::Eigen
  PRIVATE fadelink::options nlohmann_json::nlohmann_json)
# Tensor storage uses Eigen's aligned allocator, whose layout depends on the alignment bound.
# Pinning it keeps embedders built without -march=native ABI-compatible with this library.
target_compile_definitions(fadelink_core PUBLIC EIGEN_MAX_ALIGN_BYTES=64)
