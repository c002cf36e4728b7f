"""The Rerun view of a program on a clip: write an .rrd, read it back, compare with the interpreter."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")

from rerun.chunk import RrdReader

from imitgp.data.reader import Dataset
from imitgp.errors import DatasetError, ImitgpError
from imitgp.evaluate import clip_context, run_batched
from imitgp.evaluate.objectives import imitation_score
from imitgp.program.tree import Program, node
from imitgp.kinds import Window
from imitgp.view import log_program, log_summary, open_recording, program_blueprint
from imitgp.view.rerun_program import node_entity, windows_entity
from imitgp.vision.integral import window_bounds
from tests.conftest import write_clips

REFERENCE = Path(__file__).resolve().parents[2] / "imitgp" / "program" / "controllers" / "reference-flow-balance.json"
FORWARD_WINDOW = Window(0.1, 0.4, 0.5, 0.9, "+", 0.05)
YAW_WINDOWS = (Window(0.0, 0.4, 0.25, 0.85, "-", -8.0), Window(0.45, 0.2, 0.3, 0.0, "+", 1.0))
FORWARD_WIC = "command/directMove/0_add/1_windowsIntegralCompute"
YAW_WIC = "command/directMove/1_temporalRegularize/0_windowsIntegralCompute"
FLOW = f"{YAW_WIC}/0_euclideanNorm/0_hornSchunck"
SMOOTH = f"{FORWARD_WIC}/0_subsampling/0_gaussian"


def sample_program() -> Program:
    """13 nodes: both kinds of image, a flow, a subsampled image, two window integrals."""
    forward = node("add", node("scalarConstant", value=20.0), node(
        "windowsIntegralCompute",
        node("subsampling", node("gaussian", node("videoImage"), sigma=3.0), coefficient=0.5),
        alpha0=1.0, windows=(FORWARD_WINDOW,)))
    yaw = node("temporalRegularize", node(
        "windowsIntegralCompute",
        node("euclideanNorm", node("hornSchunck", node("gaussian", node("videoImage"), sigma=1.5), alpha2=2.0)),
        alpha0=0.0, windows=YAW_WINDOWS), n=3)
    return Program("command", {"command": node("directMove", forward, yaw)}, provenance={"source": "test"})


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("view") / "d.mcap"
    write_clips(path, clips=2, frames=12, width=64, height=32)
    return path


@pytest.fixture(scope="module")
def clip(dataset):
    with Dataset.open(dataset) as ds:
        return ds.clip("c0")


@pytest.fixture(scope="module")
def saved(tmp_path_factory, clip):
    """The sample program on clip c0, saved; (path, program, result, score)."""
    program = sample_program()
    result = run_batched(program, clip_context(clip), keep=True)
    assert result.valid, result.error
    path = tmp_path_factory.mktemp("rrd") / "x.rrd"
    rec, url = open_recording(program, save=path)
    assert url is None
    score = log_program(program, clip, result, recording=rec)
    rec.flush()
    rec.disconnect()
    return path, program, result, score


def rows(path: Path, entity: str, component: str, *, static: bool = False) -> tuple[np.ndarray, list]:
    """(frame numbers, values) of one component of one entity, in frame order."""
    frames, values = [], []
    chunks = RrdReader(path).stream().filter(content=f"/{entity}", is_static=static, components=component)
    for chunk in chunks:
        batch = chunk.to_record_batch()
        if not static:
            frames += batch.column("frame").to_pylist()
        values += batch.column(component).to_pylist()
    if static:
        return np.zeros(0), values
    order = np.argsort(frames, kind="stable")
    return np.asarray(frames)[order], [values[i] for i in order]


def entities(path: Path) -> set[str]:
    return {chunk.entity_path for chunk in RrdReader(path).stream()}


def test_every_part_is_logged(saved):
    path, program, _, _ = saved
    found = entities(path)
    expected = {"/camera/image", "/camera/commands/evolved", "/camera/commands/recorded", "/tree", "/summary",
                "/scores/c0", *(f"/commands/{c}/{w}" for c in ("forward", "yaw") for w in ("recorded", "evolved")),
                f"/{node_entity(FLOW)}/arrows", f"/{windows_entity(FORWARD_WIC)}", f"/{windows_entity(YAW_WIC)}"}
    expected |= {f"/{node_entity(p)}" for p, _ in program.nodes()}
    assert expected <= found, sorted(expected - found)
    assert not any(e.startswith("/world") for e in found)  # reserved for trajectories


def test_frames_and_timelines_match_the_clip(saved, clip):
    path = saved[0]
    frames, images = rows(path, "camera/image", "Image:buffer")  # noise: JPEG does not help, raw
    np.testing.assert_array_equal(frames, np.arange(len(clip)))
    assert len(images) == len(clip)
    np.testing.assert_array_equal(np.asarray(images[3], np.uint8).reshape(clip.frames.shape[1:]), clip.frames[3])
    batch = next(iter(RrdReader(path).stream().filter(content="/commands/yaw/evolved", is_static=False)))
    times = batch.to_record_batch().column("time").to_numpy().astype("timedelta64[ns]").astype(np.int64)
    np.testing.assert_allclose(times / 1e9, clip.times_s, atol=1e-9)


def test_command_series_are_the_interpreters(saved, clip):
    path, _, result, _ = saved
    _, evolved_yaw = rows(path, "commands/yaw/evolved", "Scalars:scalars")
    _, evolved_forward = rows(path, "commands/forward/evolved", "Scalars:scalars")
    _, recorded_yaw = rows(path, "commands/yaw/recorded", "Scalars:scalars")
    np.testing.assert_array_equal(np.ravel(evolved_yaw), result.yaw)
    np.testing.assert_array_equal(np.ravel(evolved_forward), result.forward)
    np.testing.assert_array_equal(np.ravel(recorded_yaw), clip.yaw_degps)
    _, wic = rows(path, node_entity(YAW_WIC), "Scalars:scalars")
    np.testing.assert_array_equal(np.ravel(wic), result.outputs[YAW_WIC])
    _, command = rows(path, node_entity("command/directMove"), "Scalars:scalars")
    assert np.asarray(command).shape == (len(clip), 2)


def test_command_arrows_point_like_the_commands(saved, clip):
    path, _, result, _ = saved
    height, width = clip.frames.shape[1:]
    _, origins = rows(path, "camera/commands/evolved", "Arrows2D:origins")
    _, vectors = rows(path, "camera/commands/evolved", "Arrows2D:vectors")
    assert np.allclose(np.asarray(origins)[:, 0], [width / 2, height])
    v = np.asarray(vectors)[:, 0]
    assert (np.sign(v[:, 0]) == -np.sign(result.yaw)).all()  # a left turn (yaw > 0) points left
    assert (v[:, 1] < 0).all()  # forward > 0 points up the image
    assert np.abs(v[:, 1]).max() <= height


def test_boxes_are_the_windows_in_pixels_of_the_integrated_image(saved, clip):
    path, _, result, _ = saved
    for wic, windows in ((FORWARD_WIC, (FORWARD_WINDOW,)), (YAW_WIC, YAW_WINDOWS)):
        source = result.outputs[wic + ("/0_subsampling" if wic == FORWARD_WIC else "/0_euclideanNorm")]
        height, width = source[0].shape
        _, centers = rows(path, windows_entity(wic), "Boxes2D:centers", static=True)
        _, halves = rows(path, windows_entity(wic), "Boxes2D:half_sizes", static=True)
        centers, halves = np.asarray(centers[0]), np.asarray(halves[0])
        got = np.concatenate([centers - halves, centers + halves], axis=1)  # x0, y0, x1, y1
        want = [(b[0], b[2], b[1], b[3]) for w in windows for b in window_bounds(w, width, height)]
        np.testing.assert_allclose(got, want)
    assert (height, width) == clip.frames.shape[1:]  # the yaw windows are on full-size images
    _, labels = rows(path, windows_entity(YAW_WIC), "Boxes2D:labels", static=True)
    assert labels[0] == ["0L -8", "0R +8", "1L +1", "1R +1"]  # the weights of mu_L and mu_R


def test_nodes_carry_labels_and_images_their_display_range(saved):
    path, program, _, _ = saved
    for node_path, current in program.nodes():
        _, labels = rows(path, node_entity(node_path), "label", static=True)
        assert labels == [[current.label()]]
    _, described = rows(path, node_entity(SMOOTH), "display_range")
    assert described[0][0].endswith("-> 0..255")
    _, described = rows(path, node_entity(FLOW), "display_range")
    assert "px/frame" in described[0][0]
    _, ids = rows(path, "tree", "GraphNodes:node_ids", static=True)
    assert ids[0] == [p for p, _ in program.nodes()]
    _, edges = rows(path, "tree", "GraphEdges:edges", static=True)
    assert len(edges[0]) == program.size - 1


def test_jpeg_where_it_helps_raw_elsewhere(saved, tmp_path, clip):
    path, program, result, _ = saved
    _, smooth = rows(path, node_entity(SMOOTH), "EncodedImage:blob")  # a blurred image compresses
    assert len(smooth) == len(clip)
    flow = node_entity(FLOW)
    assert rows(path, flow, "EncodedImage:blob")[1] or rows(path, flow, "Image:buffer")[1]
    raw = tmp_path / "raw.rrd"
    rec, _ = open_recording(program, save=raw)
    log_program(program, clip, result, recording=rec, jpeg_quality=None)
    rec.disconnect()
    assert not rows(raw, node_entity(SMOOTH), "EncodedImage:blob")[1]
    assert len(rows(raw, node_entity(SMOOTH), "Image:buffer")[1]) == len(clip)


def test_scores_and_blueprint(saved, clip):
    path, program, result, score = saved
    expected = imitation_score("c0", clip.forward_cmps, clip.yaw_degps, result.forward, result.yaw)
    assert score == expected
    _, F = rows(path, "scores/c0", "F", static=True)
    _, Y = rows(path, "scores/c0", "Y", static=True)
    assert np.ravel(F)[0] == pytest.approx(expected.F) and np.ravel(Y)[0] == pytest.approx(expected.Y)
    _, text = rows(path, "summary", "TextDocument:text", static=True)
    assert "| c0 | 12 |" in np.ravel(text)[0] and program.hash in np.ravel(text)[0]
    assert RrdReader(path).blueprints()  # the default layout travels with the file
    program_blueprint(program)


def test_clips_follow_one_another_and_a_restricted_program_logs(tmp_path, dataset):
    detection = node("scalarThreshold", node("windowsIntegralCompute", node("sobel", node("videoImage"),
                     orientation="V"), alpha0=0.0, windows=(FORWARD_WINDOW,)), level=10.0)
    command = node("directMove", node("scalarConstant", value=10.0), node(
        "windowsIntegralCompute", node("previouslyFilteredImage"), alpha0=0.0, windows=YAW_WINDOWS))
    program = Program("restricted", {"detection": detection, "command": command},
                      params={"goal_speed": 30.0, "goal_gain": 1.0})
    path = tmp_path / "two.rrd"
    rec, _ = open_recording(program, save=path)
    scores = []
    with Dataset.open(dataset) as ds:
        first = 0
        for name in ("c0", "c1"):
            clip = ds.clip(name)
            result = run_batched(program, clip_context(clip), keep=True)
            scores.append(log_program(program, clip, result, recording=rec, first_frame=first))
            first += len(clip)
    log_summary(program, scores, recording=rec)
    rec.disconnect()
    frames, _ = rows(path, "camera/image", "Image:buffer")
    np.testing.assert_array_equal(frames, np.arange(24))
    _, bools = rows(path, node_entity("detection/scalarThreshold"), "Scalars:scalars")
    assert set(np.ravel(bools)) <= {0.0, 1.0} and len(bools) == 24
    assert f"/{node_entity('command/directMove/1_windowsIntegralCompute/0_previouslyFilteredImage')}" in entities(path)
    _, text = rows(path, "summary", "TextDocument:text", static=True)
    assert "**mean**" in np.ravel(text)[-1]  # the last summary logged is the one shown


def test_an_invalid_run_logs_what_it_has(tmp_path, clip):
    from imitgp.evaluate.batched import BatchedResult

    program = sample_program()
    full = run_batched(program, clip_context(clip), keep=True)
    nan = np.full(len(clip), np.nan)
    partial = {p: v for p, v in full.outputs.items() if p.startswith(f"{YAW_WIC}/")}
    result = BatchedResult(nan, nan.copy(), False, f"{YAW_WIC}: non-finite value on frame 3", partial)
    path = tmp_path / "bad.rrd"
    rec, _ = open_recording(program, save=path)
    score = log_program(program, clip, result, recording=rec)
    rec.disconnect()
    assert np.isnan(score.F)
    assert np.isnan(np.ravel(rows(path, "commands/yaw/evolved", "Scalars:scalars")[1])).all()
    assert len(rows(path, node_entity(FLOW), "EncodedImage:blob")[1] or rows(path, node_entity(FLOW), "Image:buffer")[1]) == 12
    _, text = rows(path, "summary", "TextDocument:text", static=True)
    assert "c0: invalid" in np.ravel(text)[-1] and "| c0 | 12 | — |" in np.ravel(text)[-1]


def test_log_program_needs_kept_outputs(clip):
    program = sample_program()
    with pytest.raises(ValueError, match="keep=True"):
        log_program(program, clip, run_batched(program, clip_context(clip)))


# -- the command ----------------------------------------------------------------------------


def call_inspect(program, **options):
    from imitgp.cli.inspect import inspect

    defaults = {"dataset": None, "clip": None, "all_clips": False, "spawn": False, "save": None, "serve": False,
                "clip_seconds": None, "web_port": 9090, "grpc_port": 9876, "jpeg_quality": 85, "resize": True,
                "as_json": False, "rotation": "auto"}
    inspect(program, **(defaults | options))


def test_inspect_prints_the_tree_and_a_score_table(dataset, capsys):
    call_inspect(REFERENCE, dataset=dataset, all_clips=True, resize=False)
    out = capsys.readouterr().out
    assert "hornSchunck  alpha2=2" in out and "size 8 nodes" in out
    table = [line.split() for line in out.splitlines() if line.split()[:1] in (["c0"], ["c1"], ["mean"])]
    assert [row[0] for row in table] == ["c0", "c1", "mean"] and all(len(row) == 6 for row in table)
    call_inspect(REFERENCE, dataset=dataset, clip="c1", as_json=True, resize=False)
    report = json.loads(capsys.readouterr().out)
    assert [c["clip"] for c in report["clips"]] == ["c1"] and report["clips"][0]["frames"] == 12
    with Dataset.open(dataset) as ds:
        clip = ds.clip("c1")
    result = run_batched(Program.load(REFERENCE), clip_context(clip))
    assert report["mean"]["Y"] == pytest.approx(float(np.sqrt(np.sum((clip.yaw_degps - result.yaw) ** 2))))


def test_inspect_saves_a_recording_and_finds_the_programs_dataset(dataset, tmp_path, capsys):
    program = sample_program()
    program = Program(program.structure, program.trees, provenance={"dataset": dataset.name})
    beside = dataset.parent / "p.json"
    program.save(beside)
    out = tmp_path / "x.rrd"
    call_inspect(beside, save=out)  # the dataset is found beside the program
    assert "wrote" in capsys.readouterr().err
    frames, _ = rows(out, "camera/image", "Image:buffer")
    assert len(frames) == 12


def test_inspect_finds_the_pieces_a_program_was_evolved_on(dataset, capsys):
    program = Program.load(REFERENCE)
    program = Program(program.structure, program.trees, provenance={"dataset": str(dataset), "clip_seconds": 0.5})
    path = dataset.parent / "pieces.json"
    program.save(path)
    call_inspect(path, clip="c1/001", as_json=True, resize=False)
    report = json.loads(capsys.readouterr().out)
    assert [(c["clip"], c["frames"]) for c in report["clips"]] == [("c1/001", 5)]
    call_inspect(path, all_clips=True, clip_seconds=0.6, as_json=True, resize=False)
    assert [c["clip"] for c in json.loads(capsys.readouterr().out)["clips"]]== ["c0/000", "c0/001", "c1/000", "c1/001"]


def test_inspect_mistakes_are_one_line_errors(dataset, tmp_path):
    with pytest.raises(DatasetError, match="names no dataset.*--dataset"):
        call_inspect(REFERENCE)
    with pytest.raises(DatasetError, match="clip 'zz' matches no clip"):
        call_inspect(REFERENCE, dataset=dataset, clip="zz")
    with pytest.raises(ImitgpError, match="--clip NAME or --all"):
        call_inspect(REFERENCE, dataset=dataset, clip="c0", all_clips=True)
    with pytest.raises(ImitgpError, match="one of --rerun, --save FILE, --serve"):
        call_inspect(REFERENCE, dataset=dataset, spawn=True, save=tmp_path / "x.rrd")


def test_inspect_command_line(dataset, tmp_path):
    from tests.cli.test_cli import assert_user_error, imitgp

    out = tmp_path / "x.rrd"
    result = imitgp("inspect", REFERENCE, "--dataset", dataset, "--clip", "c1", "--native-size", "--save", out)
    assert result.returncode == 0, result.stderr
    assert len(rows(out, "camera/image", "Image:buffer")[0]) == 12
    shown = imitgp("inspect", REFERENCE, "--dataset", dataset, "--native-size")
    assert shown.returncode == 0 and "RMSE yaw" in shown.stdout and "c0" in shown.stdout
    assert_user_error(imitgp("inspect", REFERENCE), "names no dataset", "--dataset")
