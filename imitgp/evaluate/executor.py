"""Executors: where evaluations run (this process, a process pool, or Ray).

An executor is handed the run's evaluations as picklable specs by key (``"0/train"``,
``"0/validation"``, ``"1/train"``: phase and set; :mod:`imitgp.evaluate.evaluation`)
and evaluates lists of programs under one of them, returning their
:class:`~imitgp.evaluate.evaluation.Score` in order. Each worker builds an
evaluator from a spec the first time it is asked for it (reading the clips once,
or opening the world) and keeps it. Programs travel as their JSON (data, not
code). Work is handed out in small chunks through a queue, as evaluation times
have a heavy tail and fixed splits would leave workers idle. Results do not
depend on the executor.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from imitgp.errors import EvaluationError, ImitgpError, RecipeError
from imitgp.evaluate.evaluation import EvaluationSpec, Score
from imitgp.program.tree import Program

__all__ = ["ProcessExecutor", "RayExecutor", "SerialExecutor", "make_executor"]


class _Evaluators:
    """The evaluators of one worker, built from their specs when first used."""

    def __init__(self, specs: Mapping[str, EvaluationSpec]) -> None:
        self.specs = dict(specs)
        self.built: dict = {}

    def run(self, programs: list[dict], key: str, fit: bool) -> list[dict]:
        evaluator = self.built.get(key)
        if evaluator is None:
            spec = self.specs.get(key)
            if spec is None:
                raise ValueError(f"no evaluation {key!r} (known: {', '.join(self.specs)})")
            evaluator = self.built[key] = spec.build()
        return [evaluator(Program.from_json(p), fit=fit).to_json() for p in programs]


class SerialExecutor:
    """Evaluate in this process."""

    workers = 1

    def __init__(self, specs: Mapping[str, EvaluationSpec]) -> None:
        self._evaluators = _Evaluators(specs)

    def evaluate(self, programs: Sequence[Program], key: str, *, fit: bool = False) -> list[Score]:
        return [Score.from_json(s) for s in self._evaluators.run([p.to_json() for p in programs], key, fit)]

    def close(self) -> None:
        pass


_WORKER: _Evaluators | None = None


def _init_worker(specs: Mapping[str, EvaluationSpec]) -> None:
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it checkpoints and stops us
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import cv2

    cv2.setNumThreads(1)  # one process per core: no nested threading
    _WORKER = _Evaluators(specs)


def _run_chunk(programs: list[dict], key: str, fit: bool) -> list[dict]:
    assert _WORKER is not None  # set by the initializer
    return _WORKER.run(programs, key, fit)


def _chunks(items: list, workers: int) -> list[list]:
    size = max(1, len(items) // (workers * 4))
    return [items[i:i + size] for i in range(0, len(items), size)]


class ProcessExecutor:
    """Evaluate in a pool of worker processes, each holding its evaluators."""

    def __init__(self, specs: Mapping[str, EvaluationSpec], *, workers: int = 0) -> None:
        self.workers = workers or os.cpu_count() or 1
        # forkserver, not fork: a process forked after OpenCV started its thread pool can
        # deadlock in its first OpenCV call.
        context = multiprocessing.get_context("forkserver")
        self._pool = ProcessPoolExecutor(self.workers, mp_context=context, initializer=_init_worker,
                                         initargs=(dict(specs),))

    def evaluate(self, programs: Sequence[Program], key: str, *, fit: bool = False) -> list[Score]:
        payload = [p.to_json() for p in programs]
        try:
            futures = [self._pool.submit(_run_chunk, chunk, key, fit) for chunk in _chunks(payload, self.workers)]
            out: list[Score] = []
            for future in futures:
                out.extend(Score.from_json(s) for s in future.result())
        except BrokenProcessPool as error:
            raise EvaluationError(f"a worker process died ({error}); run with [executor] kind = \"serial\" "
                                  "to see why") from None
        except ImitgpError:
            raise  # a worker could not load its clips or world: the same one-line error
        return out

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class RayExecutor:
    """Evaluate on a Ray cluster (``pip install imitgp[ray]``): the specs are put once in
    Ray's object store and every actor builds its evaluators from there."""

    def __init__(self, specs: Mapping[str, EvaluationSpec], *, workers: int = 0) -> None:
        try:
            import ray
        except ImportError:
            raise RecipeError("[executor] kind = \"ray\" needs Ray: pip install 'imitgp[ray]'") from None
        self._ray = ray
        if not ray.is_initialized():
            ray.init(num_cpus=workers or None, include_dashboard=False, log_to_driver=False)
        self.workers = workers or int(ray.cluster_resources().get("CPU", 1))
        specs_ref = ray.put(dict(specs))

        @ray.remote
        class _Actor:
            def __init__(self, specs):
                self.evaluators = _Evaluators(specs)

            def run(self, programs, key, fit):
                return self.evaluators.run(programs, key, fit)

        self._actors = [_Actor.remote(specs_ref) for _ in range(self.workers)]
        self._pool = ray.util.ActorPool(self._actors)

    def evaluate(self, programs: Sequence[Program], key: str, *, fit: bool = False) -> list[Score]:
        chunks = _chunks([p.to_json() for p in programs], self.workers)
        results = self._pool.map(lambda actor, chunk: actor.run.remote(chunk, key, fit), chunks)
        return [Score.from_json(s) for chunk in results for s in chunk]

    def close(self) -> None:
        for actor in self._actors:
            self._ray.kill(actor)


def make_executor(kind: str, specs: Mapping[str, EvaluationSpec], *, workers: int = 0):
    """An executor by name: ``serial``, ``process`` or ``ray``."""
    if kind == "serial" or (kind == "process" and workers == 1):
        return SerialExecutor(specs)
    if kind == "process":
        return ProcessExecutor(specs, workers=workers)
    if kind == "ray":
        return RayExecutor(specs, workers=workers)
    raise RecipeError(f"[executor] kind {kind!r} is not serial, process or ray")
