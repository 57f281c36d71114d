# fadelink_add_layer(<layer> SHARED|STATIC <sources>...)
# One library per layer: target fadelink_<layer>, alias fadelink::<layer> (also its export name),
# public headers from <layer>/include, warnings through fadelink::options.
function(fadelink_add_layer layer kind)
  set(target fadelink_${layer})
  add_library(${target} ${kind} ${ARGN})
  add_library(fadelink::${layer} ALIAS ${target})
  set_target_properties(${target} PROPERTIES OUTPUT_NAME ${target} EXPORT_NAME ${layer})
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(${target} PRIVATE fadelink::options)
endfunction()
