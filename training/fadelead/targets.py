"""Anchor targets as OpenCOOD's PointPillars (VoxelPostprocessor.generate_label).

Assignment by the IoU of the axis-aligned BEV "standup" boxes (the enclosing rectangle of each
box's rotated footprint), which is what OpenCOOD's generate_label computes (corner2d_to_standup
+ bbox_overlaps), not the rotated polygon IoU: an anchor is positive when its IoU with a GT box
is > pos_threshold (0.6), and every GT box's best anchor (IoU > 0) is positive too; negative
when its IoU with every GT box is < neg_threshold (0.45); the best anchors are never negative.
The rectangles' IoU here has no "+1" pixel term (the boxes are in metres).

Regression targets (hwl order, per anchor (x, y, z, h, w, l, yaw)):
  dx = (x - x_a) / d_a, dy = (y - y_a) / d_a with d_a = sqrt(w_a^2 + l_a^2), dz = (z - z_a) / h_a,
  dh, dw, dl = log(h / h_a), log(w / w_a), log(l / l_a), dyaw = yaw - yaw_a
(the inverse of reference.delta_to_boxes3d). Direction bins as HEAL's get_direction_target:
bin = floor(limit_period(yaw - dir_offset, 0, 2 pi) / (2 pi / bins)), the decoding in
reference.postprocess.
"""

import math

import numpy as np


def standup(boxes):
    """(N, 7) boxes (x, y, z, l, w, h, yaw) -> (N, 4) enclosing BEV rectangles x0, y0, x1, y1."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    c, s = np.abs(np.cos(b[:, 6])), np.abs(np.sin(b[:, 6]))
    hx = 0.5 * (b[:, 3] * c + b[:, 4] * s)
    hy = 0.5 * (b[:, 3] * s + b[:, 4] * c)
    return np.stack([b[:, 0] - hx, b[:, 1] - hy, b[:, 0] + hx, b[:, 1] + hy], -1)


def rect_iou(a, b):
    """IoU matrix (N, M) of axis-aligned rectangles."""
    lo = np.maximum(a[:, None, :2], b[None, :, :2])
    hi = np.minimum(a[:, None, 2:], b[None, :, 2:])
    iw, ih = np.clip(hi - lo, 0, None).transpose(2, 0, 1)
    inter = iw * ih
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-12)


def anchors_xyzlwh(anchors):
    """reference.make_anchors' (H, W, A, 7) hwl anchors as (H*W*A, 7) (x, y, z, l, w, h, yaw)."""
    a = np.asarray(anchors, dtype=np.float64).reshape(-1, 7)
    return a[:, [0, 1, 2, 5, 4, 3, 6]]


def anchor_targets(anchors, gt, pos_threshold=0.6, neg_threshold=0.45, dir_offset=0.7853,
                   num_bins=2):
    """anchors (H, W, A, 7) hwl (numpy or torch), gt (n, 7) (x, y, z, l, w, h, yaw).
    Returns dict of numpy arrays: pos, neg (H, W, A) float32, reg (H, W, A * 7) float32,
    dir (H, W, A) int64 (the bin of the matched GT; 0 elsewhere)."""
    anchors = np.asarray(anchors, dtype=np.float64)
    h, w, na, _ = anchors.shape
    flat = anchors.reshape(-1, 7)
    pos = np.zeros(h * w * na, np.float32)
    neg = np.ones(h * w * na, np.float32)
    reg = np.zeros((h * w * na, 7), np.float32)
    dirt = np.zeros(h * w * na, np.int64)
    gt = np.asarray(gt, dtype=np.float64).reshape(-1, 7)
    if len(gt):
        iou = rect_iou(standup(anchors_xyzlwh(flat)), standup(gt))  # (HWA, n)
        best = iou.argmax(0)
        has_best = iou[best, np.arange(len(gt))] > 0
        id_best, id_best_gt = best[has_best], np.arange(len(gt))[has_best]
        id_pos, id_pos_gt = np.nonzero(iou > pos_threshold)
        neg = (iou < neg_threshold).all(1).astype(np.float32)
        id_pos = np.concatenate([id_pos, id_best])
        id_pos_gt = np.concatenate([id_pos_gt, id_best_gt])
        id_pos, first = np.unique(id_pos, return_index=True)
        id_pos_gt = id_pos_gt[first]
        pos[id_pos] = 1
        neg[id_best] = 0
        neg[id_pos] = 0
        a, g = flat[id_pos], gt[id_pos_gt]
        diag = np.sqrt(a[:, 4] ** 2 + a[:, 5] ** 2)
        reg[id_pos] = np.stack([(g[:, 0] - a[:, 0]) / diag, (g[:, 1] - a[:, 1]) / diag,
                                (g[:, 2] - a[:, 2]) / a[:, 3], np.log(g[:, 5] / a[:, 3]),
                                np.log(g[:, 4] / a[:, 4]), np.log(g[:, 3] / a[:, 5]),
                                g[:, 6] - a[:, 6]], -1)
        period = 2 * math.pi / num_bins
        rot = g[:, 6] - dir_offset
        rot = rot - np.floor(rot / (2 * math.pi)) * 2 * math.pi
        dirt[id_pos] = np.clip(np.floor(rot / period).astype(np.int64), 0, num_bins - 1)
    return {"pos": pos.reshape(h, w, na), "neg": neg.reshape(h, w, na),
            "reg": reg.reshape(h, w, na * 7), "dir": dirt.reshape(h, w, na)}


def center_target(center, use="footprint"):
    """The L_ctr target from the export's centre mask (uint8 bits): "footprint" = cells inside
    a target box or holding its centre (bits 0 | 1), "centre" = bit 0 only."""
    bits = 3 if use == "footprint" else 1
    return ((np.asarray(center) & bits) != 0).astype(np.float32)
