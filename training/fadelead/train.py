"""Training loop of one variant (training/README.md): seeded, a checkpoint every epoch that a
later run resumes from, a progress line every N steps, OUT/log.jsonl, loss and validation PNGs,
and at the end OUT/model.safetensors + OUT/config.json."""

import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch

from .dataset import TrainExport
from .evaluate import evaluate, spread
from .losses import LOSS_DEFAULTS, center_loss, detection_loss
from .model import VARIANTS, FadeLeadModel, cbp_ratio, make_config, parameter_count
from .reference import make_anchors
from .targets import anchor_targets, center_target

TRAIN_DEFAULTS = {
    "lr": 2e-3, "eps": 1e-10, "weight_decay": 1e-4,   # Adam, the paper's Appendix
    "milestones": [10, 20], "lr_gamma": 0.1,          # MultiStepLR
    "batch": 1,                 # samples per optimizer step (gradients summed, loss averaged)
    "flip": True,               # random y / x mirrors, consistent across agents
    "ctr_target": "footprint",  # L_ctr target: "footprint" (bits 0|1) or "centre" (bit 0)
    "val_ratio": 0.05,          # neighbours' ratio for the per-epoch validation AP
    "val_max_samples": 20,      # validation frames per epoch (None: the whole split)
    "every_ego": True,          # one sample per agent as the ego (dataset.TrainExport)
    "losses": dict(LOSS_DEFAULTS),
}


def split_overrides(overrides):
    """{'train': {...}, other model keys...} -> (model overrides, train config)."""
    overrides = dict(overrides or {})
    train = json.loads(json.dumps(TRAIN_DEFAULTS))
    for k, v in overrides.pop("train", {}).items():
        if k not in train:
            raise KeyError(f"unknown config key train.{k}")
        if k == "losses":
            unknown = set(v) - set(LOSS_DEFAULTS)
            if unknown:
                raise KeyError(f"unknown config keys train.losses.{sorted(unknown)}")
            train[k].update(v)
        else:
            train[k] = v
    return overrides, train


def anchors_for(grid, cfg):
    a = cfg["anchors"]
    return make_anchors(grid.anchor_grid(), grid.H, grid.W, tuple(a["yaws"]), a["l"], a["w"],
                        a["h"], a["z"]).numpy()


def sample_loss(model, sample, anchors, train_cfg, cbp_r):
    """Loss parts (tensors) of one sample."""
    t = anchor_targets(anchors, sample["boxes"])
    targets = {k: torch.from_numpy(v) for k, v in t.items()}
    out = model(torch.from_numpy(sample["bev"]), torch.from_numpy(sample["density"]),
                torch.from_numpy(sample["pairwise"]), cbp_r=cbp_r)
    parts = detection_loss(out["cls"], out["reg"], out["dir"], targets, train_cfg["losses"])
    if out["conf_logits"] is not None:
        ctr = torch.from_numpy(center_target(sample["center"], train_cfg["ctr_target"]))
        parts["ctr"] = center_loss(out["conf_logits"], ctr, train_cfg["losses"]["ctr_weight"])
    return parts


def init_from(model, path):
    """Copies the tensors of `path` (a model.safetensors or a checkpoint.pt) whose names and
    shapes the model has, e.g. a pretrained single-agent backbone and head into a cooperative
    variant. Returns a one-line summary; refuses a file that shares nothing."""
    if path.endswith(".pt"):
        source = {k: v.numpy() for k, v in torch.load(path)["model"].items()}
    else:
        from .safetensors_io import read_safetensors
        source = read_safetensors(path)[0]
    state = model.state_dict()
    taken = {k: torch.from_numpy(np.array(v, dtype=np.float32)).to(state[k].dtype)
             for k, v in source.items() if k in state and tuple(state[k].shape) == v.shape}
    if not taken:
        raise ValueError(f"{path}: no tensor matches the model's names and shapes")
    state.update(taken)
    model.load_state_dict(state)
    prefixes = sorted({k.split(".")[0] for k in taken})
    return f"initialised {len(taken)} of {len(state)} tensors from {path} ({', '.join(prefixes)})"


