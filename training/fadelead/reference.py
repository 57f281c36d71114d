"""PyTorch reference of the learned modules FadeLink's C++ runtime (fadelink::core) runs.

Every module here is the definition the C++ side reproduces; the tensor names of each module's
state_dict are the names the C++ loaders read (with the prefix the agents add: "confidence.",
"fca.", "faf.", "head.", "compressor."). tests/python/make_golden_model.py writes golden files
from these modules; training/fadelead/model.py trains them.

Definitions (fixed here and in the C++ headers):
  * ConfidenceGenerator: conv = Conv2d(C, A, 1); conf = max_a sigmoid(conv(F)); optionally
    Where2Comm's fixed Gaussian (k 5, sigma 1, weight 1/(2 pi sigma) exp(-(x^2+y^2)/(2 sigma^2)),
    not normalised, zero padding 2). The kernel is a non-persistent buffer: not in state_dict.
  * refine_confidence: C' = (1 - (D - min D) / (max D - min D)) * C; when max D == min D the
    density carries no prior and C' = C.
  * FCA: single-scale MSDeformAttn (value_proj, sampling_offsets, attention_weights, output_proj,
    all nn.Linear over channels). Queries are the given cells; the query vector is F at the
    cell (no positional embedding); reference point = cell centre ((x + 0.5) / W, (y + 0.5) / H);
    sampling offsets are in cells (divided by (W, H) as MSDeformAttn's offset_normalizer);
    softmax over the points of each head; grid_sample(bilinear, zeros, align_corners=False) of
    value_proj(F) over the whole map; output_proj; F[:, cell] += result (computed from the
    unmodified F for all queries). Heads split channels in order: head h owns channels
    [h * C / heads, (h + 1) * C / heads).
  * FAF (paper IV-D): LN = nn.LayerNorm over channels at every cell (eps 1e-5), Proj = 1x1
    conv, Conv = 3x3 conv with padding 1:
        F_r    = proj_r(ln_r(max_j F_sh_j)),  M = max_j M_j
        F_merge= conv(proj_cat(ln_cat(cat[F_ego, F_r])))
        F_fused= F_ego + proj_out(F_merge * F_r * M)
  * Max fusion ("w/o FAF"): max over [F_ego, F_sh_1, ..., F_sh_N] element-wise, zeros of
    non-shared cells included, as OpenCOOD's MaxFusion (torch.max over the stacked agents).
  * NaiveCompressor (OpenCOOD naive_compress.py; core/model/src/compressor.cc folds its BNs at load):
    encoder = [Conv2d(C, C', 3, pad 1), BN(eps 1e-3), ReLU]; decoder = [Conv2d(C', C, 3, pad 1),
    BN, ReLU, Conv2d(C, C, 3, pad 1), BN, ReLU] (state_dict: encoder.{0,1}, decoder.{0,1,3,4}).
  * Detection head (OpenCOOD PointPillars): cls_head Conv2d(C, 2, 1), reg_head Conv2d(C, 14, 1),
    dir_head Conv2d(C, 4, 1); anchors per cell (yaw 0, 90 deg), l 3.9, w 1.6, h 1.56, z -1,
    centred on the grid's cell centres; OpenCOOD's delta_to_boxes3d, the HEAL direction
    classifier (dir_offset 0.7853, 2 bins), score = sigmoid > 0.2, rotated BEV NMS IoU > 0.15
    removes (top 1000 by score first).
  * warp_affine / gaussian_smooth: the core ops' references (tests/python/make_golden_ops.py).
"""

import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from .boxes import nms_rotated
from .safetensors_io import np32


def layer_norm_channels(ln, x):
    """nn.LayerNorm(C) applied at every cell of an N x C x H x W map."""
    return ln(x.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)


def gaussian_kernel(k=5, sigma=1.0):
    c = k // 2
    y, x = np.mgrid[-c:k - c, -c:k - c]
    return (1.0 / (2 * np.pi * sigma) * np.exp(-(x ** 2 + y ** 2) / (2 * sigma ** 2))).astype(
        np.float32)


