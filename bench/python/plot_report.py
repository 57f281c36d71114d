#!/usr/bin/python3
"""Draws the PNG plots of `fadelink bench all` from its results.jsonl (matplotlib, Agg).

Writes into --out: bandwidth.png, ap_vs_bytes.png, latency_cdf.png, codec_floor.png,
capacity.png (each only when its records exist) and plots.json, which lists every plot with a
title and a note, or the reason it was omitted; report.md (written by the C++ side) embeds them.
Run with Debian's interpreter: /usr/bin/python3 bench/python/plot_report.py --results R --out D
"""
import argparse
import json
import math
import os
import sys

DSRC_FRAME_BYTES = 350_000
METHOD_ORDER = ["V2VNet", "V2XViT", "AttFuse", "When2Com", "Early", "Where2Comm", "CORE",
                "CoSDH", "FadeLead", "Late"]


def load(path):
    records = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line:
                try:
                    records.append(json.loads(line))
                except json.JSONDecodeError:
                    pass
    return records


def of(records, suite, kind=None):
    return [r for r in records if r.get("suite") == suite and (kind is None or r.get("kind") == kind)]


def number(r, *keys):
    for k in keys:
        v = r.get(k)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return float(v)
    return None


def plot_bandwidth(plt, records, out):
    rows = of(records, "bandwidth", "method")
    if not rows:
        return None, "the bandwidth suite gave no records"
    datasets = []
    for r in rows:
        if r["dataset"] not in datasets:
            datasets.append(r["dataset"])
    fig, axes = plt.subplots(1, len(datasets), figsize=(5.2 * len(datasets), 4.6), sharey=True)
    if len(datasets) == 1:
        axes = [axes]
    colors = {0.0: "#555555", 0.01: "#1f77b4", 0.05: "#ff7f0e", 0.1: "#2ca02c"}
    for ax, ds in zip(axes, datasets):
        sub = [r for r in rows if r["dataset"] == ds]
        methods = [m for m in METHOD_ORDER if any(r["method"] == m for r in sub)]
        for i, m in enumerate(methods):
            mr = sorted([r for r in sub if r["method"] == m], key=lambda r: r["ratio"])
            width = 0.8 / len(mr)
            for j, r in enumerate(mr):
                x = i - 0.4 + width * (j + 0.5)
                ratio = round(r["ratio"], 2)
                ax.bar(x, r["on_air_bytes"], width=width * 0.95, color=colors.get(ratio, "#999999"))
        ax.axhline(DSRC_FRAME_BYTES, color="red", linestyle="--", linewidth=1.2)
        ax.text(len(methods) - 0.5, DSRC_FRAME_BYTES * 1.15, "28 Mbit/s at 10 Hz", color="red",
                ha="right", fontsize=8)
        ax.set_yscale("log")
        ax.set_xticks(range(len(methods)))
        ax.set_xticklabels(methods, rotation=55, ha="right", fontsize=8)
        name = sub[0].get("dataset_name", ds)
        ax.set_title(f"{name} ({sub[0].get('shape', '')})", fontsize=10)
        ax.grid(axis="y", which="both", alpha=0.3)
    axes[0].set_ylabel("on-air bytes per frame (log)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in colors.values()]
    fig.legend(handles, ["all cells / not sparse", "1%", "5%", "10%"], loc="upper center", ncol=4,
               fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    fig.savefig(os.path.join(out, "bandwidth.png"), dpi=110)
    plt.close(fig)
    return "bandwidth.png", ("On-air bytes per frame per method and dataset shape (log scale); "
                             "bars for 1/5/10% where the method selects cells; the red line is "
                             "the 28 Mbit/s channel's 350,000 bytes per 100 ms frame.")


def label(r):
    """A detection record's line: its method, and the trained model when it ran one."""
    model = r.get("model", "hand-made")
    return str(r.get("method")) if model == "hand-made" else f"{r.get('method')} (learned {model})"


def plot_ap(plt, records, out):
    rows = [r for r in of(records, "detection") if number(r, "bytes_per_frame") is not None
            and number(r, "ap50", "ap_50") is not None]
    if not rows:
        return None, "the detection suite gave no records with ap50 and bytes_per_frame"
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.3), sharex=True)
    for ax, key in zip(axes, [("ap30", "ap_30"), ("ap50", "ap_50"), ("ap70", "ap_70")]):
        methods = []
        for r in rows:
            if label(r) not in methods:
                methods.append(label(r))
        for m in methods:
            mr = sorted([r for r in rows if label(r) == m and number(r, *key) is not None],
                        key=lambda r: number(r, "bytes_per_frame"))
            if not mr:
                continue
            xs = [max(number(r, "bytes_per_frame"), 1.0) for r in mr]
            ys = [number(r, *key) for r in mr]
            ax.plot(xs, ys, marker="o", label=str(m))
            for r, x, y in zip(mr, xs, ys):
                ratio = number(r, "ratio")
                if ratio:
                    ax.annotate(f"{ratio * 100:.0f}%", (x, y), fontsize=6, xytext=(3, 3),
                                textcoords="offset points")
        ax.axvline(DSRC_FRAME_BYTES, color="red", linestyle="--", linewidth=1)
        ax.set_xscale("log")
        ax.set_xlabel("bytes per frame (log)")
        ax.set_ylabel(key[0].upper())
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "ap_vs_bytes.png"), dpi=110)
    plt.close(fig)
    return "ap_vs_bytes.png", ("AP at IoU 0.3 / 0.5 / 0.7 against bytes per frame for every method "
                               "and ratio of the detection suite; red line: 28 Mbit/s at 10 Hz.")


