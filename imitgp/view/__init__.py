"""Viewers: a program's run on a clip in Rerun (``imitgp inspect``; DESIGN.md "Viewing").

Rerun (the ``viewer`` extra) is imported only when something is logged.
"""

from imitgp.view.rerun_program import log_program, log_summary, open_recording, program_blueprint

__all__ = ["log_program", "log_summary", "open_recording", "program_blueprint"]
