#!/usr/bin/python3
"""Writer of the golden files of FadeLink's learned modules (tests/testdata/model).

Run with Debian's interpreter (its python3-torch 1.13 CPU imports only there):

    /usr/bin/python3 tests/python/make_golden_model.py [--out tests/testdata/model]

The modules are the PyTorch references in training/fadelead/reference.py (their definitions,
which the C++ side (fadelink::core) reproduces, are documented there), the box geometry and AP in
training/fadelead/boxes.py and the safetensors writer in training/fadelead/safetensors_io.py; the
training code trains the same modules. Each golden file holds the module's weights (state_dict
names, no prefix), its inputs ("input.*") and its outputs ("output.*").
"""

import argparse
import os
import sys

import numpy as np
import torch

_HERE = os.path.dirname(os.path.abspath(__file__))
# Installed: the fadelead package next to this script; source tree: training/.
sys.path.insert(0, os.path.join(_HERE, "..", "..", "training"))
sys.path.insert(0, _HERE)

# Re-exported for make_golden_ops.py and bench/python/model_peer.py.
from fadelead.boxes import evaluate_ap, rotated_iou  # noqa: E402
from fadelead.reference import (ConfidenceGenerator, DetectionHead, Faf, Fca,  # noqa: E402,F401
                                gaussian_smooth, make_anchors, max_fusion, postprocess,
                                refine_confidence, warp_affine)
from fadelead.model import BaseBEVBackbone, attention_fusion  # noqa: E402
from fadelead.safetensors_io import np32, write_safetensors  # noqa: E402,F401

__all__ = ["ConfidenceGenerator", "DetectionHead", "Faf", "Fca", "gaussian_smooth",
           "make_anchors", "max_fusion", "np32", "postprocess", "refine_confidence",
           "warp_affine", "write_safetensors"]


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


def randomize_batch_norms(module, gen):
    """Eval-mode BNs with non-trivial statistics and affine parameters (folded by the C++ loader)."""
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                n = m.num_features
                m.weight.copy_(1 + 0.3 * torch.randn(n, generator=gen))
                m.bias.copy_(0.2 * torch.randn(n, generator=gen))
                m.running_mean.copy_(0.3 * torch.randn(n, generator=gen))
                m.running_var.copy_(0.5 + torch.rand(n, generator=gen))
    module.eval()


def golden_backbone(out, gen):
    """BaseBEVBackbone + shrink_conv + ReLU (model.py's encode) for two layouts: OpenCOOD's
    (strides 1, 2) and one with a strided first block and three deblocks (strides 2, 1, 2);
    tensors "<case>.backbone.*", "<case>.shrink_conv.*", "<case>.input", "<case>.output"."""
    cases = {  # name: (C_in, H, W, backbone config, C)
        "a": (8, 12, 20, {"layer_nums": [1, 2], "layer_strides": [1, 2], "num_filters": [8, 12],
                          "upsample_strides": [1, 2], "num_upsample_filters": [6, 10]}, 16),
        "b": (5, 16, 24, {"layer_nums": [0, 1, 1], "layer_strides": [2, 1, 2],
                          "num_filters": [6, 8, 8], "upsample_strides": [2, 2, 4],
                          "num_upsample_filters": [4, 4, 6]}, 8),
    }
    t = {}
    for name, (c_in, h, w, cfg, c) in cases.items():
        backbone = BaseBEVBackbone(cfg, c_in)
        shrink = torch.nn.Conv2d(backbone.out_channels, c, 1)
        randomize_batch_norms(backbone, gen)
        x = torch.relu(torch.randn(1, c_in, h, w, generator=gen))  # BEV-like: non-negative
        with torch.no_grad():
            y = torch.relu(shrink(backbone(x)))
        t.update({f"{name}.backbone.{k}": v for k, v in state(backbone).items()
                  if not k.endswith("num_batches_tracked")})
        t.update({f"{name}.shrink_conv.{k}": v for k, v in state(shrink).items()})
        t[f"{name}.input"], t[f"{name}.output"] = np32(x[0]), np32(y[0])
    write_safetensors(os.path.join(out, "backbone.safetensors"), t,
                      {"module": "BevBackbone", "cases": ",".join(cases)})


def golden_attention(out, gen, c, h, w, neighbours):
    """Where2comm's per-cell attention fusion (model.py attention_fusion); the neighbours' maps
    are zero off a few sent cells, as after the scatter."""
    ego = torch.randn(1, c, h, w, generator=gen)
    masks = sparse_masks(gen, neighbours, h, w, 0.3)
    shared = torch.randn(neighbours, c, h, w, generator=gen) * 1.5 * masks
    with torch.no_grad():
        fused = attention_fusion(torch.cat([ego, shared], 0))
    write_safetensors(os.path.join(out, "attention.safetensors"),
                      {"input.ego": np32(ego[0]), "input.shared": np32(shared),
                       "output.fused": np32(fused[0])}, {"module": "AttentionFusion"})


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=os.path.join(_HERE, "..", "testdata", "model"))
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
    # Their own generator, so the files above stay byte-identical.
    learned = torch.Generator().manual_seed(16)
    golden_backbone(args.out, learned)
    golden_attention(args.out, learned, 16, 12, 20, neighbours=3)
    print("wrote", sorted(os.listdir(args.out)), "AP", ap)


if __name__ == "__main__":
    main()
