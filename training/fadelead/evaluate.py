"""AP of a trained model on a split, OpenCOOD's way (opencood/utils/eval_utils.py): per frame, the ego's
detections (sigmoid > 0.2, rotated BEV NMS 0.15: reference.postprocess) matched greedily in
score order to the ego's target boxes by BEV polygon IoU, VOC all-point interpolation over the
pooled lists sorted globally by score (boxes.evaluate_ap), at IoU 0.3 / 0.5 / 0.7, with the
neighbours sending 1 / 5 / 10 % of their cells (top-k; no CBP at inference)."""

import argparse
import json
import os
import sys
import time

import numpy as np
import torch

from .boxes import evaluate_ap
from .dataset import TrainExport
from .model import FadeLeadModel, make_config
from .reference import make_anchors, postprocess
from .safetensors_io import read_safetensors

RATIOS = (0.01, 0.05, 0.10)
IOUS = (0.3, 0.5, 0.7)


def detect(model, sample, anchors, ratios):
    """[(boxes, scores, model output)] of one sample at each ratio; the agents' maps are
    encoded once."""
    with torch.no_grad():
        bev = torch.from_numpy(sample["bev"])
        feats = model.encode(bev if model.v["selection"] else bev[:1])
        result = []
        for r in ratios:
            out = model(bev, torch.from_numpy(sample["density"]),
                        torch.from_numpy(sample["pairwise"]), ratio=r, feats=feats)
            boxes, scores, keep = postprocess(out["cls"], out["reg"], out["dir"], anchors)
            result.append((boxes[keep], scores[keep], out))
    return result


def spread(count, at_most=None):
    """Indices of at most `at_most` samples evenly spaced over `count` (all when None), so a
    short validation sees every scene of the split."""
    if at_most is None or at_most >= count:
        return list(range(count))
    return sorted({int(round(x)) for x in np.linspace(0, count - 1, at_most)})


def evaluate(model, dataset, ratios=RATIOS, max_samples=None):
    """{ratio: {iou: AP}} plus the mean number of cells each neighbour sent per ratio."""
    model.eval()
    g = dataset.grid
    anchors = make_anchors(g.anchor_grid(), g.H, g.W, tuple(model.cfg["anchors"]["yaws"]),
                           model.cfg["anchors"]["l"], model.cfg["anchors"]["w"],
                           model.cfg["anchors"]["h"], model.cfg["anchors"]["z"])
    frames, sent = [[] for _ in ratios], [[] for _ in ratios]
    for i in spread(len(dataset), max_samples):
        s = dataset[i]
        for k, (boxes, scores, out) in enumerate(detect(model, s, anchors, ratios)):
            frames[k].append((boxes, scores, s["boxes"]))
            sent[k].extend(out["sent_cells"])
    result = {}
    for k, r in enumerate(ratios):
        ap = evaluate_ap(frames[k], IOUS)
        result[f"{r:g}"] = {"ap": {f"{k:g}": v for k, v in ap.items()},
                            "cells_sent": float(np.mean(sent[k])) if sent[k] else 0.0}
    return result


def load_model(model_path, config_path=None):
    """A model from OUT/model.safetensors and its OUT/config.json (the trainer's outputs)."""
    config_path = config_path or os.path.join(os.path.dirname(model_path), "config.json")
    with open(config_path) as f:
        info = json.load(f)
    model = FadeLeadModel(make_config(info["config"]), info["cell_size"])
    tensors, _ = read_safetensors(model_path)
    state = model.state_dict()
    missing = [k for k in state if k not in tensors and not k.endswith("num_batches_tracked")]
    if missing:
        raise KeyError(f"{model_path}: tensors missing: {missing[:5]}")
    model.load_state_dict({k: torch.from_numpy(np.array(tensors[k], dtype=np.float32))
                           if k in tensors else v for k, v in state.items()})
    return model


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--export", required=True, help="training export root (manifest.json)")
    p.add_argument("--model", required=True, help="model.safetensors (config.json beside it)")
    p.add_argument("--split", default="test")
    p.add_argument("--ratios", type=float, nargs="+", default=list(RATIOS))
    p.add_argument("--max-samples", type=int)
    p.add_argument("--first-ego", action="store_true",
                   help="agent 0 is the only ego (default: every agent in turn, as in the agents)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", help="write the result as JSON here")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    model = load_model(a.model)
    ds = TrainExport(a.export, a.split, max_agents=model.cfg["max_agents"],
                     every_ego=not a.first_ego)
    start = time.time()
    result = {"split": a.split, "samples": len(ds) if a.max_samples is None
              else min(len(ds), a.max_samples), "variant": model.cfg["variant"],
              "ratios": evaluate(model, ds, a.ratios, a.max_samples),
              "seconds": round(time.time() - start, 1)}
    text = json.dumps(result, indent=1)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
