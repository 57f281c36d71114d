#!/usr/bin/python3
"""PyTorch peer of FadeLink's codec pipeline, timed on the same shapes and thread count.

Encode: top-k cells by a given confidence, gather the C-vectors, 1x1 compression 256 -> 16 (a
matmul plus bias, what Conv2d(256, 16, 1) does on gathered cells), fp16 cast.
Decode dense: fp16 -> fp32, 1x1 back to 256, scatter onto a zeroed C x H x W map.
Decode sparse: fp16 -> fp32, 1x1 back to 256 (no scatter).
One JSON object per line: {"suite": "peer", "kind": "torch", "shape", "ratio", "k",
"encode_us", "decode_dense_us", "decode_sparse_us", ...}. `fadelink bench all` runs it and
compares with FadeLink's figures for the same pipeline. Without torch it prints one
{"kind": "skipped", "reason": ...} line and exits 0.

Run with Debian's interpreter: /usr/bin/python3 bench/python/codec_peer.py --threads 1
"""
import argparse
import json
import sys
import time

SHAPES = [("opv2v", 256, 48, 176), ("dair", 256, 50, 126)]
RATIOS = [0.01, 0.05, 0.10]
COMPRESSED = 16


def emit(obj):
    print(json.dumps(obj), flush=True)


def median(values):
    s = sorted(values)
    return s[len(s) // 2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    ap.add_argument("--reps", type=int, default=200, help="timed repetitions per case")
    ap.add_argument("--warmup", type=int, default=5)
    args = ap.parse_args()
    try:
        import torch
    except ImportError as e:  # the caller reports it and skips the comparison
        emit({"suite": "peer", "kind": "skipped",
              "reason": f"{sys.executable} cannot import torch ({e}); install python3-torch"})
        return 0
    torch.set_num_threads(args.threads)
    torch.set_grad_enabled(False)
    emit({"suite": "peer", "kind": "torch_info", "torch": torch.__version__,
          "python": sys.executable, "threads": torch.get_num_threads()})
    gen = torch.Generator().manual_seed(1)
    for name, c, h, w in SHAPES:
        cells = h * w
        features = torch.rand(c, h, w, generator=gen) * 4 - 2
        confidence = torch.rand(h, w, generator=gen)
        enc_w = (torch.rand(COMPRESSED, c, generator=gen) - 0.5) * 0.125
        enc_b = torch.zeros(COMPRESSED)
        dec_w = (torch.rand(c, COMPRESSED, generator=gen) - 0.5) * 0.5
        dec_b = torch.zeros(c)
        flat = features.reshape(c, cells)
        # Reused outputs, as FadeLink's decoder reuses its own (a fresh 8.65 MB tensor per call
        # would time page faults, not the pipeline).
        dense = torch.zeros(c, cells)
        mask = torch.zeros(cells)
        for ratio in RATIOS:
            k = int(ratio * cells)
            te, td, ts = [], [], []
            for i in range(args.warmup + args.reps):
                t0 = time.perf_counter_ns()
                idx = torch.topk(confidence.reshape(-1), k, sorted=False).indices
                idx, _ = torch.sort(idx)  # the wire format sends cells in increasing order
                gathered = flat.index_select(1, idx).t()           # [k, C]
                coded = torch.addmm(enc_b, gathered, enc_w.t())    # [k, 16]
                wire = coded.half().contiguous()
                t1 = time.perf_counter_ns()
                values = torch.addmm(dec_b, wire.float(), dec_w.t())   # [k, C]
                dense.zero_()
                dense.index_copy_(1, idx, values.t())
                mask.zero_()
                mask[idx] = 1
                t2 = time.perf_counter_ns()
                sparse = torch.addmm(dec_b, wire.float(), dec_w.t())
                t3 = time.perf_counter_ns()
                if i >= args.warmup:
                    te.append((t1 - t0) / 1e3)
                    td.append((t2 - t1) / 1e3)
                    ts.append((t3 - t2) / 1e3)
            emit({"suite": "peer", "kind": "torch", "shape": name, "c": c, "h": h, "w": w,
                  "ratio": ratio, "k": k, "threads": args.threads, "reps": args.reps,
                  "encode_us": median(te), "decode_dense_us": median(td),
                  "decode_sparse_us": median(ts)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
