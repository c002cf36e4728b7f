"""Executors: where evaluations run (this process, worker processes, or a Ray cluster).

An executor is handed the run's evaluations as picklable specs by key (``"0/train"``,
``"0/validation"``, ``"1/train"``: phase and set; :mod:`imitgp.evaluate.evaluation`)
and scores lists of programs under one of them, returning their
:class:`~imitgp.evaluate.evaluation.Score` in order. Results do not depend on the
executor: serial, process and Ray give the same objectives, bit for bit (tested).

How the work is split (a spec's ``split``):

``units`` (imitation)
    the clips are shared out between the workers once, balanced by frames; each
    worker keeps its clips, their contexts and its subtree cache, and runs the whole
    batch of programs on its clips, each distinct subtree once per clip; the
    parent gathers the per-clip partial results and combines them (fitting, scores).
    With fewer clips than workers, programs are split instead.
``programs`` (goal reaching)
    whole programs, handed out in small chunks from a queue (evaluation times have a
    heavy tail).

Faults. A worker that dies is started again and its task sent once more; a second
death scores the task's programs worst (NaN) with the reason, and the run goes on.
A program past the per-evaluation ``time_limit`` is tried once more, then scored
worst. Every such fault is counted in :attr:`faults` (the run records them).
Workers exit by themselves when the parent dies (``kill -9`` included): each waits
on a pipe only the parent writes to.

Programs travel as their JSON (data, not code); partial results as numpy arrays
between imitgp's own processes.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import wait

from imitgp.errors import ImitgpError, RecipeError
from imitgp.evaluate.evaluation import EvaluationSpec, Score
from imitgp.program.tree import Program

__all__ = ["Executor", "ProcessExecutor", "RayExecutor", "SerialExecutor", "make_executor", "shares"]

TIMED_OUT = "over the time limit"


def shares(weights: Sequence[float], parts: int) -> list[list[int]]:
    """Unit indices split into ``parts`` groups of about equal weight (greedy, heaviest first),
    each group in its original order."""
    groups: list[list[int]] = [[] for _ in range(parts)]
    load = [0.0] * parts
    for index in sorted(range(len(weights)), key=lambda i: (-weights[i], i)):
        k = min(range(parts), key=lambda j: (load[j], j))
        groups[k].append(index)
        load[k] += weights[index]
    return [sorted(g) for g in groups if g]


# -- what a worker does ---------------------------------------------------------------------------


class _Work:
    """A worker's evaluators and shards, built from their specs when first used."""

    def __init__(self, specs: Mapping[str, EvaluationSpec]) -> None:
        self.specs = dict(specs)
        self.built: dict = {}

    def _spec(self, key: str) -> EvaluationSpec:
        spec = self.specs.get(key)
        if spec is None:
            raise ValueError(f"no evaluation {key!r} (known: {', '.join(self.specs)})")
        return spec

    def handle(self, task: tuple) -> tuple:
        """One task: ``("score", key, None, programs, fit, limit)`` or
        ``("partials", key, units, programs, terms, limit)``; returns what it computed and
        the cache statistics of the evaluator that did it."""
        kind, key, units, programs, flag, limit = task
        loaded = [Program.from_json(p) for p in programs]
        if kind == "partials":
            cache_key = (key, tuple(units))
            shard = self.built.get(cache_key)
            if shard is None:
                shard = self.built[cache_key] = self._spec(key).part(units).build_shard()  # type: ignore[attr-defined]
            return shard.partials(loaded, terms=flag, time_limit=limit), _stats(shard.cache)
        evaluator = self.built.get((key, None))
        if evaluator is None:
            evaluator = self.built[(key, None)] = self._spec(key).build()
        if hasattr(evaluator, "many"):
            scores = evaluator.many(loaded, fit=flag, time_limit=limit)
        else:  # pragma: no cover - every built-in evaluator has many()
            scores = [evaluator(p, fit=flag) for p in loaded]
        return [s.to_json() for s in scores], _stats(getattr(evaluator, "cache", None))


