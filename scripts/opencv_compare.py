#!/usr/bin/env python3
"""OpenCV's HoughCircles on the frames of `examples/detect_speed`, for a
same-machine comparison of speed and accuracy with gdamp's detector.

    cargo run --release --example detect_speed -- 150 15 full nobatch write=target/bench150
    python3 scripts/opencv_compare.py target/bench150 [REPS]

Needs `pip install opencv-python-headless numpy scipy` (not needed by gdamp
or its tests). OpenCV runs on one thread (`cv2.setNumThreads(1)`), on the
8-bit frames already in memory (decoding excluded), with its two gradient
methods. Each method's parameters are picked from a small grid as the ones
with the best F1 score (then the fastest) on these frames, so OpenCV is
shown at its best, not at a default. Scores match detections to truth.csv
one to one (Hungarian) within half a radius, as gdamp's tests do.
"""
import csv
import itertools
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment


def load(folder):
    frames = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted(folder.glob("*.png"))]
    truth = {}
    with open(folder / "truth.csv") as f:
        for row in csv.DictReader(f):
            truth.setdefault(int(row["frame"]), []).append(
                (float(row["x_px"]), float(row["y_px"]), float(row["r_px"]))
            )
    return frames, [np.array(truth.get(k, [])) for k in range(len(frames))]


def score(found, truth):
    """(true positives, detections, truths, squared centre errors, squared radius errors)"""
    if len(found) == 0 or len(truth) == 0:
        return 0, len(found), len(truth), [], []
    d = np.hypot(found[:, None, 0] - truth[None, :, 0], found[:, None, 1] - truth[None, :, 1])
    cost = np.where(d <= 0.5 * truth[None, :, 2], d, 1e9)
    rows, cols = linear_sum_assignment(cost)
    ok = cost[rows, cols] < 1e9
    rows, cols = rows[ok], cols[ok]
    return (
        len(rows),
        len(found),
        len(truth),
        list(d[rows, cols] ** 2),
        list((found[rows, 2] - truth[cols, 2]) ** 2),
    )


def run(frames, truths, method, p1, p2, r):
    tp = nd = nt = 0
    c2, r2 = [], []
    for img, t in zip(frames, truths):
        out = cv2.HoughCircles(
            img, method, dp=1, minDist=r, param1=p1, param2=p2,
            minRadius=int(r) - 2, maxRadius=int(r) + 2,
        )
        found = np.zeros((0, 3)) if out is None else out[0].astype(float)
        a, b, c, e, f = score(found, t)
        tp, nd, nt = tp + a, nd + b, nt + c
        c2 += e
        r2 += f
    recall = tp / max(nt, 1)
    precision = tp / max(nd, 1)
    f1 = 0 if tp == 0 else 2 * recall * precision / (recall + precision)
    rms = lambda v: float(np.sqrt(np.mean(v))) if v else float("nan")
    return dict(recall=recall, precision=precision, f1=f1, centre_rms_px=rms(c2), radius_rms_px=rms(r2))


def time_ms(frames, method, p1, p2, r, reps):
    ts = []
    for k in range(reps):
        img = frames[k % len(frames)]
        t = time.perf_counter()
        cv2.HoughCircles(img, method, dp=1, minDist=r, param1=p1, param2=p2,
                         minRadius=int(r) - 2, maxRadius=int(r) + 2)
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


def main():
    folder = Path(sys.argv[1])
    reps = int(sys.argv[2]) if len(sys.argv) > 2 else 15
    cv2.setNumThreads(1)
    frames, truths = load(folder)
    r = float(np.median(np.concatenate([t[:, 2] for t in truths if len(t)])))
    mpx = frames[0].size / 1e6
    grids = {
        "HOUGH_GRADIENT": (cv2.HOUGH_GRADIENT, [50, 100, 150, 200, 300, 400], [10, 15, 20, 30, 40]),
        "HOUGH_GRADIENT_ALT": (cv2.HOUGH_GRADIENT_ALT, [100, 200, 300, 400], [0.5, 0.7, 0.8, 0.9]),
    }
    print(f"opencv {cv2.__version__}, threads {cv2.getNumThreads()}, {len(frames)} frames "
          f"of {frames[0].shape[1]} x {frames[0].shape[0]}, radius {r:g} px")
    for name, (method, p1s, p2s) in grids.items():
        best = None
        for p1, p2 in itertools.product(p1s, p2s):
            s = run(frames, truths, method, p1, p2, r)
            key = (round(s["f1"], 3), -time_ms(frames, method, p1, p2, r, 3))
            if best is None or key > best[0]:
                best = (key, p1, p2, s)
        _, p1, p2, s = best
        ms = time_ms(frames, method, p1, p2, r, reps)
        print(f"{name} (param1 {p1}, param2 {p2}): {ms:.2f} ms/frame = {mpx / ms * 1e3:.1f} MPx/s "
              f"(median of {reps}); recall {s['recall']:.4f}, precision {s['precision']:.4f}, "
              f"centre RMS {s['centre_rms_px']:.4f} px, radius RMS {s['radius_rms_px']:.4f} px")


if __name__ == "__main__":
    main()
