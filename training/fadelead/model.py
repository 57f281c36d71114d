"""FadeLead and its baselines as one configurable PyTorch model (training/README.md).

Per sample (one frame, A agents, agent 0 the ego):
  F_i   = ReLU(shrink_conv(backbone(BEV_i)))                       C x H x W each
  C_i   = sigmoid(confidence.conv(F_i))                            (L_ctr supervises the logit)
  per neighbour j, in its own frame:
    score  = (1 - norm(D_j)) * C_j (FCA's density prior; "no_fca": C_j)
    M_FG   = top-k (k = floor(r H W)) or threshold of score
    F_j    = FCA(F_j, cells of M_FG)                               (fadelead, no_cbp, no_faf)
    M_sh   = M_FG | MineBG(F_j, C_j, D_j, M_FG, r_cbp, tau)        (training only, CBP variants)
    sent   = fp16(compressor.encoder(F_j)) * M_sh                  (straight-through rounding)
    F_sh_j = compressor.decoder(sent) * M_sh                       (the decoded sent cells)
    warped into the ego frame with pairwise T[0, j] (reference.warp_affine), M_sh_j likewise
  fused = FAF(F_0, F_sh, M_sh) | max | Where2comm attention | F_0 (single)
  cls, reg, dir = head(fused)
Where2comm and CoSDH select on the smoothed max-anchor sigmoid of the agent's own cls logits
(Where2comm's confidence; CoSDH additionally multiplies by the ego's demand D_0 < 4 points, in
the ego frame after warping).
"""

import copy
import json
import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from .reference import (ConfidenceGenerator, DetectionHead, Faf, Fca, NaiveCompressor,
                        gaussian_smooth, max_fusion, refine_confidence, warp_affine)
from .safetensors_io import write_safetensors

DEFAULT_CONFIG = {
    "variant": "fadelead",
    "in_channels": 64,
    "backbone": {"layer_nums": [2, 2], "layer_strides": [1, 2], "num_filters": [64, 64],
                 "upsample_strides": [1, 2], "num_upsample_filters": [64, 64]},
    "channels": 256,
    "compressor": True,           # NaiveCompressor C -> compressed -> C on what is sent
    "compressed": 16,
    "fp16": True,                 # round what is sent to fp16 in the forward pass
    "fca": {"heads": 8, "points": 4},
    "anchors": {"yaws": [0.0, 90.0], "l": 3.9, "w": 1.6, "h": 1.56, "z": -1.0},
    "select": {"mode": "topk", "ratio": 0.05, "threshold": 0.01},
    "cbp": {"r0": 0.1, "gamma": 0.8, "step": 5, "tau": 0.01},
    "smooth": {"k": 5, "sigma": 1.0},
    "cosdh_demand_points": 4.0,
    "max_agents": 5,
    "bn_momentum": 0.1,           # OpenCOOD: 0.01; 0.1 so short CPU runs get usable BN stats
    "cls_prior": 0.01,            # cls_head bias = -log((1 - p) / p) at init (None: torch's)
}

# selection: which map ranks the cells; fca: deformable attention at the selected cells;
# cbp: MineBG during training; fusion: how the ego combines what it received.
VARIANTS = {
    "fadelead": {"selection": "density", "fca": True, "cbp": True, "fusion": "faf"},
    "no_cbp": {"selection": "density", "fca": True, "cbp": False, "fusion": "faf"},
    "no_fca": {"selection": "confidence", "fca": False, "cbp": True, "fusion": "faf"},
    "no_faf": {"selection": "density", "fca": True, "cbp": True, "fusion": "max"},
    "where2comm": {"selection": "where2comm", "fca": False, "cbp": False, "fusion": "attention"},
    "cosdh": {"selection": "cosdh", "fca": False, "cbp": False, "fusion": "max"},
    "single": {"selection": None, "fca": False, "cbp": False, "fusion": None},
}

BN_EPS = 1e-3  # OpenCOOD BaseBEVBackbone / NaiveCompressor


def make_config(overrides=None):
    """DEFAULT_CONFIG with `overrides` merged in (nested dicts merge key by key)."""
    cfg = copy.deepcopy(DEFAULT_CONFIG)

    def merge(dst, src, path):
        for k, v in src.items():
            if k not in dst:
                raise KeyError(f"unknown config key {path}{k}")
            if isinstance(dst[k], dict):
                merge(dst[k], v, f"{path}{k}.")
            else:
                dst[k] = v
    merge(cfg, overrides or {}, "")
    if cfg["variant"] not in VARIANTS:
        raise ValueError(f"variant {cfg['variant']!r} is not one of {sorted(VARIANTS)}")
    return cfg


