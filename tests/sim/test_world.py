"""World files: every built-in loads; bad files give one-line errors naming file and key."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imitgp.errors import WorldError
from imitgp.sim.geometry import clearance
from imitgp.sim.world import load_world, world_names

ROOT = Path(__file__).resolve().parents[2]

GOOD = """
[world]
name = "tiny"
box_height = 1.0

[[walls]]
points = [[0, 0], [4, 0], [4, 3], [0, 3]]
closed = true

[[boxes]]
center = [2.0, 1.5]
size = [0.5, 0.5]

[[courses]]
name = "a"
start = [0.5, 0.5]
start_yaw_deg = 90
goal = [3.5, 2.5]
"""


def _write(tmp_path, text):
    path = tmp_path / "w.toml"
    path.write_text(text)
    return path


def test_builtin_worlds_load_with_courses():
    names = world_names()
    for expected in ("bookshelves", "bookshelves-1", "bookshelves-2", "bookshelves-test", "bookshelves-validation",
                     "bookshelves-rooms", "blocks", "textured-blocks", "corridor", "corridor-test"):
        assert expected in names
    for name in names:
        world = load_world(name)
        assert world.courses, name
        assert world.name == name


def test_incremental_bookshelves_share_courses_and_add_shelves():
    worlds = [load_world(n) for n in ("bookshelves-1", "bookshelves-2", "bookshelves")]
    assert [len(w.boxes) for w in worlds] == [1, 2, 3]
    assert worlds[0].courses == worlds[1].courses == worlds[2].courses


def test_bookshelves_rooms_is_what_its_script_writes_and_keeps_the_learning_room(tmp_path):
    """The shipped bookshelves-rooms is reproducible by the command its header names, its
    first room is the bookshelves room with courses a-d, and every drawn course's straight
    line meets a bookshelf (so it has something to avoid)."""
    out = tmp_path / "rooms.toml"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "draw_learning_rooms.py"), "--seed", "1",
                    "--out", str(out)], check=True, capture_output=True, timeout=300)
    shipped = (ROOT / "imitgp" / "sim" / "worlds" / "bookshelves-rooms.toml").read_text()
    assert out.read_text() == shipped
    assert "--seed 1" in shipped.splitlines()[0]
    rooms, original = load_world("bookshelves-rooms"), load_world("bookshelves")
    assert rooms.boxes[:3] == original.boxes
    assert rooms.courses[:4] == original.courses
    assert [c.name for c in rooms.courses[4:]] == ["e", "f", "g", "h"]
    _, boxes, _, _ = rooms.segments()
    for course in rooms.courses[4:]:
        (sx, sy, _), (gx, gy) = course.start, course.goal
        line = np.linspace((sx, sy), (gx, gy), 400)
        assert min(clearance(boxes, x, y) for x, y in line) < 0.15, course.name


def test_good_file_parses_units(tmp_path):
    world = load_world(_write(tmp_path, GOOD))
    course = world.course("a")
    assert course.start[:2] == (0.5, 0.5)
    assert math.isclose(course.start[2], math.pi / 2)
    walls, boxes, _, _ = world.segments()
    assert walls.shape == (4, 4) and boxes.shape == (4, 4)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda t: t.replace("box_height", "box_heigth"), ["w.toml", "box_heigth", "did you mean box_height"]),
        (lambda t: t.replace('start = [0.5, 0.5]', 'start = [0.5]'), ["w.toml", "course 'a'", "start"]),
        (lambda t: t.replace('start = [0.5, 0.5]', 'start = [2.0, 1.5]'), ["w.toml", "inside an obstacle"]),
        (lambda t: t.replace("closed = true", 'closed = true\ntexture = "marble"'), ["texture", "marble"]),
        (lambda t: t.replace("box_height = 1.0", 'box_height = "tall"'), ["box_height", "number"]),
        (lambda t: t.replace("box_height = 1.0", "box_height = 0.1"), ["box_height", "camera"]),
        (lambda t: t.replace("[[walls]]", "[[wall]]"), ["wall", "not a key"]),
        (lambda t: t + "\n[[courses]]\nname = \"a\"\nstart = [1, 1]\ngoal = [3, 1]\n", ["'a'", "twice"]),
        (lambda t: t + "\n[world\n", ["w.toml", "TOML"]),
    ],
)
def test_bad_world_files_give_one_line_errors(tmp_path, change, words):
    with pytest.raises(WorldError) as info:
        load_world(_write(tmp_path, change(GOOD)))
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message


def test_unknown_builtin_and_missing_file_and_course():
    with pytest.raises(WorldError, match="did you mean corridor"):
        load_world("coridor")
    with pytest.raises(WorldError, match="does not exist"):
        load_world("no/such/world.toml")
    with pytest.raises(WorldError, match="no course 'zz'"):
        load_world("bookshelves").course("zz")
