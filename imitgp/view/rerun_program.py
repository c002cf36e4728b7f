"""A program run on a clip, logged to Rerun: what ``imitgp inspect`` shows (DESIGN.md "Viewing").

After Fig. 15 of Barate & Manzanera (2009): the camera image with the recorded (yellow)
and evolved (red) commands as arrows, and every intermediate node's output beside it.

Entity layout (timelines ``frame``, a sequence, and ``time``, seconds):

``camera/image``
    the input frames (gray);
``camera/commands/evolved``, ``camera/commands/recorded``
    one arrow per frame from the bottom centre: x proportional to -yaw (a left turn
    points left), y to forward (up);
``commands/forward/{recorded,evolved}``, ``commands/yaw/{recorded,evolved}``
    the commands as series (cm/s, deg/s);
``program/<tree>/<op>/<i>_<op>/...``
    each node's output, under the path of :meth:`Program.nodes`: IMAGE as a uint8 image
    (the range used is the node's ``display_range`` value), FLOW as a colour image
    (hue = direction, value = magnitude) with ``.../arrows``, REAL and BOOL as series,
    COMMAND as a two-valued series; static ``AnyValues`` give the primitive, its label
    and parameters; ``videoImage`` nodes log no data (they are ``camera/image``);
``program/.../<k>_windowsIntegralCompute/windows``
    the window pairs as boxes, in the pixels of the image the node integrates;
``tree``
    the program as a graph (node ids = paths, labels = node labels);
``scores/<clip>``, ``summary``
    F, Y and the RMSEs; a markdown summary (tree, scores table, colour legend);
``world/map``, ``world/trajectory``, ``world/robot``
    closed loop (``imitgp inspect --world``): the world's map (static), the path driven
    so far and the robot (a point and its heading) on each frame, in map pixels.

:func:`program_blueprint` lays these out: camera and commands, the program's nodes from
input to output, and the tree with the scores.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from imitgp.data.reader import Clip
from imitgp.errors import ImitgpError
from imitgp.evaluate.batched import BatchedResult
from imitgp.evaluate.objectives import ClipScore, imitation_score, mean_scores
from imitgp.kinds import Kind
from imitgp.program.tree import Node, Program
from imitgp.view import _display
from imitgp.vision.integral import window_bounds

if TYPE_CHECKING:
    import rerun as rr
    import rerun.blueprint as rrb

__all__ = [
    "CAMERA_COMMANDS",
    "CAMERA_IMAGE",
    "COMMANDS",
    "DEFAULT_JPEG_QUALITY",
    "EVOLVED_COLOR",
    "PROGRAM",
    "RECORDED_COLOR",
    "SCORES",
    "SUMMARY",
    "ROBOT",
    "TRAJECTORY",
    "WORLD_MAP",
    "course_blueprint",
    "log_course",
    "TREE",
    "log_program",
    "log_summary",
    "node_entity",
    "open_recording",
    "program_blueprint",
    "windows_entity",
]

CAMERA = "camera"
CAMERA_IMAGE = "camera/image"
CAMERA_COMMANDS = "camera/commands"
COMMANDS = "commands"
PROGRAM = "program"
TREE = "tree"
SUMMARY = "summary"
SCORES = "scores"
TRAJECTORY = "world/trajectory"
WORLD_MAP = "world/map"
ROBOT = "world/robot"

EVOLVED_COLOR = (230, 40, 40)  # Fig. 15: evolved red
RECORDED_COLOR = (255, 205, 0)  # Fig. 15: recorded yellow
POSITIVE_WEIGHT_COLOR = (255, 140, 0)  # a window whose mean adds to R (weight > 0)
NEGATIVE_WEIGHT_COLOR = (0, 170, 255)  # a window whose mean subtracts from R
ARROW_COLOR = (255, 255, 255)
KIND_COLORS = {
    Kind.IMAGE: (90, 150, 255),
    Kind.FLOW: (190, 110, 255),
    Kind.REAL: (80, 200, 120),
    Kind.BOOL: (255, 160, 60),
    Kind.COMMAND: (230, 40, 40),
}
DEFAULT_JPEG_QUALITY = 85
_CHUNK_BYTES = 8 << 20  # image columns are sent in chunks of about this size
_FORWARD_ARROW = 0.8  # the largest forward command is this fraction of the image height
_YAW_ARROW = 0.45  # the largest |yaw| is this fraction of the image width
_LABEL_CHARS = 80


def _rerun() -> Any:
    try:
        import rerun
    except ImportError:
        raise ImitgpError("the viewer needs rerun-sdk: pip install 'imitgp[viewer]'") from None
    return rerun


def node_entity(path: str) -> str:
    """The entity of a node's output, from its :meth:`Program.nodes` path."""
    return f"{PROGRAM}/{path}"


