"""Helpers shared by the tests: a tiny grid and model configuration that run in seconds."""

import os
import shutil
import tempfile

import torch

torch.set_num_threads(1)

TINY_GRID = {"x_min": -25.6, "x_max": 25.6, "y_min": -12.8, "y_max": 12.8, "cell": 1.6,
             "H": 16, "W": 32}
TINY_MODEL = {"channels": 32, "compressed": 8, "fca": {"heads": 4, "points": 2},
              "backbone": {"num_filters": [16, 16], "num_upsample_filters": [16, 16]}}
REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


class TempDir:
    def __init__(self):
        self.path = tempfile.mkdtemp(prefix="fadelead_test_")

    def __enter__(self):
        return self.path

    def __exit__(self, *exc):
        shutil.rmtree(self.path, ignore_errors=True)
