#!/usr/bin/env bash
# Installs what FadeLink needs, builds the release preset and runs the main job: the
# multi-agent demo on the built-in simulated scene. Extra arguments go to `fadelink demo`.
# Usage: scripts/run-demo.sh [demo options]   (outputs: results/demo/)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
launcher=(); command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
cmake --preset release "${launcher[@]}" >/dev/null
# Only what the demo runs (the agents are this same binary): not the tests and benchmarks' extras.
cmake --build --preset release -j"$(nproc)" --target fadelink
exec build/release/bench/fadelink demo "$@"
