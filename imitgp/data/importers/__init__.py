"""Importers behind ``imitgp record``: video + command CSV, ROS 1/2 bags, Donkeycar tubs.

Each turns its source into frames, commands and a camera and writes the standard
dataset through :func:`imitgp.data.importers._common.write_dataset`.
"""
