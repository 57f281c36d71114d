#!/usr/bin/env bash
# Installs every Debian bookworm package FadeLink needs to build, test and benchmark.
# Idempotent and non-interactive: runs `apt-get update` once, then installs only what is missing.
# Usage: scripts/setup.sh [--with-torch]   (--with-torch adds python3-torch for training, golden
# files and the PyTorch peer, and OpenBLAS: Debian's torch calls libblas.so.3, and the reference
# BLAS it otherwise gets makes a training step several times slower)
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libfastrtps-dev libfastcdr-dev fastddsgen default-jre-headless
  libeigen3-dev libzstd-dev libcli11-dev catch2 nlohmann-json3-dev libxxhash-dev
  libpng-dev clang-14 libfuzzer-14-dev libclang-rt-14-dev
  clang-format-14  # scripts/check-format.sh (ctest format:clang-format)
  iproute2 openssl libssl-dev ccache
  tshark  # tests/transport/capture_check.sh: the on-air byte count against a packet capture
  python3-matplotlib  # bench all: plots of the report (bench/python/plot_report.py)
)
if [[ "${1:-}" == "--with-torch" ]]; then packages+=(python3-torch python3-numpy libopenblas0-pthread); fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]} == 0)); then echo "setup: all ${#packages[@]} packages present"; exit 0; fi

SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
echo "setup: installing ${missing[*]}"
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "setup: done"
