"""The paper's scale in minutes: what each evaluation lever buys, measured in one run.

The section 6 workload (recipes/corridor-paper.toml: 4 islands x 100, 20 clips of 25
frames at 320x160, nothing fitted): a seeded run's first generations are recorded
(the programs each generation evaluates: the initial population, then the new
offspring), then replayed under each way of evaluating, on the same programs:

1. streaming: the streaming interpreter frame by frame, one program at a time, one core
   (the naive baseline: what a robot runs);
2. batched: the batched interpreter, one program at a time, no cache;
3. each subtree once: a generation's programs together per clip, each distinct
   subtree computed once, no cache between generations;
4. + cache: with the subtree cache across generations (default budget);
5. + all cores: the process executor (clips shared out between the workers).

1 and 2 run on a sample of each generation's programs (they are slow); 3-5 on all of
them. Prints evaluations per second, the ratio to the baseline, the projected wall
time of 40,000 evaluations, and the peak memory of a worker.

    python benchmarks/bench_evolve.py                    # 3 generations (~10 minutes)
    python benchmarks/bench_evolve.py --generations 5 --sample 30
    python benchmarks/bench_evolve.py --full             # the whole recipe, timed end to end

``--full`` measures, in one run, the baseline (1) on a sample of the initial population
and then the whole recipe with the process executor on all cores, as ``imitgp evolve``
runs it: wall time, programs bred (islands x population x (generations + 1)), and how
many of them were distinct and evaluated (an offspring identical to a program already
scored is answered by the archive).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def record_generations(recipe: Path, generations: int, directory: Path) -> list[list[dict]]:
    """The programs each generation evaluates (JSON), seen by the executor of a serial run."""
    import imitgp.evolve.run as run_module

    batches: list[list[dict]] = []
    original = run_module.make_executor

    def recording(*args, **kwargs):
        executor = original(*args, **kwargs)
        evaluate = executor.evaluate

        def spy(programs, key, *, fit=False):
            if key.endswith("/train") and fit:
                batches.append([p.to_json() for p in programs])
            return evaluate(programs, key, fit=fit)

        executor.evaluate = spy
        return executor

    run_module.make_executor = recording
    try:
        run_module.evolve(recipe, out=directory, overrides={"evolution": {"generations": generations},
                                                           "executor": {"kind": "serial"}})
    finally:
        run_module.make_executor = original
    return batches[:generations + 1]  # not best.json's last look at its details


def _specs(recipe: Path):
    from imitgp.evolve.recipe import load_recipe
    from imitgp.evolve.run import prepare

    plan = prepare(load_recipe(recipe))
    return plan.specs, plan.phases[0].specs["train"]


def streaming(programs, clips) -> float:
    from imitgp.evaluate.context import clip_context
    from imitgp.evaluate.streaming import Controller

    started = time.perf_counter()
    for program in programs:
        for clip in clips:
            ctx = clip_context(clip)
            controller = Controller(program, clip.camera)
            for t in range(len(clip)):
                controller.step(clip.frames[t], float(ctx.dt[t]), float(ctx.rotation[t]),
                                (float(ctx.target_distance[t]), float(ctx.target_direction[t])))
    return time.perf_counter() - started


def batched_one_by_one(programs, clips) -> float:
    from imitgp.evaluate.batched import run_batched
    from imitgp.evaluate.context import clip_context

    contexts = [clip_context(c) for c in clips]
    started = time.perf_counter()
    for program in programs:
        for clip, ctx in zip(clips, contexts):
            run_batched(program, ctx, clip_key=clip.name)
    return time.perf_counter() - started


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--recipe", type=Path, default=ROOT / "recipes" / "corridor-paper.toml")
    parser.add_argument("--generations", type=int, default=3)
    parser.add_argument("--sample", type=int, default=None,
                        help="programs per generation for strategies 1 and 2 (default 20); with --full, programs "
                             "of the initial population for the baseline (default 100: streaming costs vary a "
                             "lot from program to program)")
    parser.add_argument("--json", type=Path, help="write the figures here too")
    parser.add_argument("--full", action="store_true", help="time the whole recipe end to end instead")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    if args.full:
        args.sample = args.sample or 100
        return full_run(args)
    args.sample = args.sample or 20
    from imitgp.evaluate.executor import ProcessExecutor, SerialExecutor
    from imitgp.program.tree import Program

    with tempfile.TemporaryDirectory() as scratch:
        print(f"recording {args.generations} generations of {args.recipe.name} ...", file=sys.stderr, flush=True)
        batches = record_generations(args.recipe, args.generations, Path(scratch) / "run")
    specs, train = _specs(args.recipe)
    clips = train.load()
    rng = np.random.default_rng(0)
    batches = [[Program.from_json(p) for p in b] for b in batches]
    total = sum(len(b) for b in batches)
    sample = [list(rng.choice(b, size=min(args.sample, len(b)), replace=False)) for b in batches]
    sampled = sum(len(s) for s in sample)
    print(f"{len(batches)} batches, {total} programs ({sampled} sampled), {len(clips)} clips of "
          f"{len(clips[0])} frames at {clips[0].frames.shape[2]}x{clips[0].frames.shape[1]}", file=sys.stderr)
    rates = {}
    print("1/5 streaming, one core ...", file=sys.stderr, flush=True)
    rates["streaming, one core"] = sampled / sum(streaming(s, clips) for s in sample)
    print("2/5 batched, one core ...", file=sys.stderr, flush=True)
    rates["batched, one core"] = sampled / sum(batched_one_by_one(s, clips) for s in sample)
    print("3/5 each subtree once ...", file=sys.stderr, flush=True)
    no_cache = {k: _with_cache(v, 0) for k, v in specs.items()}
    rates["each subtree once, one core"] = _timed(SerialExecutor(no_cache), batches, fresh=True)
    print("4/5 + cache ...", file=sys.stderr, flush=True)
    serial = SerialExecutor(specs)
    rates["+ cache, one core"] = _timed(serial, batches)
    print("5/5 + all cores ...", file=sys.stderr, flush=True)
    pool = ProcessExecutor(specs)
    try:
        rates[f"+ all {pool.workers} cores"] = _timed(pool, batches)
        stats = pool.cache_stats.totals()
    finally:
        pool.close()
    base = rates["streaming, one core"]
    print(f"\n{args.recipe.name}: {total} programs over {len(batches)} generations "
          f"(the initial population and {len(batches) - 1} broods)")
    print(f"{'evaluation':<30} {'evals/s':>9} {'x baseline':>11} {'40,000 evaluations':>20}")
    for name, rate in rates.items():
        print(f"{name:<30} {rate:>9.2f} {rate / base:>10.1f}x {_duration(40000 / rate):>20}")
    key = next(iter(stats))
    print(f"\ncache (all workers): {100 * (stats[key]['hit_rate'] or 0):.0f}% hits, {stats[key]['entries']} entries, "
          f"{stats[key]['bytes'] / 2**20:.0f} MB; peak memory per worker {stats[key]['peak_rss_mb']:.0f} MB; "
          f"this process {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    if args.json:
        args.json.write_text(json.dumps({"rates": rates, "cache": stats, "programs": total}, indent=1))
    return 0


def full_run(args) -> int:
    """The baseline on the initial population, then the whole recipe timed (``--full``)."""
    from imitgp.evolve import engine
    from imitgp.evolve.recipe import load_recipe
    from imitgp.evolve.run import evolve, prepare

    plan = prepare(load_recipe(args.recipe))
    first = [p for island in engine.initial_population(plan.config, plan.grammars, plan.seeds) for p in island]
    rng = np.random.default_rng(0)
    sample = list(rng.choice(first, size=min(args.sample, len(first)), replace=False))
    clips = plan.phases[0].specs["train"].load()
    print(f"1/2 streaming, one core, {len(sample)} programs of the initial population ...", file=sys.stderr, flush=True)
    base = len(sample) / streaming(sample, clips)
    with tempfile.TemporaryDirectory() as scratch:
        print(f"2/2 the whole of {args.recipe.name} ...", file=sys.stderr, flush=True)
        started = time.perf_counter()
        run = evolve(args.recipe, out=Path(scratch) / "run")
        wall = time.perf_counter() - started
        info = json.loads((run / "run.json").read_text())
    bred, distinct = info["populations"]["at_most_evaluations"], info["evaluations"]
    cache = next(iter(info["cache"].values()))
    print(f"\n{args.recipe.name} in full: {wall / 60:.1f} min on {os.cpu_count()} cores; "
          f"{bred} programs bred, {distinct} distinct and evaluated ({100 * distinct / bred:.0f}%)")
    print(f"{'rate':<42} {'per s':>8} {'x baseline':>11}")
    print(f"{'streaming, one core (baseline)':<42} {base:>8.2f} {1.0:>10.1f}x")
    print(f"{'distinct evaluations, all cores':<42} {distinct / wall:>8.2f} {distinct / wall / base:>10.1f}x")
    print(f"{'programs bred (the paper counts these)':<42} {bred / wall:>8.2f} {bred / wall / base:>10.1f}x")
    print(f"cache: {100 * (cache['hit_rate'] or 0):.0f}% hits; peak memory per worker {cache['peak_rss_mb']:.0f} MB")
    if args.json:
        args.json.write_text(json.dumps({"wall_s": wall, "bred": bred, "distinct": distinct, "baseline": base,
                                         "cache": cache}, indent=1))
    return 0


def _with_cache(spec, cache_bytes: int):
    import dataclasses

    return dataclasses.replace(spec, cache_bytes=cache_bytes) if hasattr(spec, "cache_bytes") else spec


def _timed(executor, batches, fresh: bool = False) -> float:
    """Evaluations per second over the batches, one generation after the other."""
    import dataclasses

    count, seconds = 0, 0.0
    for batch in batches:
        if fresh:  # no cache between generations: a new shard every time
            executor = type(executor)({k: dataclasses.replace(v) for k, v in executor.specs.items()})
        started = time.perf_counter()
        executor.evaluate(batch, "0/train")
        seconds += time.perf_counter() - started
        count += len(batch)
    return count / seconds


def _duration(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 5400 else f"{seconds / 60:.0f} min"


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
