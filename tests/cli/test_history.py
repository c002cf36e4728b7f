"""``imitgp history``: a run's history.parquet as a summary table or CSV, without pandas."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from imitgp.evolve.run import evolve
from tests.cli.test_cli import assert_user_error, imitgp
from tests.evolve.conftest import write_balance_dataset, write_recipe


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A tiny finished evolution (2 islands x 16, generations 0-2, validation on)."""
    where = tmp_path_factory.mktemp("history")
    dataset = write_balance_dataset(where / "balance.mcap")
    return evolve(write_recipe(where, dataset, generations=2), out=where / "run")


def parquet_rows(run: Path) -> list[dict]:
    return pq.read_table(run / "history.parquet").to_pylist()


def same(text: str, value) -> bool:
    """A CSV cell against the Parquet value (null -> empty cell, NaN -> nan)."""
    if value is None:
        return text == ""
    if isinstance(value, float):
        return math.isnan(value) and text == "nan" or float(text) == value
    if isinstance(value, int):
        return int(text) == value
    return text == value


def test_csv_has_one_row_per_history_row_with_the_same_values(run_dir, tmp_path):
    out = tmp_path / "history.csv"
    result = imitgp("history", run_dir, "--csv", out)
    assert result.returncode == 0, result.stderr
    expected = parquet_rows(run_dir)
    assert f"wrote {out}: {len(expected)} rows" in result.stderr
    rows = list(csv.DictReader(out.open(newline="")))
    assert len(rows) == len(expected)
    assert list(rows[0]) == list(expected[0])  # every column, in the file's order
    assert {r["set"] for r in rows} == {"train", "validation"}  # every evaluation and validation score
    assert sum(r["set"] == "train" for r in rows) >= 2 * 16 * 2  # 2 islands x 16, and offspring
    for got, want in zip(rows, expected):
        for column, value in want.items():
            assert same(got[column], value), (column, got[column], value)

    # to stdout: the same CSV
    printed = imitgp("history", run_dir, "--csv", "-")
    assert printed.returncode == 0, printed.stderr
    assert list(csv.DictReader(io.StringIO(printed.stdout))) == rows


def test_csv_refuses_to_overwrite_without_force(run_dir, tmp_path):
    out = tmp_path / "h.csv"
    out.write_text("mine\n")
    assert_user_error(imitgp("history", run_dir, "--csv", out), str(out), "exists already", "--force")
    assert out.read_text() == "mine\n"
    assert imitgp("history", run_dir, "--csv", out, "--force").returncode == 0
    assert out.read_text().startswith('"generation","island","phase","set"')
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.csv"]  # no .part left


def test_summary_shows_each_generation_of_each_phase(run_dir):
    result = imitgp("history", run_dir)
    assert result.returncode == 0, result.stderr
    history = parquet_rows(run_dir)
    train = [r for r in history if r["set"] == "train"]
    lines = result.stdout.splitlines()
    assert lines[0] == f"{run_dir}: {len(train)} evaluations, {len(history) - len(train)} validation scores, 1 phase"
    assert "phase 0: imitation (F, Y)" in lines
    header = lines.index("phase 0: imitation (F, Y)") + 1
    assert lines[header].split() == ["generation", "evaluations", "failed", "F", "train", "Y", "train",
                                     "F", "valid.", "Y", "valid."]
    table = [line.split() for line in lines[header + 1:]]
    assert [(int(g), int(n)) for g, n, *_ in table] == [
        (g, sum(r["generation"] == g for r in train)) for g in range(3)]
    # Y train: the lowest Y evaluated up to each generation, to the table's 2 decimals
    for generation, row in enumerate(table):
        lowest = min(r["Y"] for r in train if r["generation"] <= generation)
        assert float(row[4]) == pytest.approx(lowest, abs=0.005)


def test_missing_or_damaged_history_is_a_one_line_error(tmp_path):
    assert_user_error(imitgp("history", tmp_path / "nope"), "no such run directory")
    assert_user_error(imitgp("history", tmp_path), "no history.parquet")
    (tmp_path / "history.parquet").write_bytes(b"PAR1 cut short")
    for extra in ([], ["--csv", "-"]):
        assert_user_error(imitgp("history", tmp_path, *extra), "history.parquet", "not a readable history")
