# fastddsgen_generate(TARGET <lib> IDLS <file.idl>...)
# Runs fastddsgen at build time on each IDL and builds the generated C++ into a static library.
# Like Cyclone DDS's idlc_generate: the IDL is the source of truth, generated code never lives in git.
find_program(FASTDDSGEN_EXECUTABLE fastddsgen REQUIRED)

function(fastddsgen_generate)
  cmake_parse_arguments(ARG "" "TARGET" "IDLS" ${ARGN})
  set(out_dir "${CMAKE_CURRENT_BINARY_DIR}/generated")
  set(sources "")
  foreach(idl IN LISTS ARG_IDLS)
    get_filename_component(idl_abs "${idl}" ABSOLUTE)
    get_filename_component(stem "${idl}" NAME_WE)
    set(generated
      "${out_dir}/${stem}.cxx" "${out_dir}/${stem}.h"
      "${out_dir}/${stem}PubSubTypes.cxx" "${out_dir}/${stem}PubSubTypes.h")
    add_custom_command(
      OUTPUT ${generated}
      COMMAND ${CMAKE_COMMAND} -E make_directory "${out_dir}"
      COMMAND ${FASTDDSGEN_EXECUTABLE} -replace -typeros2 -d "${out_dir}" "${idl_abs}"
      DEPENDS "${idl_abs}"
      COMMENT "fastddsgen ${stem}.idl"
      VERBATIM)
    list(APPEND sources ${generated})
  endforeach()
  add_library(${ARG_TARGET} STATIC ${sources})
  target_include_directories(${ARG_TARGET} PUBLIC $<BUILD_INTERFACE:${out_dir}>)
  target_link_libraries(${ARG_TARGET} PUBLIC fastcdr fastrtps)
  # Generated code is not ours to lint.
  target_compile_options(${ARG_TARGET} PRIVATE -w)
endfunction()
