"""Timing of the Rerun viewer's logging (docs/viewer.md, "Figures"); not a test.

    python benchmarks/bench_rerun_program.py [DATASET.mcap]

Without a dataset, records 30 s of the simulated corridor (320x160, 10 Hz) first.
Prints, for a 25-frame and a 300-frame clip, the time to evaluate the program, the
time to log and save the .rrd, and its size, with JPEG and with raw images.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from imitgp.data.reader import Dataset
from imitgp.evaluate import clip_context, run_batched
from imitgp.program.tree import Program, node
from imitgp.kinds import Window


def bench_program() -> Program:
    """13 nodes: two gaussians, subsampling, Horn-Schunck, a norm, two window integrals."""
    forward = node("add", node("scalarConstant", value=20.0), node(
        "windowsIntegralCompute",
        node("subsampling", node("gaussian", node("videoImage"), sigma=2.0), coefficient=0.5),
        alpha0=0.0, windows=(Window(0.1, 0.4, 0.5, 0.9, "+", 0.05),)))
    yaw = node("temporalRegularize", node(
        "windowsIntegralCompute",
        node("euclideanNorm", node("hornSchunck", node("gaussian", node("videoImage"), sigma=1.5), alpha2=2.0)),
        alpha0=0.0, windows=(Window(0.0, 0.4, 0.25, 0.85, "-", -8.0), Window(0.2, 0.45, 0.0, 0.3, "+", 1.0))),
        n=3)
    return Program("command", {"command": node("directMove", forward, yaw)})


def main() -> None:
    from imitgp.view.rerun_program import log_program, open_recording

    tmp = Path(tempfile.mkdtemp())
    if len(sys.argv) > 1:
        source = Path(sys.argv[1])
    else:
        from imitgp.sim.demos import record_demonstrations

        source = tmp / "corridor.mcap"
        record_demonstrations("corridor", source, clips=1, seconds=30.0)
    program = bench_program()
    import rerun  # noqa: F401 - not counted in the timings

    with Dataset.open(source) as ds:
        full = ds.clip(ds.clips[0].name)
    print(f"program: {program.size} nodes; clip {full.frames.shape[1:]} px")
    for frames in (25, 300):
        clip = type(full)(full.name, full.frames[:frames], full.stamps_ns[:frames], full.forward_cmps[:frames],
                          full.yaw_degps[:frames], full.camera, None if full.pose is None else full.pose[:frames],
                          None if full.goal is None else full.goal[:frames])
        t0 = time.perf_counter()
        result = run_batched(program, clip_context(clip), keep=True)
        t_eval = time.perf_counter() - t0
        for quality in (85, None):
            path = tmp / f"b{frames}-{quality}.rrd"
            t0 = time.perf_counter()
            rec, _ = open_recording(program, save=path)
            log_program(program, clip, result, recording=rec, jpeg_quality=quality)
            rec.flush()
            rec.disconnect()
            t_log = time.perf_counter() - t0
            print(f"{frames:4d} frames, {'JPEG q' + str(quality) if quality else 'raw':8s}: evaluate {t_eval:.2f} s, "
                  f"log + save {t_log:.2f} s, {path.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
