#!/usr/bin/python3
"""PyTorch peer of `fadelink bench model`: times the reference FAF and FCA modules on the
inputs and weights the C++ benchmark wrote, on CPU with the given thread count, and writes the
outputs back so the benchmark can report the parity at full scale.

    /usr/bin/python3 bench/python/model_peer.py --input IN.safetensors --output OUT.safetensors \
        --frames 20 --threads 1

Prints one JSON object on stdout: {"torch": version, "threads": T, "faf_dense_ms": [...],
"faf_dense_cpu_ms": [...], "fca_ms": [...], "fca_cpu_ms": [...]} (per-frame wall and
calling-thread CPU times; with one thread torch computes on the calling thread), or
{"error": "..."} when torch is missing.
With --learned MODEL_DIR it times the trained model instead (the input holds input.bev,
input.density, input.ratio): {"encode_ms": [...], "frame_ms": [...], ...} (see learned()).
The modules are training/fadelead/reference.py's (the definitions the C++ side matches).
"""

import argparse
import json
import os
import sys
import time


def timed(args, fn):
    """fn's result and its per-frame wall and calling-thread CPU milliseconds after warm-up."""
    times, cpu = [], []
    out = None
    for i in range(args.warmup + args.frames):
        start, cpu_start = time.perf_counter(), time.thread_time()
        out = fn()
        if i >= args.warmup:
            times.append((time.perf_counter() - start) * 1e3)
            cpu.append((time.thread_time() - cpu_start) * 1e3)
    return out, times, cpu


def learned(args, t):
    """The trained model's backbone (encode) and the one-agent frame the C++ bench times: encode,
    selection score, top-k, FCA, compress (fp16 code, masked), decompress one neighbour's
    message (the same code), FAF, head + post-processing. Writes output.features."""
    import torch
    from fadelead.evaluate import load_model
    from fadelead.model import select_cells
    from fadelead.reference import make_anchors, max_fusion, postprocess, refine_confidence
    from fadelead.safetensors_io import np32, write_safetensors

    model = load_model(os.path.join(args.learned, "model.safetensors"))
    model.eval()
    bev = torch.from_numpy(t["input.bev"].copy())[None]
    density = torch.from_numpy(t["input.density"].copy())[0]
    h, w = bev.shape[2:]
    k_ratio = float(t["input.ratio"][0])
    a = model.cfg["anchors"]
    anchors = make_anchors({"x_min": -140.8, "y_min": -38.4, "voxel": model.cell_size, "ds": 1},
                           h, w, tuple(a["yaws"]), a["l"], a["w"], a["h"], a["z"])

    def frame():
        feats = model.encode(bev)
        conf = model.confidence.conv(feats).sigmoid()[0, 0]
        score = refine_confidence(conf, density)
        fg = select_cells(score, k_ratio)
        if model.fca is not None:
            feats = model.fca(feats, torch.nonzero(fg.reshape(-1))[:, 0])
        m = fg.float()[None, None]
        code = model.compressor.encoder(feats).half().float() * m
        shared = model.compressor.decoder(code) * m
        fused = model.faf(feats, shared, m) if model.faf is not None else max_fusion(feats, shared)
        cls, reg, dirm = model.head(fused)
        return postprocess(cls, reg, dirm, anchors)

    with torch.no_grad():
        feats, enc_ms, enc_cpu = timed(args, lambda: model.encode(bev))
        _, frame_ms, frame_cpu = timed(args, frame)
    write_safetensors(args.output, {"output.features": np32(feats[0])})
    print(json.dumps({"torch": torch.__version__, "threads": torch.get_num_threads(),
                      "encode_ms": enc_ms, "encode_cpu_ms": enc_cpu, "frame_ms": frame_ms,
                      "frame_cpu_ms": frame_cpu, "ratio": k_ratio}))
    return 0


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--input", required=True)
    parser.add_argument("--output", required=True)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--learned", help="a model folder (model.safetensors + config.json): "
                                          "time its backbone and one-agent frame instead")
    args = parser.parse_args()
    try:
        import numpy as np
        import torch
    except ImportError as e:
        print(json.dumps({"error": f"torch is not importable: {e}"}))
        return 0
    here = os.path.dirname(os.path.abspath(__file__))
    # Installed: the fadelead package next to this script; source tree: training/.
    sys.path.insert(0, os.path.join(here, "..", "..", "training"))
    sys.path.insert(0, here)
    from fadelead.reference import Faf, Fca
    from fadelead.safetensors_io import np32, read_safetensors, write_safetensors

    torch.set_num_threads(args.threads)
    if args.learned:
        return learned(args, read_safetensors(args.input)[0])
    t, meta = read_safetensors(args.input)
    c = t["input.ego"].shape[0]
    faf = Faf(c)
    faf.load_state_dict({k[4:]: torch.from_numpy(v.copy()) for k, v in t.items()
                         if k.startswith("faf.")})
    fca = Fca(c, int(meta["heads"]), int(meta["points"]))
    fca.load_state_dict({k[4:]: torch.from_numpy(v.copy()) for k, v in t.items()
                         if k.startswith("fca.")})
    ego = torch.from_numpy(t["input.ego"].copy())[None]
    shared = torch.from_numpy(t["input.shared"].copy())
    masks = torch.from_numpy(t["input.masks"].copy())[:, None]
    features = torch.from_numpy(t["input.fca_features"].copy())[None]
    cells = torch.from_numpy(t["input.fca_cells"].astype(np.int64))

    with torch.no_grad():
        fused, faf_ms, faf_cpu = timed(args, lambda: faf(ego, shared, masks))
        enriched, fca_ms, fca_cpu = timed(args, lambda: fca(features, cells))
    write_safetensors(args.output, {"output.faf": np32(fused[0]), "output.fca": np32(enriched[0])})
    print(json.dumps({"torch": torch.__version__, "threads": torch.get_num_threads(),
                      "faf_dense_ms": faf_ms, "faf_dense_cpu_ms": faf_cpu,
                      "fca_ms": fca_ms, "fca_cpu_ms": fca_cpu}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
