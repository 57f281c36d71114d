#!/bin/sh
# Runs the command given when /usr/bin/python3 imports torch, numpy and matplotlib; otherwise
# exits 77, which ctest reports as skipped (SKIP_RETURN_CODE, tests/CMakeLists.txt).
if ! /usr/bin/python3 -c 'import torch, numpy, matplotlib' 2>/dev/null; then
  echo "skipped: /usr/bin/python3 does not import torch, numpy and matplotlib (scripts/setup.sh --with-torch)"
  exit 77
fi
exec "$@"
