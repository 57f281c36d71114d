import json
import math
import os
import unittest

import numpy as np

from training.fadelead import dataset as ds
from training.tests.common import TINY_GRID, TempDir


def export(d, **kw):
    kw.setdefault("grid", TINY_GRID)
    kw.setdefault("cars", 5)
    return ds.make_synthetic_export(d, **kw)


class DatasetTest(unittest.TestCase):
    def test_reads_what_the_synthetic_writer_writes(self):
        with TempDir() as d:
            m = export(d, frames=2, agents=3)
            self.assertEqual(m["format"], "fadelink-train")
            train = ds.TrainExport(d, "train", verify=True)
            self.assertEqual(len(train), 2)
            s = train[1]
            g = TINY_GRID
            self.assertEqual(s["bev"].shape, (3, 64, g["H"], g["W"]))
            self.assertEqual(s["bev"].dtype, np.float32)
            self.assertEqual(s["density"].shape, (3, g["H"], g["W"]))
            self.assertEqual(s["pairwise"].shape, (3, 3, 4, 4))
            self.assertEqual(s["boxes"].shape[1], 7)
            self.assertEqual(s["kinds"], ["cav", "cav", "rsu"])
            w = s["world_from_sensor"]
            np.testing.assert_allclose(s["pairwise"][1, 2], np.linalg.inv(w[2]) @ w[1], atol=1e-5)
            # Every target's centre cell carries bit 0 of the centre mask.
            for b in s["boxes"]:
                col = int((b[0] - g["x_min"]) // g["cell"])
                row = int((b[1] - g["y_min"]) // g["cell"])
                if 0 <= row < g["H"] and 0 <= col < g["W"]:
                    self.assertTrue(s["center"][0, row, col] & ds.CENTER_BIT)
            self.assertEqual(len(ds.TrainExport(d, "train", max_agents=2)[0]["kinds"]), 2)

    def test_every_ego_reorders_the_agents(self):
        with TempDir() as d:
            export(d, frames=2, agents=3)
            first = ds.TrainExport(d, "train")
            every = ds.TrainExport(d, "train", every_ego=True)
            self.assertEqual(len(every), 3 * len(first))
            s0, s2 = every[3], every[5]  # frame 1 as seen by agent 0 and by agent 2 (the RSU)
            self.assertEqual((s0["ego"], s2["ego"], s2["kinds"]), (0, 2, ["rsu", "cav", "cav"]))
            for k in ("bev", "density", "center", "world_from_sensor"):
                np.testing.assert_array_equal(s2[k], s0[k][[2, 0, 1]], err_msg=k)
            np.testing.assert_array_equal(s2["pairwise"][1, 0], s0["pairwise"][0, 2])
            np.testing.assert_array_equal(s2["pairwise"][0, 2], s0["pairwise"][2, 1])
            scene = first.scenes[0]
            ego2 = np.asarray(scene.targets.get((1, 2), np.zeros((0, 12))), np.float32)
            np.testing.assert_array_equal(s2["boxes"], ego2[:, ds.B_BOX].reshape(-1, 7))
            np.testing.assert_array_equal(s0["boxes"], first[1]["boxes"])

    def test_flip_is_consistent_and_an_involution(self):
        with TempDir() as d:
            export(d, frames=1, agents=3, cars=8, seed=3)
            s = ds.TrainExport(d, "train")[0]
            g = TINY_GRID
            for axis in ("y", "x"):
                f = ds.flip_sample(s, axis)
                w = f["world_from_sensor"]
                np.testing.assert_allclose(f["pairwise"][0, 1], np.linalg.inv(w[1]) @ w[0],
                                           atol=1e-5)
                for b in f["boxes"]:  # the flipped centre mask still marks the flipped centres
                    col = int(math.floor((b[0] - g["x_min"]) / g["cell"]))
                    row = int(math.floor((b[1] - g["y_min"]) / g["cell"]))
                    if 0 <= row < g["H"] and 0 <= col < g["W"]:
                        self.assertTrue(f["center"][0, row, col] & ds.CENTER_BIT, (axis, b))
                back = ds.flip_sample(f, axis)
                for k in ("bev", "density", "center", "world_from_sensor", "pairwise"):
                    np.testing.assert_allclose(back[k], s[k], atol=1e-6, err_msg=k)
                np.testing.assert_allclose(np.cos(back["boxes"][:, 6]), np.cos(s["boxes"][:, 6]),
                                           atol=1e-5)
                np.testing.assert_allclose(back["boxes"][:, :6], s["boxes"][:, :6], atol=1e-5)
            # Sub-cell channels: the y mirror swaps sub-row 0 and 3.
            f = ds.flip_sample(s, "y")
            np.testing.assert_array_equal(f["bev"][:, 12], s["bev"][:, 0, ::-1, :])

    def test_malformed_exports_name_file_and_field(self):
        with TempDir() as d:
            export(d, frames=1, agents=2)
            path = os.path.join(d, "manifest.json")
            with open(path) as f:
                good = json.load(f)

            def write(m):
                with open(path, "w") as f:
                    json.dump(m, f)

            def expect(mutate, words):
                m = json.loads(json.dumps(good))
                mutate(m)
                write(m)
                with self.assertRaises(ds.ExportError) as e:
                    ds.TrainExport(d, "train")
                for w in words:
                    self.assertIn(w, str(e.exception))
                write(good)

            expect(lambda m: m.update(version=2), ["manifest.json", "version"])
            expect(lambda m: m.update(format="x"), ["manifest.json", "format"])
            expect(lambda m: m["grid"].pop("cell"), ["grid.cell", "missing"])
            expect(lambda m: m["grid"].update(W=30), ["grid.W"])
            expect(lambda m: m["scenes"][0].update(frames="2"), ["scenes[0]", "frames"])
            expect(lambda m: m["scenes"][0].update(split="dev"), ["split"])
            expect(lambda m: m["scenes"][1].update(seed=1), ["seed 1", "train", "val"])
            expect(lambda m: m["scenes"][0].update(frames=2), ["bev.npy", "shape"])
            expect(lambda m: m["scenes"][0]["files"].pop("density.npy"),
                   ["files.density.npy", "missing"])
            bev = os.path.join(d, "train", "seed0001", "bev.npy")
            np.save(bev, np.zeros((1, 2, 64, 16, 31), np.float16))
            with self.assertRaises(ds.ExportError) as e:
                ds.TrainExport(d, "train")
            self.assertIn("bev.npy: shape: [1, 2, 64, 16, 31], expected [1, 2, 64, 16, 32]",
                          str(e.exception))
            np.save(bev, np.zeros((1, 2, 64, 16, 32), np.float32))
            with self.assertRaises(ds.ExportError) as e:
                ds.TrainExport(d, "train")
            self.assertIn("bev.npy: dtype", str(e.exception))
            np.save(bev, np.zeros((1, 2, 64, 16, 32), np.float16))
            with self.assertRaises(ds.ExportError) as e:
                ds.TrainExport(d, "train", verify=True)
            self.assertIn("sha256", str(e.exception))


if __name__ == "__main__":
    unittest.main()
