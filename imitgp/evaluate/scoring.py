"""A program on a dataset: which clips, read how, scored how. One place for every command.

``imitgp eval``, ``imitgp inspect`` and ``imitgp report`` all go through here, so
they resolve the dataset, cut the clips, resize the frames and choose the
rotation source the same way, and the way the run that evolved the program did
(its ``provenance``):

- the dataset: ``--dataset``, else the program's ``provenance.dataset`` (as
  written, or beside the program file);
- the clips: ``--clips`` patterns (names, globs, time ranges; after cutting into
  ``--clip-seconds`` pieces), else the sets the run recorded (``train``,
  ``validation``, ``test`` with their exact time ranges), else every clip;
- the frame size: the camera the program was evolved for;
- the rotation: ``--rotation``, else ``auto``.

Scores are the batched interpreter's, or the streaming controller's stepping
through the frames (``live``): the two agree by construction, and ``live`` is
how a robot runs the program. Baselines are fitted on the run's training clips.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imitgp.data.format import ClipInfo
from imitgp.data.reader import Clip, Dataset
from imitgp.data.select import choose_clips, matching_clips
from imitgp.errors import DatasetError
from imitgp.evaluate.context import clip_context
from imitgp.evaluate.evaluation import Score
from imitgp.evaluate.imitation import Imitation, score_of
from imitgp.evaluate.objectives import ClipScore, imitation_score
from imitgp.program.tree import Program

__all__ = ["ClipGroup", "ProgramData", "baselines_for", "dataset_of", "program_data", "score", "score_live"]

SETS = ("train", "validation", "test")


@dataclass
class ClipGroup:
    """Clips of one set, read at the program's size."""

    name: str  # "train", "validation", "test", or "clips" (asked for)
    clips: list[Clip]


@dataclass
class ProgramData:
    """What a program is scored on."""

    path: Path
    groups: list[ClipGroup]
    size: tuple[int, int] | None
    rotation: str = "auto"
    recorded_sets: dict[str, list[ClipInfo]] = field(default_factory=dict)

    @property
    def clips(self) -> list[Clip]:
        return [c for g in self.groups for c in g.clips]


def dataset_of(program_path: str | os.PathLike, program: Program, dataset: str | os.PathLike | None) -> Path:
    """``dataset``, else the program's ``provenance.dataset`` (as given, or beside the program)."""
    if dataset is not None:
        return Path(dataset)
    recorded = program.provenance.get("dataset")
    if not recorded:
        raise DatasetError(f"{program_path}: the program names no dataset (provenance.dataset); "
                           "give one with --dataset FILE")
    path = Path(str(recorded)).expanduser()
    beside = Path(program_path).parent / path
    if not path.is_absolute() and not path.exists() and beside.exists():
        return beside
    if not path.exists():
        raise DatasetError(f"{program_path}: its dataset {recorded} (provenance.dataset) is not there; "
                           "give one with --dataset FILE")
    return path


def program_size(program: Program) -> tuple[int, int] | None:
    """The frame size the program was evolved for (its camera), or None."""
    camera = program.camera or {}
    if "width" in camera and "height" in camera:
        return int(camera["width"]), int(camera["height"])
    return None


def _recorded_sets(program: Program) -> dict[str, list[ClipInfo]]:
    ranges = program.provenance.get("clip_ranges") or {}
    out = {}
    for which in SETS:
        infos = [ClipInfo(str(c["name"]), int(c["start_ns"]), int(c["end_ns"]), int(c.get("frames", 0)))
                 for c in ranges.get(which) or [] if isinstance(c, dict)]
        if infos:
            out[which] = infos
    return out