def gaussian_smooth(plane, k=5, sigma=1.0):
    """Where2Comm's smoothing of a 1 x 1 x H x W map."""
    w = torch.from_numpy(gaussian_kernel(k, sigma))[None, None]
    return F.conv2d(plane, w, padding=(k - 1) // 2)


class ConfidenceGenerator(nn.Module):
    def __init__(self, channels, anchors=2, smooth=False, k=5, sigma=1.0):
        super().__init__()
        self.conv = nn.Conv2d(channels, anchors, 1)
        self.smooth, self.k, self.sigma = smooth, k, sigma

    def forward(self, feats):  # 1 x C x H x W -> 1 x 1 x H x W
        conf = self.conv(feats).sigmoid().max(dim=1, keepdim=True)[0]
        return gaussian_smooth(conf, self.k, self.sigma) if self.smooth else conf


def refine_confidence(conf, density):
    lo, hi = density.min(), density.max()
    if hi == lo:
        return conf.clone()
    return (1 - (density - lo) / (hi - lo)) * conf


class Fca(nn.Module):
    """Single-scale MSDeformAttn with queries at the given cells, added back into F."""

    def __init__(self, channels, heads=8, points=4):
        super().__init__()
        assert channels % heads == 0
        self.heads, self.points = heads, points
        self.value_proj = nn.Linear(channels, channels)
        self.sampling_offsets = nn.Linear(channels, heads * points * 2)
        self.attention_weights = nn.Linear(channels, heads * points)
        self.output_proj = nn.Linear(channels, channels)

    def forward(self, feats, cells):  # feats 1 x C x H x W, cells (n,) long (flat y * W + x)
        _, c, h, w = feats.shape
        n = cells.shape[0]
        flat = feats[0].reshape(c, h * w).t()                       # HW x C
        query = flat[cells]                                         # n x C
        value = self.value_proj(flat).t().reshape(self.heads, c // self.heads, h, w)
        off = self.sampling_offsets(query).view(n, self.heads, self.points, 2)
        attn = self.attention_weights(query).view(n, self.heads, self.points).softmax(-1)
        ys = torch.div(cells, w, rounding_mode="floor")
        xs = cells - ys * w
        ref = torch.stack([(xs.float() + 0.5) / w, (ys.float() + 0.5) / h], -1)
        loc = ref[:, None, None, :] + off / torch.tensor([w, h], dtype=torch.float32)
        grid = (2 * loc - 1).permute(1, 0, 2, 3)                   # heads x n x points x 2
        sampled = F.grid_sample(value, grid, mode="bilinear", padding_mode="zeros",
                                align_corners=False)                # heads x C/h x n x points
        out = (sampled * attn.permute(1, 0, 2)[:, None]).sum(-1)     # heads x C/h x n
        out = self.output_proj(out.reshape(c, n).t())               # n x C
        result = feats.clone()
        result[0, :, ys, xs] += out.t()
        return result


class Faf(nn.Module):
    def __init__(self, channels):
        super().__init__()
        self.ln_r = nn.LayerNorm(channels)
        self.proj_r = nn.Conv2d(channels, channels, 1)
        self.ln_cat = nn.LayerNorm(2 * channels)
        self.proj_cat = nn.Conv2d(2 * channels, channels, 1)
        self.conv = nn.Conv2d(channels, channels, 3, padding=1)
        self.proj_out = nn.Conv2d(channels, channels, 1)

    def forward(self, ego, shared, masks):  # 1xCxHxW, NxCxHxW, Nx1xHxW
        f_r = self.proj_r(layer_norm_channels(self.ln_r, shared.max(0, keepdim=True)[0]))
        m = masks.max(0, keepdim=True)[0]
        merge = self.conv(self.proj_cat(layer_norm_channels(self.ln_cat,
                                                            torch.cat([ego, f_r], 1))))
        return ego + self.proj_out(merge * f_r * m)


def max_fusion(ego, shared):
    return torch.cat([ego, shared], 0).max(0, keepdim=True)[0]


class DetectionHead(nn.Module):
    def __init__(self, channels, anchors=2, with_dir=True):
        super().__init__()
        self.cls_head = nn.Conv2d(channels, anchors, 1)
        self.reg_head = nn.Conv2d(channels, 7 * anchors, 1)
        self.dir_head = nn.Conv2d(channels, 2 * anchors, 1) if with_dir else None

    def forward(self, feats):
        return (self.cls_head(feats), self.reg_head(feats),
                self.dir_head(feats) if self.dir_head is not None else None)


def make_anchors(grid, h, w, yaws=(0.0, 90.0), l=3.9, wa=1.6, ha=1.56, z=-1.0):
    """(H, W, A, 7) anchors in OpenCOOD's hwl order (x, y, z, h, w, l, yaw) at cell centres."""
    cell = grid["voxel"] * grid["ds"]
    xs = grid["x_min"] + (np.arange(w, dtype=np.float32) + 0.5) * cell
    ys = grid["y_min"] + (np.arange(h, dtype=np.float32) + 0.5) * cell
    cx, cy = np.meshgrid(xs.astype(np.float32), ys.astype(np.float32))
    a = np.zeros((h, w, len(yaws), 7), dtype=np.float32)
    for i, yaw in enumerate(yaws):
        a[:, :, i] = np.stack([cx, cy, np.full_like(cx, z), np.full_like(cx, ha),
                               np.full_like(cx, wa), np.full_like(cx, l),
                               np.full_like(cx, math.radians(yaw))], -1)
    return torch.from_numpy(a)


def limit_period(val, offset, period):
    return val - torch.floor(val / period + offset) * period


def delta_to_boxes3d(deltas, anchors):
    """OpenCOOD's decoding; deltas 1 x 14 x H x W, anchors H x W x 2 x 7 -> (HWA, 7) hwl."""
    d = deltas.permute(0, 2, 3, 1).reshape(-1, 7)
    a = anchors.reshape(-1, 7)
    diag = torch.sqrt(a[:, 4] ** 2 + a[:, 5] ** 2)
    boxes = torch.zeros_like(d)
    boxes[:, 0] = d[:, 0] * diag + a[:, 0]
    boxes[:, 1] = d[:, 1] * diag + a[:, 1]
    boxes[:, 2] = d[:, 2] * a[:, 3] + a[:, 2]
    boxes[:, 3:6] = torch.exp(d[:, 3:6]) * a[:, 3:6]
    boxes[:, 6] = d[:, 6] + a[:, 6]
    return boxes


def postprocess(cls, reg, dirm, anchors, score_threshold=0.2, nms_threshold=0.15,
                dir_offset=0.7853, num_bins=2):
    """Returns pre-NMS boxes (N, 7) as (x, y, z, l, w, h, yaw), their scores, and the kept rows."""
    prob = cls.sigmoid().permute(0, 2, 3, 1).reshape(-1)
    boxes = delta_to_boxes3d(reg, anchors)
    mask = prob > score_threshold
    boxes, scores = boxes[mask], prob[mask]
    if dirm is not None and boxes.shape[0] > 0:
        d = dirm.permute(0, 2, 3, 1).reshape(-1, num_bins)[mask]
        labels = torch.max(d, dim=-1)[1]
        period = 2 * np.pi / num_bins
        rot = limit_period(boxes[:, 6] - dir_offset, 0, period)
        boxes[:, 6] = rot + dir_offset + period * labels.to(d.dtype)
        boxes[:, 6] = limit_period(boxes[:, 6], 0.5, 2 * np.pi)
    # hwl -> (x, y, z, l, w, h, yaw)
    out = torch.stack([boxes[:, 0], boxes[:, 1], boxes[:, 2], boxes[:, 5], boxes[:, 4],
                       boxes[:, 3], boxes[:, 6]], -1)
    out_np, scores_np = np32(out), np32(scores)
    keep = nms_rotated(out_np, scores_np, nms_threshold)
    return out_np, scores_np, keep


def warp_affine(feats, t, cell_size):
    """OpenCOOD/HEAL warp of a 1 x C x H x W map by the 4x4 ego -> neighbour transform t."""
    _, c, h, w = feats.shape
    a = t[[0, 1]][:, [0, 1, 3]].clone()
    a[0, 1] = a[0, 1] * h / w
    a[1, 0] = a[1, 0] * w / h
    a[0, 2] = a[0, 2] / (cell_size * w) * 2
    a[1, 2] = a[1, 2] / (cell_size * h) * 2
    grid = F.affine_grid(a[None].float(), [1, c, h, w], align_corners=False)
    return F.grid_sample(feats, grid, mode="bilinear", padding_mode="zeros", align_corners=False)




class NaiveCompressor(nn.Module):
    """OpenCOOD's NaiveCompressor: C -> C' (3x3 conv, BN, ReLU) and back (two 3x3 conv blocks)."""

    def __init__(self, channels, compressed, eps=1e-3, momentum=0.01):
        super().__init__()
        self.encoder = nn.Sequential(
            nn.Conv2d(channels, compressed, 3, padding=1),
            nn.BatchNorm2d(compressed, eps=eps, momentum=momentum), nn.ReLU())
        self.decoder = nn.Sequential(
            nn.Conv2d(compressed, channels, 3, padding=1),
            nn.BatchNorm2d(channels, eps=eps, momentum=momentum), nn.ReLU(),
            nn.Conv2d(channels, channels, 3, padding=1),
            nn.BatchNorm2d(channels, eps=eps, momentum=momentum), nn.ReLU())

    def forward(self, x):
        return self.decoder(self.encoder(x))