class BaseBEVBackbone(nn.Module):
    """OpenCOOD's BaseBEVBackbone: blocks[i] = ZeroPad2d(1), Conv3x3(stride), BN, ReLU, then
    layer_nums[i] x (Conv3x3, BN, ReLU); deblocks[i] = ConvTranspose2d(s, stride s) (or a
    Conv2d(1/s, stride 1/s) for s < 1), BN, ReLU; the deblocks' outputs are concatenated."""

    def __init__(self, cfg, in_channels, momentum=0.01):
        super().__init__()
        nums, strides, filters = cfg["layer_nums"], cfg["layer_strides"], cfg["num_filters"]
        ups, up_filters = cfg["upsample_strides"], cfg["num_upsample_filters"]
        if not len(nums) == len(strides) == len(filters) == len(ups) == len(up_filters):
            raise ValueError("backbone: layer_nums, layer_strides, num_filters, "
                             "upsample_strides and num_upsample_filters differ in length")
        inputs = [in_channels] + list(filters[:-1])
        self.blocks, self.deblocks = nn.ModuleList(), nn.ModuleList()
        total = 1
        for i, (n, s, c) in enumerate(zip(nums, strides, filters)):
            layers = [nn.ZeroPad2d(1), nn.Conv2d(inputs[i], c, 3, stride=s, padding=0, bias=False),
                      nn.BatchNorm2d(c, eps=BN_EPS, momentum=momentum), nn.ReLU()]
            for _ in range(n):
                layers += [nn.Conv2d(c, c, 3, padding=1, bias=False),
                           nn.BatchNorm2d(c, eps=BN_EPS, momentum=momentum), nn.ReLU()]
            self.blocks.append(nn.Sequential(*layers))
            total *= s
            u = ups[i]
            if u != total:
                raise ValueError(f"backbone: deblock {i} upsamples by {u}, the blocks so far "
                                 f"stride {total}: the maps would not concatenate")
            if u >= 1:
                up = nn.ConvTranspose2d(c, up_filters[i], int(u), stride=int(u), bias=False)
            else:
                up = nn.Conv2d(c, up_filters[i], round(1 / u), stride=round(1 / u), bias=False)
            self.deblocks.append(nn.Sequential(
                up, nn.BatchNorm2d(up_filters[i], eps=BN_EPS, momentum=momentum), nn.ReLU()))
        self.out_channels = sum(up_filters)

    def forward(self, x):
        ups = []
        for block, deblock in zip(self.blocks, self.deblocks):
            x = block(x)
            ups.append(deblock(x))
        return torch.cat(ups, 1)


def fp16_round(x):
    """Forward: x rounded to fp16 (what goes on the wire); backward: identity."""
    return x + (x.half().float() - x).detach()


def select_cells(score, ratio=None, threshold=None):
    """Boolean mask (shaped as score): the top floor(ratio * cells) cells, or score > threshold."""
    flat = score.reshape(-1)
    mask = torch.zeros_like(flat, dtype=torch.bool)
    if threshold is not None:
        mask = flat > threshold
    else:
        k = int(math.floor(ratio * flat.numel() + 1e-9))
        if k > 0:
            mask[torch.topk(flat, k).indices] = True
    return mask.reshape(score.shape)


@torch.no_grad()
def mine_background(feats, conf, density, fg, r, tau):
    """CBP's MineBG (the FadeLead paper's Algorithm 1) on one map: feats C x H x W, conf / density /
    fg H x W. Anchors = the top floor(r H W) background cells by C_BG = (1 - C) * D; the pool is
    the other background cells; the top floor(tau H W) pool cells by cosine similarity to the
    anchors (the mean over anchors of the cosine, i.e. to their mean unit vector) are selected.
    Returns the selected mask (H x W bool)."""
    c, h, w = feats.shape
    hw = h * w
    bg = ~fg.reshape(-1)
    k_a = min(int(math.floor(r * hw + 1e-9)), int(bg.sum()))
    k_t = int(math.floor(tau * hw + 1e-9))
    sel = torch.zeros(hw, dtype=torch.bool)
    if k_a <= 0 or k_t <= 0:
        return sel.reshape(h, w)
    c_bg = ((1 - conf) * density).reshape(-1).clone()
    c_bg[~bg] = -float("inf")
    anchors = torch.topk(c_bg, k_a).indices
    pool = bg.clone()
    pool[anchors] = False
    k_t = min(k_t, int(pool.sum()))
    if k_t <= 0:
        return sel.reshape(h, w)
    unit = F.normalize(feats.reshape(c, hw), dim=0)
    sim = unit[:, anchors].mean(1) @ unit
    sim[~pool] = -float("inf")
    sel[torch.topk(sim, k_t).indices] = True
    return sel.reshape(h, w)


