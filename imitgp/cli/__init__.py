"""The ``imitgp`` command line: thin typer commands over the library API.

Modules here import heavy libraries (OpenCV, mcap, rerun) inside the command
bodies so that ``imitgp --help`` stays fast. No other sub-package imports cli.
"""