def windows_entity(path: str) -> str:
    """The boxes of a ``windowsIntegralCompute`` node's window pairs."""
    return f"{node_entity(path)}/windows"


def _short(text: str) -> str:
    return text if len(text) <= _LABEL_CHARS else text[: _LABEL_CHARS - 1] + "…"


@dataclass(frozen=True)
class _Entry:
    path: str
    node: Node
    parent: str | None
    parent_node: Node | None = None

    @property
    def kind(self) -> Kind:
        return self.node.primitive.returns

    @property
    def child_paths(self) -> list[str]:
        return [f"{self.path}/{i}_{c.op}" for i, c in enumerate(self.node.children)]


def _entries(program: Program) -> list[_Entry]:
    """Every node with its parent, in pre-order."""
    pairs = list(program.nodes())
    nodes = dict(pairs)
    out = []
    for path, current in pairs:
        parent = path.rsplit("/", 1)[0]
        out.append(_Entry(path, current, parent if parent in nodes else None, nodes.get(parent)))
    return out


def _post_order(program: Program) -> list[_Entry]:
    """Nodes from inputs to outputs: children before parents, tree by tree."""
    entries = {e.path: e for e in _entries(program)}
    order: list[_Entry] = []

    def visit(entry: _Entry) -> None:
        for child in entry.child_paths:
            visit(entries[child])
        order.append(entry)

    for entry in entries.values():
        if entry.parent is None:
            visit(entry)
    return order


# -- timelines and columns ------------------------------------------------------------------


@dataclass(frozen=True)
class _Times:
    frames: np.ndarray  # int64[T]
    seconds: np.ndarray  # float64[T]

    def columns(self, rr: Any, rows: slice = slice(None)) -> list:
        return [rr.TimeColumn("frame", sequence=self.frames[rows]),
                rr.TimeColumn("time", duration=self.seconds[rows])]

    def set_first(self, rr: Any, recording: Any) -> None:
        rr.set_time("frame", sequence=int(self.frames[0]), recording=recording)
        rr.set_time("time", duration=float(self.seconds[0]), recording=recording)


