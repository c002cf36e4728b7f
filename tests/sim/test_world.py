"""World files: every built-in loads; bad files give one-line errors naming file and key."""

from __future__ import annotations

import math

import pytest

from imitgp.errors import WorldError
from imitgp.sim.world import load_world, world_names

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
                     "blocks", "textured-blocks", "corridor", "corridor-test"):
        assert expected in names
    for name in names:
        world = load_world(name)
        assert world.courses, name
        assert world.name == name


def test_incremental_bookshelves_share_courses_and_add_shelves():
    worlds = [load_world(n) for n in ("bookshelves-1", "bookshelves-2", "bookshelves")]
    assert [len(w.boxes) for w in worlds] == [1, 2, 3]
    assert worlds[0].courses == worlds[1].courses == worlds[2].courses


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
