#!/usr/bin/python3
"""PyTorch reference of FadeLink's learned modules and writer of their golden files.

Run with Debian's interpreter (its python3-torch 1.13 CPU imports only there):

    /usr/bin/python3 tests/python/make_golden_model.py [--out tests/testdata/model]

Every module below is the definition the C++ side (fadelink::core) reproduces; the tensor names
of each module's state_dict are the names the C++ loaders read. Each golden file holds the
module's weights (state_dict names, no prefix), its inputs ("input.*") and its outputs
("output.*"), written as safetensors by this script (no safetensors package on Debian):
8-byte little-endian header length, JSON header, raw little-endian data, tensors ordered by
element size so every tensor is aligned to it.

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
  * Detection head (OpenCOOD PointPillars): cls_head Conv2d(C, 2, 1), reg_head Conv2d(C, 14, 1),
    dir_head Conv2d(C, 4, 1); anchors per cell (yaw 0, 90 deg), l 3.9, w 1.6, h 1.56, z -1,
    centred on the grid's cell centres; OpenCOOD's delta_to_boxes3d, the HEAL direction
    classifier (dir_offset 0.7853, 2 bins), score = sigmoid > 0.2, rotated BEV NMS IoU > 0.15
    removes (top 1000 by score first).
  * warp_affine / gaussian_smooth: the core ops' references; their golden files are written by
    make_golden_ops.py, which imports them from here.
  * AP: OpenCOOD eval_utils (greedy per-frame matching in score order, each GT matched once,
    global score sort, VOC all-point AP). Sorts are stable (ties keep input order).
"""

import argparse
import json
import math
import os
import struct

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F


# ----------------------------------------------------------------------------- safetensors
_DTYPES = {np.dtype(np.float32): "F32", np.dtype(np.int32): "I32", np.dtype(np.int64): "I64"}


