"""Reader of FadeLink's training export (format v1, training/README.md) and a synthetic writer.

One sample is one (scene, frame): every agent's BEV input, density, centre mask, poses and the
ego's target boxes. Files are opened with numpy memmaps (np.load(mmap_mode="r")), so a sample
reads only its own frame. Errors name the file and the field.
"""

import hashlib
import json
import math
import os

import numpy as np
import torch

FORMAT, VERSION = "fadelink-train", 1
SPLITS = ("train", "val", "test")
GEOMETRIC_CHANNELS = 64
# The per-scene files: name -> (dtype, shape as a function of (F, A, C, H, W), or None = [N, 12]).
FILES = {
    "bev.npy": (np.float16, lambda f, a, c, h, w: (f, a, c, h, w)),
    "density.npy": (np.float16, lambda f, a, c, h, w: (f, a, h, w)),
    "center.npy": (np.uint8, lambda f, a, c, h, w: (f, a, h, w)),
    "world_from_sensor.npy": (np.float64, lambda f, a, c, h, w: (f, a, 4, 4)),
    "pairwise.npy": (np.float32, lambda f, a, c, h, w: (f, a, a, 4, 4)),
    "boxes.npy": (np.float32, None),
}
CENTER_BIT, FOOTPRINT_BIT = 1, 2
# boxes.npy columns.
B_FRAME, B_AGENT, B_BOX, B_ID, B_OWN, B_ALL = 0, 1, slice(2, 9), 9, 10, 11


class ExportError(ValueError):
    """A malformed export: the message starts with the file and the field."""


def _fail(path, field, what):
    raise ExportError(f"{path}: {field}: {what}")


