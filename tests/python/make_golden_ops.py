#!/usr/bin/python3
"""Golden files for the core ops' PyTorch parity: OpenCOOD/HEAL's warp and Where2Comm's smoothing.

Run with Debian's interpreter (its python3-torch 1.13 CPU imports only there):

    /usr/bin/python3 tests/python/make_golden_ops.py [--out tests/testdata/ops]

Writes (safetensors, float32):
  warp.safetensors    case<i>.input [C, H, W], case<i>.transform [4, 4] (ego -> neighbour, as
                      OpenCOOD's pairwise_t_matrix[0, j]), case<i>.cell_size [1],
                      case<i>.output [C, H, W] = affine_grid(normalize_pairwise_tfm(T)) +
                      grid_sample(bilinear, zeros, align_corners=False); metadata "cases".
  smooth.safetensors  case<i>.input [1, H, W], case<i>.kernel_size [1], case<i>.sigma [1],
                      case<i>.output [1, H, W] (Where2Comm's fixed Gaussian conv).
  convtranspose.safetensors  case<i>.input [C_in, H, W], case<i>.weight [C_in, C_out, s, s]
                      (PyTorch's layout), case<i>.bias [C_out], case<i>.output [C_out, H s, W s] =
                      conv_transpose2d(kernel = stride = s), s = case<i>.stride [1].
The reference functions and the safetensors writer are training/fadelead's, imported through
make_golden_model.py.
"""

import argparse
import math
import os

import numpy as np
import torch

from make_golden_model import gaussian_smooth, np32, warp_affine, write_safetensors


def rigid(yaw_deg, tx, ty, roll_deg=0.0, pitch_deg=0.0, tz=0.0):
    """4x4 float32 transform Rz(yaw) Ry(pitch) Rx(roll) plus translation."""
    r, p, y = (math.radians(v) for v in (roll_deg, pitch_deg, yaw_deg))
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    t = np.eye(4)
    t[:3, :3] = rz @ ry @ rx
    t[:3, 3] = (tx, ty, tz)
    return t.astype(np.float32)


def golden_warp(out, gen):
    cell = 0.4 * 4  # PointPillars voxel 0.4 m, downsample 4 (OPV2V)
    cases = [  # (C, H, W, transform)
        (8, 12, 20, rigid(0, 0, 0)),
        (8, 12, 20, rigid(0, 3.3, -1.7)),
        (8, 12, 20, rigid(30, 5.1, 2.4)),
        (8, 12, 20, rigid(-75, -4.0, 6.5)),
        (8, 12, 20, rigid(90, 0, 0)),
        (8, 12, 20, rigid(0, 100.0, 0)),  # entirely outside: zeros
        (8, 12, 20, rigid(12, 2.2, -0.9, roll_deg=3, pitch_deg=-2, tz=0.4)),  # only x, y rows used
        (3, 11, 17, rigid(-20, 1.7, 3.1)),  # odd sizes: the grid centre is a cell centre
    ]
    tensors = {}
    for i, (c, h, w, t) in enumerate(cases):
        feats = torch.randn(1, c, h, w, generator=gen)
        with torch.no_grad():
            # The float32 transform is what the C++ side reads; widen it exactly for the reference.
            warped = warp_affine(feats, torch.from_numpy(t).double(), cell)
        tensors[f"case{i}.input"] = np32(feats[0])
        tensors[f"case{i}.transform"] = t
        tensors[f"case{i}.cell_size"] = np.array([cell], dtype=np.float32)
        tensors[f"case{i}.output"] = np32(warped[0])
    write_safetensors(os.path.join(out, "warp.safetensors"), tensors, {"cases": len(cases)})


def golden_smooth(out, gen):
    cases = [(12, 20, 5, 1.0), (9, 14, 3, 2.0), (48, 176, 5, 1.0)]  # (H, W, k, sigma)
    tensors = {}
    for i, (h, w, k, sigma) in enumerate(cases):
        plane = torch.rand(1, 1, h, w, generator=gen)
        plane[plane < 0.7] = 0.0  # confidence-like: mostly empty
        with torch.no_grad():
            smoothed = gaussian_smooth(plane, k, sigma)
        tensors[f"case{i}.input"] = np32(plane[0])
        tensors[f"case{i}.kernel_size"] = np.array([k], dtype=np.float32)
        tensors[f"case{i}.sigma"] = np.array([sigma], dtype=np.float32)
        tensors[f"case{i}.output"] = np32(smoothed[0])
    write_safetensors(os.path.join(out, "smooth.safetensors"), tensors, {"cases": len(cases)})


def golden_conv_transpose(out, gen):
    cases = [(6, 5, 4, 7, 1), (6, 5, 4, 7, 2), (3, 8, 5, 3, 3), (16, 16, 12, 20, 2)]  # in, out, H, W, s
    tensors = {}
    for i, (c_in, c_out, h, w, s) in enumerate(cases):
        x = torch.randn(1, c_in, h, w, generator=gen)
        weight = torch.randn(c_in, c_out, s, s, generator=gen) / math.sqrt(c_in)
        bias = torch.randn(c_out, generator=gen)
        with torch.no_grad():
            y = torch.nn.functional.conv_transpose2d(x, weight, bias, stride=s)
        tensors[f"case{i}.input"] = np32(x[0])
        tensors[f"case{i}.weight"] = np32(weight)
        tensors[f"case{i}.bias"] = np32(bias)
        tensors[f"case{i}.stride"] = np.array([s], dtype=np.float32)
        tensors[f"case{i}.output"] = np32(y[0])
    write_safetensors(os.path.join(out, "convtranspose.safetensors"), tensors,
                      {"cases": len(cases)})


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=os.path.join(here, "..", "testdata", "ops"))
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    gen = torch.Generator().manual_seed(20261213)
    golden_warp(args.out, gen)
    golden_smooth(args.out, gen)
    golden_conv_transpose(args.out, torch.Generator().manual_seed(16))
    print("wrote", sorted(os.listdir(args.out)))


if __name__ == "__main__":
    main()
