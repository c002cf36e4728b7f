"""A dataset's description: topics, clips, frames, rate, resolution, command ranges.

This is what ``imitgp datasets info`` prints; it is plain data (JSON-ready) so
scripts can use ``--json``. Command ranges need one pass over the command topic.
"""

from __future__ import annotations

import numpy as np

from imitgp.data.reader import Dataset
from imitgp.data.units import mps_to_cmps, radps_to_degps

__all__ = ["describe"]


def _command_ranges(ds: Dataset) -> dict | None:
    stamps, forward, yaw = ds.commands()
    if not len(stamps):
        return None
    return {
        "count": len(stamps),
        "forward_mps": [float(forward.min()), float(forward.max())],
        "yaw_radps": [float(yaw.min()), float(yaw.max())],
        "forward_cmps": [float(mps_to_cmps(forward.min())), float(mps_to_cmps(forward.max()))],
        "yaw_degps": [float(radps_to_degps(yaw.min())), float(radps_to_degps(yaw.max()))],
    }


def describe(ds: Dataset) -> dict:
    """Everything ``datasets info`` shows, as JSON-ready data."""
    frames = ds.frame_count
    times = ds.frame_times_ns()
    # The median interval: pauses between clips do not lower the rate.
    interval = float(np.median(np.diff(times))) / 1e9 if len(times) > 1 else 0.0
    camera = ds.camera
    return {
        "path": str(ds.path),
        "format_version": ds.format_version,
        "source": ds.source,
        "recovered": ds.recovered,
        "warnings": list(ds.warnings),
        "duration_s": round(ds.duration_s, 3),
        "frames": frames,
        "frame_rate_hz": round(1.0 / interval, 3) if interval > 0 else None,
        "image_topic": ds.image_topic,
        "cmd_topic": ds.cmd_topic,
        "resolution": [camera.width, camera.height] if camera else None,
        "camera": camera.to_dict() if camera else None,
        "topics": [{"topic": t.topic, "type": t.datatype, "messages": t.count} for t in ds.topics.values()],
        "clips": [
            {"name": c.name, "start_s": round((c.start_ns - ds.start_ns) / 1e9, 3),
             "duration_s": round(c.duration_s, 3), "frames": c.frames}
            for c in ds.clips
        ],
        "commands": _command_ranges(ds),
        "mapping": ds.mapping,
    }
