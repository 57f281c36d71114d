#!/usr/bin/env bash
# Installs the built tree into a scratch prefix and builds examples/ against it with
# find_package(fadelink), proving the exported package works for embedders.
set -euo pipefail
build_dir=${1:?usage: check-install.sh BUILD_DIR}
prefix="$build_dir/install"
cmake --install "$build_dir" --prefix "$prefix" >/dev/null
cmake -S examples -B "$build_dir/examples" -G Ninja -DCMAKE_PREFIX_PATH="$(realpath "$prefix")" >/dev/null
cmake --build "$build_dir/examples" -j"$(nproc)"
lib="$(realpath "$prefix")/lib"
# A sanitizer build (preset ci) installs libraries that need the ASan runtime loaded first; the
# embedder is a plain program, so preload it rather than rebuild the libraries.
preload=""
if ldd "$lib/libfadelink_core.so" | grep -q libasan; then preload="$(gcc -print-file-name=libasan.so)"; fi
LD_PRELOAD="$preload" LD_LIBRARY_PATH="$lib" "$build_dir/examples/embed_codec"
# The codec needs only core: neither the codec library nor the embedder may pull in the model.
for bin in "$lib/libfadelink_codec.so" "$build_dir/examples/embed_codec"; do
  if LD_LIBRARY_PATH="$lib" ldd "$bin" | grep -q libfadelink_model; then
    echo "check-install: $bin depends on libfadelink_model" >&2
    exit 1
  fi
done
