"""Benchmark: optical flow, de-rotation and projections on one 320x160 frame pair.

Prints, for each function of :mod:`imitgp.vision.flow`, the median time per frame
pair (or per flow, for projections) and, for the estimators, the mean endpoint error
(EPE, pixels, 16-pixel border left out) on exact translations of a smooth random
texture. Also times Horn-Schunck as the prototype ran it (100 plain Jacobi
iterations at one level) against the fixed pyramid, and prints the ratio measured in
this run.

Run: ``python benchmarks/bench_flow.py [--repeat 200] [--threads 1]`` (one OpenCV
thread by default, as in an evaluation worker process).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable

import cv2
import numpy as np

from imitgp.vision import flow as F

H, W = 160, 320
MARGIN = 16
SHIFTS = [(0.3, 0.2), (1.3, -0.7), (5.0, 2.0)]


def texture_pair(
    shift: tuple[float, float], *, sigma: float = 1.5, seed: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """(prev, cur) with cur(x + dx, y + dy) = prev(x, y) exactly (Fourier shift, periodic)."""
    rng = np.random.default_rng(seed)
    fy, fx = np.fft.fftfreq(H)[:, None], np.fft.fftfreq(W)[None, :]
    spectrum = np.fft.fft2(rng.standard_normal((H, W))) * np.exp(
        -2 * (np.pi * sigma) ** 2 * (fx**2 + fy**2)
    )
    prev = np.real(np.fft.ifft2(spectrum))
    cur = np.real(np.fft.ifft2(spectrum * np.exp(-2j * np.pi * (fx * shift[0] + fy * shift[1]))))
    scale, mean = 40.0 / prev.std(), prev.mean()
    return ((prev - mean) * scale + 128).astype(np.float32), ((cur - mean) * scale + 128).astype(
        np.float32
    )


def median_us(call: Callable[[], object], repeat: int) -> float:
    call()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6


def epe(flow: np.ndarray, shift: tuple[float, float]) -> float:
    error = flow[MARGIN:-MARGIN, MARGIN:-MARGIN] - np.asarray(shift, np.float32)
    return float(np.hypot(error[..., 0], error[..., 1]).mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200, help="timed calls per function")
    parser.add_argument(
        "--threads", type=int, default=1, help="cv2.setNumThreads (0: OpenCV's default)"
    )
    args = parser.parse_args()
    if args.threads:
        cv2.setNumThreads(args.threads)
    pairs = {shift: texture_pair(shift) for shift in SHIFTS}
    prev, cur = pairs[(1.3, -0.7)]

    estimators: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
        "horn_schunck(alpha2=2)": lambda p, c: F.horn_schunck(p, c, alpha2=2.0),
        "horn_schunck(alpha2=20)": lambda p, c: F.horn_schunck(p, c, alpha2=20.0),
        "lucas_kanade(window=1)": lambda p, c: F.lucas_kanade(p, c, window=1),
        "lucas_kanade(window=7)": lambda p, c: F.lucas_kanade(p, c, window=7),
        "lucas_kanade(window=15)": lambda p, c: F.lucas_kanade(p, c, window=15),
        "block_matching()": lambda p, c: F.block_matching(p, c),
        "HS plain, 100 it, 1 level": lambda p, c: F.horn_schunck(
            p, c, alpha2=2.0, iterations=100, levels=1
        ),
    }
    print(
        f"imitgp.vision.flow on one {W}x{H} float32 frame pair; OpenCV {cv2.__version__}, "
        f"{cv2.getNumThreads()} thread(s); median of {args.repeat} calls"
    )
    print(
        f"levels {F.PYRAMID_LEVELS}, HS iterations/level {F.HS_ITERATIONS}, LK warps/level "
        f"{F.LK_ITERATIONS}, block {F.BM_BLOCK} search +-{F.BM_SEARCH} at half resolution\n"
    )
    header = "".join(f"  EPE {s[0]:+.1f},{s[1]:+.1f}" for s in SHIFTS)
    print(f"{'function':28s} {'median us':>10s}{header}")
    timing: dict[str, float] = {}
    for name, method in estimators.items():
        repeat = args.repeat if "plain" not in name else max(10, args.repeat // 10)
        timing[name] = median_us(lambda method=method: method(prev, cur), repeat)
        errors = "".join(f"  {epe(method(*pairs[s]), s):13.3f}" for s in SHIFTS)
        print(f"{name:28s} {timing[name]:10.0f}{errors}")

    k = np.array([[134.0, 0.0, (W - 1) / 2], [0.0, 134.0, (H - 1) / 2], [0.0, 0.0, 1.0]])
    flow = F.lucas_kanade(prev, cur, window=7)
    others: dict[str, Callable[[], object]] = {
        "derotate(yaw 3 deg)": lambda: F.derotate(prev, k=k, yaw_rad=math.radians(3.0)),
        "horizontal": lambda: F.horizontal(flow),
        "vertical": lambda: F.vertical(flow),
        "euclidean_norm": lambda: F.euclidean_norm(flow),
        "manhattan_norm": lambda: F.manhattan_norm(flow),
        "time_to_contact": lambda: F.time_to_contact(flow),
    }
    for name, call in others.items():
        print(f"{name:28s} {median_us(call, args.repeat):10.0f}")

    plain, pyramid = timing["HS plain, 100 it, 1 level"], timing["horn_schunck(alpha2=2)"]
    print(
        f"\nHorn-Schunck: 100 plain iterations {plain / 1e3:.2f} ms vs pyramid "
        f"{pyramid / 1e3:.2f} ms: {plain / pyramid:.1f}x faster"
    )


if __name__ == "__main__":
    main()
