"""tests/python/make_golden_model.py, make_ap_opencood.py and make_golden_ops.py build on
training/fadelead and must still write the golden files byte for byte."""

import filecmp
import os
import subprocess
import sys
import unittest

from training.tests.common import REPO, TempDir


class GoldenTest(unittest.TestCase):
    def test_goldens_regenerate_byte_identical(self):
        for scripts, folder in ((("make_golden_model.py", "make_ap_opencood.py"), "model"),
                                (("make_golden_ops.py",), "ops")):
            with TempDir() as d:
                for script in scripts:
                    subprocess.run([sys.executable, script, "--out", d], check=True,
                                   cwd=os.path.join(REPO, "tests", "python"), capture_output=True)
                ref = os.path.join(REPO, "tests", "testdata", folder)
                names = sorted(n for n in os.listdir(ref) if n.endswith(".safetensors"))
                self.assertEqual(sorted(os.listdir(d)), names)
                for n in names:
                    self.assertTrue(filecmp.cmp(os.path.join(d, n), os.path.join(ref, n),
                                                shallow=False), f"{folder}/{n}")


if __name__ == "__main__":
    unittest.main()
