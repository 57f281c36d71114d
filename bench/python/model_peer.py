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
The modules are training/fadelead/reference.py's (the definitions the C++ side matches).
"""

import argparse
import json
import os
import sys
import time


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--input", required=True)
    parser.add_argument("--output", required=True)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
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

    def timed(fn):
        times, cpu = [], []
        out = None
        for i in range(args.warmup + args.frames):
            start, cpu_start = time.perf_counter(), time.thread_time()
            out = fn()
            if i >= args.warmup:
                times.append((time.perf_counter() - start) * 1e3)
                cpu.append((time.thread_time() - cpu_start) * 1e3)
        return out, times, cpu

    with torch.no_grad():
        fused, faf_ms, faf_cpu = timed(lambda: faf(ego, shared, masks))
        enriched, fca_ms, fca_cpu = timed(lambda: fca(features, cells))
    write_safetensors(args.output, {"output.faf": np32(fused[0]), "output.fca": np32(enriched[0])})
    print(json.dumps({"torch": torch.__version__, "threads": torch.get_num_threads(),
                      "faf_dense_ms": faf_ms, "faf_dense_cpu_ms": faf_cpu,
                      "fca_ms": fca_ms, "fca_cpu_ms": fca_cpu}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
