"""A run's views: the Rerun run view (.rrd read back) and the report (PNGs and report.md)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

pytest.importorskip("rerun")
pytest.importorskip("matplotlib")

import itertools

import cv2
from rerun.chunk import RrdReader

from imitgp.errors import DatasetError, RunError
from imitgp.evolve.run import evolve
from imitgp.program.tree import Program
from imitgp.view import _plots
from imitgp.view.report import ALL_ISLANDS, load_run, write_report
from imitgp.view.rerun_run import OBJECTIVES, front_entity, front_positions, inspect_run
from tests.evolve.conftest import write_balance_dataset, write_recipe

GENERATIONS = 5
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("run-views")
    dataset = write_balance_dataset(base / "balance.mcap")
    recipe = write_recipe(base, dataset, generations=GENERATIONS, population=10)
    return evolve(recipe, out=base / "run")


@pytest.fixture(scope="module")
def rrd(run_dir, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    assert inspect_run(run_dir, save=path) == path
    return path


@pytest.fixture(scope="module")
def report(run_dir, tmp_path_factory):
    return write_report(run_dir, tmp_path_factory.mktemp("report"), clips=2)


def _history(run_dir: Path) -> dict[str, np.ndarray]:
    table = pq.read_table(run_dir / "history.parquet").to_pydict()
    return {k: np.asarray(v) for k, v in table.items()}


def _read(path: Path, entity: str, component: str) -> tuple[list[int], list]:
    generations, values = [], []
    for chunk in RrdReader(path).stream().filter(content=entity, is_static=False, components=component):
        batch = chunk.to_record_batch()
        generations += batch.column("generation").to_pylist()
        values += batch.column(component).to_pylist()
    order = np.argsort(generations, kind="stable")
    return [generations[k] for k in order], [values[k] for k in order]


# -- the reconstruction ------------------------------------------------------------------


def test_all_island_front_at_the_end_is_front_json(run_dir):
    record = load_run(run_dir)
    last = record.fronts()[-1]
    stored = json.loads((run_dir / "front.json").read_text())["programs"]
    expected = sorted({(round(p["objectives"]["F"], 9), round(p["objectives"]["Y"], 9)) for p in stored})
    assert sorted(zip(np.round(last.x, 9), np.round(last.y, 9))) == expected


def test_fronts_never_get_worse(run_dir):
    record = load_run(run_dir)
    for island in [ALL_ISLANDS, *record.islands]:
        fronts = record.fronts(island)
        assert len(fronts) == GENERATIONS + 1
        for before, after in itertools.pairwise(fronts):
            # every point of the earlier front is weakly dominated by one of the later front
            assert before.names == after.names == ("F", "Y")
            for f, y in zip(before.x, before.y):
                assert ((after.x <= f) & (after.y <= y)).any()


def test_not_a_run_directory_is_a_one_line_recipe_error(tmp_path):
    with pytest.raises(RunError, match="not a run directory"):
        load_run(tmp_path)
    with pytest.raises(RunError, match="no such run directory"):
        load_run(tmp_path / "missing")
    (tmp_path / "history.parquet").write_text("not parquet")
    with pytest.raises(RunError, match="history") as error:
        write_report(tmp_path)
    assert "\n" not in str(error.value)


# -- the Rerun run view --------------------------------------------------------------------


def test_rrd_has_every_islands_front_on_each_generation(run_dir, rrd):
    record = load_run(run_dir)
    assert record.islands == [0, 1]
    for island in [ALL_ISLANDS, *record.islands]:
        generations, positions = _read(rrd, f"/{front_entity(island)}", "Points2D:positions")
        assert generations == list(range(GENERATIONS + 1))
        expected = front_positions(record.fronts(island)[-1].x, record.fronts(island)[-1].y)
        np.testing.assert_allclose(np.asarray(positions[-1]), expected, rtol=1e-6)


def test_rrd_best_y_series_is_the_running_min_of_history(run_dir, rrd):
    h = _history(run_dir)
    train = h["set"] == "train"
    per_generation = np.array([np.nanmin(h["Y"][train & (h["generation"] == g)]) for g in range(GENERATIONS + 1)])
    generations, values = _read(rrd, f"/{OBJECTIVES}/best_Y/all", "Scalars:scalars")
    assert generations == list(range(GENERATIONS + 1))
    np.testing.assert_allclose(np.ravel(values), np.minimum.accumulate(per_generation))
    for island in (0, 1):
        mine = train & (h["island"] == island)
        expected = np.minimum.accumulate([np.nanmin(h["Y"][mine & (h["generation"] == g)], initial=np.inf)
                                          for g in range(GENERATIONS + 1)])
        _, values = _read(rrd, f"/{OBJECTIVES}/best_Y/island_{island}", "Scalars:scalars")
        np.testing.assert_allclose(np.ravel(values), expected[np.isfinite(expected)])


def test_rrd_has_best_text_per_generation_and_the_final_tree(run_dir, rrd):
    generations, texts = _read(rrd, "/run/best", "TextDocument:text")
    assert generations == list(range(GENERATIONS + 1))
    best = Program.load(run_dir / "best.json")
    static = [chunk.to_record_batch().column("TextDocument:text").to_pylist()
              for chunk in RrdReader(rrd).stream().filter(content="/run/selected", is_static=True)]
    assert any(best.pretty() in text for batch in static for row in batch for text in row)
    lowest_y = load_run(run_dir).best_by_generation()[-1]
    assert lowest_y is not None and lowest_y["hash"] in texts[-1][0]
    assert f"{lowest_y['objectives']['Y']:.4g}" in texts[-1][0]


# -- the report ------------------------------------------------------------------------------


def test_report_writes_readable_pictures_of_the_expected_size(report):
    assert set(report.pictures) == {"fronts", "fronts_by_island", "objectives", "commands"}
    for name, path in report.pictures.items():
        image = cv2.imread(str(path))
        assert image is not None, path
        width, height = _plots.figure_pixels(name, clips=2)
        assert image.shape == (height, width, 3), name
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        assert gray.std() > 10 and (gray < 128).mean() > 0.005, f"{name} looks blank"


def test_report_md_links_the_pictures_and_holds_the_tree(report, run_dir):
    text = report.markdown.read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert sorted(links) == sorted(p.name for p in report.pictures.values())
    for link in links:
        assert (report.markdown.parent / link).is_file()
    best = Program.load(run_dir / "best.json")
    assert f"```text\n{best.pretty()}\n```" in text
    info = json.loads((run_dir / "run.json").read_text())
    for fact in (str(info["seed"]), info["dataset"], *info["validation_clips"], "wall time"):
        assert fact in text


def test_report_defaults_to_run_dir_report_and_can_leave_commands_out(run_dir):
    written = write_report(run_dir, clips=0)
    assert written.markdown == run_dir / "report" / "report.md"
    assert "commands" not in written.pictures


def test_report_without_the_dataset_is_a_dataset_error(run_dir, tmp_path):
    copy = tmp_path / "run"
    copy.mkdir()
    for name in ("history.parquet", "run.json", "recipe.toml", "front.json", "checkpoint.json"):
        (copy / name).write_bytes((run_dir / name).read_bytes())
    best = json.loads((run_dir / "best.json").read_text())
    best["provenance"]["dataset"] = str(tmp_path / "gone.mcap")
    (copy / "best.json").write_text(json.dumps(best))
    with pytest.raises(DatasetError, match="--clips 0"):
        write_report(copy, tmp_path / "out")
    assert write_report(copy, tmp_path / "out", clips=0).markdown.is_file()


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "imitgp", *args], check=False, capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "COLUMNS": "200"}, timeout=120)


def test_cli_report_writes_the_report(run_dir, tmp_path):
    out = tmp_path / "cli-report"
    done = _cli("report", str(run_dir), "-o", str(out), "--clips", "1")
    assert done.returncode == 0, done.stderr
    assert (out / "report.md").is_file() and (out / "commands.png").is_file()
    failed = _cli("report", str(tmp_path / "nothing"))
    assert failed.returncode == 2 and failed.stderr.count("\n") == 1 and "no such run directory" in failed.stderr


def test_report_of_a_run_without_best_json_has_fronts_and_a_note(run_dir, tmp_path):
    copy = tmp_path / "running"
    copy.mkdir()
    for name in ("history.parquet", "run.json", "recipe.toml", "checkpoint.json"):
        (copy / name).write_bytes((run_dir / name).read_bytes())
    written = write_report(copy)
    assert set(written.pictures) == {"fronts", "fronts_by_island", "objectives"}
    assert "No `best.json` yet" in written.markdown.read_text()


def test_cli_inspect_run_dir(run_dir, tmp_path):
    text = _cli("inspect", str(run_dir))
    assert text.returncode == 0, text.stderr
    assert "front of" in text.stdout and "best.json" in text.stdout
    out = tmp_path / "run.rrd"
    saved = _cli("inspect", str(run_dir), "--save", str(out))
    assert saved.returncode == 0, saved.stderr
    assert out.stat().st_size > 0
