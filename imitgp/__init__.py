"""imitgp: evolve readable vision controllers for mobile robots by imitation.

One sub-package per concern (DESIGN.md "Layout"), bottom up:

- ``errors``, ``kinds`` (value kinds and Table 1's parameter distributions) and
  ``registry`` (the primitive registry): what every layer names;
- ``data``: the MCAP dataset store and the importers (video, ROS bags, Donkeycar tubs);
- ``vision`` (the paper's primitives, registered on import) and ``program`` (controller
  structures, typed trees and their JSON, grammars, GP operators, shipped grammars and
  controllers);
- ``evaluate``: both interpreters, objectives, fitting, baselines, evaluations as
  plug-ins (imitation, goal reaching), executors and the subtree cache;
- ``evolve`` (recipes, NSGA-II islands, phases, run directories) and ``sim`` (the built-in
  world, its renderer, expert, goal reaching and the adapter protocol);
- ``view``: Rerun recordings, plots and reports;
- ``cli``: the ``imitgp`` command.

Data flows one way: no module imports from a higher layer, and none imports ``cli``
(``tests/test_layers.py`` checks both).
"""

import os as _os

# FFmpeg (inside OpenCV) prints its own lines ("moov atom not found", "[mjpeg @ 0x...]
# overread 8") that would break one-line errors; imitgp reports what failed itself, and
# what it could decode. Set before OpenCV loads its FFmpeg backend.
_os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET

__version__ = "0.1.0"