def _stats(cache) -> dict:
    """A worker's cache statistics and its peak memory (resident set, MB)."""
    import resource

    out = cache.stats() if cache is not None else {}
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def _worker_main(specs: Mapping[str, EvaluationSpec], requests, replies) -> None:
    """A worker process: tasks in, results out, until the parent closes the pipe (or dies)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it checkpoints and stops us
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2

    cv2.setNumThreads(1)  # one process per core: no nested threading
    work = _Work(specs)
    while True:
        try:
            message = requests.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        if message is None:
            return
        task_id, task = message
        try:
            reply = (task_id, "ok", work.handle(task))
        except ImitgpError as error:
            reply = (task_id, "user", str(error))
        except Exception:  # noqa: BLE001 - reported to the parent, which decides
            reply = (task_id, "error", traceback.format_exc(limit=8))
        try:
            replies.send(reply)
        except (BrokenPipeError, OSError):
            return


# -- the parent's side ----------------------------------------------------------------------------


@dataclass
class _Job:
    """A task and where it stands."""

    index: int
    task: tuple
    worker: int | None = None  # pinned to a worker (its clips), or any
    attempts: int = 0
    result: object = None
    done: bool = False


@dataclass
class _Stats:
    """Cache statistics per evaluation key and worker (the last each reported)."""

    by_key: dict = field(default_factory=dict)

    def update(self, key: str, worker: int, stats: dict) -> None:
        if stats:
            self.by_key.setdefault(key, {})[worker] = dict(stats)

    def totals(self) -> dict:
        out: dict = {}
        for key, workers in self.by_key.items():
            total = {name: sum(s.get(name, 0) for s in workers.values()) for name in ("hits", "misses", "entries", "bytes")}
            looked = total["hits"] + total["misses"]
            total["hit_rate"] = total["hits"] / looked if looked else None
            total["peak_rss_mb"] = max((s.get("peak_rss_mb", 0.0) for s in workers.values()), default=0.0)
            out[key] = total
        return out


class Executor:
    """The shared logic: splitting, combining, retries. Subclasses run tasks somewhere."""

    workers = 1

    def __init__(self, specs: Mapping[str, EvaluationSpec], *, time_limit: float | None = None) -> None:
        self.specs = dict(specs)
        self.time_limit = time_limit
        self.faults: list[str] = []
        self.cache_stats = _Stats()
        self._combiners: dict = {}
        self._shares: dict = {}

    # subclasses: run tasks, returning each (status, payload, stats) in order, retrying dead workers
    def _run(self, jobs: list[_Job], key: str) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def close(self) -> None:
        pass

    def evaluate(self, programs: Sequence[Program], key: str, *, fit: bool = False) -> list[Score]:
        """Score ``programs`` under the evaluation ``key`` (in order)."""
        if not programs:
            return []
        spec = self.specs[key]
        sharded = spec.split == "units" and self.workers > 1 and spec.units >= self.workers
        scores = self._sharded(list(programs), key, fit) if sharded else self._queued(list(programs), key, fit)
        retry = [k for k, s in enumerate(scores) if s.error and TIMED_OUT in s.error]
        if retry:  # a time limit missed once: once more, then worst
            again = (self._sharded if sharded else self._queued)([programs[k] for k in retry], key, fit)
            for k, score in zip(retry, again):
                scores[k] = score
                if score.error and TIMED_OUT in score.error:
                    self.faults.append(f"{key}: {programs[k].hash}: {score.error} (twice)")
        return scores

    def _queued(self, programs: list[Program], key: str, fit: bool) -> list[Score]:
        payload = [p.to_json() for p in programs]
        jobs = [_Job(i, ("score", key, None, chunk, fit, self.time_limit))
                for i, chunk in enumerate(_chunks(payload, self.workers))]
        self._run(jobs, key)
        out: list[Score] = []
        for job, chunk in zip(jobs, _chunks(payload, self.workers)):
            out.extend(self._scores(job, chunk, key))
        return out

    def _scores(self, job: _Job, chunk: list[dict], key: str) -> list[Score]:
        status, payload = job.result  # type: ignore[misc]
        if status == "ok":
            return [Score.from_json(s) for s in payload]
        names = self.specs[key].objectives
        return [Score.failed(names, payload, size=Program.from_json(p).size) for p in chunk]

    def _sharded(self, programs: list[Program], key: str, fit: bool) -> list[Score]:
        spec = self.specs[key]
        combiner = self._combiners.get(key)
        if combiner is None:
            combiner = self._combiners[key] = spec.combiner()  # type: ignore[attr-defined]
            self._shares[key] = shares(spec.unit_weights(), self.workers)
        groups = self._shares[key]
        prepared = [combiner.prepare(p, fit) for p in programs]
        payload = [p.to_json() for p, _ in prepared]
        terms = any(t for _, t in prepared)
        jobs = [_Job(w, ("partials", key, group, payload, terms, self.time_limit), worker=w)
                for w, group in enumerate(groups)]
        started = time.perf_counter()
        self._run(jobs, key)
        share = (time.perf_counter() - started) * self.workers / max(len(programs), 1)
        per_program: list[list] = [[None] * spec.units for _ in programs]
        failures: list[str | None] = [None] * len(programs)
        for job, group in zip(jobs, groups):
            status, result = job.result  # type: ignore[misc]
            for k in range(len(programs)):
                if status != "ok":
                    failures[k] = failures[k] or result
                    continue
                for unit, partial in zip(group, result[k]):
                    per_program[k][unit] = partial
        out = []
        for k, (program, _) in enumerate(prepared):
            if failures[k] is not None:
                out.append(Score.failed(spec.objectives, failures[k], size=program.size, details=spec.details))
            else:
                out.append(combiner.combine(program, per_program[k], fit=fit, seconds=share))
        return out


def _chunks(items: list, workers: int) -> list[list]:
    size = max(1, len(items) // (workers * 4))
    return [items[i:i + size] for i in range(0, len(items), size)]


class SerialExecutor(Executor):
    """Evaluate in this process."""

    workers = 1

    def __init__(self, specs: Mapping[str, EvaluationSpec], *, time_limit: float | None = None) -> None:
        super().__init__(specs, time_limit=time_limit)
        self._work = _Work(specs)

    def _run(self, jobs: list[_Job], key: str) -> None:
        for job in jobs:
            payload, stats = self._work.handle(job.task)  # a user's mistake raises: one line
            self.cache_stats.update(key, 0, stats)
            job.result, job.done = ("ok", payload), True


class ProcessExecutor(Executor):
    """Evaluate in worker processes (all cores by default), each keeping its clips and cache."""

    def __init__(self, specs: Mapping[str, EvaluationSpec], *, workers: int = 0,
                 time_limit: float | None = None) -> None:
        super().__init__(specs, time_limit=time_limit)
        self.workers = workers or os.cpu_count() or 1
        # forkserver, not fork: a process forked after OpenCV started its thread pool can
        # deadlock in its first OpenCV call.
        self._context = multiprocessing.get_context("forkserver")
        self._procs: list = [None] * self.workers
        for w in range(self.workers):
            self._start(w)
        self._next_id = 0

    def _start(self, w: int) -> None:
        requests_read, requests_write = self._context.Pipe(duplex=False)
        replies_read, replies_write = self._context.Pipe(duplex=False)
        process = self._context.Process(target=_worker_main, args=(self.specs, requests_read, replies_write),
                                        daemon=True, name=f"imitgp-worker-{w}")
        process.start()
        requests_read.close()  # the worker's ends: the parent keeps only its own
        replies_write.close()
        self._procs[w] = (process, requests_write, replies_read)

    def _restart(self, w: int) -> None:
        process, requests, replies = self._procs[w]
        for end in (requests, replies):
            end.close()
        if process.is_alive():
            process.kill()
        process.join(timeout=5)
        self._start(w)

    def _send(self, w: int, job: _Job) -> int:
        self._next_id += 1
        job.attempts += 1
        try:
            self._procs[w][1].send((self._next_id, job.task))
        except (BrokenPipeError, OSError):  # it died while idle: a new one takes the task
            self.faults.append(f"worker {w} had died (exit code {self._procs[w][0].exitcode}); started again")
            self._restart(w)
            self._procs[w][1].send((self._next_id, job.task))
        return self._next_id

    def _run(self, jobs: list[_Job], key: str) -> None:
        pending = [j for j in jobs if j.worker is None]
        busy: dict[int, tuple[int, _Job]] = {}  # worker -> (task id, job)
        pinned = {j.worker: [j] for j in jobs if j.worker is not None}

        def feed(w: int) -> None:
            queue = pinned.get(w) or []
            job = queue.pop(0) if queue else (pending.pop(0) if pending else None)
            if job is not None:
                busy[w] = (self._send(w, job), job)

        for w in range(self.workers):
            feed(w)
        while busy:
            by_conn = {self._procs[w][2]: w for w in busy}
            by_sentinel = {self._procs[w][0].sentinel: w for w in busy}
            for ready in wait(list(by_conn) + list(by_sentinel)):
                w = by_conn.get(ready)
                if w is not None and w in busy:
                    try:
                        _, status, payload = ready.recv()
                    except (EOFError, OSError):
                        self._died(w, busy, key)
                        if w not in busy:
                            feed(w)
                        continue
                    _, job = busy.pop(w)
                    if status == "user":
                        raise ImitgpError(payload)  # a worker could not read its clips: one line
                    if status == "ok":
                        result, stats = payload
                        self.cache_stats.update(key, w, stats)
                        job.result = ("ok", result)
                    else:
                        job.result = ("failed", f"the evaluation raised: {payload.strip().splitlines()[-1]}")
                        self.faults.append(f"{key}: {job.result[1]}")
                    job.done = True
                    feed(w)
                elif ready in by_sentinel and by_sentinel[ready] in busy:
                    w = by_sentinel[ready]
                    if not self._procs[w][0].is_alive():
                        self._died(w, busy, key)
                        if w not in busy:
                            feed(w)

    def _died(self, w: int, busy: dict, key: str) -> None:
        """Worker ``w`` died: start it again; its job is sent once more, or fails."""
        _, job = busy.pop(w)
        code = self._procs[w][0].exitcode
        self._restart(w)
        if job.attempts < 2:
            self.faults.append(f"{key}: worker {w} died (exit code {code}); its task is tried again")
            busy[w] = (self._send(w, job), job)
            return
        why = f"the worker evaluating it died twice (exit code {code})"
        self.faults.append(f"{key}: {why}")
        job.result, job.done = ("failed", why), True

    def close(self) -> None:
        for process, requests, replies in self._procs:
            try:
                requests.send(None)
            except (BrokenPipeError, OSError):
                pass
        for process, requests, replies in self._procs:
            process.join(timeout=5)
            if process.is_alive():
                process.kill()
            requests.close()
            replies.close()


class RayExecutor(Executor):
    """Evaluate on a Ray cluster (``pip install imitgp[ray]``): one actor per CPU, each keeping
    its clips and cache; the specs are put once in Ray's object store. ``address`` joins a
    running cluster (``ray start --head`` prints it); none starts one on this machine."""

    def __init__(self, specs: Mapping[str, EvaluationSpec], *, workers: int = 0, address: str | None = None,
                 time_limit: float | None = None) -> None:
        super().__init__(specs, time_limit=time_limit)
        try:
            import ray
        except ImportError:
            raise RecipeError("[executor] kind = \"ray\" needs Ray: pip install 'imitgp[ray]'") from None
        self._ray = ray
        # Ray started here is shut down in close(): left connected, a later `ray stop` (or
        # the cluster going away) makes Ray end this whole process a minute later.
        self._started_ray = not ray.is_initialized()
        if self._started_ray:
            try:
                if address:
                    ray.init(address=address, include_dashboard=False, log_to_driver=False)
                else:
                    ray.init(num_cpus=workers or None, include_dashboard=False, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as error:
                raise RecipeError(f"cannot join the Ray cluster at {address or 'this machine'}: {error}") from None
        self.workers = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._specs_ref = ray.put(dict(specs))

        @ray.remote(max_restarts=1)
        class _Actor:
            def __init__(self, specs):
                self.work = _Work(specs)

            def handle(self, task):
                try:
                    return "ok", self.work.handle(task)
                except ImitgpError as error:
                    return "user", str(error)
                except Exception:  # noqa: BLE001 - reported to the parent
                    return "error", traceback.format_exc(limit=8)

        self._actor_class = _Actor
        self._actors = [_Actor.remote(self._specs_ref) for _ in range(self.workers)]

    def _run(self, jobs: list[_Job], key: str) -> None:
        ray = self._ray
        pending = [j for j in jobs if j.worker is None]
        pinned = {j.worker: [j] for j in jobs if j.worker is not None}
        busy: dict = {}  # object ref -> (worker, job)

        def feed(w: int) -> None:
            queue = pinned.get(w) or []
            job = queue.pop(0) if queue else (pending.pop(0) if pending else None)
            if job is not None:
                job.attempts += 1
                busy[self._actors[w].handle.remote(job.task)] = (w, job)

        for w in range(self.workers):
            feed(w)
        while busy:
            ready, _ = ray.wait(list(busy), num_returns=1)
            w, job = busy.pop(ready[0])
            try:
                status, payload = ray.get(ready[0])
            except ray.exceptions.RayActorError as error:
                if job.attempts < 2:
                    self.faults.append(f"{key}: Ray actor {w} died; its task is tried again")
                    self._actors[w] = self._actor_class.remote(self._specs_ref)
                    job.attempts += 1
                    busy[self._actors[w].handle.remote(job.task)] = (w, job)
                    continue
                status, payload = "failed", f"the Ray actor evaluating it died twice ({type(error).__name__})"
                self.faults.append(f"{key}: {payload}")
            if status == "user":
                raise ImitgpError(payload)
            if status == "ok":
                result, stats = payload
                self.cache_stats.update(key, w, stats)
                job.result = ("ok", result)
            else:
                job.result = ("failed", payload if status == "failed" else
                              f"the evaluation raised: {payload.strip().splitlines()[-1]}")
            job.done = True
            feed(w)

    def close(self) -> None:
        for actor in self._actors:
            self._ray.kill(actor)
        self._actors = []
        if self._started_ray and self._ray.is_initialized():
            self._ray.shutdown()


def make_executor(kind: str, specs: Mapping[str, EvaluationSpec], *, workers: int = 0, address: str | None = None,
                  time_limit: float | None = None) -> Executor:
    """An executor by name: ``serial``, ``process`` or ``ray``."""
    if kind == "serial" or (kind == "process" and workers == 1):
        return SerialExecutor(specs, time_limit=time_limit)
    if kind == "process":
        return ProcessExecutor(specs, workers=workers, time_limit=time_limit)
    if kind == "ray":
        return RayExecutor(specs, workers=workers, address=address, time_limit=time_limit)
    raise RecipeError(f"[executor] kind {kind!r} is not serial, process or ray")
