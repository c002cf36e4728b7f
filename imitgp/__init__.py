"""imitgp: evolve readable vision controllers for mobile robots by imitation.

Sub-packages, one per concern (see DESIGN.md): ``data`` (MCAP dataset store and
importers), ``sim`` (built-in world and the adapter protocol), ``cli`` (the
``imitgp`` command). Data flows one way; no module imports ``cli``.
"""

__version__ = "0.1.0"