def latency_series(records):
    """(label, sorted samples in ms, exact) per transport record carrying latencies."""
    series = []
    for r in of(records, "transport"):
        label_parts = [str(r[k]) for k in ("case", "bench", "kind", "fadelink_publish", "what", "method", "name")
                       if isinstance(r.get(k), str)]
        size = number(r, "bytes", "payload_bytes", "message_bytes", "size")
        if size is not None:
            label_parts.append(f"{size:,.0f} B")
        label = " ".join(label_parts) or "transport"
        for key, v in r.items():
            if isinstance(v, list) and len(v) >= 5 and all(isinstance(x, (int, float)) for x in v[:50]):
                low = key.lower()
                if not any(t in low for t in ("lat", "sample", "us", "ms", "ns")):
                    continue
                scale = 1e-3 if low.endswith("us") or "_us" in low else (1e-6 if low.endswith("ns") or "_ns" in low else 1.0)
                series.append((f"{label} [{key}]", sorted(x * scale for x in v), True))
        # Percentile summaries, at the top level or nested one level ({"fadelink": {"p50_ms": ..}}).
        summaries = [("", r)] + [(k, v) for k, v in r.items() if isinstance(v, dict)]
        for sub, summary in summaries:
            pts = []
            for key, v in summary.items():
                low = key.lower()
                if not isinstance(v, (int, float)) or not low.startswith("p") or "_" not in low:
                    continue
                head, _, unit = low.partition("_")
                try:
                    q = float(head[1:]) / 100.0
                except ValueError:
                    continue
                if not 0 < q < 1:
                    continue
                scale = {"us": 1e-3, "ns": 1e-6, "ms": 1.0}.get(unit.split("_")[-1])
                if scale is None:
                    continue
                pts.append((v * scale, q))
            if len(pts) >= 2:
                series.append((f"{label} {sub}".strip(), sorted(pts), False))
    return series


def plot_latency(plt, records, out):
    series = latency_series(records)
    if not series:
        return None, "the transport suite gave no latency samples or percentiles"
    fig, ax = plt.subplots(figsize=(8, 4.8))
    exact = False
    for label, data, is_samples in series[:16]:
        if is_samples:
            exact = True
            n = len(data)
            ax.step(data, [(i + 1) / n for i in range(n)], where="post", label=label)
        else:
            ax.plot([p[0] for p in data], [p[1] for p in data], marker="o", linestyle="--", label=label)
    ax.set_xscale("log")
    ax.set_xlabel("one-way latency (ms, log)")
    ax.set_ylabel("fraction of messages")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "latency_cdf.png"), dpi=110)
    plt.close(fig)
    how = ("empirical CDFs of the transport suite's samples" if exact else
           "CDF points from the transport suite's percentiles only (it emits no raw samples)")
    return "latency_cdf.png", f"Latency per message size and path: {how}."


