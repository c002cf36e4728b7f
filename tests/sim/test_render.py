"""Map and view pictures, and the ``imitgp sim render`` command."""

from __future__ import annotations

import cv2
import numpy as np
from typer.testing import CliRunner

from imitgp.cli.sim import app
from imitgp.sim.render import render_map, render_view


def test_render_map_and_view_write_pngs(tmp_path):
    m = render_map("bookshelves", tmp_path / "map.png", expert=True)
    v = render_view("bookshelves", "a", tmp_path / "view.png")
    assert m.ndim == 3 and m.shape[0] > 300
    assert v.shape == (160, 320)
    back = cv2.imread(str(tmp_path / "view.png"), cv2.IMREAD_GRAYSCALE)
    assert np.array_equal(back, v)


def test_cli_sim_render(tmp_path):
    result = CliRunner().invoke(app, ["render", "corridor", "--map", str(tmp_path / "m.png"),
                                      "--view", str(tmp_path / "v.png"), "--course", "c03"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "m.png").exists() and (tmp_path / "v.png").exists()
