"""The run directory's history and best log on resume: rows written after the checkpoint are dropped."""

from __future__ import annotations

import json

from imitgp.evaluate.evaluation import Score
from imitgp.evolve.rundir import BestLog, History
from imitgp.program.tree import Program, node


def _program(value: float) -> Program:
    return Program("command", {"command": node("directMove", node("scalarConstant", value=value),
                                               node("scalarConstant", value=0.0))})


def test_history_load_keeps_a_phase_change_generation_only_up_to_the_checkpointed_phase(tmp_path):
    # a phase change keeps the generation number: generation 2 holds rows of phase 0 and of
    # phase 1; a checkpoint of (2, phase 0) was saved before the phase-1 rows were written
    history = History(tmp_path / "history.parquet", ["G"])
    for generation, phase, value in [(1, 0, 1.0), (2, 0, 2.0), (2, 1, 3.0), (3, 1, 4.0)]:
        history.add(generation, 0, phase, "train", _program(value), Score({"G": value}), 0)
    history.write()
    again = History(tmp_path / "history.parquet", ["G"])
    again.load(2, 0)
    assert list(zip(again.rows["generation"], again.rows["phase"])) == [(1, 0), (2, 0)]
    again.load(2, 1)
    assert list(zip(again.rows["generation"], again.rows["phase"])) == [(1, 0), (2, 0), (2, 1)]
    again.load(2)  # no phase given: the whole generation
    assert again.rows["G"] == [1.0, 2.0, 3.0]


def test_best_log_load_drops_lines_of_a_later_phase(tmp_path):
    path = tmp_path / "best.jsonl"
    path.write_text("".join(json.dumps({"generation": g, "phase": f, "hash": "h"}) + "\n"
                            for g, f in [(1, 0), (2, 0), (2, 1), (3, 1)]))
    log = BestLog(path)
    log.load(2, 0)
    assert [(json.loads(line)["generation"], json.loads(line)["phase"]) for line in log.lines] == [(1, 0), (2, 0)]
