"""Losses of the paper's training configuration, in OpenCOOD's PointPillarLoss
form: sigmoid focal loss (alpha 0.25, gamma 2) with positive weight 2, weighted smooth-L1
(sigma 3) with the sin-difference encoding of yaw, weight 2, the direction classifier's cross
entropy, weight 0.2, each normalised by the number of positive anchors; and L_ctr, the BCE of
the confidence logits against the centre mask (mean over cells and agents).

As OpenCOOD's PointPillarLoss, every anchor that is not positive counts as a negative (the
targets' `neg` mask, IoU < 0.45, is not used to ignore the anchors in between)."""

import torch
import torch.nn.functional as F

LOSS_DEFAULTS = {"alpha": 0.25, "gamma": 2.0, "pos_weight": 2.0, "cls_weight": 1.0,
                 "sigma": 3.0, "reg_weight": 2.0, "dir_weight": 0.2, "ctr_weight": 1.0}


def sigmoid_focal(logits, targets, weights, alpha=0.25, gamma=2.0):
    p = torch.sigmoid(logits)
    alpha_w = targets * alpha + (1 - targets) * (1 - alpha)
    pt = targets * (1 - p) + (1 - targets) * p
    bce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    return alpha_w * pt.pow(gamma) * bce * weights


def smooth_l1(diff, sigma=3.0):
    beta = 1.0 / sigma ** 2
    a = diff.abs()
    return torch.where(a < beta, 0.5 * a ** 2 / beta, a - 0.5 * beta)


def add_sin_difference(pred, target):
    """OpenCOOD's encoding of the yaw residual: sin(a - b) = sin a cos b - cos a sin b."""
    p, t = pred.clone(), target.clone()
    p[..., 6] = torch.sin(pred[..., 6]) * torch.cos(target[..., 6])
    t[..., 6] = torch.cos(pred[..., 6]) * torch.sin(target[..., 6])
    return p, t


def detection_loss(cls, reg, dirm, targets, cfg=None):
    """cls 1 x A x H x W, reg 1 x 7A x H x W, dir 1 x 2A x H x W (or None); targets from
    targets.anchor_targets as tensors. Returns dict cls, reg, dir (scalars)."""
    c = dict(LOSS_DEFAULTS, **(cfg or {}))
    pos = targets["pos"].reshape(-1)
    n_pos = pos.sum().clamp(min=1.0)
    cls_w = (1 - pos + c["pos_weight"] * pos) / n_pos
    logits = cls[0].permute(1, 2, 0).reshape(-1)
    cls_loss = sigmoid_focal(logits, pos, cls_w, c["alpha"], c["gamma"]).sum() * c["cls_weight"]
    reg_w = pos / n_pos
    p = reg[0].permute(1, 2, 0).reshape(-1, 7)
    t = targets["reg"].reshape(-1, 7)
    p, t = add_sin_difference(p, t)
    reg_loss = (smooth_l1(p - t, c["sigma"]).sum(-1) * reg_w).sum() * c["reg_weight"]
    out = {"cls": cls_loss, "reg": reg_loss}
    if dirm is not None:
        d = dirm[0].permute(1, 2, 0).reshape(-1, 2)
        ce = F.cross_entropy(d, targets["dir"].reshape(-1), reduction="none")
        out["dir"] = (ce * reg_w).sum() * c["dir_weight"]
    return out


def center_loss(conf_logits, center_target, weight=1.0):
    """conf_logits A x 1 x H x W, center_target A x H x W in {0, 1}."""
    return F.binary_cross_entropy_with_logits(conf_logits[:, 0], center_target) * weight