def cbp_ratio(cfg, epoch):
    """The curriculum r = r0 * gamma^(epoch // step)."""
    c = cfg["cbp"]
    return c["r0"] * c["gamma"] ** (epoch // c["step"])


def attention_fusion(maps):
    """Where2comm's per-cell scaled dot-product attention over the agents (maps N x C x H x W,
    ego first); returns the ego's row, 1 x C x H x W."""
    n, c, h, w = maps.shape
    x = maps.reshape(n, c, h * w).permute(2, 0, 1)          # HW x N x C
    score = torch.bmm(x, x.transpose(1, 2)) / math.sqrt(c)
    out = torch.bmm(score.softmax(-1), x)[:, 0]             # HW x C
    return out.t().reshape(1, c, h, w)


class FadeLeadModel(nn.Module):
    """The model of one variant. State_dict names are the C++ contract (training/README.md)."""

    def __init__(self, cfg, cell_size):
        super().__init__()
        self.cfg = cfg
        self.v = VARIANTS[cfg["variant"]]
        self.cell_size = float(cell_size)
        c = cfg["channels"]
        self.backbone = BaseBEVBackbone(cfg["backbone"], cfg["in_channels"], cfg["bn_momentum"])
        self.shrink_conv = nn.Conv2d(self.backbone.out_channels, c, 1)
        anchors = len(cfg["anchors"]["yaws"])
        self.head = DetectionHead(c, anchors)
        if cfg["cls_prior"]:
            p = cfg["cls_prior"]
            nn.init.constant_(self.head.cls_head.bias, -math.log((1 - p) / p))
        self.confidence = (ConfidenceGenerator(c, anchors=1)
                           if self.v["selection"] in ("density", "confidence") else None)
        self.fca = Fca(c, cfg["fca"]["heads"], cfg["fca"]["points"]) if self.v["fca"] else None
        self.faf = Faf(c) if self.v["fusion"] == "faf" else None
        self.compressor = (NaiveCompressor(c, cfg["compressed"], BN_EPS, cfg["bn_momentum"])
                           if cfg["compressor"] and self.v["fusion"] else None)

    # -- pieces
    def encode(self, bev):
        return F.relu(self.shrink_conv(self.backbone(bev)))

    def head_confidence(self, feats):
        """Where2comm's confidence: max over anchors of sigmoid(cls), smoothed; N x 1 x H x W."""
        conf = self.head.cls_head(feats).sigmoid().max(1, keepdim=True)[0]
        s = self.cfg["smooth"]
        return gaussian_smooth(conf, s["k"], s["sigma"])

    def send(self, feats, mask):
        """What a neighbour's map becomes at the receiver: 1 x C x H x W, mask 1 x 1 x H x W."""
        round_ = fp16_round if self.cfg["fp16"] else (lambda x: x)
        if self.compressor is None:
            return round_(feats) * mask
        code = round_(self.compressor.encoder(feats)) * mask
        return self.compressor.decoder(code) * mask

    def _selection(self, ratio, threshold):
        sel = self.cfg["select"]
        if ratio is None and threshold is None:
            if sel["mode"] == "threshold":
                threshold = sel["threshold"]
            else:
                ratio = sel["ratio"]
        return ratio, threshold

    # -- forward
    def forward(self, bev, density, pairwise, ratio=None, threshold=None, cbp_r=0.0, feats=None):
        """bev A x 64 x H x W, density A x H x W, pairwise A x A x 4 x 4 (T[i, j]: i -> j);
        feats: encode(bev) when the caller has it (evaluation at several ratios).
        Returns dict: cls, reg, dir (1 x . x H x W), conf_logits (A x 1 x H x W or None),
        masks (N x 1 x H x W in the ego frame), sent_cells (per neighbour, in its frame)."""
        ratio, threshold = self._selection(ratio, threshold)
        if self.v["selection"] is None:
            bev = bev[:1]  # single agent: the neighbours' maps are never used
        if feats is None:
            feats = self.encode(bev)
        a, c, h, w = feats.shape
        out = {"conf_logits": None, "masks": torch.zeros(0, 1, h, w), "sent_cells": []}
        if self.confidence is not None:
            out["conf_logits"] = self.confidence.conv(feats)
        ego = feats[:1]
        mode = self.v["selection"]
        if mode is None or a == 1 and self.v["fusion"] != "faf":
            fused = ego
        else:
            shared, masks = [], []
            head_conf = self.head_confidence(feats) if mode in ("where2comm", "cosdh") else None
            for j in range(1, a):
                fj = feats[j:j + 1]
                t = pairwise[0, j]
                if mode == "cosdh":
                    # Selection in the ego frame: the ego's demand times the warped supply.
                    sent = self.send(fj, torch.ones(1, 1, h, w))
                    supply = warp_affine(head_conf[j:j + 1], t, self.cell_size)
                    demand = (density[0] < self.cfg["cosdh_demand_points"]).float()
                    m = select_cells((demand * supply)[0, 0].detach(), ratio, threshold)
                    m = m.float()[None, None]
                    shared.append(warp_affine(sent, t, self.cell_size) * m)
                    masks.append(m)
                    out["sent_cells"].append(int(m.sum()))
                    continue
                if mode == "where2comm":
                    score = head_conf[j, 0]
                else:
                    cj = out["conf_logits"][j, 0].sigmoid()
                    score = refine_confidence(cj, density[j]) if mode == "density" else cj
                fg = select_cells(score.detach(), ratio, threshold)
                if self.fca is not None and bool(fg.any()):
                    fj = self.fca(fj, torch.nonzero(fg.reshape(-1))[:, 0])
                m = fg
                if self.v["cbp"] and self.training and cbp_r > 0:
                    cj = out["conf_logits"][j, 0].sigmoid()
                    m = fg | mine_background(fj[0].detach(), cj.detach(), density[j], fg, cbp_r,
                                             self.cfg["cbp"]["tau"])
                m = m.float()[None, None]
                out["sent_cells"].append(int(m.sum()))
                shared.append(warp_affine(self.send(fj, m), t, self.cell_size))
                masks.append(warp_affine(m, t, self.cell_size))
            if shared:
                shared, masks = torch.cat(shared, 0), torch.cat(masks, 0)
            else:  # nobody else: FAF sees a zero map with a zero mask (= F_ego + proj_out.bias)
                shared, masks = torch.zeros(1, c, h, w), torch.zeros(1, 1, h, w)
            out["masks"] = masks
            if self.v["fusion"] == "faf":
                fused = self.faf(ego, shared, masks)
            elif self.v["fusion"] == "max":
                fused = max_fusion(ego, shared)
            else:
                fused = attention_fusion(torch.cat([ego, shared], 0))
        out["cls"], out["reg"], out["dir"] = self.head(fused)
        return out

    # -- export
    def export_tensors(self):
        """{name: float32 array}: the state_dict without BN's num_batches_tracked. For the
        Where2comm / CoSDH variants the confidence the agents compute is the head's cls conv
        (max over anchors of its sigmoid), so it is also written as confidence.conv."""
        t = {k: v.detach().cpu().numpy().astype(np.float32)
             for k, v in self.state_dict().items() if not k.endswith("num_batches_tracked")}
        if self.confidence is None and self.v["selection"] is not None:
            t["confidence.conv.weight"] = t["head.cls_head.weight"].copy()
            t["confidence.conv.bias"] = t["head.cls_head.bias"].copy()
        return t

    def export(self, path, config_path=None, extra=None, fp16=False):
        tensors = self.export_tensors()
        if fp16:
            tensors = {k: v.astype(np.float16) for k, v in tensors.items()}
        meta = {"format": "fadelead-model", "variant": self.cfg["variant"],
                "heads": self.cfg["fca"]["heads"], "bn": "raw (not folded), eps 1e-3"}
        meta.update(extra or {})
        write_safetensors(path, tensors, meta)
        if config_path:
            with open(config_path, "w") as f:
                json.dump({"config": self.cfg, "cell_size": self.cell_size,
                           "tensors": {k: list(v.shape) for k, v in sorted(tensors.items())},
                           **(extra or {})}, f, indent=1)
        return tensors


def parameter_count(model):
    return sum(p.numel() for p in model.parameters())