def program_data(program_path: str | os.PathLike, program: Program, *, dataset: str | os.PathLike | None = None,
                 clips: Sequence[str] = (), clip_seconds: float | None = None, sets: Sequence[str] = (),
                 resize: bool = True, rotation: str = "auto") -> ProgramData:
    """Read the clips to score ``program`` on (see the module docstring).

    Parameters
    ----------
    clips : sequence of str
        Patterns choosing clips (or pieces); empty: the recorded sets, else all clips.
    clip_seconds : float, optional
        Cut into pieces of this length first (default: as the run did, when the
        patterns name pieces; else as stored).
    sets : sequence of str
        Of the recorded sets, only these (default: all recorded).
    """
    path = dataset_of(program_path, program, dataset)
    size = program_size(program) if resize else None
    recorded = _recorded_sets(program) if dataset is None else {}
    groups: list[ClipGroup] = []
    with Dataset.open(path) as ds:
        if clips:
            seconds = clip_seconds if clip_seconds is not None else float(program.provenance.get("clip_seconds") or 0)
            try:
                chosen = matching_clips(ds, clips, clip_seconds=seconds)
            except DatasetError:
                if clip_seconds is not None or not seconds:
                    raise
                chosen = matching_clips(ds, clips)  # the patterns name stored clips
            groups.append(ClipGroup("clips", [ds.clip(c, size=size) for c in chosen]))
        elif recorded and clip_seconds is None:
            unknown = [s for s in sets if s not in recorded]
            if unknown:
                raise DatasetError(f"{program_path}: the run recorded no {unknown[0]} clips "
                                   f"(it has {', '.join(recorded)})")
            for which in sets or [s for s in SETS if s in recorded]:
                groups.append(ClipGroup(which, [ds.clip(c, size=size) for c in recorded[which]]))
        else:
            chosen = choose_clips(ds, clip_seconds=clip_seconds or 0.0)
            groups.append(ClipGroup("clips", [ds.clip(c, size=size) for c in chosen]))
    return ProgramData(path, groups, size, rotation, recorded)


def score(program: Program, clips: Sequence[Clip], *, rotation: str = "auto") -> Score:
    """The batched score of ``program`` as it is (nothing fitted) on ``clips``."""
    return Imitation(clips, rotation=rotation)(program)


def score_live(program: Program, clips: Sequence[Clip], *, rotation: str = "auto") -> tuple[Score, int]:
    """The streaming controller's score, stepping through every frame with its own state.

    Rotation: odometry passed in where the source is odometry; else the controller
    estimates it from the frames itself (``visual``) or uses none. Returns the
    evaluation and the number of faulty steps.
    """
    from imitgp.evaluate.context import rotation_source, rotations
    from imitgp.evaluate.streaming import Controller

    scores: list[ClipScore] = []
    faults = 0
    for clip in clips:
        used = rotation_source(clip, rotation)
        measured = rotations(clip, "odometry") if used == "odometry" else None
        ctx = clip_context(clip, "none")  # targets and time steps (rotation is the controller's)
        controller = Controller(program, clip.camera, rotation="none" if used == "none" else "visual")
        commands = np.empty((len(clip), 2))
        for t in range(len(clip)):
            target = (float(ctx.target_distance[t]), float(ctx.target_direction[t]))
            given = float(measured[t]) if measured is not None else None
            commands[t] = controller.step(clip.frames[t], float(ctx.dt[t]), given, target)
        faults += controller.faults
        scores.append(imitation_score(clip.name, clip.forward_cmps, clip.yaw_degps, commands[:, 0], commands[:, 1]))
    return score_of(scores, size=program.size), faults


def baselines_for(program_path: str | os.PathLike, program: Program,
                  groups: Sequence[ClipGroup]) -> tuple[dict[str, dict], str | None]:
    """Baselines fitted on the run's training clips, scored on each group; or ({}, why not)."""
    train = _recorded_sets(program).get("train")
    if not train:
        return {}, "the program records no training clips (provenance.clip_ranges)"
    try:
        path = dataset_of(program_path, program, None)
    except DatasetError as error:
        return {}, str(error)
    from imitgp.evaluate.baselines import fit_baselines

    with Dataset.open(path) as ds:
        clips = [ds.clip(c, size=program_size(program)) for c in train]
    fitted = fit_baselines(clips, limits=dict(program.limits) or None)
    out = {}
    for group in groups:
        if group.clips and {c.frames.shape[1:] for c in group.clips} == {clips[0].frames.shape[1:]}:
            out[group.name] = fitted.scores(group.clips)
    return out, None


def finite(value: float | None) -> float | None:
    """JSON-safe: None for NaN/inf."""
    return None if value is None or not math.isfinite(value) else float(value)