def _send_frames(rr: Any, entity: str, frames: np.ndarray, times: _Times, jpeg_quality: int | None,
                 recording: Any) -> bool:
    """Log ``uint8`` frames (gray or RGB) as a column, JPEG where it helps; True if JPEG."""
    count = len(frames)
    blobs = None
    if jpeg_quality:
        probe = frames[: min(count, 4)]
        if _display.jpeg_helps(_display.encode_jpeg(probe, jpeg_quality), probe):
            blobs = _display.encode_jpeg(frames, jpeg_quality)
    if blobs is not None:
        rr.log(entity, rr.EncodedImage.from_fields(media_type="image/jpeg"), static=True, recording=recording)
        row_bytes = max(1, sum(len(b) for b in blobs) // count)
    else:
        height, width = frames.shape[1:3]
        color = "RGB" if frames.ndim == 4 else "L"
        image_format = rr.components.ImageFormat(width=width, height=height, color_model=color,
                                                 channel_datatype="U8")
        rr.log(entity, rr.Image.from_fields(format=image_format), static=True, recording=recording)
        row_bytes = frames[0].nbytes
    step = max(1, _CHUNK_BYTES // row_bytes)
    for start in range(0, count, step):
        rows = slice(start, start + step)
        if blobs is not None:
            columns = rr.EncodedImage.columns(blob=blobs[rows])
        else:
            columns = rr.Image.columns(buffer=frames[rows].reshape(len(frames[rows]), -1))
        rr.send_columns(entity, indexes=times.columns(rr, rows), columns=columns, recording=recording)
    return blobs is not None


def _send_series(rr: Any, entity: str, values: np.ndarray, times: _Times, recording: Any) -> None:
    rr.send_columns(entity, indexes=times.columns(rr), columns=rr.Scalars.columns(
        scalars=np.asarray(values, np.float64)), recording=recording)


# -- the parts ------------------------------------------------------------------------------


def _log_tree(rr: Any, program: Program, recording: Any) -> None:
    entries = _entries(program)
    edges = [(e.parent, e.path) for e in entries if e.parent is not None]
    positions = _display.tree_layout(edges, [e.path for e in entries if e.parent is None])
    rr.log(TREE, rr.GraphNodes(
        [e.path for e in entries],
        labels=[_short(e.node.label()) for e in entries],
        colors=[KIND_COLORS[e.kind] for e in entries],
        positions=[positions[e.path] for e in entries],
    ), rr.GraphEdges(edges, graph_type="directed"), static=True, recording=recording)


def _log_node_info(rr: Any, entry: _Entry, recording: Any) -> None:
    node = entry.node
    spec = node.primitive
    params = {name: spec.params[name].to_json(value) for name, value in node.params.items()}
    rr.log(node_entity(entry.path), rr.AnyValues(
        primitive=node.op, label=node.label(), kind=entry.kind.value, params=json.dumps(params),
        summary=spec.summary,
    ), static=True, recording=recording)


def _is_camera(node: Node) -> bool:
    """The camera image itself (``videoImage``): it reads the context's image and nothing else."""
    return node.primitive.reads == {"image"}


def _log_node(rr: Any, entry: _Entry, value: Any, times: _Times, jpeg_quality: int | None,
              recording: Any) -> None:
    entity = node_entity(entry.path)
    kind = entry.kind
    if kind is Kind.IMAGE:
        if _is_camera(entry.node):  # the camera view shows it already
            return
        frames = list(value)
        shown = _display.display_range(frames)
        _send_frames(rr, entity, _display.to_uint8(frames, shown), times, jpeg_quality, recording)
        times.set_first(rr, recording)
        rr.log(entity, rr.AnyValues(display_range=shown.describe()), recording=recording)
    elif kind is Kind.FLOW:
        flows = list(value)
        scale = _display.flow_scale(flows)
        _send_frames(rr, entity, _display.flow_to_rgb(flows, scale), times, jpeg_quality, recording)
        origins, vectors, gain = _display.flow_arrows(flows, scale)
        count, per_frame = vectors.shape[:2]
        rr.log(f"{entity}/arrows", rr.Arrows2D.from_fields(colors=[ARROW_COLOR]), static=True,
               recording=recording)
        rr.send_columns(f"{entity}/arrows", indexes=times.columns(rr), columns=rr.Arrows2D.columns(
            vectors=vectors.reshape(-1, 2), origins=np.tile(origins, (count, 1)),
        ).partition([per_frame] * count), recording=recording)
        times.set_first(rr, recording)
        rr.log(entity, rr.AnyValues(display_range=(
            f"hue = direction, value 255 = {scale:.4g} px/frame; arrows x{gain:.3g}")), recording=recording)
    elif kind is Kind.COMMAND:
        rr.log(entity, rr.SeriesLines(names=["forward cm/s", "yaw deg/s"],
                                      colors=[(120, 120, 255), EVOLVED_COLOR]), static=True, recording=recording)
        _send_series(rr, entity, np.asarray(value, np.float64).reshape(-1, 2), times, recording)
    else:  # REAL, BOOL
        rr.log(entity, rr.SeriesLines(names=_short(entry.node.label()), colors=KIND_COLORS[kind]),
               static=True, recording=recording)
        series = np.broadcast_to(np.asarray(value, np.float64), times.frames.shape)
        _send_series(rr, entity, series, times, recording)


def _log_windows(rr: Any, entry: _Entry, outputs: Mapping[str, Any], clip: Clip, recording: Any) -> None:
    child = entry.child_paths[0]
    source = outputs.get(child)
    height, width = (source[0].shape[:2] if source is not None and len(source)
                     else (clip.camera.height, clip.camera.width))
    mins, sizes, colors, labels = [], [], [], []
    for i, window in enumerate(entry.node.params["windows"]):
        left, right = window_bounds(window, width, height)
        weights = (window.alpha, window.alpha if window.sign == "+" else -window.alpha)
        for side, (x0, x1, y0, y1), weight in zip("LR", (left, right), weights):
            mins.append((x0, y0))
            sizes.append((x1 - x0, y1 - y0))
            colors.append(POSITIVE_WEIGHT_COLOR if weight >= 0 else NEGATIVE_WEIGHT_COLOR)
            labels.append(f"{i}{side} {weight:+.3g}")
    rr.log(windows_entity(entry.path), rr.Boxes2D(mins=mins, sizes=sizes, colors=colors, labels=labels),
           static=True, recording=recording)


def _log_commands(rr: Any, clip: Clip, result: BatchedResult, times: _Times, recording: Any) -> None:
    recorded = np.stack([clip.forward_cmps, clip.yaw_degps], axis=1).astype(np.float64)
    evolved = np.stack([result.forward, result.yaw], axis=1).astype(np.float64)
    for column, name, unit in ((0, "forward", "cm/s"), (1, "yaw", "deg/s")):
        for which, values, color in (("recorded", recorded, RECORDED_COLOR), ("evolved", evolved, EVOLVED_COLOR)):
            entity = f"{COMMANDS}/{name}/{which}"
            rr.log(entity, rr.SeriesLines(names=f"{name} {which} ({unit})", colors=color, widths=2.0),
                   static=True, recording=recording)
            _send_series(rr, entity, values[:, column], times, recording)
    # Fig. 15 arrows, one scale for both so they compare.
    height, width = clip.frames.shape[1:3]
    both = np.nan_to_num(np.concatenate([recorded, evolved]))
    top_forward, top_yaw = np.abs(both[:, 0]).max(), np.abs(both[:, 1]).max()
    k_forward = _FORWARD_ARROW * height / top_forward if top_forward > 0 else 1.0
    k_yaw = _YAW_ARROW * width / top_yaw if top_yaw > 0 else 1.0
    origin = np.tile([width / 2.0, float(height)], (len(clip), 1))
    for which, values, color in (("recorded", recorded, RECORDED_COLOR), ("evolved", evolved, EVOLVED_COLOR)):
        entity = f"{CAMERA_COMMANDS}/{which}"
        vectors = np.nan_to_num(np.stack([-values[:, 1] * k_yaw, -values[:, 0] * k_forward], axis=1))
        rr.log(entity, rr.Arrows2D.from_fields(colors=[color], radii=[max(1.0, width / 160.0)]),
               static=True, recording=recording)
        rr.send_columns(entity, indexes=times.columns(rr), columns=rr.Arrows2D.columns(
            vectors=vectors, origins=origin), recording=recording)
    times.set_first(rr, recording)
    rr.log(CAMERA_COMMANDS, rr.AnyValues(
        scale=f"arrow y = {k_forward:.3g} px per cm/s forward, x = -{k_yaw:.3g} px per deg/s yaw"),
        recording=recording)


def _score_values(score: ClipScore) -> dict[str, float]:
    return {"frames": score.frames, "F": score.F, "Y": score.Y, "rmse_forward": score.rmse_forward,
            "rmse_yaw": score.rmse_yaw}


def log_program(program: Program, clip: Clip, result: BatchedResult, *, recording: rr.RecordingStream | None = None,
                jpeg_quality: int | None = DEFAULT_JPEG_QUALITY, first_frame: int = 0,
                time_offset_s: float = 0.0) -> ClipScore:
    """Log a program's run on a clip: input, every node's output, windows, commands, tree, scores.

    Parameters
    ----------
    program : Program
    clip : Clip
        The clip the program ran on.
    result : BatchedResult
        ``run_batched(program, clip_context(clip), keep=True)`` (with every node's output).
    recording : rerun.RecordingStream, optional
        Where to log; the global recording when None.
    jpeg_quality : int or None
        JPEG quality (1-100) of the images, used for each entity whose frames it makes
        under 70 % of their raw size; None or 0 logs raw images.
    first_frame, time_offset_s : int, float
        Where the clip starts on the ``frame`` and ``time`` (s) timelines, to log several
        clips one after the other.

    Returns
    -------
    ClipScore
        Formula (3) on the clip, as logged under ``scores/<clip>``.

    Notes
    -----
    Static parts (tree, labels, windows, the summary) are logged again with each clip;
    after several clips, :func:`log_summary` writes the summary of them all.
    """
    if result.outputs is None:
        raise ValueError("log_program needs every node's output: run_batched(..., keep=True)")
    if len(result.forward) != len(clip):
        raise ValueError(f"the result has {len(result.forward)} frames, the clip {clip.name!r} {len(clip)}")
    if jpeg_quality is not None and not 0 <= jpeg_quality <= 100:
        raise ValueError(f"jpeg_quality must be in 0..100, got {jpeg_quality}")
    rr = _rerun()
    times = _Times(first_frame + np.arange(len(clip), dtype=np.int64),
                   time_offset_s + np.asarray(clip.times_s, np.float64))
    score = imitation_score(clip.name, clip.forward_cmps, clip.yaw_degps, result.forward, result.yaw)

    _send_frames(rr, CAMERA_IMAGE, clip.frames, times, jpeg_quality, recording)
    _log_commands(rr, clip, result, times, recording)
    _log_tree(rr, program, recording)
    for entry in _entries(program):
        _log_node_info(rr, entry, recording)
        value = result.outputs.get(entry.path)
        if value is not None:
            _log_node(rr, entry, value, times, jpeg_quality, recording)
        if entry.node.primitive.integrates_windows:
            _log_windows(rr, entry, result.outputs, clip, recording)
    rr.log(f"{SCORES}/{clip.name}", rr.AnyValues(**_score_values(score), valid=result.valid,
                                                  error=result.error or ""), static=True, recording=recording)
    log_summary(program, [score], errors={clip.name: result.error} if result.error else None,
                recording=recording)
    rr.reset_time(recording=recording)
    return score


def log_course(program: Program, run: Any, outputs: Sequence[Mapping[str, Any]], world: Any, camera: Any, *,
               recording: rr.RecordingStream | None = None, jpeg_quality: int | None = DEFAULT_JPEG_QUALITY,
               first_frame: int = 0) -> None:
    """Log a closed-loop course: the camera, every node, the program's commands, and the robot's
    path on the world's map (``run``: a :class:`~imitgp.sim.goal.CourseRun` with its frames;
    ``outputs``: the controller's node outputs at each frame)."""
    from imitgp.sim.render import map_image, map_pixels

    rr = _rerun()
    count = len(run.frames)
    nan = np.full(count, np.nan)  # nothing recorded: the program drives
    clip = Clip(run.course, np.stack(run.frames), np.arange(count, dtype=np.int64) * 100_000_000, nan, nan.copy(),
                camera)
    assembled: dict[str, Any] = {}
    for path in outputs[0] if outputs else {}:
        values = [step.get(path) for step in outputs]
        first = values[0]
        assembled[path] = values if isinstance(first, np.ndarray) and first.ndim >= 2 else np.asarray(values)
    result = BatchedResult(run.commands[:, 0].copy(), run.commands[:, 1].copy(), outputs=assembled)
    log_program(program, clip, result, recording=recording, jpeg_quality=jpeg_quality, first_frame=first_frame)
    image = map_image(world, tracks={run.course: run.path}, courses=(run.course,))
    rr.log(WORLD_MAP, rr.Image(image[:, :, ::-1]), static=True, recording=recording)
    pixels = map_pixels(world, run.path[:, :2])
    heading = np.stack([np.cos(run.path[:, 2]), -np.sin(run.path[:, 2])], axis=1) * 20.0
    for k in range(count):
        rr.set_time("frame", sequence=first_frame + k, recording=recording)
        rr.set_time("time", duration=k / 10.0, recording=recording)
        rr.log(TRAJECTORY, rr.LineStrips2D([pixels[: k + 1]], colors=[EVOLVED_COLOR], radii=[1.5]),
               recording=recording)
        rr.log(ROBOT, rr.Arrows2D(origins=[pixels[k]], vectors=[heading[k]], colors=[(255, 255, 255)],
                                  radii=[2.0]), recording=recording)
    verdict = f"reached in {run.time:.1f} s" if run.reached else f"not reached in {run.time:.0f} s"
    rr.log(SUMMARY, rr.TextDocument("\n".join([
        f"# {run.course}: {verdict}", "", "| G (s) | C (s) | closest to the goal (m) | faulty frames |",
        "|---:|---:|---:|---:|", f"| {run.G:.2f} | {run.C:.2f} | {run.d_min:.2f} | {run.faults} |", "",
        "Formula (2): G is the time to the goal, else t_max + d_min / 0.1 m/s; C the time within 18 cm "
        "of an obstacle. The red arrow over the camera is the program's command (x = -yaw, y = forward).",
        "", "```text", program.pretty(), "```"]), media_type=rr.MediaType.MARKDOWN), static=True,
        recording=recording)
    rr.reset_time(recording=recording)


def _number(value: float) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.4g}"


def log_summary(program: Program, scores: Sequence[ClipScore], *, errors: Mapping[str, str] | None = None,
                title: str | None = None, recording: rr.RecordingStream | None = None) -> None:
    """Log the markdown summary (static ``summary``): the tree, the scores of each clip and their mean."""
    rr = _rerun()
    lines = [f"# {title or 'program'}", "",
             f"{program.structure} structure, {program.size} nodes, depth {program.depth}, hash `{program.hash}`",
             "", "| clip | frames | F | Y | RMSE forward (cm/s) | RMSE yaw (deg/s) |",
             "|---|---:|---:|---:|---:|---:|"]
    for s in scores:
        lines.append(f"| {s.clip} | {s.frames} | {_number(s.F)} | {_number(s.Y)} | "
                     f"{_number(s.rmse_forward)} | {_number(s.rmse_yaw)} |")
    if len(scores) > 1:
        mean = mean_scores(list(scores))
        lines.append(f"| **mean** | {sum(s.frames for s in scores)} | {_number(mean['F'])} | "
                     f"{_number(mean['Y'])} | {_number(mean['rmse_forward'])} | {_number(mean['rmse_yaw'])} |")
    for name, error in (errors or {}).items():
        lines += ["", f"**{name}: invalid** — {error}"]
    legend = ("Arrows over the camera: evolved **red**, recorded **yellow** (x = -yaw, y = forward). "
              "Windows: orange adds its mean to R, blue subtracts it. Flow: hue = direction "
              "(red right, yellow-green down, cyan left, violet up), brightness = magnitude.")
    lines += ["", legend, "", "```text", program.pretty(), "```"]
    rr.log(SUMMARY, rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN), static=True,
           recording=recording)


