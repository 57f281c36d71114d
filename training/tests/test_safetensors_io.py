import glob
import json
import os
import struct
import unittest

import numpy as np

from training.fadelead import safetensors_io as st
from training.tests.common import REPO, TempDir


class SafetensorsTest(unittest.TestCase):
    def test_round_trip_every_dtype(self):
        rng = np.random.default_rng(0)
        t = {"f32": rng.standard_normal((3, 4)).astype(np.float32),
             "f16": rng.standard_normal(5).astype(np.float16),
             "f64": rng.standard_normal(2),
             "i32": np.arange(7, dtype=np.int32), "i64": np.arange(3, dtype=np.int64),
             "i8": np.array([-3, 4], np.int8), "u8": np.array([1, 255], np.uint8),
             "b": np.array([True, False]), "empty": np.zeros((0, 4), np.float32),
             "scalar": np.float32(2.5).reshape(())}
        with TempDir() as d:
            p = os.path.join(d, "x.safetensors")
            st.write_safetensors(p, t, {"k": 1})
            back, meta = st.read_safetensors(p)
        self.assertEqual(meta, {"k": "1"})
        self.assertEqual(set(back), set(t))
        for k, v in t.items():
            self.assertEqual(back[k].dtype, np.asarray(v).dtype, k)
            np.testing.assert_array_equal(back[k], v)

    def test_layout_as_the_cpp_reader_wants(self):
        t = {"a8": np.zeros(3, np.uint8), "b32": np.ones(5, np.float32),
             "c16": np.ones(3, np.float16), "d64": np.ones(1, np.int64)}
        data = st.serialize(t)
        (n,) = struct.unpack("<Q", data[:8])
        self.assertEqual(n % 8, 0)
        header = json.loads(data[8:8 + n])
        begins = sorted((v["data_offsets"][0], k) for k, v in header.items())
        self.assertEqual([k for _, k in begins], ["d64", "b32", "c16", "a8"])  # by element size
        for k, v in header.items():
            self.assertEqual((8 + n + v["data_offsets"][0]) % t[k].itemsize, 0, k)

    def test_bf16(self):
        x = np.array([1.0, -2.5, 3.14159, 1e-3], np.float32)
        back, _ = st.parse(st.serialize({"x": x}, bf16={"x"}))
        self.assertEqual(back["x"].dtype, np.float32)
        np.testing.assert_allclose(back["x"], x, rtol=1 / 128)

    def test_golden_files_reserialize_identically(self):
        pattern = os.path.join(REPO, "tests", "testdata", "model", "*.safetensors")
        for path in sorted(glob.glob(pattern)):
            t, meta = st.read_safetensors(path)
            with open(path, "rb") as f:
                self.assertEqual(st.serialize(t, meta), f.read(), path)

    def test_malformed(self):
        good = st.serialize({"a": np.ones(4, np.float32), "b": np.ones(2, np.int32)})
        (n,) = struct.unpack("<Q", good[:8])
        header = json.loads(good[8:8 + n])

        def with_header(h, body=good[8 + n:]):
            text = json.dumps(h).encode()
            return struct.pack("<Q", len(text)) + text + body

        cases = {
            "fewer than the 8-byte": good[:5],
            "exceeds": struct.pack("<Q", 10 ** 6) + good[8:],
            "not valid JSON": struct.pack("<Q", 3) + b"{x}",
            "unknown dtype": with_header(dict(header, a=dict(header["a"], dtype="F8"))),
            "bytes for": with_header(dict(header, a=dict(header["a"], shape=[3]))),
            "overlaps": with_header(dict(header, b=dict(header["b"], data_offsets=[8, 16]))),
            "outside": with_header(dict(header, b=dict(header["b"], data_offsets=[16, 40]))),
            "appears twice": struct.pack("<Q", 37) + b'{"__metadata__":{},"__metadata__":{}}',
        }
        for what, data in cases.items():
            with self.assertRaises(st.SafetensorsError, msg=what) as e:
                st.parse(data, "f.safetensors")
            self.assertIn(what, str(e.exception))
            self.assertIn("f.safetensors", str(e.exception))


if __name__ == "__main__":
    unittest.main()
