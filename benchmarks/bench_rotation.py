"""How well the visual rotation estimate follows the truth, and what it costs.

On the simulator's datasets, whose ``/odom`` is the true heading, compares
:func:`imitgp.vision.rotation.estimate_yaw` between consecutive frames with the
odometry's heading change, at the stored size and at the default recipe's half
size; and on synthetic pure rotations (a textured frame warped by K R K^-1).
Prints per-frame errors in degrees beside the true rotation's spread, and the
time per frame pair.

    python benchmarks/bench_rotation.py
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import cv2
import numpy as np

from imitgp.data import Camera, Dataset
from imitgp.evaluate.context import rotations
from imitgp.vision.flow import derotate
from imitgp.vision.rotation import estimate_yaw

ROOT = Path(__file__).resolve().parents[1]


def on_dataset(path: Path, size: tuple[int, int] | None) -> dict:
    errors, truths, seconds, pairs = [], [], 0.0, 0
    with Dataset.open(path) as ds:
        for info in ds.clips:
            clip = ds.clip(info, size=size)
            truth = rotations(clip, "odometry")
            for t in range(1, len(clip)):
                started = time.perf_counter()
                estimate = estimate_yaw(clip.frames[t - 1], clip.frames[t], k=clip.camera.k)
                seconds += time.perf_counter() - started
                errors.append(estimate - truth[t])
                truths.append(truth[t])
                pairs += 1
    error, truth = np.degrees(errors), np.degrees(truths)
    return {"pairs": pairs, "rms_error": float(np.sqrt(np.mean(error**2))),
            "median_abs_error": float(np.median(np.abs(error))), "rms_truth": float(np.sqrt(np.mean(truth**2))),
            "max_truth": float(np.abs(truth).max()),
            "correlation": float(np.corrcoef(error + truth, truth)[0, 1]), "ms": 1e3 * seconds / pairs}


def synthetic() -> list[tuple[float, float]]:
    camera = Camera.from_hfov(320, 160, 100.0)
    rng = np.random.default_rng(0)
    frame = cv2.GaussianBlur(rng.uniform(0, 255, (160, 320)).astype(np.float32), (0, 0), 2.0)
    out = []
    for degrees in (-10.0, -5.0, -2.0, -0.5, 0.5, 2.0, 5.0, 10.0):
        turned = derotate(frame, k=camera.k, yaw_rad=math.radians(degrees))
        out.append((degrees, math.degrees(estimate_yaw(frame, turned, k=camera.k))))
    return out


def main() -> None:
    cv2.setNumThreads(1)
    print("visual rotation estimate vs the simulator's odometry (per frame pair, degrees)")
    print(f"{'dataset':<26} {'size':>8} {'pairs':>6} {'RMS error':>10} {'median |e|':>11} {'RMS truth':>10} "
          f"{'max truth':>10} {'corr':>6} {'ms/pair':>8}")
    for name in ("corridor-sim.mcap", "bookshelves-demos.mcap"):
        for size in (None, (160, 80)):
            r = on_dataset(ROOT / "datasets" / name, size)
            shown = "stored" if size is None else f"{size[0]}x{size[1]}"
            print(f"{name:<26} {shown:>8} {r['pairs']:>6} {r['rms_error']:>10.3f} {r['median_abs_error']:>11.3f} "
                  f"{r['rms_truth']:>10.3f} {r['max_truth']:>10.2f} {r['correlation']:>6.3f} {r['ms']:>8.2f}")
    print("\npure rotations of a textured 320x160 frame (100 degree lens): true -> estimated, degrees")
    print("  " + ", ".join(f"{true:+.1f} -> {estimate:+.2f}" for true, estimate in synthetic()))


if __name__ == "__main__":
    main()
