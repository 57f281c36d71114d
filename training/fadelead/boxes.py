"""Bounding-box geometry and OpenCOOD's AP, as the C++ side computes them.

  * Boxes are (x, y, z, l, w, h, yaw) in metres / radians; BEV corners counter-clockwise.
  * rotated_iou: BEV polygon IoU (Sutherland-Hodgman clip of two convex quads), float64.
  * nms_rotated: rotated BEV NMS, a box removes later ones with IoU > threshold (top 1000 by
    score first; sorts are stable, ties keep input order).
  * evaluate_ap: OpenCOOD eval_utils (greedy per-frame matching in score order, each GT matched
    once, VOC all-point AP), with the pooled lists sorted by score (global_sort=True, HEAL's
    way) or kept in frame order (global_sort=False, OpenCOOD's default), optionally after
    OpenCOOD's range filter (in_range). core/model/src/evaluation.cc is its C++ twin
    (tests/testdata/model/ap.safetensors and ap_opencood.safetensors check both).
"""

import math

import numpy as np


def box_corners_bev(box):
    """Counter-clockwise BEV corners of (x, y, z, l, w, h, yaw) in float64."""
    x, y, l, w, yaw = float(box[0]), float(box[1]), float(box[3]), float(box[4]), float(box[6])
    c, s = math.cos(yaw), math.sin(yaw)
    pts = []
    for dx, dy in ((l / 2, w / 2), (-l / 2, w / 2), (-l / 2, -w / 2), (l / 2, -w / 2)):
        pts.append((x + dx * c - dy * s, y + dx * s + dy * c))
    return pts


def polygon_area(pts):
    a = 0.0
    for i in range(len(pts)):
        x0, y0 = pts[i]
        x1, y1 = pts[(i + 1) % len(pts)]
        a += x0 * y1 - x1 * y0
    return abs(a) * 0.5


def clip_convex(subject, clip):
    """Sutherland-Hodgman: subject polygon clipped by a counter-clockwise convex polygon."""
    out = list(subject)
    for i in range(len(clip)):
        if not out:
            break
        ax, ay = clip[i]
        bx, by = clip[(i + 1) % len(clip)]
        ex, ey = bx - ax, by - ay
        inp, out = out, []
        for j in range(len(inp)):
            px, py = inp[j]
            qx, qy = inp[(j + 1) % len(inp)]
            sp = ex * (py - ay) - ey * (px - ax)
            sq = ex * (qy - ay) - ey * (qx - ax)
            if sp >= 0:
                out.append((px, py))
            if (sp >= 0) != (sq >= 0):
                t = sp / (sp - sq)
                out.append((px + t * (qx - px), py + t * (qy - py)))
    return out


def rotated_iou(a, b):
    pa, pb = box_corners_bev(a), box_corners_bev(b)
    inter = clip_convex(pa, pb)
    ia = polygon_area(inter) if len(inter) >= 3 else 0.0
    union = polygon_area(pa) + polygon_area(pb) - ia
    return ia / union if union > 0 else 0.0


def stable_desc(scores):
    return np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")


def nms_rotated(boxes, scores, threshold, top=1000):
    order = list(stable_desc(scores)[:top])
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    # Boxes whose circumscribed circles are apart have IoU exactly 0: skip the polygon clip.
    centre, radius = boxes[:, 0:2], 0.5 * np.hypot(boxes[:, 3], boxes[:, 4])
    keep = []
    while order:
        i = order.pop(0)
        keep.append(i)
        near = np.hypot(*(centre[order] - centre[i]).T) <= radius[order] + radius[i] + 1e-6
        order = [j for j, n in zip(order, near)
                 if not (n and rotated_iou(boxes[i], boxes[j]) > threshold)]
    return keep


def voc_ap(rec, prec):
    mrec = [0.0] + list(rec) + [1.0]
    mpre = [0.0] + list(prec) + [0.0]
    for i in range(len(mpre) - 2, -1, -1):
        mpre[i] = max(mpre[i], mpre[i + 1])
    ap = 0.0
    for i in range(1, len(mrec)):
        if mrec[i] != mrec[i - 1]:
            ap += (mrec[i] - mrec[i - 1]) * mpre[i]
    return ap


def in_range(box, eval_range):
    """OpenCOOD's range filter: all four BEV corners inside (x_min, x_max, y_min, y_max),
    bounds included."""
    x_min, x_max, y_min, y_max = eval_range
    return all(x_min <= x <= x_max and y_min <= y <= y_max for x, y in box_corners_bev(box))


def evaluate_ap(frames, thresholds=(0.3, 0.5, 0.7), global_sort=True, eval_range=None):
    """frames: list of (det_boxes (N,7), det_scores (N,), gt_boxes (M,7)) -> {thr: AP}.

    global_sort: OpenCOOD's calculate_ap(global_sort_detections); eval_range: drop boxes
    outside (x_min, x_max, y_min, y_max) before matching (see in_range)."""
    if eval_range is not None:
        kept = []
        for det, score, gt in frames:
            d = [i for i in range(len(det)) if in_range(det[i], eval_range)]
            g = [i for i in range(len(gt)) if in_range(gt[i], eval_range)]
            kept.append((np.asarray(det)[d].reshape(-1, 7), np.asarray(score)[d],
                         np.asarray(gt)[g].reshape(-1, 7)))
        frames = kept
    result = {}
    for thr in thresholds:
        tps, fps, scs, gt_total = [], [], [], 0
        for det, score, gt in frames:
            gt_total += len(gt)
            remaining = list(range(len(gt)))
            for i in stable_desc(score):
                ious = [rotated_iou(det[i], gt[g]) for g in remaining]
                if not ious or max(ious) < thr:
                    tps.append(0)
                    fps.append(1)
                else:
                    tps.append(1)
                    fps.append(0)
                    remaining.pop(int(np.argmax(ious)))
                scs.append(float(score[i]))
        order = stable_desc(scs) if global_sort else np.arange(len(scs))
        tp = np.cumsum(np.asarray(tps, dtype=np.int64)[order]) if tps else np.zeros(0)
        fp = np.cumsum(np.asarray(fps, dtype=np.int64)[order]) if fps else np.zeros(0)
        if gt_total == 0:
            result[thr] = 0.0
            continue
        rec = [float(t) / gt_total for t in tp]
        prec = [float(t) / (f + t) for t, f in zip(tp, fp)]
        result[thr] = voc_ap(rec, prec)
    return result


