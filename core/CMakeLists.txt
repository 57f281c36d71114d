fadelink_add_layer(core SHARED
  src/status.cc
  src/bev_grid.cc
  src/pose.cc
  src/half.cc
  src/file_io.cc
  src/safetensors.cc
  src/npy.cc
  src/ops.cc
  src/sparse_map.cc
  src/box.cc
  src/channel_compressor.cc
)
target_link_libraries(fadelink_core
  PUBLIC Eigen3::Eigen
  PRIVATE nlohmann_json::nlohmann_json)
# Tensor storage uses Eigen's aligned allocator, whose layout depends on the alignment bound.
# Pinning it keeps embedders built without -march=native ABI-compatible with this library.
target_compile_definitions(fadelink_core PUBLIC EIGEN_MAX_ALIGN_BYTES=64)
# OpenMP only for the ops' explicit `threads` arguments (Conv3x3); Eigen's own products stay
# single-threaded, so nothing runs on more than one core unless the caller asks for it.
find_package(OpenMP REQUIRED COMPONENTS CXX)
target_link_libraries(fadelink_core PRIVATE OpenMP::OpenMP_CXX)
target_compile_definitions(fadelink_core PRIVATE EIGEN_DONT_PARALLELIZE)

# The model runtime (fadelink::model): its own target so the codec, which needs only core,
# does not bring the learned modules to an embedder.
add_subdirectory(model)
