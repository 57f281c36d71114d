#!/usr/bin/python3
"""Writes ap_opencood.safetensors: a few frames of detections and ground truth, and the AP of
training/fadelead/boxes.py's evaluate_ap (OpenCOOD's eval_utils) on them at IoU 0.3 / 0.5 / 0.7,
with and without the global score sort, with and without OPV2V's range filter (x +-140.8 m,
y +-40 m). tests/model/evaluation_test.cc matches ApEvaluator against it.

Run from anywhere with Debian's python3 (numpy only): deterministic by its seed.
    /usr/bin/python3 tests/python/make_ap_opencood.py [--out tests/testdata/model]
"""

import argparse
import os
import sys

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(_HERE, "..", "..", "training"))

from fadelead.boxes import evaluate_ap  # noqa: E402
from fadelead.safetensors_io import write_safetensors  # noqa: E402

OPV2V_RANGE = (-140.8, 140.8, -40.0, 40.0)


def make_frames(rng, count):
    frames = []
    for _ in range(count):
        g = int(rng.integers(3, 8))
        gt = np.zeros((g, 7), dtype=np.float32)
        # Some boxes straddle or leave the range (x beyond 140.8 m, y beyond 40 m).
        gt[:, 0] = rng.uniform(-150, 150, g)
        gt[:, 1] = rng.uniform(-44, 44, g)
        gt[:, 2] = -1.0
        gt[:, 3] = rng.uniform(3.5, 4.8, g)
        gt[:, 4] = rng.uniform(1.6, 2.1, g)
        gt[:, 5] = 1.56
        gt[:, 6] = rng.uniform(-np.pi, np.pi, g)
        dets = []
        for i in range(g):
            for _ in range(rng.integers(0, 3)):  # a miss, a detection or a duplicate
                d = gt[i].copy()
                d[0:2] += rng.normal(0, 0.4, 2)
                d[3:5] *= rng.uniform(0.85, 1.15, 2)
                d[6] += rng.normal(0, 0.15)
                dets.append(d)
        for _ in range(rng.integers(1, 4)):  # false positives
            d = gt[0].copy()
            d[0:2] = (rng.uniform(-150, 150), rng.uniform(-44, 44))
            dets.append(d)
        frames.append((np.asarray(dets, dtype=np.float32).reshape(-1, 7), None, gt))
    # Distinct float32 scores over the whole run: OpenCOOD's np.argsort is not stable, so ties
    # would make its order (and AP) implementation-defined.
    total = sum(len(d) for d, _, _ in frames)
    scores = rng.permutation(np.linspace(0.21, 0.99, total)).astype(np.float32)
    assert len(np.unique(scores)) == total
    out, k = [], 0
    for det, _, gt in frames:
        out.append((det, scores[k:k + len(det)], gt))
        k += len(det)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(_HERE, "..", "testdata", "model"))
    out = parser.parse_args().out
    rng = np.random.default_rng(14)
    frames = make_frames(rng, 6)
    t, meta = {}, {"module": "ApEvaluator", "frames": str(len(frames)),
                   "range": ",".join(repr(v) for v in OPV2V_RANGE)}
    for f, (det, score, gt) in enumerate(frames):
        t[f"input.frame{f}.det"] = det
        t[f"input.frame{f}.score"] = score
        t[f"input.frame{f}.gt"] = gt
    for sort in ("global", "frame"):
        for ranged in (False, True):
            ap = evaluate_ap(frames, global_sort=sort == "global",
                             eval_range=OPV2V_RANGE if ranged else None)
            for thr in (0.3, 0.5, 0.7):
                key = f"ap_{sort}{'_range' if ranged else ''}_{int(round(thr * 100))}"
                meta[key] = repr(ap[thr])  # float64, exact
    for thr in ("30", "50", "70"):  # the fixture must separate the modes
        assert meta[f"ap_global_{thr}"] != meta[f"ap_frame_{thr}"], thr
        assert meta[f"ap_global_{thr}"] != meta[f"ap_global_range_{thr}"], thr
    write_safetensors(os.path.join(out, "ap_opencood.safetensors"), t, meta)
    for key in sorted(k for k in meta if k.startswith("ap_")):
        print(key, meta[key])


if __name__ == "__main__":
    main()
