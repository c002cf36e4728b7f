"""Shared test helpers: small generated datasets and videos, the shared fixtures' path."""

from __future__ import annotations

import signal
from pathlib import Path

import cv2
import numpy as np
import pytest

from imitgp.data import Camera, DatasetWriter

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def interruptible() -> None:
    """``preexec_fn`` for a child that a test stops with SIGINT: SIGINT handled as from a
    terminal (a shell's background job, e.g. a CI step run with ``&``, would ignore it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def shared_data(*parts: str) -> Path:
    """A path under ../shared/data, skipping the test (with the reason) when absent."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"real fixture {path} is not here (../shared/data is absent)")
    return path


def frame_for(i: int, width: int = 64, height: int = 32) -> np.ndarray:
    """A deterministic, distinct gray frame (frame number encoded in it)."""
    rng = np.random.default_rng(i)
    image = rng.integers(0, 256, (height, width), dtype=np.uint8)
    image[0, :4] = np.frombuffer(int(i).to_bytes(4, "little"), np.uint8)
    return image


def write_clips(path: Path, *, clips: int = 3, frames: int = 25, width: int = 64, height: int = 32,
                period_ns: int = 100_000_000, pause_ns: int = 500_000_000, t0_ns: int = 1_000_000_000,
                odometry: bool = True, chunk_size: int = 1 << 20, image_format: str = "raw") -> dict:
    """Write a dataset of ``clips`` clips; returns what was written, for comparisons."""
    camera = Camera.from_hfov(width, height, 90.0)
    truth: dict = {"frames": {}, "commands": {}, "stamps": {}, "poses": {}}
    with DatasetWriter(path, camera=camera, source="test", chunk_size=chunk_size,
                       image_format=image_format) as writer:
        t = t0_ns
        for c in range(clips):
            name = f"c{c}"
            start = t
            imgs, cmds, stamps, poses = [], [], [], []
            for i in range(frames):
                k = c * frames + i
                forward, yaw = 0.3 + 0.01 * c, 0.05 * np.sin(k)
                writer.add_command(t - 20_000_000, forward, yaw)  # a command 20 ms before each frame
                image = frame_for(k, width, height)
                writer.add_frame(t, image)
                if odometry:
                    writer.add_odometry(t, 0.01 * k, -0.02 * k, 0.001 * k, forward, yaw)
                imgs.append(image)
                cmds.append((forward, yaw))
                stamps.append(t)
                poses.append((0.01 * k, -0.02 * k, 0.001 * k))
                t += period_ns
            if odometry:
                writer.add_goal(start, 3.0, 1.0 + c)
            writer.add_clip(name, start, t)
            truth["frames"][name] = np.stack(imgs)
            truth["commands"][name] = np.asarray(cmds)
            truth["stamps"][name] = np.asarray(stamps)
            truth["poses"][name] = np.asarray(poses)
            t += pause_ns
    truth["camera"] = camera
    return truth


def write_video(path: Path, frames: int = 30, fps: float = 10.0, size: tuple[int, int] = (160, 120),
                fourcc: str = "MJPG") -> list[np.ndarray]:
    """Write a colour video with OpenCV; returns the BGR frames written."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
    assert writer.isOpened(), f"OpenCV cannot write {fourcc}"
    written = []
    for i in range(frames):
        image = np.full((size[1], size[0], 3), 40, np.uint8)
        cv2.rectangle(image, (5 * i % size[0], 20), (5 * i % size[0] + 30, 80), (0, 200, 255), -1)
        writer.write(image)
        written.append(image)
    writer.release()
    return written


def write_commands_csv(path: Path, rows: list[tuple[float, float, float]], header: str = "time_s,forward_mps,yaw_radps") -> Path:
    path.write_text(header + "\n" + "".join(f"{t},{f},{y}\n" for t, f, y in rows))
    return path
