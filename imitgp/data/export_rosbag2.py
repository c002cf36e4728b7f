"""Exporting a whole dataset as a rosbag2 bag: a folder of ``metadata.yaml`` and MCAP storage.

A dataset is one MCAP file; ``ros2 bag info DIR`` and ``ros2 bag play DIR`` want a bag
folder with ``metadata.yaml`` beside the storage file. :func:`export_rosbag2` writes one with
``rosbags.rosbag2.Writer`` (MCAP storage plugin, zstd chunks, metadata version
:data:`ROSBAG2_VERSION`), copying every message of every topic as it is: the same topic,
type, timestamp (the MCAP log time, which is rosbag2's receive time) and CDR bytes, with
the dataset's own message definitions (its ``ros2msg`` schemas; the type hash, RIHS01, is
computed from them). Nothing is decoded or re-serialised.

The clips, which MCAP keeps as metadata records, go in ``metadata.yaml``'s
``custom_data`` (also stored in the bag's MCAP file by the storage plugin):
``imitgp/clips`` is a JSON list of ``{"name", "start_ns", "end_ns", "frames"}``
(half-open log-time ranges, ns) and ``imitgp/dataset`` a JSON object of where the bag
came from. A plain ROS 2 file (no imitgp records) has no clips to write.

The bag is written inside a temporary sibling folder (``<DIR>.<random>.part``) and renamed
to ``DIR`` only when complete, so a failed export leaves no folder that looks whole. An
existing non-empty ``DIR`` is kept unless ``force`` is given.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from imitgp import __version__
from imitgp.data.reader import Dataset
from imitgp.errors import DatasetError

__all__ = ["CLIPS_KEY", "DATASET_KEY", "ROSBAG2_VERSION", "BagExport", "export_rosbag2"]

# metadata.yaml version: 8 stores QoS profiles as a YAML string, as older rosbag2 releases
# read them (9 differs only there, and this bag offers no QoS profiles).
ROSBAG2_VERSION = 8
CLIPS_KEY = "imitgp/clips"
DATASET_KEY = "imitgp/dataset"
_REPLACED = "replaced"  # an existing DIR waits here, in the temporary folder, while the new bag moves in


@dataclass(frozen=True)
class BagExport:
    """What :func:`export_rosbag2` wrote.

    Attributes
    ----------
    path : Path
        The bag folder.
    topics : dict of str to int
        Messages written per topic.
    clips : int
        Clips listed in ``custom_data``.
    """

    path: Path
    topics: dict[str, int]
    clips: int

    @property
    def messages(self) -> int:
        """Messages written, all topics together."""
        return sum(self.topics.values())


def _check_target(directory: Path, dataset: Path, force: bool) -> None:
    """Refuse a file, a folder that holds the dataset, or a non-empty folder without ``force``."""
    if directory.exists() and not directory.is_dir():
        raise DatasetError(f"{directory}: is a file, not a folder; give a folder for the bag")
    if dataset.resolve().is_relative_to(directory.resolve()):
        raise DatasetError(f"{directory}: holds the dataset itself ({dataset}); give another folder")
    if directory.is_dir() and any(directory.iterdir()) and not force:
        raise DatasetError(f"{directory}: exists already and is not empty; use --force to replace it")


def _type_hash(msgtype: str, definition: str, where: str) -> str:
    """RIHS01 hash of a type from its ``ros2msg`` definition bundle."""
    from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)  # one store per schema: schemas cannot conflict
    try:
        store.register(get_types_from_msg(definition, msgtype))
        return store.hash_rihs01(msgtype)
    except (TypesysError, ValueError, KeyError, SyntaxError) as error:
        raise DatasetError(f"{where}: the message definition of {msgtype} cannot be read "
                           f"({type(error).__name__}: {error})") from None


def _add_connections(writer, dataset: Dataset) -> dict[int, object]:
    """A bag connection per topic and type, carrying the dataset's own definition; by channel id
    (MCAP channels of the same topic and type share one)."""
    by_type: dict[tuple[str, str], object] = {}
    connections = {}
    for channel, schema in dataset.raw_channels():
        where = f"{dataset.path}: topic {channel.topic!r}"
        if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
            encoding = schema.encoding if schema is not None else "no schema"
            raise DatasetError(f"{where} is {channel.message_encoding} ({encoding}), not a ROS 2 message "
                               "(CDR with a ros2msg schema); a rosbag2 bag cannot hold it")
        msgtype = dataset.topics[channel.topic].datatype
        key = (channel.topic, msgtype)
        if key not in by_type:
            definition = schema.data.decode("utf-8", errors="replace")
            by_type[key] = writer.add_connection(channel.topic, msgtype, msgdef=definition,
                                                 rihs01=_type_hash(msgtype, definition, where))
        connections[channel.id] = by_type[key]
    return connections


def _custom_data(dataset: Dataset) -> dict[str, str]:
    """The clips and the dataset's provenance, as ``custom_data`` strings."""
    if dataset.format_version is None:  # a plain ROS 2 file: its one clip 'all' is made up
        return {}
    clips = [{"name": c.name, "start_ns": c.start_ns, "end_ns": c.end_ns, "frames": c.frames}
             for c in dataset.clips]
    origin = {"format": "imitgp-dataset", "format_version": dataset.format_version, "source": dataset.source,
              "exported_from": dataset.path.name, "exported_by": f"imitgp {__version__}"}
    return {CLIPS_KEY: json.dumps(clips), DATASET_KEY: json.dumps(origin)}


