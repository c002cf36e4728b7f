"""The imitgp dataset format: metadata record names, keys and the format version.

A dataset is an MCAP file (profile ``ros2``) of the topics in
:mod:`imitgp.data.messages`, plus MCAP metadata records:

``imitgp/dataset`` (one)
    ``format`` = ``imitgp-dataset``, ``format_version``, ``created_by``,
    ``source`` (what it was recorded or imported from).
``imitgp/clip/<clip name>`` (one per clip, each under its own name; the simulator
    writes each as soon as its clip is complete, importers after the last frame —
    an import is written to ``.part`` and renamed only when whole)
    ``name``, ``start_ns``, ``end_ns`` (half-open ``[start, end)`` in log time),
    ``frames`` (image messages in that range). One name per clip, so that tools
    which key metadata by record name (Rerun's MCAP importer) keep every
    clip. Files written before this name all their clip records ``imitgp/clip``;
    they are read the same way (same format version: such files also carry the
    clip index, which is what both old and new readers open).
``imitgp/clip-index`` (one, written last)
    ``clips``: a JSON list of every clip's fields, so that opening a file reads one
    record instead of one per clip. A file cut short lacks it; its per-clip
    records are then found by the record-by-record recovery read.

Files without these records (any ROS 2 MCAP bag) are read too: they hold one clip
named ``all``, or clips cut by length or listed ranges.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "CLIP_INDEX_RECORD",
    "CLIP_RECORD",
    "DATASET_RECORD",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "ClipInfo",
    "clip_record_name",
    "is_clip_record",
]

FORMAT_NAME = "imitgp-dataset"
FORMAT_VERSION = 1
DATASET_RECORD = "imitgp/dataset"
CLIP_RECORD = "imitgp/clip"  # the prefix of per-clip record names (alone: the older files' name)
CLIP_INDEX_RECORD = "imitgp/clip-index"


def clip_record_name(clip: str) -> str:
    """The metadata record name of one clip: ``imitgp/clip/<clip>``."""
    return f"{CLIP_RECORD}/{clip}"


def is_clip_record(record: str) -> bool:
    """Whether a metadata record name is a per-clip record, new (``imitgp/clip/<clip>``)
    or old (``imitgp/clip``); the clip index is not one."""
    return record == CLIP_RECORD or record.startswith(CLIP_RECORD + "/")


@dataclass(frozen=True)
class ClipInfo:
    """A named time range of a dataset (the paper's short sequences).

    Attributes
    ----------
    name : str
        Unique name within the file.
    start_ns, end_ns : int
        Half-open log-time range ``[start_ns, end_ns)`` in nanoseconds.
    frames : int
        Number of images in the range.
    """

    name: str
    start_ns: int
    end_ns: int
    frames: int

    @property
    def duration_s(self) -> float:
        """Length of the range in seconds."""
        return (self.end_ns - self.start_ns) / 1e9

    def to_metadata(self) -> dict[str, str]:
        return {
            "name": self.name,
            "start_ns": str(self.start_ns),
            "end_ns": str(self.end_ns),
            "frames": str(self.frames),
        }

    @classmethod
    def from_metadata(cls, data: dict[str, str]) -> ClipInfo:
        """Parse a per-clip record (new or old name); ValueError when a field is missing or bad."""
        try:
            return cls(data["name"], int(data["start_ns"]), int(data["end_ns"]), int(data["frames"]))
        except KeyError as missing:
            raise ValueError(f"clip record lacks {missing}") from None