def plot_codec_floor(plt, records, out):
    rows = of(records, "all", "codec_vs_floor")
    floors = of(records, "all", "memory_floor")
    if not rows or not floors:
        return None, "the codec suite gave no timing records to compare with the floor"
    f = floors[0]
    sel = [r for r in rows if r.get("quant") == "fp16"] or rows
    shapes = []
    for r in sel:
        if r.get("shape") not in shapes:
            shapes.append(r.get("shape"))
    fig, axes = plt.subplots(1, len(shapes), figsize=(6.5 * len(shapes), 4.6), sharey=True)
    if len(shapes) == 1:
        axes = [axes]
    for ax, shape in zip(axes, shapes):
        sub = [r for r in sel if r.get("shape") == shape]
        labels = [f"{r.get('policy')} {100 * (r.get('ratio') or 0):.0f}%"
                  + (f" C'={r['coded_channels']}" if r.get("coded_channels") not in (None, 256) else "")
                  for r in sub]
        xs = range(len(sub))
        ax.bar([x - 0.2 for x in xs], [r.get("encode_gbps", 0) for r in sub], width=0.4, label="encode")
        ax.bar([x + 0.2 for x in xs], [r.get("decode_dense_gbps", 0) for r in sub], width=0.4,
               label="dense decode")
        ax.axhline(f["read_gbps"], color="green", linestyle="--", linewidth=1,
                   label=f"streaming read {f['read_gbps']:.1f} GB/s")
        ax.axhline(f["fill_gbps"], color="red", linestyle="--", linewidth=1,
                   label=f"zero fill {f['fill_gbps']:.1f} GB/s")
        ax.axhline(f["memcpy_gbps"], color="purple", linestyle=":", linewidth=1,
                   label=f"memcpy {f['memcpy_gbps']:.1f} GB/s")
        ax.set_xticks(list(xs))
        ax.set_xticklabels(labels, rotation=60, ha="right", fontsize=7)
        ax.set_title(str(shape), fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("GB/s of memory touched")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "codec_floor.png"), dpi=110)
    plt.close(fig)
    return "codec_floor.png", ("Codec encode and dense decode as GB/s of memory touched (fp16 rows "
                               "of the codec suite) against the single-core floors measured in the "
                               "same run.")


def plot_capacity(plt, records, out):
    rows = [r for r in of(records, "transport")
            if "capacity" in " ".join(str(r.get(k, "")) for k in ("test", "kind", "bench", "what"))]
    agents_key = None
    for key in ("max_agents_at_10hz", "max_agents", "agents", "capacity_agents", "agents_at_10hz"):
        if any(number(r, key) is not None for r in rows):
            agents_key = key
            break
    if not rows or agents_key is None:
        return None, "no capacity records (with an agent count) from the transport suite"
    rows = [r for r in rows if number(r, agents_key) is not None]
    labels = []
    for r in rows:
        name = str(r.get("method", r.get("policy", r.get("kind", r.get("name", "?")))))
        ratio = number(r, "ratio")
        labels.append(f"{name} {ratio * 100:.0f}%" if ratio else name)
    fig, ax = plt.subplots(figsize=(8, 4.2))
    values = [number(r, agents_key) for r in rows]
    ax.bar(range(len(rows)), [max(v, 0.05) for v in values], color="#1f77b4")
    for i, v in enumerate(values):
        ax.text(i, max(v, 0.05) * 1.1, f"{v:g}", ha="center", fontsize=7)
    ax.set_yscale("log")
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels(labels, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel("agents at 10 Hz within 28 Mbit/s (log)")
    ax.grid(axis="y", alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "capacity.png"), dpi=110)
    plt.close(fig)
    return "capacity.png", f"Capacity: `{agents_key}` per method and ratio from the transport suite."


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    records = load(args.results)
    index = {"plots": []}
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:
        reason = f"{sys.executable} cannot import matplotlib ({e}); install python3-matplotlib"
        for pid in ("bandwidth", "ap_vs_bytes", "latency_cdf", "codec_floor", "capacity"):
            index["plots"].append({"id": pid, "file": "", "note": reason})
        with open(os.path.join(args.out, "plots.json"), "w") as f:
            json.dump(index, f, indent=1)
        print(reason, file=sys.stderr)
        return 0
    titles = {"bandwidth": "Bytes per frame per method", "ap_vs_bytes": "AP against bytes per frame",
              "latency_cdf": "Latency CDF", "codec_floor": "Codec throughput against the memory floor",
              "capacity": "Capacity at 10 Hz within 28 Mbit/s"}
    for pid, fn in (("bandwidth", plot_bandwidth), ("ap_vs_bytes", plot_ap),
                    ("latency_cdf", plot_latency), ("codec_floor", plot_codec_floor),
                    ("capacity", plot_capacity)):
        try:
            file, note = fn(plt, records, args.out)
        except Exception as e:  # one bad plot must not lose the others
            file, note = None, f"plotting failed: {type(e).__name__}: {e}"
        index["plots"].append({"id": pid, "title": titles[pid], "file": file or "", "note": note})
        print(f"{pid}: {file or 'omitted'}", file=sys.stderr)
    with open(os.path.join(args.out, "plots.json"), "w") as f:
        json.dump(index, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