def _write_bag(dataset: Dataset, bag: Path, custom_data: dict[str, str]) -> dict[str, int]:
    """Write the bag folder ``bag`` (which must not exist); messages per topic."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    writer = Writer(bag, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    for key, value in custom_data.items():
        writer.set_custom_data(key, value)
    counts = {channel.topic: 0 for channel, _ in dataset.raw_channels()}
    with writer:
        connections = _add_connections(writer, dataset)
        for channel, message in dataset.raw_messages():
            writer.write(connections[channel.id], message.log_time, message.data)
            counts[channel.topic] += 1
    return counts


def _move_into_place(bag: Path, directory: Path, staging: Path) -> None:
    """Rename the finished bag to ``directory``, moving an existing one aside first."""
    if not directory.exists():
        os.replace(bag, directory)
        return
    old = staging / _REPLACED
    os.replace(directory, old)
    try:
        os.replace(bag, directory)
    except BaseException:
        with contextlib.suppress(OSError):
            os.replace(old, directory)  # put the old folder back
        raise


def export_rosbag2(dataset: Dataset, directory: str | os.PathLike, *, force: bool = False) -> BagExport:
    """Write every message of ``dataset`` into a rosbag2 bag folder (MCAP storage).

    Parameters
    ----------
    dataset : Dataset
        An open dataset (or any ROS 2 MCAP file opened as one).
    directory : path-like
        The bag folder to make: ``metadata.yaml`` and ``<name>.mcap`` inside. An empty
        folder is filled; a missing one is made (with its parents).
    force : bool
        Replace ``directory`` when it exists and is not empty.

    Returns
    -------
    BagExport
        The folder, messages per topic, and how many clips ``custom_data`` lists.

    Raises
    ------
    DatasetError
        ``directory`` is a file, holds the dataset, or is not empty (without ``force``);
        a topic is not a ROS 2 message; the dataset is damaged.

    Examples
    --------
    >>> with Dataset.open("datasets/corridor-sim.mcap") as ds:  # doctest: +SKIP
    ...     export_rosbag2(ds, "bags/corridor")                 # then: ros2 bag info bags/corridor
    """
    shown = Path(directory)
    _check_target(shown, dataset.path, force)
    target = Path(os.path.abspath(shown))  # '.' and 'a/..' have a name to rename to
    custom_data = _custom_data(dataset)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f"{target.name}.", suffix=".part", dir=target.parent))
    except OSError as error:
        raise DatasetError(f"{shown}: cannot write the bag there ({type(error).__name__}: {error})") from None
    try:
        bag = staging / target.name
        counts = _write_bag(dataset, bag, custom_data)
        _move_into_place(bag, target, staging)
    except OSError as error:  # a full disk, a folder in use: the old DIR (if any) is kept
        raise DatasetError(f"{shown}: cannot write the bag ({type(error).__name__}: {error})") from None
    finally:
        if target.exists() or not (staging / _REPLACED).exists():  # never drop the only copy of the old DIR
            shutil.rmtree(staging, ignore_errors=True)
    return BagExport(shown, counts, len(dataset.clips) if CLIPS_KEY in custom_data else 0)
