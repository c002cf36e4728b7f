"""Benchmark: every primitive on a 25-frame 320x160 clip, batched vs streaming vs bare kernel.

For each primitive, with its inputs computed beforehand, prints the per-frame cost
of the batched interpreter's node evaluation, of the streaming interpreter's
step, and of the bare OpenCV/numpy kernel it wraps (called directly in a loop),
all measured in this run, with the batched/bare ratio. Goals (issue 3): batched
within 1.3x of the bare kernel for every spatial and temporal primitive;
Horn-Schunck <= 5 ms and block matching <= 1.5 ms per frame.

Times are the minimum over repeats, the three ways measured alternately.
Run: ``python benchmarks/bench_primitives.py [--repeat 15]``.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from imitgp.data.camera import Camera
from imitgp.evaluate._nodes import apply_clip, apply_step
from imitgp.kinds import Window
import imitgp.vision  # noqa: F401  (registers the built-in primitives)
from imitgp.registry import primitives as all_primitives
from imitgp.vision import flow
from imitgp.registry import FrameContext
from imitgp.vision.spatial import LAPLACIAN_KERNEL, SOBEL_KERNELS, gabor_kernel

T, W, H = 25, 320, 160
WINDOWS = (Window(0.05, 0.4, 0.2, 0.9, "-", 1.0), Window(0.1, 0.3, 0.0, 0.5, "+", 0.5))
PARAMS = {
    "gaussian": {"sigma": 3.0}, "threshold": {"level": 128.0},
    "gabor": {"orientation": 30.0, "wavelength": 5.0, "bandwidth": 1.0},
    "diffOfGaussians": {"sigma1": 1.0, "sigma2": 3.0}, "sobel": {"orientation": "V"},
    "subsampling": {"coefficient": 0.5}, "dilation": {"radius": 1}, "erosion": {"radius": 1},
    "recursiveMean": {"alpha": 0.3}, "hornSchunck": {"alpha2": 2.0}, "lucasKanade": {"window": 7},
    "windowsIntegralCompute": {"alpha0": 0.0, "windows": WINDOWS}, "temporalRegularize": {"n": 5},
    "scalarThreshold": {"level": 0.0}, "scalarConstant": {"value": 1.0},
}
_ones3 = np.ones((3, 3), np.uint8)
# The bare kernel of each primitive, on one frame (or on the (T,) series for scalars).
BARE = {
    "gaussian": lambda a: cv2.GaussianBlur(a, (0, 0), 3.0),
    "laplacian": lambda a: cv2.filter2D(a, -1, LAPLACIAN_KERNEL),
    "threshold": lambda a: cv2.threshold(a, 128.0, 255.0, cv2.THRESH_BINARY)[1],
    "gabor": lambda a: cv2.filter2D(a, -1, gabor_kernel(30.0, 5.0, 1.0)),
    "diffOfGaussians": lambda a: cv2.subtract(cv2.GaussianBlur(a, (0, 0), 1.0), cv2.GaussianBlur(a, (0, 0), 3.0)),
    "sobel": lambda a: cv2.filter2D(a, -1, SOBEL_KERNELS["V"]),
    "subsampling": lambda a: cv2.resize(a, (160, 80), interpolation=cv2.INTER_AREA),
    "dilation": lambda a: cv2.dilate(a, _ones3), "erosion": lambda a: cv2.erode(a, _ones3),
    "temporalMin": lambda a, b: cv2.min(a, b), "temporalMax": lambda a, b: cv2.max(a, b),
    "temporalSum": lambda a, b: cv2.add(a, b), "temporalDiff": lambda a, b: cv2.subtract(b, a),
    "recursiveMean": lambda a, b: cv2.addWeighted(b, 0.3, a, 0.7, 0.0),
    "hornSchunck": lambda a, b: flow.horn_schunck(a, b, alpha2=2.0),
    "lucasKanade": lambda a, b: flow.lucas_kanade(a, b, window=7),
    "blockMatching": lambda a, b: flow.block_matching(a, b),
    "horizontalProjection": flow.horizontal, "verticalProjection": flow.vertical,
    "euclideanNorm": flow.euclidean_norm, "manhattanNorm": flow.manhattan_norm,
    "timeToContact": flow.time_to_contact,
    "windowsIntegralCompute": lambda a: cv2.integral(a, sdepth=cv2.CV_64F),
}
PAIRS = {"temporalMin", "temporalMax", "temporalSum", "temporalDiff", "recursiveMean",
         "hornSchunck", "lucasKanade", "blockMatching"}


def clip_frames() -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    base = cv2.GaussianBlur(rng.uniform(0, 255, (H, W + 4 * T)).astype(np.float32), (0, 0), 2.0)
    return [np.ascontiguousarray(base[:, 4 * t:4 * t + W]) for t in range(T)]


def timed_together(fns, repeat: int) -> list[float]:
    """Per-frame time of each function, run alternately (so drifts in machine load and
    memory state hit all alike); the minimum over repeats, as timeit advises."""
    samples = [[] for _ in fns]
    for _ in range(repeat):
        for fn, out in zip(fns, samples):
            t0 = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t0)
    return [min(s) / T for s in samples]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args()
    frames = clip_frames()
    camera = Camera.from_hfov(W, H, 100.0)
    ctx = FrameContext(frames, np.full(T, 0.1), np.full(T, 0.01), np.zeros(T), np.zeros(T), camera.k,
                       None, (W, H))
    the_flow = [flow.lucas_kanade(frames[max(t - 1, 0)], frames[t], window=7) for t in range(T)]
    series = np.linspace(-5, 5, T)
    print(f"{'primitive':24s} {'batched':>10s} {'stream':>10s} {'bare':>10s} {'ratio':>6s}   (us per frame)")
    rows = []
    for name, spec in sorted(all_primitives().items()):
        if spec.mode == "terminal" or name == "directMove":
            continue
        params = PARAMS.get(name, {})
        inputs = []
        for kind in spec.inputs:
            inputs.append({"IMAGE": frames, "FLOW": the_flow, "REAL": series,
                           "BOOL": series > 0}[kind.value])
        def batched_run():
            return apply_clip(spec, params, inputs, ctx, T)

        def streaming():
            state = {}
            for t in range(T):
                apply_step(spec, params, [x[t] for x in inputs], ctx.at(t), state, "k")

        bare_fn = BARE.get(name)
        if bare_fn is None:  # scalar ops: no separate kernel to compare with
            batched, stream = timed_together([batched_run, streaming], args.repeat)
            bare = float("nan")
        else:
            if name in PAIRS:
                def bare_run():
                    return [bare_fn(inputs[0][max(t - 1, 0)], inputs[0][t]) for t in range(T)]
            else:
                def bare_run():
                    return [bare_fn(inputs[0][t]) for t in range(T)]
            batched, stream, bare = timed_together([batched_run, streaming, bare_run], args.repeat)
        ratio = batched / bare if bare == bare else float("nan")
        rows.append((name, spec.symbol, batched, stream, bare, ratio))
        print(f"{name:24s} {batched * 1e6:10.1f} {stream * 1e6:10.1f} {bare * 1e6:10.1f} {ratio:6.2f}")
    spatial_temporal = [r for r in rows if r[1] in ("SPATIAL_FILTER", "TEMPORAL_FILTER")]
    worst = max(spatial_temporal, key=lambda r: r[5])
    hs = next(r for r in rows if r[0] == "hornSchunck")
    bm = next(r for r in rows if r[0] == "blockMatching")
    print(f"\nworst spatial/temporal batched/bare ratio: {worst[5]:.2f} ({worst[0]})   goal <= 1.3")
    print(f"hornSchunck batched: {hs[2] * 1e3:.2f} ms/frame   goal <= 5 ms")
    print(f"blockMatching batched: {bm[2] * 1e3:.2f} ms/frame   goal <= 1.5 ms")


if __name__ == "__main__":
    main()
