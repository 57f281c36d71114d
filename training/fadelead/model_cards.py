"""models/ from scripts/train.sh's runs: each variant's weights, configuration, curves, test AP
and a model card (README.md), and models/README.md with the table of every variant and the
paper's ablation table. Everything in a card is read from the run's own files (config.json,
log.jsonl, test_ap.json): nothing is typed in by hand."""

import argparse
import json
import os
import shutil
import sys

from .model import VARIANTS

ORDER = ("fadelead", "no_cbp", "no_fca", "no_faf", "where2comm", "cosdh", "single")
DESCRIPTION = {
    "fadelead": "FadeLead: density-refined confidence, FCA, CBP in training, FAF fusion",
    "no_cbp": "FadeLead without CBP (only the predicted foreground is shared from the start)",
    "no_fca": "FadeLead without FCA (plain confidence selection, no deformable attention)",
    "no_faf": "FadeLead without FAF (element-wise max fusion)",
    "where2comm": "Where2comm: smoothed detection-confidence selection, per-cell attention fusion",
    "cosdh": "CoSDH: the ego's demand (cells with < 4 points) times the sender's supply, max fusion",
    "single": "Single agent: no sharing (its boxes are also what late fusion sends)",
}
RATIOS, IOUS = ("0.01", "0.05", "0.1"), ("0.3", "0.5", "0.7")
FILES = ("model.safetensors", "config.json", "loss.png", "val_ap.png", "test_ap.json")


