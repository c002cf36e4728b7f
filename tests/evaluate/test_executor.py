"""Executors: the same scores however the work is split, caches change no value, faults survived."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from imitgp.data import Dataset
from imitgp.evaluate.batched import SubtreeCache, run_batched, run_programs
from imitgp.evaluate.context import clip_context
from imitgp.evaluate.executor import ProcessExecutor, SerialExecutor, shares
from imitgp.evaluate.fitting import FitOptions
from imitgp.evaluate.imitation import ImitationSpec
from imitgp.program.grammar import load_grammar
from imitgp.program.operators import Limits, generate_program
from tests.conftest import write_clips


def population(count: int, seed: int = 0, depth: int = 6):
    grammar = load_grammar("command")
    rng = np.random.default_rng(seed)
    return [generate_program("command", {"command": grammar}, rng, limits=Limits(depth, 24)) for _ in range(count)]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("data") / "d.mcap"
    write_clips(path, clips=6, frames=8, width=48, height=24, odometry=False)
    return path


def spec_of(path, fit=FitOptions(), cache_bytes=64 << 20) -> ImitationSpec:
    with Dataset.open(path) as ds:
        clips = tuple(ds.clips)
    return ImitationSpec(path=str(path), clips=clips, fit=fit, limits={"forward": (-100.0, 100.0),
                                                                     "yaw": (-180.0, 180.0)},
                         cache_bytes=cache_bytes)


def objectives(scores):
    return [(s.objectives["F"], s.objectives["Y"], s.error is None) for s in scores]


def test_shares_balance_by_weight_and_keep_order():
    assert shares([1, 1, 1, 1], 2) == [[0, 2], [1, 3]]
    groups = shares([10, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1], 2)
    assert sorted(i for g in groups for i in g) == list(range(11)) and [0] in groups
    assert shares([3.0], 4) == [[0]]


def test_a_batch_computes_each_subtree_once_and_gives_the_same_results(dataset):
    with Dataset.open(dataset) as ds:
        clip = ds.clip(ds.clips[0])
    ctx = clip_context(clip)
    programs = population(30, seed=3)
    alone = [run_batched(p, ctx) for p in programs]
    together = run_programs(programs, ctx, cache=SubtreeCache(0))
    for a, b in zip(alone, together):
        assert a.valid == b.valid
        if a.valid:
            np.testing.assert_array_equal(a.forward, b.forward)
            np.testing.assert_array_equal(a.yaw, b.yaw)


@pytest.mark.parametrize("fit", [FitOptions(), FitOptions(coefficients=True, scaling=True, folds=3)])
def test_the_cache_changes_no_objective(dataset, fit):
    programs = population(40, seed=1)
    without = spec_of(dataset, fit, cache_bytes=0).build()
    tiny = spec_of(dataset, fit, cache_bytes=200_000).build()  # evicts all the time
    large = spec_of(dataset, fit, cache_bytes=1 << 30).build()
    reference = objectives(without.many(programs, fit=True))
    for evaluator in (tiny, large):
        for _ in range(2):  # the second time from the cache (offspring share their parents' subtrees)
            assert objectives(evaluator.many(programs, fit=True)) == reference
    assert large.cache.hits > 0 and tiny.cache.bytes <= 200_000


def test_gdsf_eviction_keeps_what_is_costly_per_byte():
    cache = SubtreeCache(max_bytes=4000)
    cheap = np.zeros(300)   # 2.4 kB, cheap to make
    dear = np.zeros(50)     # 0.4 kB, costly
    cache.put("dear", dear, cost=1.0)
    cache.put("cheap", cheap, cost=1e-4)
    cache.put("other", np.zeros(300), cost=1e-4)  # over the budget: the cheapest per byte goes
    assert "dear" in cache and "other" in cache and "cheap" not in cache
    assert cache.bytes <= 4000 and cache.stats()["entries"] == 2


def test_serial_and_sharded_processes_give_the_same_scores(dataset):
    fit = FitOptions(coefficients=True, scaling=True, folds=3)
    specs = {"0/train": spec_of(dataset, fit)}
    programs = population(24, seed=5)
    serial = SerialExecutor(specs).evaluate(programs, "0/train", fit=True)
    pool = ProcessExecutor(specs, workers=2)
    try:
        sharded = pool.evaluate(programs, "0/train", fit=True)
        stats = pool.cache_stats.totals()["0/train"]
    finally:
        pool.close()
    assert objectives(serial) == objectives(sharded)
    assert [s.program for s in serial] == [s.program for s in sharded]
    assert stats["misses"] > 0 and stats["bytes"] > 0


def test_a_worker_that_dies_is_restarted_and_its_task_retried(dataset):
    specs = {"0/train": spec_of(dataset)}
    programs = population(60, seed=7, depth=7)
    expected = objectives(SerialExecutor(specs).evaluate(programs, "0/train"))
    pool = ProcessExecutor(specs, workers=2)
    try:
        pool.evaluate(programs[:2], "0/train")  # both workers up
        idle = pool._procs[1][0]
        os.kill(idle.pid, signal.SIGKILL)  # dies between tasks
        idle.join(5)
        assert objectives(pool.evaluate(programs, "0/train")) == expected
        assert any("worker 1 had died" in fault for fault in pool.faults)
        # Programs not seen before (the workers' caches would answer the old ones at once),
        # so that the kill lands while worker 0 is in a task.
        fresh = population(120, seed=8, depth=7)
        busy = pool._procs[0][0].pid
        killer = threading.Timer(0.02, lambda: os.kill(busy, signal.SIGKILL))  # dies in a task
        killer.start()
        again = pool.evaluate(fresh, "0/train")
        killer.join()
        if pool._procs[0][0].pid == busy:  # a very fast machine finished first: the next batch sees it
            assert objectives(pool.evaluate(programs, "0/train")) == expected
    finally:
        pool.close()
    assert objectives(again) == objectives(SerialExecutor(specs).evaluate(fresh, "0/train"))
    assert pool._procs[0][0].pid != busy  # it was started again
    assert any("worker 0" in fault for fault in pool.faults)


def test_an_evaluation_past_the_time_limit_is_retried_then_scored_worst(dataset):
    specs = {"0/train": spec_of(dataset)}
    programs = population(6, seed=2)
    executor = SerialExecutor(specs, time_limit=1e-9)  # nothing fits in a nanosecond
    scores = executor.evaluate(programs, "0/train")
    assert all(not s.valid and "over the time limit" in s.error for s in scores)
    assert all(np.isnan(s.objectives["Y"]) for s in scores)
    assert len(executor.faults) == len(programs) and all("twice" in f for f in executor.faults)


def test_killing_the_main_process_leaves_no_worker_behind(tmp_path):
    from tests.evolve.conftest import write_balance_dataset, write_recipe

    data = write_balance_dataset(tmp_path / "balance.mcap")
    recipe = write_recipe(tmp_path, data, generations=300, executor="process", workers=2)
    run = tmp_path / "run"
    process = subprocess.Popen([sys.executable, "-m", "imitgp", "evolve", recipe, "--out", run],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 60
    while not (run / "checkpoint.json").is_file():
        assert time.time() < deadline and process.poll() is None
        time.sleep(0.1)
    group = os.getpgid(process.pid)
    assert len(_members(group)) >= 3  # the main process, the forkserver and two workers
    process.kill()  # kill -9 of the main process only
    process.wait()
    deadline = time.time() + 20
    while _members(group):
        assert time.time() < deadline, f"left behind: {_members(group)}"
        time.sleep(0.2)


def _members(group: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if os.getpgid(int(entry.name)) == group and (entry / "stat").read_text().split()[2] != "Z":
                    out.append(int(entry.name))
            except (OSError, ProcessLookupError):
                continue
    return out
