"""Import Donkeycar "tub v2" recordings (``manifest.json``, ``catalog_N.catalog``, ``images/``).

A tub v2 folder holds a ``manifest.json`` of JSON lines (inputs, types, metadata,
session info, and a last line with the catalog ``paths`` and ``deleted_indexes``),
catalogs of JSON lines (one record per frame: ``_index``, ``_timestamp_ms``, the
image file name and the user's ``user/angle`` and ``user/throttle``) and the JPEG
images under ``images/``. Records whose index is deleted are skipped. The
steering/throttle mapping to a velocity command is documented on
:func:`import_tub` and in ``docs/importers-bag-tub.md``. Everything is written
through :func:`imitgp.data.importers._common.write_dataset`; files are parsed with
:mod:`json` only.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from imitgp.data.camera import Camera
from imitgp.data.importers._common import (
    ClipPlan,
    ImportSummary,
    Progress,
    fit_frame,
    write_dataset,
)
from imitgp.errors import ImportSourceError

__all__ = ["DEFAULT_PLAN", "DEFAULT_TUB_HFOV_DEG", "import_tub", "tub_command"]

# Horizontal field of view assumed for Donkeycar's stock wide-angle camera.
DEFAULT_TUB_HFOV_DEG = 120.0

_MANIFEST = "manifest.json"
_IMAGES = "images"
_ANGLE = "user/angle"
_THROTTLE = "user/throttle"
_TIMESTAMP = "_timestamp_ms"
_INDEX = "_index"
_DEFAULT_IMAGE_KEY = "cam/image_array"
DEFAULT_PLAN = ClipPlan(gap_s=0.5, prefix="seg-", segments=True)  # frozen: a safe shared default


@dataclass(frozen=True)
class _Record:
    """One kept catalog record: where it came from, its time and the user's controls."""

    t_ns: int
    index: int
    image: Path
    angle: float
    throttle: float
    where: str  # "catalog_0.catalog line 12", for messages


def _json_lines(file: Path, folder: Path) -> Iterator[tuple[int, object]]:
    """(line number, parsed value) of every non-blank line; one-line errors for bad JSON."""
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ImportSourceError(f"{folder}: {file.name} is missing") from None
    except (OSError, UnicodeDecodeError) as bad:
        raise ImportSourceError(f"{file}: cannot be read ({bad})") from None
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            yield number, json.loads(line)
        except json.JSONDecodeError as bad:
            raise ImportSourceError(f"{file}: line {number} is not valid JSON ({bad.msg})") from None


def _read_manifest(folder: Path) -> tuple[str, list[Path], set[int]]:
    """The image key, the catalog files in order and the deleted indexes."""
    file = folder / _MANIFEST
    lines = list(_json_lines(file, folder))
    if len(lines) < 2 or not isinstance(lines[0][1], list) or not isinstance(lines[1][1], list):
        raise ImportSourceError(
            f"{file}: not a tub v2 manifest (its first two lines must list the inputs and their types)")
    inputs, types = lines[0][1], lines[1][1]
    image_keys = [key for key, kind in zip(inputs, types) if kind == "image_array"]
    if not image_keys:
        raise ImportSourceError(f"{file}: line 1 lists no input of type image_array (inputs: {inputs})")
    image_key = _DEFAULT_IMAGE_KEY if _DEFAULT_IMAGE_KEY in image_keys else image_keys[0]
    for key in (_ANGLE, _THROTTLE):
        if key not in inputs:
            raise ImportSourceError(f"{file}: line 1 lists no {key!r} input (inputs: {inputs})")
    number, last = lines[-1]
    if not isinstance(last, dict) or not isinstance(last.get("paths"), list):
        raise ImportSourceError(f"{file}: line {number} (the last) has no 'paths' list of catalogs")
    deleted = last.get("deleted_indexes", [])
    if not isinstance(deleted, list) or not all(isinstance(i, int) for i in deleted):
        raise ImportSourceError(f"{file}: line {number}: 'deleted_indexes' is not a list of integers")
    catalogs = []
    for name in last["paths"]:
        if not isinstance(name, str) or Path(name).name != name:
            raise ImportSourceError(f"{file}: line {number}: catalog path {name!r} is not a file name")
        catalogs.append(folder / name)
    return image_key, catalogs, set(deleted)


