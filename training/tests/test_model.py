import math
import unittest

import numpy as np
import torch

from training.fadelead import model as M
from training.fadelead.dataset import make_synthetic_export, TrainExport
from training.fadelead.reference import warp_affine
from training.tests.common import TINY_GRID, TINY_MODEL, TempDir


def tiny(variant, **kw):
    cfg = M.make_config(dict(TINY_MODEL, variant=variant, **kw))
    torch.manual_seed(0)
    return M.FadeLeadModel(cfg, TINY_GRID["cell"])


def contract(cfg):
    """The tensor names and shapes of training/README.md for a configuration (written out here
    independently of the model code)."""
    c, cp, a = cfg["channels"], cfg["compressed"], len(cfg["anchors"]["yaws"])
    b = cfg["backbone"]
    t, cin = {}, cfg["in_channels"]
    for i, (n, nf, nu, u) in enumerate(zip(b["layer_nums"], b["num_filters"],
                                            b["num_upsample_filters"], b["upsample_strides"])):
        t[f"backbone.blocks.{i}.1.weight"] = [nf, cin, 3, 3]
        for j in range(n + 1):
            if j:
                t[f"backbone.blocks.{i}.{3 * j + 1}.weight"] = [nf, nf, 3, 3]
            for f in ("weight", "bias", "running_mean", "running_var"):
                t[f"backbone.blocks.{i}.{3 * j + 2}.{f}"] = [nf]
        t[f"backbone.deblocks.{i}.0.weight"] = [nf, nu, u, u]
        for f in ("weight", "bias", "running_mean", "running_var"):
            t[f"backbone.deblocks.{i}.1.{f}"] = [nu]
        cin = nf
    t["shrink_conv.weight"], t["shrink_conv.bias"] = [c, sum(b["num_upsample_filters"]), 1, 1], [c]
    for n, o in (("cls_head", a), ("reg_head", 7 * a), ("dir_head", 2 * a)):
        t[f"head.{n}.weight"], t[f"head.{n}.bias"] = [o, c, 1, 1], [o]
    t["confidence.conv.weight"], t["confidence.conv.bias"] = [1, c, 1, 1], [1]
    h, p = cfg["fca"]["heads"], cfg["fca"]["points"]
    for n, o in (("value_proj", c), ("sampling_offsets", 2 * h * p), ("attention_weights", h * p),
                 ("output_proj", c)):
        t[f"fca.{n}.weight"], t[f"fca.{n}.bias"] = [o, c], [o]
    for n, shape in (("ln_r", [c]), ("ln_cat", [2 * c])):
        t[f"faf.{n}.weight"], t[f"faf.{n}.bias"] = shape, shape
    for n, o, i, k in (("proj_r", c, c, 1), ("proj_cat", c, 2 * c, 1), ("conv", c, c, 3),
                       ("proj_out", c, c, 1)):
        t[f"faf.{n}.weight"], t[f"faf.{n}.bias"] = [o, i, k, k], [o]
    for n, o, i in (("encoder.0", cp, c), ("decoder.0", c, cp), ("decoder.3", c, c)):
        t[f"compressor.{n}.weight"], t[f"compressor.{n}.bias"] = [o, i, 3, 3], [o]
    for n, o in (("encoder.1", cp), ("decoder.1", c), ("decoder.4", c)):
        for f in ("weight", "bias", "running_mean", "running_var"):
            t[f"compressor.{n}.{f}"] = [o]
    return t


class ModelTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = TempDir()
        make_synthetic_export(cls.tmp.path, grid=TINY_GRID, frames=1, agents=3, cars=5)
        cls.sample = TrainExport(cls.tmp.path, "train")[0]

    @classmethod
    def tearDownClass(cls):
        cls.tmp.__exit__()

    def inputs(self):
        s = self.sample
        return (torch.from_numpy(s["bev"]), torch.from_numpy(s["density"]),
                torch.from_numpy(s["pairwise"]))

    def test_every_variant_runs_forward_and_backward(self):
        h, w = TINY_GRID["H"], TINY_GRID["W"]
        for v in M.VARIANTS:
            m = tiny(v)
            m.train()
            out = m(*self.inputs(), ratio=0.05, cbp_r=0.1)
            self.assertEqual(out["cls"].shape, (1, 2, h, w), v)
            self.assertEqual(out["reg"].shape, (1, 14, h, w), v)
            self.assertEqual(out["dir"].shape, (1, 4, h, w), v)
            k = math.floor(0.05 * h * w)
            if v in ("fadelead", "no_fca", "no_faf"):  # CBP adds floor(tau HW) = 5 cells
                self.assertEqual(out["sent_cells"], [k + 5, k + 5], v)
            elif v != "single":
                self.assertEqual(out["sent_cells"], [k, k], v)
            (out["cls"].sum() + out["reg"].sum() + out["dir"].sum()).backward()
            m.eval()
            self.assertEqual(m(*self.inputs(), ratio=0.05, cbp_r=0.1)["sent_cells"],
                             [] if v == "single" else [k, k], v)

    def test_threshold_selection_and_nothing_selected(self):
        m = tiny("fadelead", select={"mode": "threshold", "threshold": 2.0})
        m.eval()
        out = m(*self.inputs())
        self.assertEqual(out["sent_cells"], [0, 0])
        self.assertEqual(float(out["masks"].sum()), 0.0)
        m = tiny("fadelead", select={"mode": "threshold", "threshold": -1.0})
        m.eval()
        hw = TINY_GRID["H"] * TINY_GRID["W"]
        self.assertEqual(m(*self.inputs())["sent_cells"], [hw, hw])

    def test_exported_names_are_the_contract(self):
        m = tiny("fadelead")
        t = m.export_tensors()
        self.assertEqual({k: list(v.shape) for k, v in t.items()}, contract(m.cfg))
        w2c = tiny("where2comm").export_tensors()
        np.testing.assert_array_equal(w2c["confidence.conv.weight"], w2c["head.cls_head.weight"])
        self.assertNotIn("faf.conv.weight", w2c)

    def test_selection_and_mine_background(self):
        torch.manual_seed(2)
        score = torch.rand(8, 10)
        m = M.select_cells(score, ratio=0.1)
        self.assertEqual(int(m.sum()), 8)
        self.assertTrue(score[m].min() >= score[~m].max())
        self.assertEqual(int(M.select_cells(score, threshold=0.5).sum()), int((score > 0.5).sum()))
        feats = torch.randn(6, 8, 10)
        conf, dens = torch.rand(8, 10), torch.rand(8, 10) * 10
        sel = M.mine_background(feats, conf, dens, m, r=0.1, tau=0.05)
        self.assertEqual(int(sel.sum()), 4)              # floor(0.05 * 80)
        self.assertFalse((sel & m).any())                # background only
        c_bg = ((1 - conf) * dens).masked_fill(m, -1)
        anchors = torch.topk(c_bg.reshape(-1), 8).indices
        self.assertFalse(sel.reshape(-1)[anchors].any())  # the anchors themselves are not sent
        self.assertFalse(M.mine_background(feats, conf, dens, m, r=0.0, tau=0.05).any())
        cfg = M.make_config()
        self.assertAlmostEqual(M.cbp_ratio(cfg, 4), 0.1)
        self.assertAlmostEqual(M.cbp_ratio(cfg, 5), 0.08)
        self.assertAlmostEqual(M.cbp_ratio(cfg, 10), 0.064)

    def test_fp16_straight_through_and_warp_identity(self):
        x = torch.tensor([1.0 + 1e-4, 3.0], requires_grad=True)
        y = M.fp16_round(x)
        self.assertEqual(float(y[0]), 1.0)
        y.sum().backward()
        np.testing.assert_array_equal(x.grad.numpy(), [1.0, 1.0])
        f = torch.randn(1, 3, 6, 8)
        torch.testing.assert_close(warp_affine(f, torch.eye(4), 1.6), f, atol=1e-5, rtol=1e-5)

    def test_warp_with_pairwise_0j_brings_neighbour_maps_into_the_ego_frame(self):
        """The footprints in agent j's centre mask, warped with T[0, j] (ego -> j, as the agents'
        EgoToNeighbour), land on the ego's footprints of the same cars; also after flips."""
        from training.fadelead.dataset import flip_sample
        with TempDir() as d:
            make_synthetic_export(d, grid=TINY_GRID, frames=1, agents=3, cars=8, seed=2)
            s = TrainExport(d, "train")[0]
        h, w = TINY_GRID["H"], TINY_GRID["W"]

        def iou(a, b, valid):
            return float(((a & b) & valid).sum()) / max(float(((a | b) & valid).sum()), 1.0)

        for t in (s, flip_sample(s, "y"), flip_sample(s, "x")):
            fp = torch.from_numpy(((t["center"] & 2) > 0).astype(np.float32))[:, None]
            for j in (1, 2):
                tf = torch.from_numpy(t["pairwise"][0, j])
                valid = warp_affine(torch.ones(1, 1, h, w), tf, TINY_GRID["cell"])[0, 0] > 0.99
                ego = fp[0, 0] > 0
                good = warp_affine(fp[j:j + 1], tf, TINY_GRID["cell"])[0, 0] > 0.5
                wrong = warp_affine(fp[j:j + 1], torch.from_numpy(t["pairwise"][j, 0]),
                                    TINY_GRID["cell"])[0, 0] > 0.5
                self.assertGreater(iou(good, ego, valid), 0.5)
                self.assertLess(iou(wrong, ego, valid), 0.2)

    def test_config_errors(self):
        with self.assertRaises(KeyError):
            M.make_config({"chanels": 3})
        with self.assertRaises(ValueError):
            M.make_config({"variant": "v2vnet"})
        with self.assertRaises(ValueError):  # the deblocks' maps would not concatenate
            tiny("single", backbone={"upsample_strides": [1, 1]})


if __name__ == "__main__":
    unittest.main()