def course_blueprint(program: Program) -> rrb.Blueprint:
    """The program layout with the world's map and the robot's path below the tree."""
    _rerun()
    import rerun.blueprint as rrb

    return program_blueprint(program, extra_views=[
        rrb.Spatial2DView(origin="/world", name="world: path driven, robot")])


def program_blueprint(program: Program, *, extra_views: Sequence[Any] = ()) -> rrb.Blueprint:
    """A layout: camera and commands | the nodes from input to output | tree and scores.

    ``extra_views`` (e.g. a trajectory view over :data:`TRAJECTORY`) go below the tree.
    """
    _rerun()
    import rerun.blueprint as rrb

    camera_contents = [f"+ /{CAMERA}/**"]
    node_views = []
    for entry in _post_order(program):
        node, kind = entry.node, entry.kind
        if node.primitive.integrates_windows and _is_camera(node.children[0]):
            camera_contents.append(f"+ /{windows_entity(entry.path)}")
        if kind in (Kind.IMAGE, Kind.FLOW):
            if _is_camera(node):
                continue
            contents = [f"+ /{node_entity(entry.path)}", f"+ /{node_entity(entry.path)}/arrows"]
            parent = entry.parent
            if entry.parent_node is not None and entry.parent_node.primitive.integrates_windows:
                contents.append(f"+ /{windows_entity(parent)}")
            node_views.append(rrb.Spatial2DView(origin="/", contents=contents, name=_short(node.label())))
        elif kind in (Kind.REAL, Kind.BOOL) and node.op != "scalarConstant":
            node_views.append(rrb.TimeSeriesView(origin=f"/{node_entity(entry.path)}", contents="$origin",
                                                 name=_short(node.label())))
    left = rrb.Vertical(
        rrb.Spatial2DView(origin="/", contents=camera_contents, name="camera: evolved red, recorded yellow"),
        rrb.TimeSeriesView(origin=f"/{COMMANDS}/forward", name="forward (cm/s)"),
        rrb.TimeSeriesView(origin=f"/{COMMANDS}/yaw", name="yaw (deg/s)"),
        row_shares=[3, 2, 2],
    )
    right = rrb.Vertical(
        rrb.GraphView(origin=f"/{TREE}", name="program tree",
                      force_link=rrb.archetypes.ForceLink(enabled=False),
                      force_many_body=rrb.archetypes.ForceManyBody(enabled=False)),
        rrb.TextDocumentView(origin=f"/{SUMMARY}", name="scores"),
        *extra_views,
    )
    middle = rrb.Grid(*node_views, name="program, input to output") if node_views else None
    columns = [left, middle, right] if middle is not None else [left, right]
    return rrb.Blueprint(
        rrb.Horizontal(*columns, column_shares=[2, 4, 2] if middle is not None else [1, 1]),
        rrb.TimePanel(timeline="frame"),
        collapse_panels=False,
    )


