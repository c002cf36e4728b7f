"""Executors: where fitness evaluations run (this process, a process pool, or Ray).

Every executor holds the clip set in each worker once (read from the dataset when
the worker starts, or put once in Ray's object store) and evaluates lists of
programs, returning their :class:`~imitgp.evaluate.fitness.Evaluation` in order.
Programs travel as their JSON (data, not code). Work is handed out in small
chunks through a queue, as evaluation times have a heavy tail and fixed splits
would leave workers idle. Results do not depend on the executor.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field

from imitgp.data.format import ClipInfo
from imitgp.data.reader import Clip, Dataset
from imitgp.errors import EvaluationError, ImitgpError, RecipeError
from imitgp.evaluate.fitness import Evaluation, ImitationFitness
from imitgp.evaluate.fitting import FitOptions
from imitgp.program.tree import Program

__all__ = ["SETS", "ClipSet", "ProcessExecutor", "RayExecutor", "SerialExecutor", "load_clips", "make_executor"]

SETS = ("train", "validation", "test")


@dataclass(frozen=True)
class ClipSet:
    """Which clips of which dataset, and how to score on them: what every worker loads.

    Attributes
    ----------
    path : str
        The dataset file.
    train, validation, test : tuple of ClipInfo
        The clips (or cut pieces) of each set, as time ranges of the file.
    size : (width, height) or None
        Resize frames to this.
    rotation : str
        The rotation source for flow de-rotation (:mod:`imitgp.evaluate.context`).
    fit : FitOptions
        What is fitted on the training clips.
    limits : dict of output to (lo, hi), optional
        The robot's command limits (cm/s, deg/s).
    """

    path: str
    train: tuple[ClipInfo, ...]
    validation: tuple[ClipInfo, ...] = ()
    test: tuple[ClipInfo, ...] = ()
    size: tuple[int, int] | None = None
    rotation: str = "auto"
    fit: FitOptions = field(default_factory=FitOptions)
    limits: dict | None = None


def load_clips(spec: ClipSet, sets: tuple[str, ...] = SETS) -> dict[str, list[Clip]]:
    """Read the clips of each set asked for (the others empty)."""
    with Dataset.open(spec.path) as ds:
        return {which: [ds.clip(info, size=spec.size) for info in getattr(spec, which)] if which in sets else []
                for which in SETS}


class _Fitnesses:
    """The fitness of each clip set; only the training clips fit programs."""

    def __init__(self, clips: dict[str, list[Clip]], spec: ClipSet, cache_bytes: int) -> None:
        self.fitness = {
            which: ImitationFitness(clips[which], rotation=spec.rotation, fit=spec.fit, limits=spec.limits,
                                    cache_bytes=cache_bytes if which == "train" else cache_bytes // 4)
            for which in SETS if clips[which]}

    def run(self, programs: list[dict], which: str) -> list[dict]:
        fitness = self.fitness.get(which)
        if fitness is None:
            raise ValueError(f"no {which} clips")
        return [fitness(Program.from_json(p), fit=which == "train").to_json() for p in programs]


class SerialExecutor:
    """Evaluate in this process."""

    workers = 1

    def __init__(self, spec: ClipSet, *, cache_bytes: int = 64 << 20) -> None:
        self._fitness = _Fitnesses(load_clips(spec), spec, cache_bytes)

    def evaluate(self, programs: Sequence[Program], which: str = "train") -> list[Evaluation]:
        return [Evaluation.from_json(e) for e in self._fitness.run([p.to_json() for p in programs], which)]

    def close(self) -> None:
        pass


_WORKER: _Fitnesses | None = None


def _init_worker(spec: ClipSet, cache_bytes: int) -> None:
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it checkpoints and stops us
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2

    cv2.setNumThreads(1)  # one process per core: no nested threading
    _WORKER = _Fitnesses(load_clips(spec), spec, cache_bytes)


def _run_chunk(programs: list[dict], which: str) -> list[dict]:
    assert _WORKER is not None  # set by the initializer
    return _WORKER.run(programs, which)


def _chunks(items: list, workers: int) -> list[list]:
    size = max(1, len(items) // (workers * 4))
    return [items[i:i + size] for i in range(0, len(items), size)]


class ProcessExecutor:
    """Evaluate in a pool of worker processes, each holding the clips."""

    def __init__(self, spec: ClipSet, *, workers: int = 0, cache_bytes: int = 64 << 20) -> None:
        self.workers = workers or os.cpu_count() or 1
        load_clips(ClipSet(spec.path, spec.train[:1], size=spec.size), ("train",))  # fail early here
        # forkserver, not fork: a process forked after OpenCV started its thread pool can
        # deadlock in its first OpenCV call.
        context = multiprocessing.get_context("forkserver")
        self._pool = ProcessPoolExecutor(self.workers, mp_context=context, initializer=_init_worker,
                                         initargs=(spec, cache_bytes))

    def evaluate(self, programs: Sequence[Program], which: str = "train") -> list[Evaluation]:
        payload = [p.to_json() for p in programs]
        try:
            futures = [self._pool.submit(_run_chunk, chunk, which) for chunk in _chunks(payload, self.workers)]
            out: list[Evaluation] = []
            for future in futures:
                out.extend(Evaluation.from_json(e) for e in future.result())
        except BrokenProcessPool as error:
            raise EvaluationError(f"a worker process died ({error}); run with [executor] kind = \"serial\" "
                                  "to see why") from None
        except ImitgpError:
            raise  # a worker could not load the clips: the same one-line error
        return out

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayExecutor:
    """Evaluate on a Ray cluster (``pip install imitgp[ray]``): the clips are put once in
    Ray's object store and every actor reads them from there."""

    def __init__(self, spec: ClipSet, *, workers: int = 0, cache_bytes: int = 64 << 20) -> None:
        try:
            import ray
        except ImportError:
            raise RecipeError("[executor] kind = \"ray\" needs Ray: pip install 'imitgp[ray]'") from None
        self._ray = ray
        if not ray.is_initialized():
            ray.init(num_cpus=workers or None, include_dashboard=False, log_to_driver=False)
        self.workers = workers or int(ray.cluster_resources().get("CPU", 1))
        clips_ref = ray.put(load_clips(spec))

        @ray.remote
        class _Actor:
            def __init__(self, clips, cache_bytes):
                self.fitness = _Fitnesses(clips, spec, cache_bytes)

            def run(self, programs, which):
                return self.fitness.run(programs, which)

        self._actors = [_Actor.remote(clips_ref, cache_bytes) for _ in range(self.workers)]
        self._pool = ray.util.ActorPool(self._actors)

    def evaluate(self, programs: Sequence[Program], which: str = "train") -> list[Evaluation]:
        chunks = _chunks([p.to_json() for p in programs], self.workers)
        results = self._pool.map(lambda actor, chunk: actor.run.remote(chunk, which), chunks)
        return [Evaluation.from_json(e) for chunk in results for e in chunk]

    def close(self) -> None:
        for actor in self._actors:
            self._ray.kill(actor)


def make_executor(kind: str, spec: ClipSet, *, workers: int = 0, cache_bytes: int = 64 << 20):
    """An executor by name: ``serial``, ``process`` or ``ray``."""
    if kind == "serial" or (kind == "process" and workers == 1):
        return SerialExecutor(spec, cache_bytes=cache_bytes)
    if kind == "process":
        return ProcessExecutor(spec, workers=workers, cache_bytes=cache_bytes)
    if kind == "ray":
        return RayExecutor(spec, workers=workers, cache_bytes=cache_bytes)
    raise RecipeError(f"[executor] kind {kind!r} is not serial, process or ray")