def _read_run(run, manifest):
    with open(os.path.join(run, "config.json")) as f:
        info = json.load(f)
    with open(os.path.join(run, "test_ap.json")) as f:
        test = json.load(f)
    with open(os.path.join(run, "log.jsonl")) as f:
        log = [json.loads(line) for line in f if line.strip()]
    epochs = [r for r in log if r["type"] == "epoch"]
    rates = sorted(r["steps_per_s"] for r in log if r["type"] == "step")
    wall = info.get("wall_seconds", epochs[-1]["seconds"] if epochs else 0.0)
    return {"info": info, "test": test, "epochs": epochs, "wall": wall, "manifest": manifest,
            "step_s": 1 / rates[len(rates) // 2] if rates else float("nan")}


def _payload_bytes(cells, cfg):
    """The values each neighbour sends per message: cells x compressed channels x 2 bytes (fp16),
    before the index and header the wire format adds (measured by the agents)."""
    per_cell = cfg["compressed"] if cfg["compressor"] else cfg["channels"]
    return cells * per_cell * (2 if cfg["fp16"] else 4)


def _ap_table(test, cfg, sharing):
    rows = ["| neighbours send | AP@0.3 | AP@0.5 | AP@0.7 | cells / message | fp16 values / message |",
            "|---|---|---|---|---|---|"]
    for r in RATIOS if sharing else RATIOS[:1]:
        res = test["ratios"].get(r)
        if res is None:
            continue
        ap = res["ap"]
        cells = res["cells_sent"]
        label = f"{float(r) * 100:g} % of cells" if sharing else "nothing (single agent)"
        rows.append(f"| {label} | {ap['0.3']:.4f} | {ap['0.5']:.4f} | {ap['0.7']:.4f} | "
                    f"{cells:.0f} | {_payload_bytes(cells, cfg) / 1000:.1f} kB |")
    return "\n".join(rows)


def card(variant, run):
    info, test = run["info"], run["test"]
    cfg, tc = info["config"], info["train_config"]
    v = VARIANTS[variant]
    scenes = info["scenes"]
    sharing = v["selection"] is not None
    bb = cfg["backbone"]
    curriculum = ""
    if v["cbp"]:
        c = cfg["cbp"]
        curriculum = (f"- CBP: r = {c['r0']} x {c['gamma']}^(epoch // {c['step']}), tau = {c['tau']}"
                      " (per epoch: " + ", ".join(f"{e['cbp_r']:.3f}" for e in run["epochs"])
                      + "); inference sends the foreground only.\n")
    history = "\n".join(f"| {e['epoch'] + 1} | {e['val_loss']:.3f} | "
                        + " | ".join(f"{e['val_ap'].get(k, float('nan')):.3f}" for k in IOUS)
                        + " |" for e in run["epochs"])
    init = info.get("init")
    m = run["manifest"]
    frames = sorted({s["frames"] for s in m["scenes"]})
    sc, g = m["scene"], m["grid"]
    return f"""# {variant}

{DESCRIPTION[variant]}. Trained by `scripts/train.sh` on this repository's simulator; the
files here are that run's outputs (`model.safetensors`: fp32 state_dict under the C++ loaders'
names, BatchNorm unfolded, eps 1e-3; `config.json`: the model configuration the C++ runtime and
`training/evaluate.py` read; `loss.png`, `val_ap.png`: the curves; `test_ap.json`: the test
evaluation).

## Data
`fadelink dataset export` ({m['exporter']}): {sc['num_connected']} connected vehicles
{'and the roadside unit' if sc['roadside_unit'] else 'and no roadside unit'}, {sc['num_vehicles']} vehicles,
grid {g['W']} x {g['H']} at {g['cell']} m, pose noise {'on' if sc['pose_noise'] else 'off'};
train seeds {scenes['train']}, validation {scenes['val']}, test {scenes['test']}; {frames} frames
per scene, one in {m['frame_stride']} of the 10 Hz scene's frames; every agent is the ego of its
own sample in turn. Targets: vehicles with at least {m['gt_min_points']} LiDAR hit(s) of any
agent, in the ego's frame.

## Model
64 geometric BEV channels -> BaseBEVBackbone (layer_nums {bb['layer_nums']}, strides
{bb['layer_strides']}, filters {bb['num_filters']}, upsample {bb['upsample_strides']} to
{bb['num_upsample_filters']}) -> shrink_conv to C = {cfg['channels']} -> detection head (2
anchors). Selection {v['selection']}, FCA {'on' if v['fca'] else 'off'} (heads
{cfg['fca']['heads']}, points {cfg['fca']['points']}), CBP {'on' if v['cbp'] else 'off'}, fusion
{v['fusion']}; NaiveCompressor C -> {cfg['compressed']} -> C, fp16 rounding of what is sent in
the forward pass.

## Training
{"- Started from the single-agent pretraining run's backbone, shrink_conv and head (models/README.md)." if init else '- From scratch.'}
- {info['epochs']} epochs of {info['steps'] // max(info['epochs'], 1)} steps ({info['steps']} steps, batch {tc['batch']}, y / x flips {'on' if tc['flip'] else 'off'}); Adam lr {tc['lr']}, eps {tc['eps']}, weight decay {tc['weight_decay']}, MultiStep x{tc['lr_gamma']} after epochs {tc['milestones']}; focal loss (alpha 0.25, gamma 2, positive weight 2), smooth-L1 (sigma 3, weight 2), direction (0.2){', L_ctr (BCE on the ' + tc['ctr_target'] + ' mask)' if v['selection'] in ('density', 'confidence') else ''}; seed {info['seed']}.
{curriculum}- Wall time {run['wall'] / 60:.1f} min on this machine (2-core x86-64 VM, {info.get('threads', 1)} torch threads, OpenBLAS; other work ran beside it at times: see the note of the session that trained it).

Validation (every epoch, {tc['val_max_samples']} samples spread over the split, neighbours at {tc['val_ratio'] * 100:g} %):

| epoch | val loss | AP@0.3 | AP@0.5 | AP@0.7 |
|---|---|---|---|---|
{history}

## Test AP (PyTorch, `training/evaluate.py`, {test['samples']} samples of the test split)
OpenCOOD's way: sigmoid > 0.2, rotated NMS 0.15, greedy matching by BEV IoU in score order,
VOC all-point AP over the pooled, globally sorted detections.

{_ap_table(test, cfg, sharing)}

## Deviations from the paper's training configuration, and why
- Backbone and C: the paper's PointPillars backbone at C = 256 costs several seconds per step on
  2 CPU cores; C = {cfg['channels']} with a {len(bb['layer_nums'])}-block backbone takes {run['step_s']:.2f} s a step here (median)
  and keeps the agents' inference real-time. The {cfg['compressed']}-channel fp16 code on the wire is the paper's.
- Epochs: short epochs of a fixed number of steps, so the learning-rate steps and CBP's decay
  (every epoch instead of every 5) happen within the 45-minute budget per variant.
- Data: FadeLink's simulator (geometric BEV channels from ray-cast LiDAR), not OPV2V/CARLA.

## Known limits
- Trained and tested on the simulator only; the AP is not comparable with published OPV2V figures.
- Short training (a few thousand steps of batch 1): the validation curve may still be rising at
  the last epoch, and the hand-made pipeline's detector scores well above it on the same scenes
  (`fadelink bench detection --models models`).
- The roadside unit's view (a pole-mounted sensor, few samples of it) is its weak spot: its own
  AP is far below the vehicles' (the agents report AP per agent).
"""


def ablation_row(name, runs):
    run = runs.get(name)
    v = VARIANTS[name]
    mark = lambda b: "yes" if b else "no"  # noqa: E731
    cells = [mark(v["fca"]), mark(v["cbp"]), mark(v["fusion"] == "faf")]
    if run is None:
        return "| " + " | ".join(cells) + " | not trained | | |"
    ap = run["test"]["ratios"]["0.01"]["ap"]
    base = runs.get("fadelead")
    out = []
    for k in IOUS:
        text = f"{ap[k]:.4f}"
        if base is not None and name != "fadelead":
            text += f" ({ap[k] - base['test']['ratios']['0.01']['ap'][k]:+.4f})"
        out.append(text)
    return "| " + " | ".join(cells + out) + " |"


def pretraining(runs_dir):
    """The paragraph on the pretraining run every variant starts from (runs_dir/pretrain)."""
    path = os.path.join(runs_dir, "pretrain")
    if not os.path.exists(os.path.join(path, "config.json")):
        return ""
    with open(os.path.join(path, "config.json")) as f:
        info = json.load(f)
    with open(os.path.join(path, "log.jsonl")) as f:
        epochs = [r for r in map(json.loads, f) if r["type"] == "epoch"]
    wall = info.get("wall_seconds", epochs[-1]["seconds"] if epochs else 0.0)
    last = epochs[-1]["val_ap"] if epochs else {}
    return (f"Every variant starts from one single-agent pretraining run (variant `single`, "
            f"{info['epochs']} epochs, {info['steps']} steps, {wall / 60:.1f} min here, last "
            f"validation AP@0.5 {last.get('0.5', float('nan')):.3f}), then trains "
            f"its own modules and the shared ones with the same schedule (the card's), the "
            f"single-agent variant included, so every row has the same data and budget.\n")


def index(runs, runs_dir):
    rows = ["| variant | what | AP@0.5 1 % | AP@0.5 5 % | AP@0.5 10 % | AP@0.7 1 % | AP@0.7 5 % | "
            "AP@0.7 10 % | fp16 values at 1 % | training |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name in ORDER:
        if name not in runs:
            continue
        run = runs[name]
        r = run["test"]["ratios"]
        cfg = run["info"]["config"]
        sharing = VARIANTS[name]["selection"] is not None
        cell = lambda k, q: f"{r[q]['ap'][k]:.4f}" if q in r and (sharing or q == "0.01") else ""  # noqa: E731
        bytes_1 = (f"{_payload_bytes(r['0.01']['cells_sent'], cfg) / 1000:.1f} kB" if sharing
                   else "-")
        rows.append(f"| [{name}]({name}/README.md) | {DESCRIPTION[name]} | "
                    + " | ".join(cell("0.5", q) for q in RATIOS) + " | "
                    + " | ".join(cell("0.7", q) for q in RATIOS)
                    + f" | {bytes_1} | {run['wall'] / 60:.1f} min |")
    ablation = ["| FCA | CBP | FAF | AP@0.3 | AP@0.5 | AP@0.7 |", "|---|---|---|---|---|---|"]
    ablation += [ablation_row(n, runs) for n in ("no_cbp", "no_fca", "no_faf", "fadelead")]
    return f"""# Shipped models

Every file here is written by `scripts/train.sh` (`training/model_cards.py` copies each run's
outputs and writes the cards from them); rerunning it reproduces them (seeded; torch's CPU
kernels are deterministic at a fixed thread count). Each folder holds `model.safetensors`,
`config.json`, the curves and the test evaluation; `fadelink agent/demo --model models/<variant>`
runs one in the C++ agents.

{pretraining(runs_dir)}
Test AP (PyTorch, test split, every agent as the ego; the neighbours send the given share of
their cells; "fp16 values" is cells x 16 channels x 2 bytes per message, before the index and
header that the wire format adds):

{chr(10).join(rows)}

## Ablation (the paper's Table "Ablation study", neighbours at 1 %)

{chr(10).join(ablation)}

The paper reports that without CBP training collapses on OPV2V; here every cooperative variant
starts from the pretrained single-agent backbone and head, which gives the shared features
meaning from the first step. Whether that removes the collapse is read off the `no_cbp`
curves ([no_cbp/loss.png](no_cbp/loss.png), [no_cbp/val_ap.png](no_cbp/val_ap.png)).
"""


def install(runs_dir, models_dir, export):
    with open(os.path.join(export, "manifest.json")) as f:
        manifest = json.load(f)
    runs = {}
    for name in ORDER:
        run = os.path.join(runs_dir, name)
        if not all(os.path.exists(os.path.join(run, f)) for f in FILES):
            continue
        runs[name] = _read_run(run, manifest)
        dst = os.path.join(models_dir, name)
        os.makedirs(dst, exist_ok=True)
        for f in FILES:
            shutil.copyfile(os.path.join(run, f), os.path.join(dst, f))
        # The pretraining run's path as seen from the runs folder, not this machine's.
        info = runs[name]["info"]
        if info.get("init"):
            info["init"] = os.path.relpath(info["init"], runs_dir)
            with open(os.path.join(dst, "config.json"), "w") as f:
                json.dump(info, f, indent=1)
        with open(os.path.join(dst, "README.md"), "w") as f:
            f.write(card(name, runs[name]))
    if not runs:
        raise ValueError(f"{runs_dir}: no finished run (each needs {', '.join(FILES)})")
    with open(os.path.join(models_dir, "README.md"), "w") as f:
        f.write(index(runs, runs_dir))
    return sorted(runs)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", required=True, help="scripts/train.sh's runs folder")
    p.add_argument("--models", required=True, help="the models/ folder to write")
    p.add_argument("--export", required=True, help="the training export the runs read")
    a = p.parse_args(argv)
    print("installed:", ", ".join(install(a.runs, a.models, a.export)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