def open_recording(program: Program, *, save: str | Path | None = None, spawn: bool = False,
                   serve: bool = False, web_port: int | None = None, grpc_port: int | None = None,
                   application_id: str = "imitgp", recording_id: str | None = None,
                   blueprint: Any = None) -> tuple[rr.RecordingStream, str | None]:
    """A recording stream with one sink: a file, a spawned viewer, or a served web viewer.

    Returns the stream and, when serving, the web viewer's address.
    """
    rr = _rerun()
    if sum((save is not None, spawn, serve)) != 1:
        raise ValueError("open_recording needs exactly one of save=, spawn=True, serve=True")
    blueprint = blueprint if blueprint is not None else program_blueprint(program)
    rec = rr.RecordingStream(application_id, recording_id=recording_id or program.hash)
    rec.set_log_time_enabled(False)  # the clip's own timelines only
    rec.set_log_tick_enabled(False)
    url = None
    if save is not None:
        rec.save(str(save), default_blueprint=blueprint)
    elif spawn:
        rec.spawn(default_blueprint=blueprint)
    else:
        from urllib.parse import quote

        grpc_url = rec.serve_grpc(grpc_port=grpc_port, default_blueprint=blueprint)
        rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=grpc_url)
        port = web_port or 9090  # Rerun's default
        if not _wait_listening(port):  # Rerun may move to another port unannounced
            raise RuntimeError(f"port {port} did not open")
        url = f"http://localhost:{port}/?url={quote(grpc_url, safe='')}"
    return rec, url


def _wait_listening(port: int, timeout: float = 10.0) -> bool:
    """Whether the web viewer's server accepts connections within ``timeout`` s (it starts in
    a thread of its own; it was seen refusing them after the address was printed)."""
    import socket
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1.0):
                return True
        except OSError:
            time.sleep(0.05)
    return False
