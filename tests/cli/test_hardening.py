"""Bad input and faults through the command line, as a new user (or a careless script) causes them.

Every case runs ``python -m imitgp`` in a fresh copy of a small workspace (a dataset, a
video with its command log, a program, a recipe, a finished run, files that must not be
overwritten) and checks:

- the exit code (2: refused, a user's mistake; 0: done, maybe with a warning line);
- a refusal is one line on stderr, ``imitgp: error: ...`` naming what is wrong, with no
  traceback and no ``internal error``;
- every file that existed before, input or output, is byte-identical afterwards, and a
  refused command leaves no new file (no partial output, no ``.part``);
- it answers within its time limit (a hang fails the case).

The classes follow the hardening issue: lost or damaged files, hangs, garbage accepted,
internal errors, and the rest (one-line usage errors, exit codes). Faults (a full disk,
SIGTERM or Ctrl-C during ``record``) are in the second half. A full disk is simulated with
the file-size limit (``RLIMIT_FSIZE``, SIGXFSZ ignored): a write past it fails with
``EFBIG`` exactly where a full disk fails with ``ENOSPC``.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import interruptible, write_clips, write_commands_csv, write_video

# -- the workspace -----------------------------------------------------------------------------

RECIPE = """name = "tiny"
[dataset]
path = "data.mcap"
validation = 0.34
[structure]
max_depth = 5
max_size = 12
[evolution]
islands = 1
population = 4
generations = 1
seed = 2
[executor]
kind = "serial"
"""


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("workspace")
    write_clips(root / "data.mcap", clips=3, frames=12)
    write_video(root / "v.avi", frames=30, fps=10.0)
    write_commands_csv(root / "v.csv", [(0.1 * i, 0.3, 0.05) for i in range(30)])
    from imitgp.program.tree import Program

    Program.load("reference-flow-balance").save(root / "prog.json")
    (root / "recipe.toml").write_text(RECIPE)
    for name in ("keep.csv", "keep.mkv", "keep.rrd", "keep.png"):
        (root / name).write_bytes(b"keep me\n")
    done = _run(root, ["evolve", "recipe.toml", "--out", "run"], timeout=300)
    assert done.returncode == 0, done.stderr
    return root


@pytest.fixture
def ws(template, tmp_path) -> Path:
    target = tmp_path / "ws"
    shutil.copytree(template, target)
    return target


def _run(cwd: Path, args: list[str], *, timeout: float = 60, env: dict | None = None,
         preexec: Callable | None = None) -> subprocess.CompletedProcess:
    environment = {k: v for k, v in os.environ.items() if k != "IMITGP_DEBUG"}
    environment.update(env or {})
    return subprocess.run([sys.executable, "-m", "imitgp", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env=environment, preexec_fn=preexec)


def _snapshot(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@dataclass
class Case:
    args: list[str]
    code: int = 2
    says: str = ""  # a fragment of the one stderr line (refusals) or of stderr (successes)
    setup: Callable[[Path], None] | None = None
    timeout: float = 60
    new_files: bool = False  # a refusal may leave new files (e.g. a run directory it began)
    env: dict = field(default_factory=dict)


def check(ws: Path, case: Case) -> subprocess.CompletedProcess:
    if case.setup is not None:
        case.setup(ws)
    before = _snapshot(ws)
    try:
        result = _run(ws, case.args, timeout=case.timeout, env=case.env)
    except subprocess.TimeoutExpired:
        pytest.fail(f"no answer within {case.timeout} s (a hang): imitgp {' '.join(case.args)}")
    after = _snapshot(ws)
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr, result.stderr
    assert result.returncode == case.code, result.stderr
    lines = result.stderr.strip().splitlines()
    if case.code != 0:
        assert len(lines) == 1 and lines[0].startswith("imitgp: "), result.stderr
        assert case.says in lines[0], lines[0]
        if not case.new_files:
            assert set(after) == set(before), f"left {sorted(set(after) - set(before))}"
    else:
        assert case.says in result.stderr, result.stderr
    changed = [name for name, digest in before.items() if after.get(name) != digest]
    assert not changed, f"changed or removed: {changed}"
    return result


def _write(name: str, text: str | bytes) -> Callable[[Path], None]:
    def setup(ws: Path) -> None:
        (ws / name).write_bytes(text if isinstance(text, bytes) else text.encode())
    return setup


def _recipe(**tables: dict) -> Callable[[Path], None]:
    """r.toml: recipe.toml with keys changed, e.g. ``evolution={"population": 9}`` (``top``: no table)."""
    def setup(ws: Path) -> None:
        import tomllib

        from imitgp.evolve.recipe import to_toml

        data = tomllib.loads(RECIPE)
        for table, values in tables.items():
            (data if table == "top" else data.setdefault(table, {})).update(values)
        (ws / "r.toml").write_text(to_toml(data))
    return setup


def _deep_program(levels: int) -> Callable[[Path], None]:
    def setup(ws: Path) -> None:
        # written as text: json.dumps itself recurses too deep past ~1000 levels
        image = '{"op": "gaussian", "params": {"sigma": 1.0}, "children": [' * levels
        image += '{"op": "videoImage"}' + "]}" * levels
        command = {"op": "directMove", "children": [
            {"op": "windowsIntegralCompute", "params": {"alpha0": 0.0, "windows": [
                {"x1": 0.1, "x2": 0.4, "y1": 0.1, "y2": 0.9, "sign": "-", "alpha": 1.0}]}, "children": ["IMAGE"]},
            {"op": "scalarConstant", "params": {"value": 10.0}}]}
        program = {"format": "imitgp-program", "format_version": 1, "structure": "command",
                   "trees": {"command": command}}
        (ws / "deep.json").write_text(json.dumps(program).replace('"IMAGE"', image))
    return setup


def _edit_json(name: str, edit: Callable[[dict], None]) -> Callable[[Path], None]:
    def setup(ws: Path) -> None:
        data = json.loads((ws / name).read_text())
        edit(data)
        (ws / name).write_text(json.dumps(data))
    return setup


def _camera(value) -> Callable[[dict], None]:
    def edit(program: dict) -> None:
        program["camera"] = value
    return edit


def _checkpoint(edit: Callable[[dict], None]) -> Callable[[Path], None]:
    return _edit_json("run/checkpoint.json", edit)


def _set_generation(value: int) -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        data["generation"] = value
    return edit


def _objectives_to(value) -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        key = next(iter(data["archive"]))
        data["archive"][key] = [value for _ in data["archive"][key]]
    return edit


def _truncate(name: str, keep: float) -> Callable[[Path], None]:
    def setup(ws: Path) -> None:
        data = (ws / name).read_bytes()
        (ws / name).write_bytes(data[: int(len(data) * keep)])
    return setup


def _dataset_with_clips(clips: list[tuple[str, int, int]]) -> Callable[[Path], None]:
    """bad.mcap: 24 frames at 10 Hz from t = 1 s, with these clip records (name, start_ns, end_ns),
    written as another tool might (the writer itself refuses them)."""
    def setup(ws: Path) -> None:
        from imitgp.data.camera import Camera
        from imitgp.data.format import ClipInfo, clip_record_name
        from imitgp.data.writer import DatasetWriter

        with DatasetWriter(ws / "bad.mcap", camera=Camera.from_hfov(32, 16, 90.0), source="test") as writer:
            for i in range(24):
                t = 1_000_000_000 + 100_000_000 * i
                writer.add_command(t, 0.3, 0.1)
                writer.add_frame(t, np.full((16, 32), 10 * i % 256, np.uint8))
            for k, (name, start, end) in enumerate(clips):
                info = ClipInfo(name, start, end, 0)
                writer._writer.add_metadata(clip_record_name(name), info.to_metadata())
                writer._clips[f"{name}#{k}"] = info  # into the index too
    return setup


def _tub(times_ms: list[int], *, cut_jpeg: int | None = None) -> Callable[[Path], None]:
    """A Donkeycar tub v2; image ``cut_jpeg`` replaced by the first half of a JPEG."""
    def setup(ws: Path) -> None:
        import cv2

        from tests.data.test_import_tub import _make_tub

        tub = _make_tub(ws / "tub", times_ms)
        if cut_jpeg is not None:
            ok, jpeg = cv2.imencode(".jpg", np.full((12, 16, 3), 128, np.uint8))
            image = tub / "images" / f"{cut_jpeg}_cam_image_array_.png"
            image.write_bytes(jpeg.tobytes()[: len(jpeg) // 2])
    return setup


def _broken_bag_metadata(ws: Path) -> None:
    (ws / "bag").mkdir()
    (ws / "bag" / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: [oops\n  storage: x\n")


S = 1_000_000_000
CASES: dict[str, Case] = {
    # -- lost or damaged files: never overwrite an input, nor an existing output without --force
    "export-csv-onto-its-dataset": Case(["datasets", "export", "data.mcap", "--clip", "c0", "--csv", "data.mcap"],
                                        says="is the dataset being read"),
    "export-video-onto-its-dataset": Case(["datasets", "export", "data.mcap", "--clip", "c0", "--video",
                                           "data.mcap"], says="data.mcap"),
    "export-csv-over-a-file": Case(["datasets", "export", "data.mcap", "--clip", "c0", "--csv", "keep.csv"],
                                   says="use --force"),
    "export-video-over-a-file": Case(["datasets", "export", "data.mcap", "--clip", "c0", "--video", "keep.mkv"],
                                     says="use --force"),
    "drive-commands-onto-its-video": Case(["drive", "prog.json", "--video", "v.avi", "--commands-out", "v.avi"],
                                          says="is the video being read"),
    "drive-commands-over-a-file": Case(["drive", "prog.json", "--video", "v.avi", "--commands-out", "keep.csv"],
                                       says="use --force"),
    "inspect-save-over-a-file": Case(["inspect", "prog.json", "--dataset", "data.mcap", "--save", "keep.rrd"],
                                     says="use --force"),
    "render-map-over-a-file": Case(["sim", "render", "corridor", "--map", "keep.png"], says="use --force"),
    "render-view-over-a-file": Case(["sim", "render", "corridor", "--view", "keep.png", "--course", "c01"],
                                    says="use --force"),
    "record-over-its-video": Case(["record", "--from-video", "v.avi", "--commands", "v.csv", "-o", "v.avi"],
                                  says="is the video being read"),
    "record-over-a-dataset": Case(["record", "--sim", "corridor", "--expert", "--clips", "1", "-o", "data.mcap"],
                                  says="use --force"),
    "history-csv-over-a-file": Case(["history", "run", "--csv", "keep.csv"], says="use --force"),
    "eval-plot-over-a-file": Case(["eval", "prog.json", "--world", "corridor", "--courses", "c01", "--t-max", "2",
                                   "--plot", "keep.png"], says="use --force"),
    "report-over-a-file": Case(["report", "run", "--out", "keep.png"], says="keep.png"),
    # -- hangs: absurd sizes and durations are refused at once
    "eval-clip-seconds-1e-9": Case(["eval", "prog.json", "--dataset", "data.mcap", "--clip-seconds", "1e-9"],
                                   says="clip", timeout=30),
    "eval-clip-seconds-1e-6": Case(["eval", "prog.json", "--dataset", "data.mcap", "--clip-seconds", "1e-6"],
                                   says="clip", timeout=30),
    "recipe-clip-seconds-1e-9": Case(["evolve", "r.toml", "--out", "o"], setup=_recipe(dataset={"clip_seconds": 1e-9}),
                                     says="clip_seconds", timeout=30),
    "record-sim-seconds-1e9": Case(["record", "--sim", "corridor", "--expert", "--clips", "1", "--seconds", "1e9",
                                    "-o", "o.mcap"], says="--seconds", timeout=30),
    "record-sim-clips-1e8": Case(["record", "--sim", "corridor", "--expert", "--clips", "100000000", "-o", "o.mcap"],
                                 says="--clips", timeout=30),
    "recipe-population-1e8": Case(["evolve", "r.toml", "--out", "o"], setup=_recipe(evolution={"population": 100000000}),
                                  says="population", timeout=30),
    "recipe-islands-1e6": Case(["evolve", "r.toml", "--out", "o"], setup=_recipe(evolution={"islands": 1000000}),
                               says="islands", timeout=30),
    # -- garbage accepted: refused, or taken with a warning that says what was done
    "csv-value-1e308": Case(["record", "--from-video", "v.avi", "--commands", "bad.csv", "-o", "o.mcap"],
                            setup=_write("bad.csv", "time_s,forward_mps,yaw_radps\n0,1e308,0\n1,0.3,0\n"),
                            says="forward_mps"),
    "csv-times-in-ms": Case(["record", "--from-video", "v.avi", "--commands", "bad.csv", "-o", "o.mcap"],
                            setup=_write("bad.csv", "time_s,forward_mps,yaw_radps\n" + "".join(
                                f"{100 * i},0.3,0.0\n" for i in range(30))), says="milliseconds"),
    "csv-header-twice": Case(["record", "--from-video", "v.avi", "--commands", "bad.csv", "-o", "o.mcap"],
                             setup=_write("bad.csv", "time_s,time_s,yaw_radps\n0,0.3,0\n"), says="time_s"),
    "csv-row-too-long": Case(["record", "--from-video", "v.avi", "--commands", "bad.csv", "-o", "o.mcap"],
                             setup=_write("bad.csv", "time_s,forward_mps,yaw_radps\n0,0.3,0,7\n"), says="line 2"),
    "csv-not-utf8": Case(["record", "--from-video", "v.avi", "--commands", "bad.csv", "-o", "o.mcap"],
                         setup=_write("bad.csv", b"time_s,forward_mps,yaw_radps\n0,0.3,\xff\xfe\n"), says="bad.csv"),
    "csv-nan-speed": Case(["record", "--from-video", "v.avi", "--commands", "bad.csv", "-o", "o.mcap"],
                          setup=_write("bad.csv", "time_s,forward_mps,yaw_radps\n0,nan,0\n1,0.3,0\n"),
                          says="forward_mps"),
    "video-shorter-than-announced": Case(["record", "--from-video", "v.avi", "--commands", "v.csv", "-o", "o.mcap"],
                                         setup=_truncate("v.avi", 0.5), code=0, says="frames the container announces"),
    "clip-range-past-the-end": Case(["record", "--from-video", "v.avi", "--commands", "v.csv", "--clip-ranges",
                                     "0:100", "-o", "o.mcap"], says="100"),
    "clip-range-reversed": Case(["record", "--from-video", "v.avi", "--commands", "v.csv", "--clip-ranges",
                                 "2:1", "-o", "o.mcap"], says="2:1"),
    "gap-negative": Case(["record", "--from-video", "v.avi", "--commands", "v.csv", "--gap", "-1", "-o", "o.mcap"],
                         says="--gap"),
    "clip-seconds-negative-on-record": Case(["record", "--from-video", "v.avi", "--commands", "v.csv",
                                             "--clip-seconds", "-1", "-o", "o.mcap"], says="--clip-seconds"),
    "tub-image-cut-short": Case(["record", "--from-tub", "tub", "-o", "o.mcap"], code=0, says="damaged image",
                                setup=_tub([1000 + 50 * i for i in range(8)], cut_jpeg=3)),
    "tub-two-frames-at-one-time": Case(["record", "--from-tub", "tub", "-o", "o.mcap"], code=0,
                                       says="share their timestamp",
                                       setup=_tub([1000, 1050, 1050, 1100, 1150, 1200])),
    "dataset-clip-reversed": Case(["datasets", "info", "bad.mcap"], code=0, says="warning",
                                  setup=_dataset_with_clips([("a", 1 * S, 2 * S), ("b", 3 * S, int(2.5 * S))])),
    "dataset-clip-outside-frames": Case(["datasets", "info", "bad.mcap"], code=0, says="warning",
                                        setup=_dataset_with_clips([("a", 1 * S, 2 * S), ("far", 90 * S, 91 * S)])),
    "dataset-clip-names-repeated": Case(["datasets", "info", "bad.mcap"], says="'a'",
                                        setup=_dataset_with_clips([("a", 1 * S, 2 * S), ("a", 2 * S, 3 * S)])),
    "eval-on-a-repeated-name": Case(["eval", "prog.json", "--dataset", "bad.mcap"], says="'a'",
                                    setup=_dataset_with_clips([("a", 1 * S, 2 * S), ("a", 2 * S, 3 * S)])),
    "eval-clip-seconds-negative": Case(["eval", "prog.json", "--dataset", "data.mcap", "--clip-seconds", "-1"],
                                       says="--clip-seconds"),
    "eval-clip-seconds-nan": Case(["eval", "prog.json", "--dataset", "data.mcap", "--clip-seconds", "nan"],
                                  says="--clip-seconds"),
    "program-camera-a-word": Case(["show", "prog.json"], setup=_edit_json("prog.json", _camera("wide")),
                                  says="camera"),
    "program-camera-negative": Case(["eval", "prog.json", "--dataset", "data.mcap"],
                                    setup=_edit_json("prog.json", _camera({"width": 0, "height": -4, "hfov_deg": 60})),
                                    says="camera"),
    "program-key-twice": Case(["show", "dup.json"], setup=_write(
        "dup.json", '{"format": "imitgp-program", "format": "imitgp-program", "format_version": 1}'), says="twice"),
    "recipe-migrants-over-population": Case(["evolve", "r.toml", "--out", "o"],
                                            setup=_recipe(evolution={"migrants": 50, "islands": 2, "migration_interval": 1}),
                                            says="migrants"),
    "recipe-name-climbs-out": Case(["evolve", "r.toml"], setup=_recipe(top={"name": "../../x"}), says="name"),
    "recipe-name-absolute": Case(["evolve", "r.toml"], setup=_recipe(top={"name": "/tmp/x"}), says="name"),
    "resume-generation-99": Case(["evolve", "recipe.toml", "--resume", "run"],
                                 setup=_checkpoint(_set_generation(99)), says="checkpoint"),
    "resume-generation-negative": Case(["evolve", "recipe.toml", "--resume", "run"],
                                       setup=_checkpoint(_set_generation(-5)), says="checkpoint"),
    "resume-objectives-edited": Case(["evolve", "recipe.toml", "--resume", "run"],
                                     setup=_checkpoint(_objectives_to(0.0)), says="checkpoint"),
    "resume-objectives-strings": Case(["evolve", "recipe.toml", "--resume", "run"],
                                      setup=_checkpoint(_objectives_to("low")), says="checkpoint"),
    "resume-no-islands": Case(["evolve", "recipe.toml", "--resume", "run"],
                              setup=_checkpoint(lambda d: d.update(islands=[])), says="checkpoint"),
    "resume-run-json-truncated": Case(["evolve", "recipe.toml", "--resume", "run"],
                                      setup=_truncate("run/run.json", 0.5), says="run.json"),
    "resume-history-garbage": Case(["evolve", "recipe.toml", "--resume", "run"],
                                   setup=_write("run/history.parquet", b"PAR1 not really"), says="history"),
    # -- internal errors: numbers out of range, encodings, formats, depth, damaged runs
    "eval-clip-seconds-1e30": Case(["eval", "prog.json", "--dataset", "data.mcap", "--clip-seconds", "1e30"],
                                   says="--clip-seconds"),
    "eval-clip-seconds-inf": Case(["eval", "prog.json", "--dataset", "data.mcap", "--clip-seconds", "inf"],
                                  says="--clip-seconds"),
    "recipe-clip-seconds-inf": Case(["evolve", "r.toml", "--out", "o"], setup=_recipe(dataset={"clip_seconds": float("inf")}),
                                    says="clip_seconds"),
    "evolve-seed-negative": Case(["evolve", "recipe.toml", "--seed", "-1", "--out", "o"], says="--seed"),
    "render-width-zero": Case(["sim", "render", "corridor", "--view", "o.png", "--width", "0"], says="--width"),
    "render-hfov-zero": Case(["sim", "render", "corridor", "--view", "o.png", "--hfov", "0"], says="--hfov"),
    "render-huge": Case(["sim", "render", "corridor", "--view", "o.png", "--width", "200000", "--height", "200000"],
                        says="--width"),
    "render-map-as-mcap": Case(["sim", "render", "corridor", "--map", "out.mcap"], says="out.mcap"),
    "drive-hfov-zero": Case(["drive", "nocam.json", "--video", "v.avi", "--hfov", "0"], says="--hfov",
                            setup=_edit_json("prog.json", _camera(None))),
    "drive-hfov-nan": Case(["drive", "prog.json", "--video", "v.avi", "--hfov", "nan"], says="--hfov"),
    "program-camera-huge": Case(["eval", "prog.json", "--dataset", "data.mcap"],
                                setup=_edit_json("prog.json", _camera({"width": 100000, "height": 100000,
                                                                       "hfov_deg": 60})), says="camera"),
    "grammar-not-utf8": Case(["evolve", "r.toml", "--out", "o"],
                             setup=lambda ws: (_write("g.toml", b'name = "\xff"\n')(ws),
                                               _recipe(structure={"grammar": "g.toml"})(ws)), says="g.toml"),
    "dataset-format-version-a-word": Case(["datasets", "info", "odd.mcap"], says="odd.mcap"),
    "program-300-levels-show": Case(["show", "deep.json"], setup=_deep_program(300), says="deep"),
    "program-300-levels-eval": Case(["eval", "deep.json", "--dataset", "data.mcap"], setup=_deep_program(300),
                                    says="deep"),
    "program-10000-levels": Case(["show", "deep.json"], setup=_deep_program(10000), says="deep"),
    "recipe-seed-300-levels": Case(["evolve", "r.toml", "--out", "o"],
                                   setup=lambda ws: (_deep_program(300)(ws), _recipe(structure={"seeds": ["deep.json"]})(ws)),
                                   says="deep"),
    "output-under-a-file": Case(["record", "--sim", "corridor", "--expert", "--clips", "1", "--seconds", "1",
                                 "-o", "keep.csv/o.mcap"], says="keep.csv"),
    "export-under-a-file": Case(["datasets", "export", "data.mcap", "--clip", "c0", "--csv", "keep.png/o.csv"],
                                says="keep.png"),
    # -- the rest: one-line usage errors, exit codes
    "option-not-a-number": Case(["evolve", "recipe.toml", "--workers", "abc"], says="--workers"),
    "unknown-option": Case(["eval", "prog.json", "--frobnicate"], says="--frobnicate"),
    "missing-argument": Case(["show"], says="program"),
    "bag-metadata-yaml-broken": Case(["record", "--from-bag", "bag", "-o", "o.mcap"], setup=_broken_bag_metadata,
                                     says="metadata.yaml"),
    "eval-of-a-program-that-fails": Case(["eval", "nan.json", "--dataset", "data.mcap"], says="invalid",
                                         setup=lambda ws: (ws / "nan.json").write_text(json.dumps({
                                             "format": "imitgp-program", "format_version": 1, "structure": "command",
                                             "trees": {"command": {"op": "directMove", "children": [
                                                 {"op": "multiply", "children": [  # overflows to inf
                                                     {"op": "scalarConstant", "params": {"value": 1e300}},
                                                     {"op": "scalarConstant", "params": {"value": 1e300}}]},
                                                 {"op": "scalarConstant", "params": {"value": 0.0}}]}}}))),
}


def _odd_format_version(ws: Path) -> None:
    from mcap.writer import Writer

    with open(ws / "odd.mcap", "wb") as stream:
        writer = Writer(stream)
        writer.start("ros2", "imitgp")
        writer.add_metadata("imitgp/dataset", {"format": "imitgp-dataset", "format_version": "abc"})
        writer.finish()


CASES["dataset-format-version-a-word"].setup = _odd_format_version
CASES["drive-hfov-zero"].setup = lambda ws: (_edit_json("prog.json", _camera(None))(ws),
                                              shutil.copy(ws / "prog.json", ws / "nocam.json"))


@pytest.mark.parametrize("name", sorted(CASES))
def test_case(ws, name):
    check(ws, CASES[name])


def test_with_force_the_output_is_replaced(ws):
    done = _run(ws, ["datasets", "export", "data.mcap", "--clip", "c0", "--csv", "keep.csv", "--force"])
    assert done.returncode == 0, done.stderr
    assert (ws / "keep.csv").read_text().startswith("time_s,forward_mps,yaw_radps")
    assert not [p for p in ws.iterdir() if p.name.startswith((".keep", "keep.csv."))]


# -- faults: a full disk, signals --------------------------------------------------------------

def _file_size_limit(limit: int) -> Callable[[], None]:
    def preexec() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG) instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return preexec


FULL_DISK = {
    "export-video": (["datasets", "export", "data.mcap", "--clip", "c0", "--video", "o.mkv"], 2_000),
    "export-csv": (["datasets", "export", "data.mcap", "--clip", "c0", "--csv", "o.csv"], 200),
    "record-sim": (["record", "--sim", "corridor", "--expert", "--clips", "2", "--seconds", "2", "-o", "o.mcap"],
                   100_000),
    "record-video": (["record", "--from-video", "v.avi", "--commands", "v.csv", "-o", "o.mcap"], 20_000),
    "evolve": (["evolve", "recipe.toml", "--out", "o"], 3_000),
    "drive": (["drive", "prog.json", "--video", "v.avi", "--commands-out", "o.csv"], 300),
    "render": (["sim", "render", "corridor", "--map", "o.png"], 5_000),
    "history-csv": (["history", "run", "--csv", "o.csv"], 200),
    "rosbag2": (["datasets", "export", "data.mcap", "--rosbag2", "bag"], 20_000),
}


@pytest.mark.skipif(not hasattr(signal, "SIGXFSZ"), reason="needs POSIX file-size limits")
@pytest.mark.parametrize("name", sorted(FULL_DISK))
def test_a_full_disk_leaves_no_partial_file(ws, name):
    args, limit = FULL_DISK[name]
    before = _snapshot(ws)
    result = _run(ws, args, preexec=_file_size_limit(limit), timeout=120)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and lines[0].startswith("imitgp: error: ") and "Traceback" not in result.stderr, result.stderr
    assert "too large" in lines[0] or "space" in lines[0], lines[0]
    after = _snapshot(ws)
    assert all(after.get(k) == v for k, v in before.items())
    new = sorted(set(after) - set(before))
    if name == "evolve":  # the run directory began; but nothing half written in it
        assert not [n for n in new if n.endswith(".part") or ".tmp" in n], new
    else:
        assert new == [], new


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_record_stopped_by_a_signal_says_so_and_leaves_nothing(ws, signum, code):
    process = subprocess.Popen([sys.executable, "-m", "imitgp", "record", "--sim", "corridor", "--expert",
                                "--clips", "20", "--seconds", "5", "-o", "long.mcap"], cwd=ws,
                               stderr=subprocess.PIPE, text=True, preexec_fn=interruptible)
    deadline = time.time() + 60
    while not list(ws.glob("*.part")):
        assert time.time() < deadline and process.poll() is None, "the recording did not start"
        time.sleep(0.05)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=30)
    # a shell shows 128 + the signal either way: Python may end itself by the signal after
    # the exit (a KeyboardInterrupt it judged unhandled), which is what shells expect too
    assert process.returncode in (code, -signum), stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "interrupted" in lines[0] and "Traceback" not in stderr, stderr
    assert not list(ws.glob("long.mcap*"))


def test_corpus_size():
    # the number of cases, for the note (each one a class member above)
    total = len(CASES) + len(FULL_DISK) + 2 + 1
    assert total >= 80