def _require(obj, key, kind, path, field):
    if not isinstance(obj, dict) or key not in obj:
        _fail(path, field, "missing")
    value = obj[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        _fail(path, field, f"expected {kind.__name__}, got {type(value).__name__} {value!r}")
    return value


class Grid:
    """The BEV grid of the manifest: H rows along y (row 0 at y_min), W columns along x (col 0
    at x_min), cell centres at x_min + (c + 0.5) * cell, as
    core/include/fadelink/core/bev_grid.h."""

    def __init__(self, d, path="<grid>"):
        for k in ("x_min", "x_max", "y_min", "y_max", "cell"):
            setattr(self, k, _require(d, k, float, path, f"grid.{k}"))
        self.H = _require(d, "H", int, path, "grid.H")
        self.W = _require(d, "W", int, path, "grid.W")
        if not self.cell > 0:
            _fail(path, "grid.cell", f"must be > 0, got {self.cell}")
        for n, lo, hi, name in ((self.W, self.x_min, self.x_max, "W"),
                                (self.H, self.y_min, self.y_max, "H")):
            if n <= 0 or abs((hi - lo) / self.cell - n) > 1e-3:
                _fail(path, f"grid.{name}", f"{n} cells do not span [{lo}, {hi}] at {self.cell} m")

    def as_dict(self):
        return {k: getattr(self, k) for k in ("x_min", "x_max", "y_min", "y_max", "cell", "H", "W")}

    def anchor_grid(self):
        """The dict reference.make_anchors reads."""
        return {"x_min": self.x_min, "y_min": self.y_min, "voxel": self.cell, "ds": 1}

    def symmetric(self, axis):
        lo, hi = (self.x_min, self.x_max) if axis == "x" else (self.y_min, self.y_max)
        return abs(lo + hi) < 1e-6


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class Scene:
    """One scene folder: memmapped arrays checked against the manifest's counts."""

    def __init__(self, root, entry, grid, channels, index, verify=False):
        where = f"{os.path.join(root, 'manifest.json')}: scenes[{index}]"
        self.dir = _require(entry, "dir", str, where, "dir")
        self.split = _require(entry, "split", str, where, "split")
        if self.split not in SPLITS:
            _fail(where, "split", f"{self.split!r} is not one of {SPLITS}")
        self.seed = _require(entry, "seed", int, where, "seed")
        self.frames = _require(entry, "frames", int, where, "frames")
        self.agents = _require(entry, "agents", int, where, "agents")
        if self.frames <= 0 or self.agents <= 0:
            _fail(where, "frames/agents", f"must be positive, got {self.frames}, {self.agents}")
        files = _require(entry, "files", dict, where, "files")
        self.path = os.path.join(root, self.dir)
        agents_path = os.path.join(self.path, "agents.json")
        try:
            with open(agents_path) as f:
                self.agent_info = json.load(f)
        except (OSError, json.JSONDecodeError) as e:
            _fail(agents_path, "agents", str(e))
        if not isinstance(self.agent_info, list) or len(self.agent_info) != self.agents:
            _fail(agents_path, "agents", f"expected a list of {self.agents} entries")
        for i, a in enumerate(self.agent_info):
            _require(a, "id", int, agents_path, f"[{i}].id")
            kind = _require(a, "kind", str, agents_path, f"[{i}].kind")
            if kind not in ("cav", "rsu"):
                _fail(agents_path, f"[{i}].kind", f"{kind!r} is not 'cav' or 'rsu'")
        self.arrays = {}
        for name, (dtype, shape_of) in FILES.items():
            p = os.path.join(self.path, name)
            if name not in files:
                _fail(where, f"files.{name}", "missing")
            try:
                a = np.load(p, mmap_mode="r")
            except (OSError, ValueError) as e:
                _fail(p, "file", str(e))
            want = (shape_of(self.frames, self.agents, channels, grid.H, grid.W) if shape_of
                    else (a.shape[0] if a.ndim == 2 else -1, 12))
            if a.dtype != np.dtype(dtype):
                _fail(p, "dtype", f"{a.dtype}, expected {np.dtype(dtype)}")
            if tuple(a.shape) != tuple(want):
                _fail(p, "shape", f"{list(a.shape)}, expected {list(want)}")
            if verify and sha256(p) != files[name]:
                _fail(p, "sha256", f"does not match the manifest's files.{name}")
            self.arrays[name] = a
        boxes = np.asarray(self.arrays["boxes.npy"])
        if len(boxes):
            fr, ag = boxes[:, B_FRAME], boxes[:, B_AGENT]
            bad = ((fr < 0) | (fr >= self.frames) | (ag < 0) | (ag >= self.agents)
                   | (fr != np.round(fr)))
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                _fail(os.path.join(self.path, "boxes.npy"), f"row {row}",
                      f"frame {fr[row]} / agent {ag[row]} outside {self.frames} frames, "
                      f"{self.agents} agents")
        # Per (frame, agent): the target rows (all_hits >= 1).
        self.targets = {}
        for row in boxes[boxes[:, B_ALL] >= 1] if len(boxes) else []:
            self.targets.setdefault((int(row[B_FRAME]), int(row[B_AGENT])), []).append(row)


def load_manifest(root, verify=False):
    path = os.path.join(root, "manifest.json")
    try:
        with open(path) as f:
            m = json.load(f)
    except OSError as e:
        _fail(path, "file", str(e))
    except json.JSONDecodeError as e:
        _fail(path, "json", str(e))
    if _require(m, "format", str, path, "format") != FORMAT:
        _fail(path, "format", f"{m['format']!r}, expected {FORMAT!r}")
    if _require(m, "version", int, path, "version") != VERSION:
        _fail(path, "version", f"{m['version']}, this reader reads {VERSION}")
    grid = Grid(_require(m, "grid", dict, path, "grid"), path)
    channels = _require(m, "channels", int, path, "channels")
    if channels != GEOMETRIC_CHANNELS:
        _fail(path, "channels", f"{channels}, expected {GEOMETRIC_CHANNELS}")
    entries = _require(m, "scenes", list, path, "scenes")
    scenes = [Scene(root, e, grid, channels, i, verify) for i, e in enumerate(entries)]
    split_of = {}
    for i, s in enumerate(scenes):
        if split_of.setdefault(s.seed, s.split) != s.split:
            _fail(path, f"scenes[{i}].seed",
                  f"seed {s.seed} is in both {split_of[s.seed]} and {s.split}")
    return m, grid, scenes


# ----------------------------------------------------------------------------- flips
def _flip_channels(bev, axis):
    """Channel permutation and sign changes of agents/.../bev_encoder.h's 64 channels under a
    mirror of y (axis "y": sub-cell rows reversed) or x (sub-cell columns reversed)."""
    out = bev.copy()
    idx = np.arange(16)
    sr, sc = idx // 4, idx % 4
    perm = 4 * (3 - sr) + sc if axis == "y" else 4 * sr + (3 - sc)
    for base in (0, 16, 32):
        out[..., base + perm, :, :] = bev[..., base + idx, :, :]
    band = bev[..., 49, :, :] > 0  # centroid and correlation are defined where band points are
    centroid = 58 if axis == "y" else 57
    for ch in (centroid, 61):  # centroid in 0..1 -> 1 - v; correlation (rho + 1) / 2 -> 1 - v
        out[..., ch, :, :] = np.where(band, 1 - bev[..., ch, :, :], bev[..., ch, :, :])
    return out


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def flip_sample(sample, axis):
    """Mirrors a sample in every agent's sensor frame (S = diag(1, -1, 1) for y, (-1, 1, 1) for
    x): maps flipped along rows / columns (the grid must be symmetric), W_i -> W_i S,
    T_ij -> S T_ij S, box y -> -y, yaw -> -yaw (x: x -> -x, yaw -> pi - yaw)."""
    s = dict(sample)
    dim = -2 if axis == "y" else -1
    s["bev"] = np.flip(_flip_channels(sample["bev"], axis), dim).copy()
    for k in ("density", "center"):
        s[k] = np.flip(sample[k], dim).copy()
    S = np.diag([1.0, -1.0, 1.0, 1.0] if axis == "y" else [-1.0, 1.0, 1.0, 1.0])
    s["world_from_sensor"] = sample["world_from_sensor"] @ S
    s["pairwise"] = (S.astype(np.float32) @ sample["pairwise"] @ S.astype(np.float32))
    b = sample["boxes"].copy()
    if axis == "y":
        b[:, 1], b[:, 6] = -b[:, 1], _wrap(-b[:, 6])
    else:
        b[:, 0], b[:, 6] = -b[:, 0], _wrap(np.pi - b[:, 6])
    s["boxes"] = b
    return s


class TrainExport(torch.utils.data.Dataset):
    """Samples (scene, frame) of one split. Each item (numpy arrays, A = agents kept):
      bev [A, 64, H, W] float32, density [A, H, W] float32, center [A, H, W] uint8,
      world_from_sensor [A, 4, 4] float64, pairwise [A, A, 4, 4] float32 (T[i, j]: i -> j),
      boxes [n, 7] float32 ego targets (x, y, z, l, w, h, yaw), box_ids [n] int64,
      scene, frame, ego, kinds.
    every_ego: False: agent 0 is the ego of every sample; True: each (scene, frame) gives one
    sample per agent as the ego, the agents reordered [ego, the others in order] (boxes, maps,
    poses and pairwise alike), as every agent process detects for itself.
    flip: None, or a numpy Generator: each sample is mirrored in y and/or x with probability
    1/2 each (consistently across agents); needs a grid symmetric about the sensor."""

    def __init__(self, root, split, max_agents=None, flip=None, verify=False, every_ego=False):
        self.manifest, self.grid, scenes = load_manifest(root, verify)
        if split not in SPLITS:
            raise ValueError(f"split {split!r} is not one of {SPLITS}")
        self.scenes = [s for s in scenes if s.split == split]
        self.max_agents = max_agents
        self.index = [(i, f, e) for i, s in enumerate(self.scenes) for f in range(s.frames)
                      for e in range(self._kept(s) if every_ego else 1)]
        self.set_flip(flip)

    def set_flip(self, rng):
        """Random mirrors drawn from `rng` (a numpy Generator), or none (None)."""
        if rng is not None and not (self.grid.symmetric("x") and self.grid.symmetric("y")):
            raise ValueError("flips need a grid symmetric about the sensor")
        self.flip = rng

    def __len__(self):
        return len(self.index)

    def _kept(self, scene):
        return scene.agents if self.max_agents is None else min(scene.agents, self.max_agents)

    def __getitem__(self, i):
        si, f, ego = self.index[i]
        s = self.scenes[si]
        order = [ego] + [j for j in range(self._kept(s)) if j != ego]
        arr = s.arrays
        rows = np.asarray(s.targets.get((f, ego), np.zeros((0, 12), np.float32)),
                          dtype=np.float32)
        sample = {
            "bev": np.asarray(arr["bev.npy"][f, order], dtype=np.float32),
            "density": np.asarray(arr["density.npy"][f, order], dtype=np.float32),
            "center": np.array(arr["center.npy"][f, order]),
            "world_from_sensor": np.array(arr["world_from_sensor.npy"][f, order]),
            "pairwise": np.array(arr["pairwise.npy"][f][np.ix_(order, order)]),
            "boxes": rows[:, B_BOX].reshape(-1, 7).copy(),
            "box_ids": rows[:, B_ID].astype(np.int64),
            "scene": s.dir, "frame": f, "ego": ego,
            "kinds": [s.agent_info[j]["kind"] for j in order],
        }
        if self.flip is not None:
            for axis in ("y", "x"):
                if self.flip.random() < 0.5:
                    sample = flip_sample(sample, axis)
        return sample


# ----------------------------------------------------------------------------- synthetic
def _pose(x, y, yaw, z):
    t = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = (x, y, z)
    return t


def _box_cells(grid, box):
    """(rows, cols) of cells whose centre lies inside the BEV footprint of box (x,y,z,l,w,h,yaw)."""
    x, y, l, w, yaw = box[0], box[1], box[3], box[4], box[6]
    xs = grid.x_min + (np.arange(grid.W) + 0.5) * grid.cell
    ys = grid.y_min + (np.arange(grid.H) + 0.5) * grid.cell
    cx, cy = np.meshgrid(xs, ys)
    dx, dy = cx - x, cy - y
    c, s = math.cos(yaw), math.sin(yaw)
    u, v = dx * c + dy * s, -dx * s + dy * c
    return np.nonzero((np.abs(u) <= l / 2) & (np.abs(v) <= w / 2))


def _synthetic_frame(rng, grid, info, cars):
    """Poses of the agents and the cars in the world: [(vehicle_id, centre, lwh, yaw)]."""
    half_x, half_y = (grid.x_max - grid.x_min) / 2, (grid.y_max - grid.y_min) / 2
    poses = [_pose(0.0, 0.0, rng.uniform(-np.pi, np.pi), 1.8)]
    for i in range(1, len(info)):
        poses.append(_pose(rng.uniform(-min(30, half_x / 2), min(30, half_x / 2)),
                           rng.uniform(-min(12, half_y / 2), min(12, half_y / 2)),
                           rng.uniform(-np.pi, np.pi), info[i]["sensor_height"]))
    # Cars drawn in the ego's frame (inside the ego's grid), then put in the world.
    world, placed = [], []
    yaw0 = math.atan2(poses[0][1, 0], poses[0][0, 0])
    for v in range(cars):
        for _ in range(100):  # cars at least 5.5 m apart: no two footprints overlap
            b = np.array([rng.uniform(-min(0.8 * half_x, 50), min(0.8 * half_x, 50)),
                          rng.uniform(-0.8 * half_y, 0.8 * half_y), -1.0,
                          rng.uniform(3.8, 4.8), rng.uniform(1.7, 2.1), 1.5,
                          rng.uniform(-np.pi, np.pi)])
            if all(math.hypot(b[0] - x, b[1] - y) >= 5.5 for x, y in placed):
                break
        placed.append((b[0], b[1]))
        p = poses[0] @ np.array([b[0], b[1], b[2], 1.0])
        world.append((v + 100, p[:3], b[3:6], b[6] + yaw0))
    return poses, world


def _paint_agent(rng, grid, boxes, bev, density, center):
    """One agent's maps from its boxes [(vehicle_id, box, own_hits, all_hits)]: targets in the
    centre mask, the boxes it hits as blobs in the BEV, ground returns thinning with range."""
    for vid, box, own, total in boxes:
        if total < 1:
            continue
        rr, cc = _box_cells(grid, box)
        center[rr, cc] |= FOOTPRINT_BIT
        col = int(math.floor((box[0] - grid.x_min) / grid.cell))
        row = int(math.floor((box[1] - grid.y_min) / grid.cell))
        if 0 <= row < grid.H and 0 <= col < grid.W:
            center[row, col] |= CENTER_BIT
        if own == 0 or len(rr) == 0:
            continue
        pts = rng.uniform(5, 30, len(rr))
        bev[0:16, rr, cc] = (rng.random((len(rr), 16)) < 0.8).T
        bev[16:32, rr, cc] = 1.5 / 4.0
        bev[49, rr, cc] = np.log1p(pts)
        bev[52, rr, cc] = 1.0 / 4.0
        density[rr, cc] += pts.astype(np.float16)
    xs = grid.x_min + (np.arange(grid.W) + 0.5) * grid.cell
    ys = grid.y_min + (np.arange(grid.H) + 0.5) * grid.cell
    r = np.hypot(*np.meshgrid(xs, ys))
    ground = rng.poisson(np.clip(40.0 / (1 + r), 0, 30)).astype(np.float32)
    density += ground.astype(np.float16)
    bev[32:48] = (ground > 0)[None]
    bev[50] = np.log1p(ground)
    bev[48] = np.log1p(density.astype(np.float32))
    bev[63] = density > 0


def _synthetic_scene(rng, grid, frames, agents, cars):
    """agents.json entries and the scene's arrays (file name -> array)."""
    kinds = ["cav"] * (agents - 1) + ["rsu"] if agents > 2 else ["cav"] * agents
    info = [{"id": i + 1, "kind": k, "sensor_height": 1.8 if k == "cav" else 4.0}
            for i, k in enumerate(kinds)]
    bev = np.zeros((frames, agents, GEOMETRIC_CHANNELS, grid.H, grid.W), np.float16)
    density = np.zeros((frames, agents, grid.H, grid.W), np.float16)
    center = np.zeros((frames, agents, grid.H, grid.W), np.uint8)
    wfs = np.zeros((frames, agents, 4, 4))
    pairwise = np.zeros((frames, agents, agents, 4, 4), np.float32)
    rows = []
    for f in range(frames):
        poses, world = _synthetic_frame(rng, grid, info, cars)
        for i in range(agents):
            wfs[f, i] = poses[i]
            for j in range(agents):
                pairwise[f, i, j] = (np.linalg.inv(poses[j]) @ poses[i]).astype(np.float32)
        local = []  # per agent: (vehicle_id, box in its frame, own hits); a car within 40 m is hit
        for i in range(agents):
            inv = np.linalg.inv(poses[i])
            yaw_i = math.atan2(poses[i][1, 0], poses[i][0, 0])
            per = []
            for vid, p, lwh, yaw in world:
                q = inv @ np.array([*p, 1.0])
                box = np.array([q[0], q[1], q[2], *lwh, _wrap(yaw - yaw_i)])
                per.append((vid, box, int(rng.integers(20, 200)) if math.hypot(q[0], q[1]) < 40
                            else 0))
            local.append(per)
        for i in range(agents):
            boxes = [(vid, box, own, sum(local[j][k][2] for j in range(agents)))
                     for k, (vid, box, own) in enumerate(local[i])]
            rows += [[f, i, *box, vid, own, total] for vid, box, own, total in boxes]
            _paint_agent(rng, grid, boxes, bev[f, i], density[f, i], center[f, i])
    return info, {"bev.npy": bev, "density.npy": density, "center.npy": center,
                  "world_from_sensor.npy": wfs, "pairwise.npy": pairwise,
                  "boxes.npy": np.asarray(rows, np.float32).reshape(-1, 12)}


def make_synthetic_export(root, scenes=(("train", 1), ("val", 2), ("test", 3)), frames=2,
                          agents=3, grid=None, cars=6, seed=0):
    """Writes an export in format v1 exactly: cars as blobs in the BEV (band occupancy, heights,
    counts, the seen flag), densities, centre masks, poses, pairwise transforms and boxes.
    Agents stand within 30 m of the ego, cars within 50 m along x; a car is hit by an agent
    within 40 m of it (hidden from the others: only its own hits paint the agent's BEV)."""
    grid = Grid(grid or {"x_min": -140.8, "x_max": 140.8, "y_min": -38.4, "y_max": 38.4,
                         "cell": 1.6, "H": 48, "W": 176})
    rng = np.random.default_rng(seed)
    entries = []
    for split, scene_seed in scenes:
        d = os.path.join(root, split, f"seed{scene_seed:04d}")
        os.makedirs(d, exist_ok=True)
        info, arrays = _synthetic_scene(rng, grid, frames, agents, cars)
        with open(os.path.join(d, "agents.json"), "w") as fh:
            json.dump(info, fh)
        sums = {}
        for name, a in arrays.items():
            np.save(os.path.join(d, name), a)
            sums[name] = sha256(os.path.join(d, name))
        entries.append({"dir": f"{split}/seed{scene_seed:04d}", "split": split,
                        "seed": scene_seed, "frames": frames, "agents": agents, "files": sums})
    manifest = {"format": FORMAT, "version": VERSION, "grid": grid.as_dict(),
                "channels": GEOMETRIC_CHANNELS, "exporter": "fadelead.dataset synthetic",
                "scenes": entries}
    with open(os.path.join(root, "manifest.json"), "w") as fh:
        json.dump(manifest, fh, indent=1)
    return manifest