def _number(value: object, key: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ImportSourceError(f"{where}: {key!r} is {value!r}, not a finite number")
    return float(value)


def _ms_to_ns(ms: float) -> int:
    """Milliseconds to ns, exact for integers (a float ms epoch time has ~0.2 us resolution)."""
    whole = int(ms)
    return whole * 1_000_000 + round((ms - whole) * 1e6)


def _read_records(folder: Path, image_key: str, catalogs: Sequence[Path],
                  deleted: set[int]) -> list[_Record]:
    """Every kept record of every catalog, in time order (ties by index)."""
    images = folder / _IMAGES
    records = []
    for catalog in catalogs:
        for number, record in _json_lines(catalog, folder):
            where = f"{catalog}: line {number}"
            if not isinstance(record, dict):
                raise ImportSourceError(f"{where} is not a JSON object")
            missing = [k for k in (_INDEX, _TIMESTAMP, image_key, _ANGLE, _THROTTLE) if k not in record]
            if missing:
                raise ImportSourceError(f"{where} lacks {', '.join(repr(k) for k in missing)}")
            index = record[_INDEX]
            if isinstance(index, bool) or not isinstance(index, int):
                raise ImportSourceError(f"{where}: {_INDEX!r} is {index!r}, not an integer")
            if index in deleted:
                continue
            stamp = record[_TIMESTAMP]
            if _number(stamp, _TIMESTAMP, where) < 0:
                raise ImportSourceError(f"{where}: {_TIMESTAMP!r} is negative ({stamp})")
            name = record[image_key]
            if not isinstance(name, str) or not name or Path(name).name != name:
                raise ImportSourceError(f"{where}: {image_key!r} is {name!r}, not an image file name")
            image = images / name
            if not image.is_file():
                raise ImportSourceError(f"{where}: image file {image} is missing")
            records.append(_Record(
                t_ns=_ms_to_ns(stamp),
                index=index,
                image=image,
                angle=_number(record[_ANGLE], _ANGLE, where),
                throttle=_number(record[_THROTTLE], _THROTTLE, where),
                where=where,
            ))
    records.sort(key=lambda r: (r.t_ns, r.index))
    unique = [r for k, r in enumerate(records) if k == 0 or r.t_ns != records[k - 1].t_ns]
    if len(unique) < len(records):
        warnings.warn(f"{folder}: {len(records) - len(unique)} record(s) share their timestamp with the one "
                      "before; the first of each is kept", stacklevel=2)
    return unique


_JPEG_START, _JPEG_END = b"\xff\xd8", b"\xff\xd9"


def _image_problem(record: _Record) -> tuple[np.ndarray | None, str]:
    """The image's gray pixels, or None and why not (missing, empty, cut short, undecodable)."""
    try:
        data = np.fromfile(record.image, np.uint8)
    except OSError as error:
        return None, f"cannot be read ({error.strerror})"
    if not data.size:
        return None, "is empty"
    head = data[:2].tobytes()
    if head == _JPEG_START and _JPEG_END not in data[-64:].tobytes():
        return None, "is cut short (no JPEG end marker)"  # libjpeg would decode half of it
    # cv2.imdecode of the bytes: cv2.imread silently mishandles some non-ASCII paths.
    gray = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    return (gray, "") if gray is not None else (None, "does not decode")


def _load_gray(record: _Record) -> np.ndarray:
    gray, why = _image_problem(record)
    if gray is None:
        raise ImportSourceError(f"{record.where}: image file {record.image} {why}")
    return gray


def _frames(records: Sequence[_Record], first: np.ndarray,
            size: tuple[int, int] | None) -> Iterator[tuple[int, np.ndarray]]:
    """Decoded frames, one at a time, all of the first one's size unless resized.

    A damaged image (cut short, undecodable) is skipped, with one warning at the end
    naming the first and counting them: its command stays, so the frame before it holds.
    """
    native = first.shape
    skipped: list[str] = []
    for k, record in enumerate(records):
        if k == 0:
            gray = first
        else:
            gray, why = _image_problem(record)
            if gray is None:
                skipped.append(f"{record.image.name} {why}")
                continue
        if size is None and gray.shape != native:
            raise ImportSourceError(
                f"{record.where}: image {record.image.name} is {gray.shape[1]}x{gray.shape[0]} but "
                f"earlier ones are {native[1]}x{native[0]}; pass size= (--size) to resize them all")
        yield record.t_ns, fit_frame(gray, size)
    if skipped:
        warnings.warn(f"{len(skipped)} damaged image(s) skipped (first: {skipped[0]})", stacklevel=2)


def _first_image(records: list[_Record]) -> tuple[list[_Record], np.ndarray]:
    """The records from the first whose image decodes, and that image."""
    for k, record in enumerate(records):
        gray, _ = _image_problem(record)
        if gray is not None:
            if k:
                warnings.warn(f"{k} damaged image(s) at the start skipped (first: {records[0].image.name})",
                              stacklevel=2)
            return records[k:], gray
    raise ImportSourceError(f"{records[0].where}: no image of the tub decodes (first: {records[0].image})")


def _locate(path: Path) -> Path:
    if not path.exists():
        raise ImportSourceError(f"{path}: no such folder")
    if path.is_file():
        if path.name == _MANIFEST:
            return path.parent
        raise ImportSourceError(f"{path}: not a Donkeycar tub (pass the tub folder, with {_MANIFEST})")
    if not (path / _MANIFEST).is_file():
        if (path / "meta.json").is_file():
            raise ImportSourceError(
                f"{path}: a Donkeycar tub v1 (meta.json, record_*.json); only tub v2 "
                f"({_MANIFEST} and catalogs) is supported")
        raise ImportSourceError(f"{path}: not a Donkeycar tub v2 folder (no {_MANIFEST})")
    return path


def _check_options(max_yaw_deg: float, max_forward_mps: float, size: tuple[int, int] | None,
                   hfov_deg: float, image_format: str) -> None:
    if image_format not in ("raw", "png"):
        raise ImportSourceError(f"image_format {image_format!r} must be 'raw' or 'png'")
    if not (math.isfinite(max_yaw_deg) and max_yaw_deg > 0):
        raise ImportSourceError(f"max_yaw_deg {max_yaw_deg} must be a positive number of deg/s")
    if not (math.isfinite(max_forward_mps) and max_forward_mps > 0):
        raise ImportSourceError(f"max_forward_mps {max_forward_mps} must be a positive speed in m/s")
    if size is not None and (len(size) != 2 or int(size[0]) < 1 or int(size[1]) < 1):
        raise ImportSourceError(f"size {size!r} must be (width, height) in pixels, both positive")
    if not 0.0 < hfov_deg < 180.0:
        raise ImportSourceError(f"hfov_deg {hfov_deg} must be in (0, 180) degrees")


def tub_command(angle: float, throttle: float, *, max_yaw_deg: float = 90.0,
                max_forward_mps: float = 1.0, invert_angle: bool = False) -> tuple[float, float]:
    """The velocity command of one Donkeycar record: ``(forward_mps, yaw_radps)``.

    ``forward_mps = throttle * max_forward_mps``;
    ``yaw_radps = -angle * radians(max_yaw_deg)`` (``+angle`` with ``invert_angle``).
    """
    sign = 1.0 if invert_angle else -1.0
    # + 0.0 turns -0.0 (straight ahead) into 0.0.
    return throttle * max_forward_mps + 0.0, sign * angle * math.radians(max_yaw_deg) + 0.0


def import_tub(
    path: str | os.PathLike,
    output: str | os.PathLike,
    *,
    max_yaw_deg: float = 90.0,
    max_forward_mps: float = 1.0,
    invert_angle: bool = False,
    size: tuple[int, int] | None = None,
    hfov_deg: float = DEFAULT_TUB_HFOV_DEG,
    plan: ClipPlan = DEFAULT_PLAN,
    image_format: Literal["raw", "png"] = "raw",
    progress: Progress | None = None,
) -> ImportSummary:
    """Convert a Donkeycar tub v2 folder into an imitgp dataset.

    Parameters
    ----------
    path : path-like
        The tub folder (holding ``manifest.json``), or its ``manifest.json``.
    output : path-like
        The dataset file to write (MCAP).
    max_yaw_deg : float
        Yaw rate at full steering (``|user/angle| = 1``), deg/s. Default 90.
    max_forward_mps : float
        Forward speed at full throttle (``user/throttle = 1``), m/s. Default 1.
    invert_angle : bool
        Flip the steering sign, for a car whose positive angle steers left.
    size : (width, height) or None
        Resize frames to this size (area averaging); None (default) keeps the
        tub's size (160x120 on a stock car).
    hfov_deg : float
        Horizontal field of view of the camera in degrees; tubs record no
        intrinsics. Default 120 (:data:`DEFAULT_TUB_HFOV_DEG`), a rough value for
        Donkeycar's stock wide-angle camera seen as a pinhole; set it for your lens.
    plan : ClipPlan
        How frames are cut into clips. Default: a pause longer than 0.5 s between
        records (a stop, or a new session) starts a new segment; segments are named
        ``seg-000``, ``seg-001``... and, cut into pieces, ``seg-000/000``...
    image_format : {'raw', 'png'}
        How frames are stored: ``raw`` mono8 Image messages (default, fast to read)
        or ``png`` CompressedImage messages (a little smaller, slower to read).
    progress : callable, optional
        Called with the number of frames written so far.

    Returns
    -------
    ImportSummary
        What was written.

    Raises
    ------
    ImportSourceError
        Missing folder, not a tub v2, a missing catalog or image file, a malformed
        JSON line or a record lacking a key (the message names the file and line).

    Notes
    -----
    Each kept record becomes one frame and one command at its ``_timestamp_ms``:

    - ``forward_mps = user/throttle * max_forward_mps``
    - ``yaw_radps = -user/angle * radians(max_yaw_deg)``

    Donkeycar's steering is ``-1`` full left, ``+1`` full right (its PWM steering
    maps -1 to the left pulse); ROS yaw is positive to the left, hence the minus
    sign (``invert_angle`` drops it). A fixed yaw rate per unit of steering is a
    simplification: a car's real yaw rate also grows with speed. The mapping is
    stored in the dataset (``datasets info`` shows it), so a yaw in deg/s can be
    read back as ``user/angle``. The commands
    are the user's (``user/*``) whatever ``user/mode`` says. Records listed in
    the manifest's ``deleted_indexes`` are skipped. Images are streamed, one in
    memory at a time.

    Examples
    --------
    >>> import_tub("data/tub_1", "tub_1.mcap", max_yaw_deg=120)  # doctest: +SKIP
    """
    path = Path(path)
    _check_options(max_yaw_deg, max_forward_mps, size, hfov_deg, image_format)
    folder = _locate(path)
    image_key, catalogs, deleted = _read_manifest(folder)
    records = _read_records(folder, image_key, catalogs, deleted)
    if not records:
        raise ImportSourceError(f"{path}: the tub holds no record (after {len(deleted)} deleted ones)")
    commands = [
        (r.t_ns, *tub_command(r.angle, r.throttle, max_yaw_deg=max_yaw_deg,
                              max_forward_mps=max_forward_mps, invert_angle=invert_angle))
        for r in records
    ]
    records, first = _first_image(records)
    height, width = first.shape
    camera = Camera.from_hfov(width, height, float(hfov_deg))
    if size is not None:
        size = (int(size[0]), int(size[1]))
        camera = camera.resized(*size)
    mapping = {"importer": "donkeycar-tub", "max_yaw_deg": float(max_yaw_deg),
               "max_forward_mps": float(max_forward_mps), "invert_angle": bool(invert_angle),
               "yaw_radps": f"{'+' if invert_angle else '-'}user/angle * radians(max_yaw_deg)",
               "forward_mps": "user/throttle * max_forward_mps"}
    return write_dataset(
        output,
        camera=camera,
        source=f"Donkeycar tub {path}",
        frames=_frames(records, first, size),
        commands=commands,
        plan=plan,
        image_format=image_format,
        progress=progress,
        mapping=mapping,
    )
