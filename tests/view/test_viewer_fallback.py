"""``--rerun`` where no viewer window can open: the web viewer (or a file) instead, in one line.

The commands run as a user runs them (``python -m imitgp`` in a real process, the
environment of a lab server over SSH: no display variables, the venv not on PATH).
A served viewer runs until Ctrl-C, so those tests wait for the logged data, fetch the
page, then send SIGINT, as a user would.
"""

from __future__ import annotations

import os
import random
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pytest.importorskip("rerun")

from imitgp.view import _display as d
from tests.conftest import interruptible, write_clips
from tests.view.test_rerun_program import REFERENCE

ROOT = Path(__file__).resolve().parents[2]
DISPLAY_VARIABLES = ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")
BESIDE = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
NOISE = ("Traceback", "internal error", "gRPC", "ERROR", "WARN")


_PICKED: set[int] = set()


def _free_port() -> int:
    """A free port below the ephemeral range (32768-60999 on Linux), so that no outgoing
    connection of the viewer's own can take it before its server binds it (a bind(0) port is
    one the kernel hands out to such connections too: the test failed now and then)."""
    rng = random.Random(os.getpid() * 1000 + len(_PICKED))
    for _ in range(200):
        port = rng.randrange(20000, 32000)
        if port in _PICKED:
            continue
        with socket.socket() as s:
            try:
                s.bind(("0.0.0.0", port))
            except OSError:
                continue
        _PICKED.add(port)
        return port
    raise RuntimeError("no free port in 20000-32000")


def _headless(**extra: str) -> dict[str, str]:
    """The environment of an SSH session without X forwarding."""
    env = {k: v for k, v in os.environ.items() if k not in DISPLAY_VARIABLES}
    return env | {"COLUMNS": "200"} | extra


def _imitgp(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "imitgp", *map(str, args)], check=False, cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=120)


def _no_viewer_on_the_default_port() -> None:
    if d._listening(d.VIEWER_PORT):  # a viewer there would be used, as Rerun itself does
        pytest.skip(f"something listens on port {d.VIEWER_PORT}")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("fallback") / "d.mcap"
    write_clips(path, clips=1, frames=12, width=64, height=32)
    return path


def _serve_until_ctrl_c(args: list[str], env: dict[str, str], web_port: int) -> tuple[int, list[str]]:
    """Run imitgp until it has logged the clip, check the web viewer answers, then Ctrl-C.

    Returns the exit code and every stderr line.
    """
    process = subprocess.Popen([sys.executable, "-m", "imitgp", *args], cwd=ROOT, env=env, text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=interruptible)
    lines: list[str] = []
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            line = process.stderr.readline()
            if not line:
                break
            lines.append(line.rstrip("\n"))
            if "frames logged" in line:
                with urllib.request.urlopen(f"http://localhost:{web_port}/", timeout=10) as page:
                    assert page.status == 200
                time.sleep(2.0)  # the summary and the flush, then it waits for Ctrl-C
                break
        process.send_signal(signal.SIGINT)
        _, rest = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    return process.returncode, lines + rest.splitlines()


# -- the rules ----------------------------------------------------------------------------------


def test_no_display_needs_one_of_the_display_variables_on_linux():
    reason = d.no_display({}, platform="linux")
    assert reason is not None and all(name in reason for name in DISPLAY_VARIABLES)
    assert d.no_display({"DISPLAY": ""}, platform="linux") is not None  # set but empty
    assert d.no_display({"DISPLAY": "localhost:10.0"}, platform="linux") is None  # ssh -X
    assert d.no_display({"WAYLAND_DISPLAY": "wayland-0"}, platform="linux") is None
    assert d.no_display({}, platform="darwin") is None and d.no_display({}, platform="win32") is None


@pytest.mark.skipif(not BESIDE.is_file(), reason=f"no Rerun viewer beside {sys.executable}")
def test_the_viewer_is_found_beside_the_interpreter_when_path_lacks_it(tmp_path):
    # The interpreter run by its full path, PATH an empty folder: a venv's imitgp run
    # without activating the venv.
    found = subprocess.run(
        [sys.executable, "-c", "from imitgp.view._display import viewer_executable; print(viewer_executable())"],
        check=False, cwd=ROOT, env=os.environ | {"PATH": str(tmp_path)}, capture_output=True, text=True, timeout=60)
    assert found.returncode == 0, found.stderr
    assert found.stdout.strip() == str(BESIDE)


