#!/usr/bin/python3
"""CLI of fadelead.model_cards (see training/README.md); run with Debian's /usr/bin/python3."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fadelead.model_cards import main  # noqa: E402

sys.exit(main())
