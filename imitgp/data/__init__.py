"""The dataset store: MCAP files of ROS 2 messages, an indexed clip reader, importers.

Public API: :class:`Dataset` (open, list clips, read one clip), :class:`Clip`,
:class:`ClipInfo`, :class:`DatasetWriter`, :class:`Camera`. Importers live in
:mod:`imitgp.data.importers`; exports in :mod:`imitgp.data.export` (a clip as video and
CSV) and :mod:`imitgp.data.export_rosbag2` (a dataset as a rosbag2 bag folder); unit
conversions in :mod:`imitgp.data.units`.
"""

from imitgp.data.camera import Camera
from imitgp.data.format import ClipInfo
from imitgp.data.reader import Clip, Dataset
from imitgp.data.writer import DatasetWriter

__all__ = ["Camera", "Clip", "ClipInfo", "Dataset", "DatasetWriter"]