def plot(history, steps, out):
    """OUT/loss.png (training loss per logged step, validation loss per epoch) and
    OUT/val_ap.png (validation AP per epoch)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    if steps:
        x = [s["step"] for s in steps]
        for k in sorted({k for s in steps for k in s["loss"]}):
            ax.plot(x, [s["loss"].get(k, np.nan) for s in steps], label=f"train {k}")
    if history:
        ax.plot([h["step"] for h in history], [h["val_loss"] for h in history], "ko-",
                label="val total")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "loss.png"), dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4))
    for iou in ("0.3", "0.5", "0.7"):
        ax.plot([h["epoch"] + 1 for h in history], [h["val_ap"].get(iou, np.nan) for h in history],
                "o-", label=f"AP@{iou}")
    ax.set_xlabel("epoch")
    ax.set_ylabel("validation AP")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "val_ap.png"), dpi=100)
    plt.close(fig)


def load_overrides(config):
    """--config: a dict, a JSON file or inline JSON."""
    if isinstance(config, dict):
        return config
    if config and os.path.exists(config):
        with open(config) as f:
            return json.load(f)
    return json.loads(config or "{}")


def train_step(model, opt, dataset, batch, anchors, train_cfg, cbp_r):
    """One optimizer step over the samples `batch`; returns the mean loss parts and total."""
    opt.zero_grad()
    sums = {}
    for i in batch:
        parts = sample_loss(model, dataset[int(i)], anchors, train_cfg, cbp_r)
        (sum(parts.values()) / len(batch)).backward()
        for name, v in parts.items():
            sums[name] = sums.get(name, 0.0) + float(v) / len(batch)
    opt.step()
    sums["total"] = sum(sums.values())
    return sums


def validate(model, dataset, anchors, train_cfg):
    """Validation loss (inference mode: no CBP) and AP at the validation ratio."""
    model.eval()
    if not len(dataset):
        return float("nan"), {}
    n = train_cfg["val_max_samples"]
    with torch.no_grad():
        loss = float(np.mean([float(sum(sample_loss(model, dataset[i], anchors, train_cfg,
                                                    0.0).values()))
                              for i in spread(len(dataset), n)]))
    ratio = train_cfg["val_ratio"]
    return loss, evaluate(model, dataset, (ratio,), n)[f"{ratio:g}"]["ap"]


def restore(a, model, opt, sched, cfg, train_cfg):
    """--resume: the state after the checkpoint's epoch; else a fresh log (and --init).
    Returns (first epoch, step, history, steps, wall seconds of the earlier sessions)."""
    ckpt_path = os.path.join(a.out, "checkpoint.pt")
    if a.resume and os.path.exists(ckpt_path):
        ck = torch.load(ckpt_path)
        if ck["config"] != cfg or ck["train_config"] != train_cfg:
            raise ValueError(f"{ckpt_path}: trained with another configuration; use a new --out")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        print(f"resumed from {ckpt_path} after epoch {ck['epoch'] + 1}", flush=True)
        return (ck["epoch"] + 1, ck["step"], ck["history"], ck["steps"],
                ck.get("wall_seconds", 0.0))
    log_path = os.path.join(a.out, "log.jsonl")
    if os.path.exists(log_path):
        os.remove(log_path)
    if a.init:
        print(init_from(model, a.init), flush=True)
    return 0, 0, [], [], 0.0


def run(a):
    """Trains per the parsed arguments; returns {'history', 'steps', 'model'}."""
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    torch.use_deterministic_algorithms(True, warn_only=True)
    os.makedirs(a.out, exist_ok=True)
    model_over, train_cfg = split_overrides(load_overrides(a.config))
    model_over["variant"] = a.variant
    cfg = make_config(model_over)
    train_ds, val_ds = (TrainExport(a.export, split, max_agents=cfg["max_agents"],
                                    every_ego=train_cfg["every_ego"]) for split in ("train", "val"))
    if len(train_ds) == 0:
        raise ValueError(f"{a.export}: the train split is empty")
    model = FadeLeadModel(cfg, train_ds.grid.cell)
    opt = torch.optim.Adam(model.parameters(), lr=train_cfg["lr"], eps=train_cfg["eps"],
                           weight_decay=train_cfg["weight_decay"])
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, train_cfg["milestones"],
                                                 train_cfg["lr_gamma"])
    start_epoch, step, history, steps, wall_before = restore(a, model, opt, sched, cfg, train_cfg)
    anchors = anchors_for(train_ds.grid, cfg)
    nb = train_cfg["batch"]
    per_epoch = len(train_ds) if a.max_steps is None else min(len(train_ds), a.max_steps * nb)
    steps_per_epoch = math.ceil(per_epoch / nb)
    print(f"{cfg['variant']}: {parameter_count(model):,} parameters, {len(train_ds)} train / "
          f"{len(val_ds)} val samples, {steps_per_epoch} steps per epoch", flush=True)
    log = open(os.path.join(a.out, "log.jsonl"), "a")

    def record(rec):
        log.write(json.dumps(rec) + "\n")
        log.flush()

    t_start, train_seconds, done_here = time.time(), 0.0, 0

    def wall():  # over every session of the run (a resume adds to the checkpoint's)
        return wall_before + time.time() - t_start
    for epoch in range(start_epoch, a.epochs):
        model.train()
        # Per-epoch generators: the order and flips of epoch e do not depend on a resume.
        order = np.random.default_rng([a.seed, epoch]).permutation(len(train_ds))[:per_epoch]
        train_ds.set_flip(np.random.default_rng([a.seed, epoch, 1]) if train_cfg["flip"] else None)
        cbp_r = cbp_ratio(cfg, epoch) if VARIANTS[cfg["variant"]]["cbp"] else 0.0
        for k in range(steps_per_epoch):
            t_step = time.time()
            sums = train_step(model, opt, train_ds, order[k * nb:(k + 1) * nb], anchors,
                              train_cfg, cbp_r)
            step, done_here = step + 1, done_here + 1
            train_seconds += time.time() - t_step
            if step % a.log_every == 0 or k == steps_per_epoch - 1:
                rate = done_here / max(train_seconds, 1e-9)  # training steps only
                left = (a.epochs - epoch - 1) * steps_per_epoch + steps_per_epoch - k - 1
                steps.append({"type": "step", "epoch": epoch, "step": step, "loss": sums,
                              "lr": opt.param_groups[0]["lr"], "cbp_r": cbp_r,
                              "steps_per_s": rate, "eta_s": left / rate,
                              "seconds": wall()})
                record(steps[-1])
                print(f"epoch {epoch + 1}/{a.epochs} step {k + 1}/{steps_per_epoch} "
                      + " ".join(f"{n} {v:.4f}" for n, v in sums.items())
                      + f" | {rate:.2f} steps/s ETA {left / rate / 60:.1f} min", flush=True)
        sched.step()
        val_loss, val_ap = validate(model, val_ds, anchors, train_cfg)
        history.append({"type": "epoch", "epoch": epoch, "step": step, "val_loss": val_loss,
                        "val_ap": val_ap, "cbp_r": cbp_r, "seconds": wall()})
        record(history[-1])
        print(f"epoch {epoch + 1}/{a.epochs} done: val loss {val_loss:.4f} AP "
              + " ".join(f"@{k} {v:.3f}" for k, v in val_ap.items()), flush=True)
        ckpt_path = os.path.join(a.out, "checkpoint.pt")
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(),
                    "scheduler": sched.state_dict(), "epoch": epoch, "step": step,
                    "history": history, "steps": steps, "config": cfg,
                    "train_config": train_cfg, "wall_seconds": wall()}, ckpt_path + ".tmp")
        os.replace(ckpt_path + ".tmp", ckpt_path)  # a crash never leaves half a checkpoint
        plot(history, steps, a.out)
    log.close()
    scenes = {s: sorted(x.seed for x in TrainExport(a.export, s).scenes)
              for s in ("train", "val", "test")}
    model.export(os.path.join(a.out, "model.safetensors"), os.path.join(a.out, "config.json"),
                 extra={"epochs": a.epochs, "steps": step, "seed": a.seed, "threads": a.threads,
                        "wall_seconds": round(wall(), 1), "init": a.init,
                        "train_config": train_cfg, "scenes": scenes,
                        "exporter": train_ds.manifest.get("exporter", "")},
                 fp16=a.fp16_weights)
    return {"history": history, "steps": steps, "model": model}


def parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--export", required=True, help="training export root (manifest.json)")
    p.add_argument("--variant", default="fadelead", choices=sorted(VARIANTS))
    p.add_argument("--epochs", type=int, default=1)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    p.add_argument("--config", help="JSON overrides (a file or inline): model keys, 'train': {...}")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--max-steps", type=int, help="steps per epoch at most (smoke runs)")
    p.add_argument("--log-every", type=int, default=10)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--fp16-weights", action="store_true", help="store the exported weights as F16")
    p.add_argument("--init", help="start from the matching tensors of a model.safetensors or "
                                  "checkpoint.pt (e.g. a pretrained single-agent run)")
    return p


def main(argv=None):
    run(parser().parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
