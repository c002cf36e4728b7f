"""A generated dataset whose yaw is a known function of the image, and tiny recipes on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imitgp.data import Camera, DatasetWriter

GAIN = 0.4  # deg/s of yaw per gray level of left-minus-right brightness


def write_balance_dataset(path: Path, *, clips: int = 8, frames: int = 10, seed: int = 0,
                          following: set[int] | None = None) -> Path:
    """Frames whose left and right halves have their own brightness; yaw = GAIN (L - R) deg/s
    (with ``following``: only on those clips; on the others a steady 10 deg/s with a
    wandering hand, so that a line fitted to all of them does not carry over)."""
    rng = np.random.default_rng(seed)
    camera = Camera.from_hfov(32, 16, 90.0)
    with DatasetWriter(path, camera=camera, source="test: brightness balance") as writer:
        t = 0
        for c in range(clips):
            start = t
            left, right = rng.uniform(40, 200, 2)
            for _ in range(frames):
                left = np.clip(left + rng.normal(0, 8), 0, 255)
                right = np.clip(right + rng.normal(0, 8), 0, 255)
                image = np.empty((16, 32), np.uint8)
                image[:, :16], image[:, 16:] = round(left), round(right)
                image = np.clip(image + rng.integers(-3, 4, image.shape), 0, 255).astype(np.uint8)
                yaw_degps = GAIN * (image[:, :16].mean() - image[:, 16:].mean())
                if following is not None and c not in following:
                    yaw_degps = 10.0 + rng.normal(0, 2)
                writer.add_command(t, 0.3, np.radians(yaw_degps))
                writer.add_frame(t, image)
                t += 100_000_000
            writer.add_clip(f"b{c}", start, t)
            t += 500_000_000
    return path


RECIPE = """
name = "tiny"
[dataset]
path = "{dataset}"
validation = 0.25
[structure]
kind = "command"
max_depth = 6
max_size = 20
[evolution]
islands = 2
population = {population}
generations = {generations}
migration_interval = 3
migrants = 2
parameter_mutation = {param}
seed = {seed}
[objectives]
size = {size}
[executor]
kind = "{executor}"
workers = {workers}
"""


@pytest.fixture
def balance_dataset(tmp_path_factory) -> Path:
    return write_balance_dataset(tmp_path_factory.mktemp("data") / "balance.mcap")


def write_recipe(directory: Path, dataset: Path, *, generations: int = 6, seed: int = 3, executor: str = "serial",
                 workers: int = 1, size: bool = False, name: str = "tiny.toml", param: float = 0.2, population: int = 16) -> Path:
    path = directory / name
    path.write_text(RECIPE.format(dataset=dataset, generations=generations, seed=seed, executor=executor,
                                  workers=workers, size=str(size).lower(), param=param, population=population))
    return path
