"""The built wheel works outside the repository: grammars, worlds and controllers travel inside it.

The wheel is built from this checkout (pip, in an isolated build environment) and
installed with ``--no-deps`` into a fresh virtual environment; that venv reaches the
dependencies already installed here through a ``.pth`` file naming this environment's
site-packages (after its own, and without their ``.pth`` files, so the editable imitgp of
this checkout is not seen: checked, ``imitgp.__file__`` is the venv's). From a folder
outside the repository, a small recipe naming the built-in grammar and seed evolves;
``eval`` and ``inspect --save`` run on its best.json.
"""

from __future__ import annotations

import os
import site as site_module
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from tests.conftest import write_clips

ROOT = Path(__file__).resolve().parents[1]

RECIPE = """name = "outside"
[dataset]
path = "data.mcap"
validation = 0.34
[structure]
grammar = "command"
seeds = ["reference-flow-balance"]
max_depth = 8
max_size = 16
[evolution]
islands = 1
population = 6
generations = 1
seed = 3
[executor]
kind = "serial"
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The folder the wheel was installed into."""
    root = tmp_path_factory.mktemp("wheel")
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(root / "dist"),
                            str(ROOT)], capture_output=True, text=True, timeout=600)
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = (root / "dist").glob("imitgp-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for data in ("imitgp/program/grammars/command.toml", "imitgp/program/controllers/reference-flow-balance.json",
                 "imitgp/sim/worlds/corridor.toml", "imitgp/py.typed"):
        assert data in names, f"{data} is not in {wheel.name}"
    assert not [n for n in names if n.startswith(("tests/", "recipes/", "datasets/"))]
    venv = root / "venv"
    made = subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], capture_output=True,
                          text=True, timeout=120)
    assert made.returncode == 0, made.stderr
    python = venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               capture_output=True, text=True, check=True).stdout.strip())
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site),
                           str(wheel)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    here = {sysconfig.get_path("purelib"), sysconfig.get_path("platlib"), *site_module.getsitepackages()}
    here = {path for path in here if Path(path).is_dir()}
    (site / "zz_dependencies_of_the_test_environment.pth").write_text("\n".join(sorted(here)) + "\n")
    return python


def _imitgp(python: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("IMITGP_DEBUG", "PYTHONPATH")}
    return subprocess.run([str(python), "-m", "imitgp", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env=env)


def test_the_wheel_runs_evolve_eval_and_inspect_outside_the_repository(installed, tmp_path):
    work = tmp_path / "project"
    work.mkdir()
    where = subprocess.run([str(installed), "-c", "import imitgp; print(imitgp.__file__)"], cwd=work,
                           capture_output=True, text=True)
    assert Path(where.stdout.strip()).is_relative_to(installed.parents[1]), where.stdout + where.stderr
    write_clips(work / "data.mcap", clips=3, frames=12)
    (work / "recipe.toml").write_text(RECIPE)

    evolved = _imitgp(installed, work, "evolve", "recipe.toml", "--out", "run")
    assert evolved.returncode == 0, evolved.stderr
    best = work / "run" / "best.json"
    assert best.is_file() and (work / "run" / "history.parquet").is_file()

    scored = _imitgp(installed, work, "eval", "run/best.json", "--json")
    assert scored.returncode == 0, scored.stderr
    assert '"validation"' in scored.stdout and '"Y"' in scored.stdout

    pytest.importorskip("rerun", reason="inspect --save needs the viewer extra: pip install 'imitgp[viewer]'")
    shown = _imitgp(installed, work, "inspect", "run/best.json", "--save", "best.rrd")
    assert shown.returncode == 0, shown.stderr
    assert (work / "best.rrd").stat().st_size > 1000

    grammars = _imitgp(installed, work, "grammars")
    assert grammars.returncode == 0 and "command" in grammars.stdout, grammars.stderr
