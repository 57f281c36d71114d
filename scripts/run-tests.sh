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
# Fast DDS 2.9 keeps process-lifetime allocations and trips new_delete_type_mismatch when a
# participant is deleted; those checks are for our own code, run locally without DDS.
export ASAN_OPTIONS="detect_leaks=0:abort_on_error=1:new_delete_type_mismatch=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
ctest --preset ci -j"$(nproc)"
bash scripts/check-install.sh build/ci
