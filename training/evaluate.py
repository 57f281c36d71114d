#!/usr/bin/python3
"""CLI of fadelead.evaluate (see training/README.md); run with Debian's /usr/bin/python3."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fadelead import blas_threads_from_argv  # noqa: E402

blas_threads_from_argv(sys.argv)  # before torch loads OpenBLAS
from fadelead.evaluate import main  # noqa: E402

sys.exit(main())
