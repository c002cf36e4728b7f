"""Every command in a README.md or docs/*.md code block marked ```bash runnable``` works.

Each block runs line by line (comments dropped) with bash, in a fresh folder where
``datasets`` and ``recipes`` are links to the repository's, so commands read the shipped
data as a user in a clone would and write only into that folder; ``imitgp`` is the console
script beside this interpreter. A command that fails fails the test, with its output.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```bash runnable\n(.*?)^```", re.S | re.M)


def runnable_blocks() -> list[tuple[str, int, str]]:
    """(file, block number, command) for every command line in a runnable block."""
    found = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for k, block in enumerate(FENCE.findall(doc.read_text(encoding="utf-8"))):
            for line in block.splitlines():
                command = re.sub(r"\s+#.*$", "", line).strip()
                if command and not command.startswith("#"):
                    found.append((doc.relative_to(ROOT).as_posix(), k, command))
    return found


COMMANDS = runnable_blocks()


def test_the_docs_have_runnable_blocks():
    files = {f for f, _, _ in COMMANDS}
    assert {"README.md", "docs/sim.md"} <= files, files


@pytest.mark.parametrize("where, block, command", COMMANDS, ids=[f"{f}:{b}:{c.split()[1]}" for f, b, c in COMMANDS])
def test_a_runnable_command_works(tmp_path, where, block, command):
    for name in ("datasets", "recipes"):
        (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    env.pop("IMITGP_DEBUG", None)
    done = subprocess.run(["bash", "-c", command], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, env=env)
    assert done.returncode == 0, f"{where}: {command}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    assert "Traceback" not in done.stderr
