#!/usr/bin/env bash
# Installs the Debian bookworm packages FadeLink needs: by default what building it and running
# the demo need; --tests adds what the test suite needs, --fuzz the libFuzzer toolchain of
# scripts/fuzz.sh, --with-torch python3-torch for training, golden files and the PyTorch peer, and
# OpenBLAS (Debian's torch calls libblas.so.3; the reference BLAS it otherwise gets makes a
# training step several times slower). Idempotent and non-interactive: runs `apt-get update`
# once, then installs only what is missing.
# Usage: scripts/setup.sh [--tests] [--fuzz] [--with-torch]
set -euo pipefail

# What building FadeLink and running the demo need (scripts/run-demo.sh).
packages=(
  build-essential cmake ninja-build git
  libfastrtps-dev libfastcdr-dev fastddsgen default-jre-headless  # fastddsgen runs on Java
  libeigen3-dev libzstd-dev libcli11-dev catch2 nlohmann-json3-dev libxxhash-dev
  libpng-dev openssl libssl-dev ccache
)
for arg in "$@"; do
  case "$arg" in
    --tests)  # what the test suite adds (scripts/run-tests.sh)
      packages+=(
        iproute2  # network namespaces: the multi-host transport tests
        clang-format-14  # scripts/check-format.sh (ctest format:clang-format)
        tshark  # tests/transport/capture_check.sh: the on-air byte count against a packet capture
        python3-matplotlib  # bench all: plots of the report (bench/python/plot_report.py)
      ) ;;
    --fuzz) packages+=(clang-14 libfuzzer-14-dev libclang-rt-14-dev) ;;  # scripts/fuzz.sh
    # libblas3: the reference BLAS the golden files were written with (training/tests/test_golden.py)
    --with-torch) packages+=(python3-torch python3-numpy libopenblas0-pthread libblas3) ;;
    *) echo "setup: unknown option $arg (use --tests, --fuzz, --with-torch)" >&2; exit 2 ;;
  esac
done

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]} == 0)); then echo "setup: all ${#packages[@]} packages present"; exit 0; fi

SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
echo "setup: installing ${missing[*]}"
$SUDO apt-get update -qq
# --force-unsafe-io: no fsync per unpacked file, as Debian's container images do; it halves the
# install time here (108 s -> 54 s for the default set); after a crash mid-install,
# `apt-get install --reinstall` of the packages repairs them.
$SUDO apt-get install -y -qq --no-install-recommends -o Dpkg::Options::=--force-unsafe-io \
  "${missing[@]}"
echo "setup: done"
