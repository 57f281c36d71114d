# Warnings and per-configuration flags travel through an interface target instead of global flags.
add_library(fadelink_options INTERFACE)
add_library(fadelink::options ALIAS fadelink_options)
target_compile_options(fadelink_options INTERFACE
  $<BUILD_INTERFACE:-Wall -Wextra -Wpedantic -Wno-unused-parameter
  # GCC 12 reports false positives inside its own AVX-512 intrinsics when Eigen inlines them.
  -Wno-maybe-uninitialized>)
if(FADELINK_NATIVE)
  target_compile_options(fadelink_options INTERFACE $<BUILD_INTERFACE:-march=native>)
endif()
if(FADELINK_SANITIZE)
  target_compile_options(fadelink_options INTERFACE
    $<BUILD_INTERFACE:-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined>)
  target_link_options(fadelink_options INTERFACE
    $<BUILD_INTERFACE:-fsanitize=address,undefined>)
endif()
install(TARGETS fadelink_options EXPORT fadelinkTargets)
# In the optimised sanitizer build (preset ci) the tests and the fadelink command's own sources
# (CLI, bench suites), thin drivers of the layers, build at -O1: half the compile time of -O2 for
# the same checks; the layers keep -O2. tests/ and bench/ add it as a directory option.
set(FADELINK_DRIVER_COMPILE_OPTIONS
  "$<$<AND:$<BOOL:${FADELINK_SANITIZE}>,$<CONFIG:RelWithDebInfo>>:-O1>")