def write_safetensors(path, tensors, metadata=None):
    """Writes {name: np.ndarray} as safetensors (data ordered by element size, then name)."""
    arrays = {k: np.ascontiguousarray(v) for k, v in tensors.items()}
    for name, a in arrays.items():
        if a.dtype not in _DTYPES:
            raise ValueError(f"{name}: unsupported dtype {a.dtype}")
    order = sorted(arrays, key=lambda k: (-arrays[k].dtype.itemsize, k))
    header = {}
    offset = 0
    for name in order:
        a = arrays[name]
        header[name] = {"dtype": _DTYPES[a.dtype], "shape": list(a.shape),
                        "data_offsets": [offset, offset + a.nbytes]}
        offset += a.nbytes
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    text = json.dumps(header, sort_keys=True, separators=(",", ":")).encode()
    text += b" " * ((8 - len(text) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for name in order:
            f.write(arrays[name].astype(arrays[name].dtype.newbyteorder("<"), copy=False).tobytes())


def np32(t):
    return t.detach().cpu().numpy().astype(np.float32)


# ----------------------------------------------------------------------------- modules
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


def box_corners_bev(box):
    """Counter-clockwise BEV corners of (x, y, z, l, w, h, yaw) in float64."""
    x, y, l, w, yaw = float(box[0]), float(box[1]), float(box[3]), float(box[4]), float(box[6])
    c, s = math.cos(yaw), math.sin(yaw)
    pts = []
    for dx, dy in ((l / 2, w / 2), (-l / 2, w / 2), (-l / 2, -w / 2), (l / 2, -w / 2)):
        pts.append((x + dx * c - dy * s, y + dx * s + dy * c))
    return pts


def polygon_area(pts):
    a = 0.0
    for i in range(len(pts)):
        x0, y0 = pts[i]
        x1, y1 = pts[(i + 1) % len(pts)]
        a += x0 * y1 - x1 * y0
    return abs(a) * 0.5


def clip_convex(subject, clip):
    """Sutherland-Hodgman: subject polygon clipped by a counter-clockwise convex polygon."""
    out = list(subject)
    for i in range(len(clip)):
        if not out:
            break
        ax, ay = clip[i]
        bx, by = clip[(i + 1) % len(clip)]
        ex, ey = bx - ax, by - ay
        inp, out = out, []
        for j in range(len(inp)):
            px, py = inp[j]
            qx, qy = inp[(j + 1) % len(inp)]
            sp = ex * (py - ay) - ey * (px - ax)
            sq = ex * (qy - ay) - ey * (qx - ax)
            if sp >= 0:
                out.append((px, py))
            if (sp >= 0) != (sq >= 0):
                t = sp / (sp - sq)
                out.append((px + t * (qx - px), py + t * (qy - py)))
    return out


def rotated_iou(a, b):
    pa, pb = box_corners_bev(a), box_corners_bev(b)
    inter = clip_convex(pa, pb)
    ia = polygon_area(inter) if len(inter) >= 3 else 0.0
    union = polygon_area(pa) + polygon_area(pb) - ia
    return ia / union if union > 0 else 0.0


def stable_desc(scores):
    return np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")


def nms_rotated(boxes, scores, threshold, top=1000):
    order = list(stable_desc(scores)[:top])
    keep = []
    while order:
        i = order.pop(0)
        keep.append(i)
        order = [j for j in order if not rotated_iou(boxes[i], boxes[j]) > threshold]
    return keep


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


def voc_ap(rec, prec):
    mrec = [0.0] + list(rec) + [1.0]
    mpre = [0.0] + list(prec) + [0.0]
    for i in range(len(mpre) - 2, -1, -1):
        mpre[i] = max(mpre[i], mpre[i + 1])
    ap = 0.0
    for i in range(1, len(mrec)):
        if mrec[i] != mrec[i - 1]:
            ap += (mrec[i] - mrec[i - 1]) * mpre[i]
    return ap


def evaluate_ap(frames, thresholds=(0.3, 0.5, 0.7)):
    """frames: list of (det_boxes (N,7), det_scores (N,), gt_boxes (M,7)) -> {thr: AP}."""
    result = {}
    for thr in thresholds:
        tps, fps, scs, gt_total = [], [], [], 0
        for det, score, gt in frames:
            gt_total += len(gt)
            remaining = list(range(len(gt)))
            for i in stable_desc(score):
                ious = [rotated_iou(det[i], gt[g]) for g in remaining]
                if not ious or max(ious) < thr:
                    tps.append(0)
                    fps.append(1)
                else:
                    tps.append(1)
                    fps.append(0)
                    remaining.pop(int(np.argmax(ious)))
                scs.append(float(score[i]))
        order = stable_desc(scs)
        tp = np.cumsum(np.asarray(tps, dtype=np.int64)[order]) if tps else np.zeros(0)
        fp = np.cumsum(np.asarray(fps, dtype=np.int64)[order]) if fps else np.zeros(0)
        if gt_total == 0:
            result[thr] = 0.0
            continue
        rec = [float(t) / gt_total for t in tp]
        prec = [float(t) / (f + t) for t, f in zip(tp, fp)]
        result[thr] = voc_ap(rec, prec)
    return result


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


# ----------------------------------------------------------------------------- goldens
def state(module):
    return {k: np32(v) for k, v in module.state_dict().items()}


def sparse_masks(gen, n, h, w, fraction):
    """n binary masks, each with `fraction` of the cells set in a few blobs."""
    masks = torch.zeros(n, 1, h, w)
    for j in range(n):
        k = max(1, int(fraction * h * w))
        cells = torch.randperm(h * w, generator=gen)[:k]
        masks[j, 0].view(-1)[cells] = 1
    return masks


def golden_confidence(out, gen, c, h, w):
    m = ConfidenceGenerator(c)
    feats = torch.randn(1, c, h, w, generator=gen)
    with torch.no_grad():
        conf = m(feats)
        smooth = gaussian_smooth(conf)
    density = torch.randint(0, 40, (1, 1, h, w), generator=gen).float()
    refined = refine_confidence(conf, density)
    t = state(m)
    t.update({"input.features": np32(feats[0]), "input.density": np32(density[0]),
              "output.confidence": np32(conf[0]), "output.smoothed": np32(smooth[0]),
              "output.refined": np32(refined[0])})
    write_safetensors(os.path.join(out, "confidence.safetensors"), t,
                      {"module": "ConfidenceGenerator", "kernel": 5, "sigma": 1.0})


def golden_fca(out, gen, c, h, w, heads, points):
    m = Fca(c, heads, points)
    with torch.no_grad():
        # Offsets of a few cells (some points leave the map) and peaked attention, so the test
        # exercises the zero padding and the bias weighting.
        m.sampling_offsets.weight.mul_(4.0)
        m.sampling_offsets.bias.copy_(torch.randn(heads * points * 2, generator=gen) * 3.0)
        m.attention_weights.weight.mul_(3.0)
    feats = torch.randn(1, c, h, w, generator=gen)
    n = max(1, h * w // 10)
    cells = torch.randperm(h * w, generator=gen)[:n]
    # Border cells included so samples fall outside the map.
    cells[0], cells[1] = 0, h * w - 1
    cells = torch.unique(cells)
    with torch.no_grad():
        result = m(feats, cells)
    t = state(m)
    t.update({"input.features": np32(feats[0]), "input.cells": cells.numpy().astype(np.int32),
              "output.features": np32(result[0])})
    write_safetensors(os.path.join(out, "fca.safetensors"), t,
                      {"module": "Fca", "heads": heads, "points": points})


def golden_faf(out, gen, c, h, w, neighbours):
    m = Faf(c)
    with torch.no_grad():
        for ln in (m.ln_r, m.ln_cat):  # non-trivial affine LN parameters
            ln.weight.copy_(1 + 0.2 * torch.randn(ln.weight.shape, generator=gen))
            ln.bias.copy_(0.1 * torch.randn(ln.bias.shape, generator=gen))
    ego = torch.randn(1, c, h, w, generator=gen)
    masks = sparse_masks(gen, neighbours, h, w, 0.06)
    masks[0, 0, 0, 0] = 1  # a corner cell: the 3x3 conv reaches the zero padding
    masks[1, 0, h - 1, w - 1] = 0.5  # a fractional (warped) mask value
    shared = torch.randn(neighbours, c, h, w, generator=gen) * masks
    with torch.no_grad():
        fused = m(ego, shared, masks)
        maxed = max_fusion(ego, shared)
    t = state(m)
    t.update({"input.ego": np32(ego[0]), "input.shared": np32(shared[:, :, :, :]),
              "input.masks": np32(masks[:, 0]), "output.fused": np32(fused[0]),
              "output.max_fused": np32(maxed[0])})
    write_safetensors(os.path.join(out, "faf.safetensors"), t, {"module": "Faf"})


TEST_GRID = {"x_min": -16.0, "y_min": -9.6, "x_max": 16.0, "y_max": 9.6, "voxel": 0.4, "ds": 4}


def golden_detection(out, gen, c, h, w):
    m = DetectionHead(c)
    with torch.no_grad():
        m.reg_head.weight.mul_(0.3)
        m.reg_head.bias.zero_()
        m.cls_head.bias.fill_(-1.3)
    feats = torch.randn(1, c, h, w, generator=gen)
    anchors = make_anchors(TEST_GRID, h, w)
    with torch.no_grad():
        cls, reg, dirm = m(feats)
        boxes, scores, keep = postprocess(cls, reg, dirm, anchors)
        boxes_nodir, scores_nodir, keep_nodir = postprocess(cls, reg, None, anchors)
    t = state(m)
    t.update({"input.features": np32(feats[0]), "output.cls": np32(cls[0]),
              "output.reg": np32(reg[0]), "output.dir": np32(dirm[0]),
              "output.candidates": boxes, "output.candidate_scores": scores,
              "output.kept": np.asarray(keep, dtype=np.int32),
              "output.boxes": boxes[keep], "output.scores": scores[keep],
              "output.nodir_candidates": boxes_nodir,
              "output.nodir_kept": np.asarray(keep_nodir, dtype=np.int32)})
    write_safetensors(os.path.join(out, "detection.safetensors"), t,
                      dict(module="DetectionHead", **{k: str(v) for k, v in TEST_GRID.items()}))


def golden_ap(out, rng):
    """Frames of GT cars and detections: jittered GT, misses, false positives, score ties."""
    frames = []
    for f in range(6):
        g = rng.integers(2, 9)
        gt = np.zeros((g, 7), dtype=np.float32)
        gt[:, 0] = rng.uniform(-40, 40, g)
        gt[:, 1] = rng.uniform(-20, 20, g)
        gt[:, 2] = -1.0
        gt[:, 3] = rng.uniform(3.5, 4.8, g)
        gt[:, 4] = rng.uniform(1.6, 2.1, g)
        gt[:, 5] = 1.56
        gt[:, 6] = rng.uniform(-np.pi, np.pi, g)
        dets, scores = [], []
        for i in range(g):
            for _ in range(rng.integers(0, 3)):  # 0 (a miss), 1 or 2 (a duplicate) detections
                d = gt[i].copy()
                d[0:2] += rng.normal(0, 0.3, 2)
                d[3:5] *= rng.uniform(0.85, 1.15, 2)
                d[6] += rng.normal(0, 0.15)
                dets.append(d)
                scores.append(rng.uniform(0.2, 1.0))
        for _ in range(rng.integers(0, 4)):  # false positives
            d = gt[0].copy()
            d[0:2] = rng.uniform(-40, 40, 2)
            dets.append(d)
            scores.append(rng.uniform(0.2, 0.7))
        if f == 2 and dets:
            scores[-1] = scores[0]  # a score tie
        frames.append((np.asarray(dets, dtype=np.float32).reshape(-1, 7),
                       np.asarray(scores, dtype=np.float32), gt))
    ap = evaluate_ap(frames)
    t = {}
    for f, (det, score, gt) in enumerate(frames):
        t[f"input.frame{f}.det"] = det
        t[f"input.frame{f}.score"] = score
        t[f"input.frame{f}.gt"] = gt
    # AP as float32 for the file plus exact float64 decimal text in the metadata.
    t["output.ap"] = np.asarray([ap[0.3], ap[0.5], ap[0.7]], dtype=np.float32)
    # Box pairs for the IoU alone: overlapping at random angles, identical, disjoint, nested.
    a = np.tile(np.asarray([0, 0, -1, 4.0, 1.8, 1.56, 0], dtype=np.float32), (40, 1))
    b = a.copy()
    a[:, 6] = rng.uniform(-np.pi, np.pi, 40)
    b[:, 0:2] = rng.normal(0, 1.5, (40, 2))
    b[:, 3] *= rng.uniform(0.6, 1.4, 40)
    b[:, 6] = rng.uniform(-np.pi, np.pi, 40)
    b[1] = a[1]                       # identical: IoU 1
    b[2, 0] = 10.0                    # disjoint: IoU 0
    b[3] = a[3]
    b[3, 3:5] *= 0.5                  # nested: area ratio
    b[4] = a[4]
    b[4, 6] += np.float32(np.pi / 2)  # same centre, crossed
    t["input.iou_a"], t["input.iou_b"] = a, b
    t["output.iou"] = np.asarray([rotated_iou(x, y) for x, y in zip(a, b)], dtype=np.float32)
    write_safetensors(os.path.join(out, "ap.safetensors"), t,
                      {"module": "ApEvaluator", "frames": len(frames),
                       "ap30": repr(ap[0.3]), "ap50": repr(ap[0.5]), "ap70": repr(ap[0.7])})
    return ap


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=os.path.join(here, "..", "testdata", "model"))
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    torch.manual_seed(20260913)
    gen = torch.Generator().manual_seed(4)
    c, h, w = 32, 12, 20
    golden_confidence(args.out, gen, c, h, w)
    golden_fca(args.out, gen, c, h, w, heads=4, points=4)
    golden_faf(args.out, gen, c, h, w, neighbours=3)
    golden_detection(args.out, gen, c, h, w)
    ap = golden_ap(args.out, np.random.default_rng(7))
    print("wrote", sorted(os.listdir(args.out)), "AP", ap)


if __name__ == "__main__":
    main()
