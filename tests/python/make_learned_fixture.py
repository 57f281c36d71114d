#!/usr/bin/python3
"""End-to-end parity fixture of a trained FadeLead model (tests/model/learned_model_test.cc).

One command, from the repository root, with Debian's interpreter (its python3-torch 1.13 CPU):

    /usr/bin/python3 tests/python/make_learned_fixture.py --model models/fadelead

reads MODEL/model.safetensors + MODEL/config.json (default: the shipped models/fadelead) and
writes --out (default tests/testdata/model/learned/fixture.safetensors): one frame of A agents on
the model's full grid run through FadeLeadModel.forward, the recorded inputs and PyTorch's
outputs. With --export DIR [--split test --index I] the frame is sample I of a training export
(the shipped fixture: `fadelink dataset export` as scripts/train.sh runs it, test split, index
150); without, a synthetic one (fadelead.dataset.make_synthetic_export, OPV2V grid 176 x 48).

The fixture stays small (about 440 KB for the shipped one): each agent's 64-channel BEV is stored as its non-zero
cells ("input.bev<j>.cells" I32), a palette of the distinct fp16 cell vectors ("...palette"
[u, 64] F16, the export's own precision, so exact) and each cell's palette row ("...rows" I32);
its density the same way ("input.density<j>" F16 at those cells; zero elsewhere). Outputs:
  output.ego_features        [P, C] the ego's encoded features at P probe cells
  output.probe_cells         [P] I32
  output.cells<j>            [k] I32 the cells neighbour j selects (ascending), j = 1 .. A-1
  output.score<j>            [k] its selection score at them
  output.features<j>         [k, C] its features after FCA at them
  output.code<j>             [k, C'] the fp16-rounded compressor code at them (what is sent)
  output.fused               [P, C] the fused map at the probe cells
  output.boxes [n, 7], output.scores [n]  detections (x, y, z, l, w, h, yaw) after NMS
  input.gt [g, 7]            the ego's ground truth; metadata ap30 / ap50 / ap70 (OpenCOOD AP of
                             this frame, fadelead.boxes.evaluate_ap), k, ratio, agents.
"""

import argparse
import json
import math
import os
import sys
import tempfile

import numpy as np
import torch

_HERE = os.path.dirname(os.path.abspath(__file__))
_REPO = os.path.join(_HERE, "..", "..")
sys.path.insert(0, os.path.join(_REPO, "training"))

from fadelead.boxes import evaluate_ap  # noqa: E402
from fadelead.dataset import TrainExport, make_synthetic_export  # noqa: E402
from fadelead.evaluate import load_model  # noqa: E402
from fadelead.model import select_cells  # noqa: E402
from fadelead.reference import make_anchors, postprocess, refine_confidence  # noqa: E402
from fadelead.safetensors_io import np32, write_safetensors  # noqa: E402

SHIPPED = os.path.join(_REPO, "models", "fadelead")
FIXTURE = os.path.join(_HERE, "..", "testdata", "model", "learned", "fixture.safetensors")
RATIO = 0.01  # the agents' default share; k = floor(0.01 * 8448) = 84 cells per neighbour
PROBES = 96


def sample_of(args):
    if args.export:
        return TrainExport(args.export, args.split)[args.index]
    with tempfile.TemporaryDirectory() as tmp:
        make_synthetic_export(tmp, scenes=(("test", 3),), frames=1)
        s = TrainExport(tmp, "test")[0]
        return {k: (np.array(v) if isinstance(v, np.ndarray) else v) for k, v in s.items()}


def sparse_bev(bev, density):
    """(cells, palette, rows, density at the cells) of one agent's maps."""
    c = bev.shape[0]
    x = bev.astype(np.float16).reshape(c, -1).T
    cells = np.nonzero(np.any(x != 0, axis=1) | (density.reshape(-1) != 0))[0]
    palette, rows = np.unique(x[cells], axis=0, return_inverse=True)
    return (cells.astype(np.int32), palette.astype(np.float16), rows.astype(np.int32).reshape(-1),
            density.reshape(-1)[cells].astype(np.float16))


