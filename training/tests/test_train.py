"""Smoke run of the trainer on a tiny synthetic export: the loss falls over a few steps, the
checkpoint resumes, and the exported file has the contract's names and loads back."""

import json
import os
import subprocess
import sys
import unittest

import numpy as np

from training.fadelead import evaluate, safetensors_io, train
from training.fadelead.dataset import make_synthetic_export
from training.tests.common import REPO, TINY_GRID, TINY_MODEL, TempDir
from training.tests.test_model import contract


class TrainSmokeTest(unittest.TestCase):
    def test_loss_falls_resume_and_export(self):
        with TempDir() as d:
            data, out = os.path.join(d, "export"), os.path.join(d, "run")
            # One training frame, so 4 steps are 4 passes over the same sample.
            make_synthetic_export(data, scenes=(("train", 1), ("val", 2), ("test", 3)),
                                  grid=TINY_GRID, frames=1, agents=3, cars=6, seed=5)
            config = dict(TINY_MODEL, train={"flip": False, "val_max_samples": 1,
                                             "every_ego": False})
            args = train.parser().parse_args(
                ["--export", data, "--variant", "fadelead", "--epochs", "4", "--out", out,
                 "--log-every", "1", "--config", json.dumps(config)])
            args.epochs = 3
            first = train.run(args)
            args.epochs, args.resume = 4, True
            result = train.run(args)
            totals = [s["loss"]["total"] for s in result["steps"]]
            self.assertEqual(len(totals), 4)
            self.assertLess(totals[-1], totals[0])
            self.assertEqual(len(first["history"]), 3)
            self.assertEqual([h["epoch"] for h in result["history"]], [0, 1, 2, 3])
            for name in ("checkpoint.pt", "log.jsonl", "loss.png", "val_ap.png",
                         "model.safetensors", "config.json"):
                self.assertTrue(os.path.exists(os.path.join(out, name)), name)
            with open(os.path.join(out, "log.jsonl")) as f:
                kinds = [json.loads(line)["type"] for line in f]
            self.assertEqual(kinds.count("step"), 4)
            self.assertEqual(kinds.count("epoch"), 4)
            tensors, meta = safetensors_io.read_safetensors(os.path.join(out, "model.safetensors"))
            self.assertEqual(meta["variant"], "fadelead")
            model = result["model"]
            self.assertEqual({k: list(v.shape) for k, v in tensors.items()}, contract(model.cfg))
            for k, v in tensors.items():
                self.assertEqual(v.dtype, np.float32, k)
            loaded = evaluate.load_model(os.path.join(out, "model.safetensors"))
            for k, v in model.state_dict().items():
                if k.endswith("num_batches_tracked"):  # not exported (unused with a momentum)
                    continue
                np.testing.assert_array_equal(loaded.state_dict()[k].numpy(), v.numpy(), k)
            # The evaluation CLI on the test split.
            res = os.path.join(d, "ap.json")
            subprocess.run([sys.executable, os.path.join(REPO, "training", "evaluate.py"),
                            "--export", data, "--model", os.path.join(out, "model.safetensors"),
                            "--split", "test", "--out", res], check=True,
                           capture_output=True, text=True)
            with open(res) as f:
                ap = json.load(f)
            self.assertEqual(sorted(ap["ratios"]), ["0.01", "0.05", "0.1"])
            self.assertEqual(sorted(ap["ratios"]["0.05"]["ap"]), ["0.3", "0.5", "0.7"])
            # A cooperative variant starts from this run's backbone and head.
            coop = train.parser().parse_args(
                ["--export", data, "--variant", "where2comm", "--epochs", "0", "--out",
                 os.path.join(d, "coop"), "--config", json.dumps(config),
                 "--init", os.path.join(out, "model.safetensors")])
            started = train.run(coop)["model"].state_dict()
            for k in ("backbone.blocks.0.1.weight", "shrink_conv.bias", "head.reg_head.weight"):
                np.testing.assert_array_equal(started[k].numpy(), tensors[k], k)


class OverfitTest(unittest.TestCase):
    def test_one_frame_is_learned_exactly(self):
        """Targets, losses, decoding and AP agree: 150 steps on one frame give AP 1 on it."""
        import torch
        from training.fadelead.dataset import TrainExport
        from training.fadelead.model import FadeLeadModel, make_config
        from training.fadelead.boxes import evaluate_ap
        with TempDir() as d:
            make_synthetic_export(d, scenes=(("train", 1),), grid=TINY_GRID, frames=1,
                                  agents=1, cars=6, seed=1)
            s = TrainExport(d, "train")[0]
            self.assertGreaterEqual(len(s["boxes"]), 3)
            torch.manual_seed(0)
            cfg = make_config(dict(TINY_MODEL, variant="single"))
            model = FadeLeadModel(cfg, TINY_GRID["cell"])
            _, tc = train.split_overrides({})
            anchors = train.anchors_for(TrainExport(d, "train").grid, cfg)
            opt = torch.optim.Adam(model.parameters(), lr=2e-3, eps=1e-10, weight_decay=1e-4)
            for _ in range(150):
                opt.zero_grad()
                sum(train.sample_loss(model, s, anchors, tc, 0.0).values()).backward()
                opt.step()
            model.eval()
            (boxes, scores, _), = evaluate.detect(model, s, torch.from_numpy(anchors), (0.05,))
            ap = evaluate_ap([(boxes, scores, s["boxes"])])
            self.assertEqual(ap, {0.3: 1.0, 0.5: 1.0, 0.7: 1.0})


if __name__ == "__main__":
    unittest.main()
