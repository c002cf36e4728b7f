"""Grammars as data: the shipped ones load; mistakes name the file, line and rule."""

from __future__ import annotations

import numpy as np
import pytest

from imitgp.errors import GrammarError
from imitgp.program.grammar import load_grammar
from imitgp.program.operators import generate
from imitgp.program.tree import walk
from imitgp.kinds import Kind


@pytest.mark.parametrize("name", ["command", "restricted-command", "restricted-detection", "free",
                                  "command-morphology", "restricted-detection-symmetric"])
def test_shipped_grammars_load(name):
    grammar = load_grammar(name)
    assert grammar.min_depth(grammar.start) >= 2
    root = generate(grammar, np.random.default_rng(0), max_depth=8)
    assert root.primitive.returns is (Kind.BOOL if "detection" in name else Kind.COMMAND)


def test_table_2_probabilities_are_the_papers():
    grammar = load_grammar("restricted-command")
    real = {r.text: r.p for r in grammar.rules["REAL"]}
    assert real["windowsIntegralCompute(IMAGE)"] == 0.5 and real["scalarConstant"] == 0.15
    image = {r.text: r.p for r in grammar.rules["IMAGE"]}
    assert image == {"videoImage": 0.3, "previouslyFilteredImage": 0.3, "SPATIAL_FILTER(IMAGE)": 0.25,
                     "PROJECTION(OPTICAL_FLOW)": 0.1, "TEMPORAL_FILTER(IMAGE)": 0.05}
    assert grammar.kind_of("OPTICAL_FLOW") is Kind.FLOW


def test_detection_grammar_has_no_constants_or_binary_operators():
    used = load_grammar("restricted-detection").uses()
    assert {"scalarThreshold", "not", "windowsIntegralCompute"} <= used
    assert not used & {"scalarConstant", "add", "subtract", "multiply", "divide", "directMove"}


def test_symmetric_detection_grammar_is_the_papers_with_summed_window_pairs():
    paper, symmetric = load_grammar("restricted-detection"), load_grammar("restricted-detection-symmetric")
    assert symmetric.uses() == paper.uses() - {"windowsIntegralCompute"} | {"symmetricWindowsIntegral"}
    rng = np.random.default_rng(4)
    for _ in range(100):
        for _, node in walk(generate(symmetric, rng, max_depth=6), ""):
            if node.op == "symmetricWindowsIntegral":
                assert {w.sign for w in node.params["windows"]} == {"+"}


def test_generation_follows_the_rule_probabilities():
    grammar = load_grammar("restricted-command")
    rng = np.random.default_rng(1)
    counts = {"windowsIntegralCompute": 0, "scalarConstant": 0}
    for _ in range(3000):
        op = generate(grammar, rng, max_depth=3, symbol="REAL").op
        if op in counts:
            counts[op] += 1
    # depth 3 allows all REAL rules; windows : constant = 0.5 : 0.15
    assert counts["windowsIntegralCompute"] / counts["scalarConstant"] == pytest.approx(0.5 / 0.15, rel=0.15)


def test_depth_bound_is_respected():
    grammar = load_grammar("command")
    rng = np.random.default_rng(2)
    assert max(generate(grammar, rng, max_depth=4).depth for _ in range(300)) <= 4


def _grammar(tmp_path, body: str):
    path = tmp_path / "g.toml"
    path.write_text('name = "t"\nstart = "START"\n\n[rules]\nSTART = [{ p = 1.0, rule = "COMMAND" }]\n'
                    'COMMAND = [{ p = 1.0, rule = "directMove(REAL, REAL)" }]\n' + body)
    return path


@pytest.mark.parametrize("body,message", [
    ('REAL = [\n  { p = 0.5, rule = "scalarConstant" },\n  { p = 0.4, rule = "add(REAL, REAL)" },\n]\n',
     r"g.toml:8: REAL -> scalarConstant: the probabilities of REAL sum to 0.9, not 1"),
    ('REAL = [\n  { p = 0.5, rule = "scalarConstant" },\n  { p = 0.5, rule = "gausian(IMAGE)" },\n]\n'
     'IMAGE = [{ p = 1.0, rule = "videoImage" }]\n',
     r"g.toml:9: REAL -> gausian\(IMAGE\): unknown primitive 'gausian'"),
    ('REAL = [\n  { p = 0.5, rule = "scalarConstant" },\n  { p = 0.5, rule = "gaussian(IMAGE)" },\n]\n'
     'IMAGE = [{ p = 1.0, rule = "videoImage" }]\n',
     r"g.toml:9: REAL -> gaussian\(IMAGE\): gives IMAGE, but the other rules of REAL give REAL"),
    ('REAL = [{ p = 1.0, rule = "add(REAL, REAL)" }]\n', r"REAL can never terminate"),
    ('REAL = [{ p = 1.0, rule = "windowsIntegralCompute(PICTURE)" }]\n',
     r"PICTURE is not a non-terminal of this grammar"),
    ('REAL = [{ p = 1.0, rule = "windowsIntegralCompute(IMAGE)" }]\nIMAGE = [\n'
     '  { p = 0.5, rule = "videoImage" },\n  { p = 0.5, rule = "dilation(IMAGE)" },\n]\n',
     r"dilation is beyond the paper; set extensions = true"),
    ('REAL = [{ p = 1.0, rule = "add(REAL)" }, ]\n', r"add takes \(REAL, REAL\), not \(REAL\)"),
])
def test_grammar_mistakes_name_file_line_and_rule(tmp_path, body, message):
    with pytest.raises(GrammarError, match=message):
        load_grammar(_grammar(tmp_path, body))


def test_missing_grammar_lists_the_shipped_ones(tmp_path):
    with pytest.raises(GrammarError, match="shipped grammars: command, command-morphology"):
        load_grammar("nonesuch")
    assert load_grammar("command").name == "command"  # shipped inside the package, found by name
