"""Programs as data: JSON round trip, validation naming the node, printing, hashing."""

from __future__ import annotations

import json

import numpy as np
import pytest

from imitgp.errors import ProgramError
from imitgp.program.random import random_program
from imitgp.program.tree import Node, Program, node
from imitgp.kinds import Window


def reference_like() -> Program:
    windows = (Window(0.05, 0.45, 0.3, 0.9, "-", 1.5),)
    flow = node("horizontalProjection", node("hornSchunck", node("videoImage"), alpha2=2.0))
    return Program("command", {"command": node(
        "directMove", node("scalarConstant", value=30.0),
        node("windowsIntegralCompute", flow, alpha0=0.0, windows=windows))})


def test_json_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(7)
    for _ in range(30):
        program = random_program(rng, max_depth=7, extensions=True)
        text = json.dumps(program.to_json())
        again = Program.from_json(json.loads(text))
        assert again.hash == program.hash
        assert json.dumps(again.to_json()) == text
    path = program.save(tmp_path / "p.json")
    assert Program.load(path).to_json() == program.to_json()


def test_equal_subtrees_hash_equal_and_symbols_do_not_matter():
    a = node("gaussian", node("videoImage"), sigma=2.0)
    b = node("gaussian", node("videoImage"), sigma=2.0, symbol="SPATIAL_FILTER")
    c = node("gaussian", node("videoImage"), sigma=2.5)
    assert a.hash == b.hash and a == b and a.hash != c.hash


def test_printer_shows_the_indented_tree_with_parameters():
    text = reference_like().pretty()
    assert "structure: command" in text
    assert "├─ scalarConstant  value=30" in text
    assert "└─ windowsIntegralCompute  alpha0=0" in text
    assert "hornSchunck  alpha2=2" in text and "[- x0.05-0.45 y0.30-0.90 a1.5]" in text


def _bad(tree: dict) -> dict:
    data = reference_like().to_json()
    data["trees"]["command"] = tree
    return data


@pytest.mark.parametrize("tree,message", [
    ({"op": "directMove", "children": [{"op": "scalarConstant", "params": {"value": 1.0}},
                                       {"op": "gaussian", "params": {"sigma": 2.0},
                                        "children": [{"op": "videoImage"}]}]},
     "gaussian: input"),  # wrong type before range: gaussian gives IMAGE, not REAL
    ({"op": "directMove", "children": [{"op": "scalarConstant", "params": {"value": 1.0}},
                                       {"op": "windowsIntegralCompute",
                                        "params": {"alpha0": 0.0, "windows": []},
                                        "children": [{"op": "videoImage"}]}]},
     "windowsIntegralCompute: parameter windows must be a non-empty list"),
    ({"op": "directMove", "children": [{"op": "scalarConstant", "params": {"value": 1.0}},
                                       {"op": "windowsIntegralCompute",
                                        "params": {"alpha0": 0.0, "windows": [
                                            {"x1": 0.1, "x2": 0.2, "y1": 0, "y2": 1, "sign": "+",
                                             "alpha": 1}]},
                                        "children": [{"op": "gaussian", "params": {"sigma": 25.0},
                                                      "children": [{"op": "videoImage"}]}]}]},
     "command/directMove/1/windowsIntegralCompute/0/gaussian: parameter sigma = 25.0 is outside [0.0001, 20]"),
    ({"op": "directMove", "children": [{"op": "noSuchThing"}, {"op": "targetDistance"}]},
     "unknown primitive 'noSuchThing'"),
    ({"op": "directMove", "children": [{"op": "scalarConstant", "params": {"value": 1.0}}]},
     "directMove: takes 2 inputs (REAL, REAL), got 1"),
    ({"op": "scalarConstant", "params": {"value": 1.0}}, "the root must give COMMAND"),
])
def test_malformed_programs_name_the_node(tree, message):
    with pytest.raises(ProgramError) as error:
        Program.from_json(_bad(tree))
    if message == "gaussian: input":
        assert "input 1 must be REAL, but gaussian gives IMAGE" in str(error.value)
    else:
        assert message in str(error.value)


def test_load_refuses_non_json_and_other_formats(tmp_path):
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(ProgramError, match="not valid JSON"):
        Program.load(tmp_path / "x.json")
    (tmp_path / "y.json").write_text(json.dumps({"format": "something"}))
    with pytest.raises(ProgramError, match="not an imitgp program"):
        Program.load(tmp_path / "y.json")
    with pytest.raises(ProgramError, match="no such program file"):
        Program.load(tmp_path / "z.json")


def test_restricted_structure_checks_its_parts():
    detection = node("scalarThreshold", node("windowsIntegralCompute", node("sobel", node("videoImage"),
                                                                            orientation="V"),
                                             alpha0=0.0, windows=(Window(0, 0.5, 0, 1, "-", 1.0),)),
                     level=5.0)
    command = node("directMove", node("scalarConstant", value=20.0),
                   node("windowsIntegralCompute", node("previouslyFilteredImage"), alpha0=0.0,
                        windows=(Window(0, 0.5, 0, 1, "-", 1.0),)))
    program = Program("restricted", {"detection": detection, "command": command},
                      params={"goal_speed": 30.0, "goal_gain": 1.0})
    assert Program.from_json(program.to_json()).hash == program.hash
    with pytest.raises(ProgramError, match="needs goal_gain"):
        Program("restricted", {"detection": detection, "command": command}, params={"goal_speed": 30.0})
    with pytest.raises(ProgramError, match="needs the restricted structure"):
        Program("command", {"command": command})
    assert isinstance(detection, Node) and program.size == detection.size + command.size


def test_scaling_and_limits_round_trip_print_and_leave_the_hash_alone(tmp_path):
    plain = reference_like()
    fitted = plain.replace(scaling={"yaw": (0.5, -2.0)}, limits={"yaw": (-90.0, 90.0), "forward": (0.0, 60.0)})
    assert fitted.hash == plain.hash  # the genome is the same: scaling and limits are set around it
    again = Program.load(fitted.save(tmp_path / "p.json"))
    assert again.scaling == {"yaw": (0.5, -2.0)} and again.limits["forward"] == (0.0, 60.0)
    text = again.pretty()
    assert "yaw = 0.5 x tree - 2, bounded to [-90, 90] deg/s" in text
    assert "forward = bounded to [0, 60] cm/s" in text
    assert again.scale(10.0, 10.0) == (10.0, 3.0)
    assert again.bound(np.array([-5.0, 70.0]), 200.0)[0].tolist() == [0.0, 60.0]
    assert again.bound(1.0, 200.0)[1] == 90.0


@pytest.mark.parametrize("field,value,message", [
    ("scaling", {"spin": {"slope": 1, "offset": 0}}, "unknown output 'spin'"),
    ("scaling", {"yaw": {"slope": 1}}, "scaling lacks 'offset'"),
    ("scaling", {"yaw": {"slope": "x", "offset": 0}}, "must be two numbers"),
    ("limits", {"yaw": [5, -5]}, "lo < hi"),
    ("limits", {"yaw": [0, float("inf")]}, "finite"),
    ("limits", {"yaw": 3}, r"\[lo, hi\]"),
])
def test_bad_scaling_or_limits_are_named(field, value, message):
    data = reference_like().to_json()
    data[field] = value
    with pytest.raises(ProgramError, match=message):
        Program.from_json(data)
