"""tests/python/make_golden_model.py, make_ap_opencood.py and make_golden_ops.py build on
training/fadelead and must still write the golden files byte for byte."""

import filecmp
import os
import subprocess
import sys
import unittest

from training.tests.common import REPO, TempDir

# The golden files were written with Debian's reference BLAS (libblas3); OpenBLAS, which
# scripts/setup.sh --with-torch installs for training speed, sums in another order. Putting the
# reference library first on the loader path makes torch's libblas.so.3 that one again.
REFERENCE_BLAS = "/usr/lib/x86_64-linux-gnu/blas"


class GoldenTest(unittest.TestCase):
    def test_goldens_regenerate_byte_identical(self):
        env = dict(os.environ)
        self.assertTrue(os.path.exists(os.path.join(REFERENCE_BLAS, "libblas.so.3")),
                        "the goldens need Debian's reference BLAS (libblas3, installed by "
                        "scripts/setup.sh --with-torch)")
        env["LD_LIBRARY_PATH"] = REFERENCE_BLAS + os.pathsep + env.get("LD_LIBRARY_PATH", "")
        for scripts, folder in ((("make_golden_model.py", "make_ap_opencood.py"), "model"),
                                (("make_golden_ops.py",), "ops")):
            with TempDir() as d:
                for script in scripts:
                    subprocess.run([sys.executable, script, "--out", d], check=True,
                                   cwd=os.path.join(REPO, "tests", "python"), capture_output=True, env=env)
                ref = os.path.join(REPO, "tests", "testdata", folder)
                names = sorted(n for n in os.listdir(ref) if n.endswith(".safetensors"))
                self.assertEqual(sorted(os.listdir(d)), names)
                for n in names:
                    self.assertTrue(filecmp.cmp(os.path.join(d, n), os.path.join(ref, n),
                                                shallow=False), f"{folder}/{n}")


if __name__ == "__main__":
    unittest.main()