def rebuild(bev_shape, cells, palette, rows, dens, h, w):
    """The dense maps the C++ test rebuilds from the stored ones (what PyTorch then runs on)."""
    bev = np.zeros((bev_shape[0], h * w), np.float32)
    bev[:, cells] = palette[rows].astype(np.float32).T
    density = np.zeros(h * w, np.float32)
    density[cells] = dens.astype(np.float32)
    return bev.reshape(bev_shape), density.reshape(h, w)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", default=SHIPPED, help="folder of model.safetensors + config.json")
    parser.add_argument("--out", default=FIXTURE, help="fixture path")
    parser.add_argument("--export", help="a training export to take the frame from")
    parser.add_argument("--split", default="test")
    parser.add_argument("--index", type=int, default=0)
    parser.add_argument("--agents", type=int, default=3, help="agents kept (ego first)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True, warn_only=True)
    model = load_model(os.path.join(args.model, "model.safetensors"))
    model.eval()
    with open(os.path.join(args.model, "config.json")) as f:
        cfg = json.load(f)["config"]

    s = sample_of(args)
    a = min(args.agents, s["bev"].shape[0])
    _, c_in, h, w = s["bev"].shape
    t = {}
    bevs, densities = [], []
    for j in range(a):
        cells, palette, rows, dens = sparse_bev(s["bev"][j], s["density"][j])
        t[f"input.bev{j}.cells"], t[f"input.bev{j}.palette"] = cells, palette
        t[f"input.bev{j}.rows"], t[f"input.density{j}"] = rows, dens
        bev, density = rebuild((c_in, h, w), cells, palette, rows, dens, h, w)
        bevs.append(bev)
        densities.append(density)
    bev = torch.from_numpy(np.stack(bevs))
    density = torch.from_numpy(np.stack(densities))
    pairwise = torch.from_numpy(np.ascontiguousarray(s["pairwise"][:a, :a], dtype=np.float32))
    t["input.pairwise"] = np32(pairwise)
    t["input.gt"] = np.asarray(s["boxes"], np.float32).reshape(-1, 7)

    k = int(math.floor(RATIO * h * w + 1e-9))
    probes = np.random.default_rng(5).choice(h * w, PROBES, replace=False)
    probes = np.sort(probes).astype(np.int32)
    t["output.probe_cells"] = probes
    with torch.no_grad():
        feats = model.encode(bev)
        out = model(bev, density, pairwise, ratio=RATIO, feats=feats)
        c = feats.shape[1]
        t["output.ego_features"] = np32(feats[0].reshape(c, -1)[:, probes].t())
        # The neighbours' stages as forward runs them (density selection, FCA, the code).
        gaps = []
        for j in range(1, a):
            score = score_of(model, feats, out, density, j)
            fg = select_cells(score, RATIO)
            cells = torch.nonzero(fg.reshape(-1))[:, 0]
            assert len(cells) == k == out["sent_cells"][j - 1]
            ranked = torch.sort(score.reshape(-1), descending=True)[0]
            gaps.append(float((ranked[k - 1] - ranked[k]) / ranked[k - 1]))
            fj = model.fca(feats[j:j + 1], cells) if model.fca is not None else feats[j:j + 1]
            code = model.compressor.encoder(fj).half().float()
            t[f"output.cells{j}"] = cells.numpy().astype(np.int32)
            t[f"output.score{j}"] = np32(score.reshape(-1)[cells])
            t[f"output.features{j}"] = np32(fj[0].reshape(c, -1)[:, cells].t())
            t[f"output.code{j}"] = np32(code[0].reshape(code.shape[1], -1)[:, cells].t())
        fused = fused_map(model, feats, out, bev, density, pairwise, a)
        t["output.fused"] = np32(fused[0].reshape(c, -1)[:, probes].t())
        anchors = make_anchors({"x_min": -140.8, "y_min": -38.4, "voxel": model.cell_size,
                                "ds": 1}, h, w, tuple(cfg["anchors"]["yaws"]), cfg["anchors"]["l"],
                               cfg["anchors"]["w"], cfg["anchors"]["h"], cfg["anchors"]["z"])
        boxes, scores, keep = postprocess(out["cls"], out["reg"], out["dir"], anchors)
    t["output.boxes"], t["output.scores"] = boxes[keep].reshape(-1, 7), scores[keep]
    ap = evaluate_ap([(boxes[keep], scores[keep], t["input.gt"])])
    meta = {"agents": str(a), "k": str(k), "ratio": repr(RATIO), "variant": cfg["variant"],
            "ap30": repr(ap[0.3]), "ap50": repr(ap[0.5]), "ap70": repr(ap[0.7]),
            "min_selection_gap": repr(min(gaps) if gaps else 1.0)}
    path = args.out or os.path.join(args.model, "fixture.safetensors")
    write_safetensors(path, t, meta)
    print(f"wrote {path} ({os.path.getsize(path):,} B): {len(keep)} boxes, "
          f"{len(t['input.gt'])} targets, AP {ap}, k {k}, smallest relative gap at the "
          f"selection boundary {meta['min_selection_gap']}")
    return 0


def score_of(model, feats, out, density, j):
    """Neighbour j's selection score as forward computes it (H x W)."""
    mode = model.v["selection"]
    if mode == "where2comm":
        return model.head_confidence(feats)[j, 0]
    if mode not in ("density", "confidence"):
        raise SystemExit(f"variant {model.cfg['variant']}: selection {mode} is not recorded by "
                         "this fixture (CoSDH selects in the ego frame)")
    cj = out["conf_logits"][j, 0].sigmoid()
    return refine_confidence(cj, density[j]) if mode == "density" else cj


def fused_map(model, feats, out, bev, density, pairwise, a):
    """The fused map forward computed (forward does not return it): the head is 1x1 convs, so
    the fused map is recovered by re-running the fusion stage on forward's own masks."""
    from fadelead.model import attention_fusion
    from fadelead.reference import max_fusion, warp_affine
    ego = feats[:1]
    if a == 1 or model.v["fusion"] is None:
        return ego if model.faf is None else model.faf(ego, torch.zeros_like(ego),
                                                       torch.zeros_like(ego[:, :1]))
    shared, masks = [], []
    for j in range(1, a):
        fg = select_cells(score_of(model, feats, out, density, j), RATIO)
        cells = torch.nonzero(fg.reshape(-1))[:, 0]
        fj = model.fca(feats[j:j + 1], cells) if model.fca is not None else feats[j:j + 1]
        m = fg.float()[None, None]
        shared.append(warp_affine(model.send(fj, m), pairwise[0, j], model.cell_size))
        masks.append(warp_affine(m, pairwise[0, j], model.cell_size))
    shared, masks = torch.cat(shared), torch.cat(masks)
    assert torch.equal(masks, out["masks"])
    if model.v["fusion"] == "faf":
        fused = model.faf(ego, shared, masks)
    elif model.v["fusion"] == "max":
        fused = max_fusion(ego, shared)
    else:
        fused = attention_fusion(torch.cat([ego, shared]))
    assert torch.equal(model.head(fused)[0], out["cls"]), "the recovered fused map is not forward's"
    return fused


if __name__ == "__main__":
    sys.exit(main())