def test_start_viewer_uses_a_viewer_already_listening(monkeypatch):
    for name in DISPLAY_VARIABLES:  # a viewer forwarded with ssh -R works without a display
        monkeypatch.delenv(name, raising=False)
    with socket.socket() as viewer:
        viewer.bind(("127.0.0.1", 0))
        viewer.listen()
        assert d.start_viewer(port=viewer.getsockname()[1]) is None


def test_start_viewer_without_a_display_or_a_viewer_says_why(monkeypatch):
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_SOCKET", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    if sys.platform.startswith("linux"):
        assert d.start_viewer(port=_free_port()).startswith("no display (none of DISPLAY")
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(d, "viewer_executable", lambda: None)
    assert d.start_viewer(port=_free_port()).startswith("no Rerun viewer beside")


def _fake_viewer(folder: Path, body: str) -> Path:
    """An executable standing in for ``rerun``, run by this interpreter."""
    path = folder / "rerun"
    path.write_text(f"#!{sys.executable}\nimport sys, socket, time, os\n{body}\n")
    path.chmod(0o755)
    return path


@pytest.mark.skipif(os.name == "nt", reason="a script as executable")
def test_start_viewer_spawns_the_viewer_on_the_port_and_keeps_its_messages_out(tmp_path, monkeypatch, capfd):
    port = _free_port()
    pid_file = tmp_path / "pid"
    fake = _fake_viewer(tmp_path, f"""
port = int(next(a for a in sys.argv if a.startswith("--port=")).split("=")[1])
print("INFO re_grpc_server: Listening for gRPC connections", file=sys.stderr, flush=True)
s = socket.socket(); s.bind(("127.0.0.1", port)); s.listen()
open({str(pid_file)!r}, "w").write(str(os.getpid()))
time.sleep(60)
""")
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(d, "viewer_executable", lambda: fake)
    try:
        assert d.start_viewer(port=port) is None
        assert d._listening(port)
    finally:
        if pid_file.is_file():
            os.kill(int(pid_file.read_text()), signal.SIGTERM)
    assert "Listening" not in capfd.readouterr().err


@pytest.mark.skipif(os.name == "nt", reason="a script as executable")
def test_start_viewer_reports_a_viewer_that_cannot_open_its_window(tmp_path, monkeypatch, capfd):
    fake = _fake_viewer(tmp_path, """
print("Error: winit EventLoopError: os error at linux/mod.rs:788: Failed to open connection to X server",
      file=sys.stderr)
sys.exit(1)
""")
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(d, "viewer_executable", lambda: fake)
    reason = d.start_viewer(port=_free_port())  # Rerun waits a few seconds for it to listen
    assert reason == f"the Rerun viewer {fake} could not open a window (Failed to open connection to X server)"
    assert "winit" not in capfd.readouterr().err


# -- the commands -------------------------------------------------------------------------------


def test_rerun_without_a_display_serves_the_web_viewer_until_ctrl_c(dataset):
    _no_viewer_on_the_default_port()
    web, grpc = _free_port(), _free_port()
    code, lines = _serve_until_ctrl_c(
        ["inspect", str(REFERENCE), "--dataset", str(dataset), "--native-size", "--rerun",
         "--web-port", str(web), "--grpc-port", str(grpc)], _headless(), web)
    assert code == 0, lines
    about = [line for line in lines if "viewer" in line]
    assert len(about) == 1, lines
    assert about[0].startswith("no display (none of DISPLAY, WAYLAND_DISPLAY, WAYLAND_SOCKET is set): "
                               "serving the web viewer instead at ")
    # the gRPC endpoint's path is Rerun's own (/proxy up to 0.46, /relay from 0.47)
    assert re.search(rf"http://localhost:{web}/\?url=rerun%2Bhttp%3A%2F%2F127\.0\.0\.1%3A{grpc}%2F(proxy|relay) ",
                     about[0]), about[0]
    assert "Ctrl-C" in about[0] and f"forward ports {web} and {grpc}" in about[0]
    assert lines == [about[0], "c0: 12 frames logged"], lines
    assert not any(noise in line for line in lines for noise in NOISE)


