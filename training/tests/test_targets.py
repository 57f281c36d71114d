import math
import unittest

import numpy as np
import torch

from training.fadelead import losses, targets
from training.fadelead.reference import delta_to_boxes3d, make_anchors, postprocess

GRID = {"x_min": -16.0, "y_min": -9.6, "voxel": 1.6, "ds": 1}


class TargetsTest(unittest.TestCase):
    def setUp(self):
        self.h, self.w = 12, 20
        self.anchors = make_anchors(GRID, self.h, self.w)
        self.gt = np.array([[2.3, 1.1, -0.9, 4.2, 1.8, 1.5, 0.3],
                            [-8.0, -4.0, -1.1, 4.6, 2.0, 1.6, 1.9],
                            [9.0, 5.0, -1.0, 3.9, 1.6, 1.56, -2.8]], np.float32)

    def test_standup_iou(self):
        a = np.array([[0, 0, 0, 4, 2, 1.5, 0.0]])
        b = np.array([[1, 0, 0, 4, 2, 1.5, 0.0], [0, 0, 0, 4, 2, 1.5, math.pi / 2]])
        iou = targets.rect_iou(targets.standup(a), targets.standup(b))
        np.testing.assert_allclose(iou, [[6 / 10, 4 / 12]], atol=1e-9)

    def test_targets_decode_back_to_the_gt(self):
        t = targets.anchor_targets(self.anchors.numpy(), self.gt)
        self.assertGreaterEqual(t["pos"].sum(), len(self.gt))  # each GT has its best anchor
        self.assertFalse(((t["pos"] > 0) & (t["neg"] > 0)).any())
        reg = torch.from_numpy(t["reg"]).permute(2, 0, 1)[None]
        boxes = delta_to_boxes3d(reg, self.anchors).numpy()       # hwl
        pos = t["pos"].reshape(-1) > 0
        dec = boxes[pos][:, [0, 1, 2, 5, 4, 3, 6]]
        for d in dec:  # every positive decodes to one of the GT boxes exactly
            err = np.abs(self.gt[:, :6] - d[:6]).max(1)
            self.assertLess(err.min(), 1e-4)
        # The direction bins make postprocess recover the GT yaw (mod 2 pi).
        logits = torch.full((1, 2, self.h, self.w), -9.0)
        pos = t["pos"].transpose(2, 0, 1).reshape(-1) > 0
        logits.view(-1)[:] = torch.from_numpy(np.where(pos, 9.0, -9.0))
        onehot = np.eye(2, dtype=np.float32)[t["dir"]].reshape(self.h, self.w, 4)
        dirm = torch.from_numpy(onehot).permute(2, 0, 1)[None] * 5
        out, scores, keep = postprocess(logits, reg, dirm, self.anchors)
        self.assertEqual(len(keep), len(self.gt))
        for box in out[keep]:
            i = np.abs(self.gt[:, :2] - box[:2]).sum(1).argmin()
            self.assertAlmostEqual(math.cos(box[6] - self.gt[i, 6]), 1.0, places=4)

    def test_losses(self):
        t = {k: torch.from_numpy(v)
             for k, v in targets.anchor_targets(self.anchors.numpy(), self.gt).items()}
        reg = torch.from_numpy(t["reg"].numpy()).permute(2, 0, 1)[None]
        cls = (t["pos"].permute(2, 0, 1)[None] * 2 - 1) * 20
        onehot = torch.nn.functional.one_hot(t["dir"], 2).float().reshape(self.h, self.w, 4)
        dirm = onehot.permute(2, 0, 1)[None] * 30
        perfect = losses.detection_loss(cls, reg, dirm, t)
        for k, v in perfect.items():
            self.assertLess(float(v), 1e-4, k)
        bad = losses.detection_loss(-cls, reg + 1, -dirm, t)
        for k, v in bad.items():
            self.assertGreater(float(v), 0.1, k)
        # Smooth L1 with sigma 3: quadratic below 1/9, linear above.
        x = torch.tensor([0.05, 1.0])
        np.testing.assert_allclose(losses.smooth_l1(x, 3.0).numpy(),
                                   [0.5 * 9 * 0.05 ** 2, 1 - 0.5 / 9], rtol=1e-6)
        # Focal loss: alpha 0.25 on positives, (1 - p)^2 modulation.
        f = losses.sigmoid_focal(torch.tensor([0.0]), torch.tensor([1.0]), torch.tensor([1.0]))
        self.assertAlmostEqual(float(f), 0.25 * 0.25 * math.log(2), places=6)


if __name__ == "__main__":
    unittest.main()
