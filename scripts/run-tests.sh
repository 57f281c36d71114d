#!/usr/bin/env bash
# Installs what FadeLink needs, builds it (preset `ci`: optimised, ASan + UBSan), runs every
# test through CTest, then installs the libraries and builds the example against the installed
# package. Usage: scripts/run-tests.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --tests --with-torch  # the training tests and smoke run need torch
launcher=(); command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
cmake --preset ci "${launcher[@]}"
cmake --build --preset ci -j"$(nproc)"
# ASAN_OPTIONS is set per test (tests/CMakeLists.txt): LeakSanitizer on, off only where Fast
# DDS participants run. clang-format is checked by the test format:clang-format.
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
ctest --preset ci -j"$(nproc)"
bash scripts/check-install.sh build/ci