@pytest.mark.skipif(not sys.platform.startswith("linux") or not BESIDE.is_file(),
                    reason="an X display that does not exist; the venv's viewer")
def test_rerun_finds_the_viewer_beside_the_interpreter_and_falls_back_when_it_fails(dataset, tmp_path):
    # PATH without rerun (the interpreter by its full path), and a DISPLAY with no X server
    # behind it (ssh -X whose forwarding died): the viewer beside the interpreter is spawned,
    # exits at once, and the web viewer is served instead.
    _no_viewer_on_the_default_port()
    if Path("/tmp/.X11-unix/X987").exists():
        pytest.skip("an X server runs on :987")
    web, grpc = _free_port(), _free_port()
    code, lines = _serve_until_ctrl_c(
        ["inspect", str(REFERENCE), "--dataset", str(dataset), "--native-size", "--rerun",
         "--web-port", str(web), "--grpc-port", str(grpc)], _headless(DISPLAY=":987", PATH=str(tmp_path)), web)
    assert code == 0, lines
    assert len(lines) == 2 and lines[1] == "c0: 12 frames logged", lines
    assert lines[0].startswith(f"the Rerun viewer {BESIDE} could not open a window ("), lines
    assert f"serving the web viewer instead at http://localhost:{web}/" in lines[0]
    assert not any(noise in line for line in lines for noise in (*NOISE, "in PATH", "winit"))


def test_a_port_in_use_is_a_one_line_error_pointing_to_save(dataset):
    from tests.cli.test_cli import assert_user_error

    _no_viewer_on_the_default_port()
    with socket.socket() as taken:
        taken.bind(("0.0.0.0", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = _imitgp("inspect", REFERENCE, "--dataset", dataset, "--native-size", "--rerun",
                       "--web-port", _free_port(), "--grpc-port", port, env=_headless())
        served = _imitgp("inspect", REFERENCE, "--dataset", dataset, "--native-size", "--serve", "--web-port", port)
    assert_user_error(done, "no display (none of DISPLAY", f"the web viewer cannot be served (port {port} is in use)",
                      "write a recording with --save FILE")
    assert_user_error(served, f"cannot serve the web viewer (port {port} is in use)", "--web-port", "--save FILE")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    from imitgp.evolve.run import evolve
    from tests.evolve.conftest import write_balance_dataset, write_recipe

    base = tmp_path_factory.mktemp("fallback-run")
    dataset = write_balance_dataset(base / "balance.mcap", clips=4)
    return evolve(write_recipe(base, dataset, generations=2, population=6), out=base / "run")


def test_run_views_without_a_display_are_written_to_a_file_instead(run_dir, tmp_path):
    from rerun.chunk import RrdReader

    _no_viewer_on_the_default_port()
    shown = _imitgp("inspect", run_dir, "--rerun", env=_headless())
    assert shown.returncode == 0, shown.stderr
    rrd = run_dir / "run.rrd"
    assert shown.stderr.splitlines() == [(
        f"no display (none of DISPLAY, WAYLAND_DISPLAY, WAYLAND_SOCKET is set): wrote {rrd} instead; "
        f"open it with `rerun {rrd}` where there is a display")]
    assert sum(1 for _ in RrdReader(rrd).stream()) > 0
    out = tmp_path / "report"
    reported = _imitgp("report", run_dir, "-o", out, "--clips", "0", "--rerun", env=_headless())
    assert reported.returncode == 0, reported.stderr
    last = reported.stderr.splitlines()[-1]
    assert last.startswith("no display") and f"wrote {out / 'run.rrd'} instead" in last
    assert (out / "run.rrd").stat().st_size > 0 and not any(n in reported.stderr for n in NOISE)
