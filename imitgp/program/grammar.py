"""Grammars as data files: non-terminals, rules with probabilities (Table 2), checks.

A grammar file (TOML; the shipped ones are ``imitgp/program/grammars/*.toml``, named
``command``, ``free``... in recipes, see :mod:`imitgp.program.shipped`) lists, per non-terminal, its
rules and their selection probabilities. A rule is one of:

``videoImage``
    a primitive with no inputs (a terminal of the tree);
``add(REAL, REAL)``
    a primitive applied to non-terminals;
``SPATIAL_FILTER(IMAGE)``
    a *class* non-terminal applied to non-terminals: the class's own rules name
    the primitives (``gaussian``, ``laplacian``...) and how likely each is; each
    must take those inputs.
``COMMAND``
    another non-terminal (a chain rule, e.g. ``START -> COMMAND``).

Loading checks that the probabilities of every non-terminal sum to 1, every
primitive is known (and extensions are allowed only when the file says
``extensions = true``), every rule is type-correct, and every non-terminal can
terminate within the depth bound; errors name the file, the line and the rule.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from imitgp.errors import GrammarError
from imitgp.kinds import Kind
from imitgp.program import shipped
from imitgp.registry import Primitive, get

__all__ = ["KIND_OF_SYMBOL", "Grammar", "Rule", "load_grammar"]

_TOLERANCE = 1e-6
_RULE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\((.*)\))?\s*$")

# The value types that non-terminal names stand for (others: classes or chains).
KIND_OF_SYMBOL = {"IMAGE": Kind.IMAGE, "OPTICAL_FLOW": Kind.FLOW, "FLOW": Kind.FLOW, "REAL": Kind.REAL,
                  "BOOL": Kind.BOOL, "COMMAND": Kind.COMMAND}


@dataclass(frozen=True)
class Rule:
    """One production: ``head -> text`` with probability ``p``.

    Attributes
    ----------
    head : str
        The non-terminal it rewrites.
    p : float
        Selection probability among ``head``'s rules.
    name : str
        A primitive, a class non-terminal, or (chain) a non-terminal.
    args : tuple of str
        The non-terminals the primitive or class is applied to.
    form : {'primitive', 'class', 'chain'}
    line : int
        Line in the grammar file (for errors).
    """

    head: str
    p: float
    name: str
    args: tuple[str, ...]
    form: str
    line: int

    @property
    def text(self) -> str:
        return f"{self.name}({', '.join(self.args)})" if self.args else self.name


class Grammar:
    """A checked grammar. Use :func:`load_grammar`."""

    def __init__(self, name: str, start: str, rules: dict[str, list[Rule]], *, source: str,
                 description: str = "", extensions: bool = False) -> None:
        self.name = name
        self.start = start
        self.rules = rules
        self.source = source
        self.description = description
        self.extensions = extensions
        self._check()

    # -- structure ------------------------------------------------------------------------

    @cached_property
    def classes(self) -> set[str]:
        """Non-terminals used as classes of primitives (``SPATIAL_FILTER(IMAGE)``)."""
        return {r.name for rules in self.rules.values() for r in rules if r.form == "class"}

    def kind_of(self, symbol: str) -> Kind:
        """The value type a (non-class) non-terminal derives."""
        return self._kinds[symbol]

    def min_depth(self, symbol: str) -> int:
        """The smallest tree depth (in primitive nodes) a non-terminal can derive."""
        return self._depth[symbol]

    def rule_depth(self, rule: Rule) -> int:
        """The smallest depth a rule can derive."""
        if rule.form == "chain":
            return self._depth.get(rule.name, math.inf)  # type: ignore[return-value]
        return 1 + max((self._depth.get(a, math.inf) for a in rule.args), default=0)  # type: ignore[return-value]

    def primitives_of(self, rule: Rule) -> list[tuple[Primitive, float]]:
        """The primitives a rule can produce, with their probability within the rule."""
        if rule.form == "primitive":
            return [(get(rule.name), 1.0)]
        return [(get(r.name), r.p) for r in self.rules[rule.name]]

    def uses(self) -> set[str]:
        """Every primitive the grammar can produce."""
        return {r.name for rules in self.rules.values() for r in rules if r.form == "primitive"}

    # -- checks ---------------------------------------------------------------------------

    def _error(self, rule: Rule | None, message: str) -> GrammarError:
        where = f"{self.source}" + (f":{rule.line}: {rule.head} -> {rule.text}" if rule else "")
        return GrammarError(f"{where}: {message}")

    def _check(self) -> None:
        if self.start not in self.rules:
            raise GrammarError(f"{self.source}: the start symbol {self.start!r} has no rules")
        for head, rules in self.rules.items():
            if not rules:
                raise GrammarError(f"{self.source}: {head} has no rules")
            total = sum(r.p for r in rules)
            if abs(total - 1.0) > _TOLERANCE:
                raise self._error(rules[0], f"the probabilities of {head} sum to {total:.6g}, not 1")
            for rule in rules:
                if not rule.p > 0:
                    raise self._error(rule, f"probability {rule.p} must be positive")
        for rules in self.rules.values():
            for rule in rules:
                self._check_names(rule)
        self._kinds = self._infer_kinds()
        for rules in self.rules.values():
            for rule in rules:
                self._check_types(rule)
        self._depth = self._min_depths()
        # Report a non-terminal whose own rules loop before the chains that lead to it.
        def blame(h: str) -> tuple[bool, bool]:  # self-recursive heads first, chains last
            return (not any(h in r.args for r in self.rules[h]), all(r.form == "chain" for r in self.rules[h]))

        for head in sorted(self.rules, key=blame):
            if head not in self.classes and not math.isfinite(self._depth[head]):
                raise self._error(self.rules[head][0], f"{head} can never terminate: every rule "
                                                       "leads back to itself")

    def _check_names(self, rule: Rule) -> None:
        for arg in rule.args:
            if arg not in self.rules:
                raise self._error(rule, f"{arg} is not a non-terminal of this grammar")
        if rule.form == "primitive":
            try:
                spec = get(rule.name)
            except KeyError:
                raise self._error(rule, f"unknown primitive {rule.name!r} (see `imitgp primitives`)") from None
            if spec.extension and not self.extensions:
                raise self._error(rule, f"{rule.name} is beyond the paper; set extensions = true to use it")

    def _infer_kinds(self) -> dict[str, Kind]:
        kinds: dict[str, Kind] = {}
        for head, rules in self.rules.items():
            if head in self.classes:
                continue
            found = {self._rule_kind(r, kinds) for r in rules} - {None}
            if len(found) > 1:
                # Name the rule that disagrees: with the head's conventional type, else the first rule's.
                expected = KIND_OF_SYMBOL.get(head) or next(
                    k for k in (self._rule_kind(r, kinds) for r in rules) if k is not None)
                odd = next(r for r in rules if self._rule_kind(r, kinds) not in (None, expected))
                raise self._error(odd, f"gives {self._rule_kind(odd, kinds).value}, but the other rules of "
                                       f"{head} give {expected.value}")
        # Chains (START -> COMMAND) take the type of what they lead to: resolve to a fixpoint.
        for _ in range(len(self.rules) + 1):
            for head, rules in self.rules.items():
                if head in self.classes or head in kinds:
                    continue
                found = {self._rule_kind(r, kinds) for r in rules} - {None}
                if len(found) == 1:
                    kinds[head] = found.pop()
        for head in self.rules:
            if head not in self.classes and head not in kinds:
                raise self._error(self.rules[head][0], f"the type of {head} cannot be told")
        return kinds

    def _rule_kind(self, rule: Rule, kinds: dict[str, Kind]) -> Kind | None:
        if rule.form == "primitive":
            return get(rule.name).returns
        if rule.form == "class":
            returns = {get(r.name).returns for r in self.rules[rule.name]}
            return returns.pop() if len(returns) == 1 else None
        return kinds.get(rule.name)

    def _check_types(self, rule: Rule) -> None:
        if rule.head in self.classes:
            if rule.form != "primitive" or rule.args:
                raise self._error(rule, f"a class's rules name primitives only ({rule.head} is used "
                                        f"as a class, e.g. {rule.head}(IMAGE))")
            return
        want = [self._kinds[a] for a in rule.args]
        for spec, _ in self.primitives_of(rule) if rule.form != "chain" else []:
            if list(spec.inputs) != want:
                raise self._error(rule, f"{spec.name} takes ({', '.join(k.value for k in spec.inputs)}), "
                                        f"not ({', '.join(k.value for k in want)})")
            if spec.returns is not self._kinds[rule.head]:
                raise self._error(rule, f"{spec.name} gives {spec.returns.value}, but {rule.head} is "
                                        f"{self._kinds[rule.head].value}")
        if rule.form == "chain" and rule.name in self.classes:
            raise self._error(rule, f"{rule.name} is a class; apply it, e.g. {rule.name}(IMAGE)")

    def _min_depths(self) -> dict[str, float]:
        depth: dict[str, float] = {head: math.inf for head in self.rules}
        changed = True
        while changed:
            changed = False
            for head, rules in self.rules.items():
                if head in self.classes:
                    continue
                best = min(self._rule_min(r, depth) for r in rules)
                if best < depth[head]:
                    depth[head], changed = best, True
        return depth

    @staticmethod
    def _rule_min(rule: Rule, depth: dict[str, float]) -> float:
        if rule.form == "chain":
            return depth[rule.name]
        return 1 + max((depth[a] for a in rule.args), default=0)

    def check_depth(self, max_depth: int) -> None:
        """Refuse a depth bound the start symbol cannot fit in."""
        need = self._depth[self.start]
        if need > max_depth:
            raise GrammarError(f"{self.source}: {self.start} needs depth {need}, more than the "
                               f"bound {max_depth}")

    def __repr__(self) -> str:
        return f"Grammar({self.name!r}, {sum(len(r) for r in self.rules.values())} rules)"


def _parse_rule(head: str, entry: object, text: str, source: str, nonterminals: set[str]) -> Rule:
    line = _line_of(text, head, entry)
    if not isinstance(entry, dict) or set(entry) != {"p", "rule"}:
        raise GrammarError(f"{source}:{line}: {head}: each rule is {{ p = <probability>, rule = \"...\" }}, "
                           f"got {entry!r}")
    p, rule_text = entry["p"], entry["rule"]
    if isinstance(p, bool) or not isinstance(p, (int, float)) or not isinstance(rule_text, str):
        raise GrammarError(f"{source}:{line}: {head}: p must be a number and rule a string")
    match = _RULE.match(rule_text)
    if not match:
        raise GrammarError(f"{source}:{line}: {head} -> {rule_text}: not NAME or NAME(ARG, ...)")
    name, args_text = match.group(1), match.group(2)
    args = tuple(a.strip() for a in args_text.split(",")) if args_text and args_text.strip() else ()
    if any(not a for a in args):
        raise GrammarError(f"{source}:{line}: {head} -> {rule_text}: an empty argument")
    if name in nonterminals:
        form = "class" if args else "chain"
    else:
        form = "primitive"
    return Rule(head, float(p), name, args, form, line)


def _line_of(text: str, head: str, entry: object) -> int:
    """Best-effort line number of a rule in the file (tomllib gives none)."""
    lines = text.splitlines()
    start = next((i for i, line in enumerate(lines) if re.match(rf"^\s*{re.escape(head)}\s*=", line)), 0)
    if isinstance(entry, dict) and isinstance(entry.get("rule"), str):
        needle = f'"{entry["rule"]}"'
        for i in range(start, len(lines)):
            if needle in lines[i]:
                return i + 1
    return start + 1


def load_grammar(path_or_name: str | os.PathLike) -> Grammar:
    """Load and check a grammar file, or a shipped one by name (``command``, ``free``...).

    Raises
    ------
    GrammarError
        With the file, line and rule of the first problem.
    """
    try:
        text, where = shipped.read_text(path_or_name, "grammar")
    except ValueError as error:
        raise GrammarError(str(error)) from None
    path = Path(path_or_name)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise GrammarError(f"{where}: not valid TOML ({error})") from None
    unknown = set(data) - {"name", "description", "start", "extensions", "rules"}
    if unknown:
        raise GrammarError(f"{where}: unknown key {sorted(unknown)[0]!r} (keys: name, description, start, "
                           "extensions, rules)")
    rules_data = data.get("rules")
    if not isinstance(rules_data, dict) or not rules_data:
        raise GrammarError(f"{where}: needs a [rules] table")
    heads = set(rules_data)  # names that are non-terminals (classes or chains); the rest primitives
    rules: dict[str, list[Rule]] = {}
    for head, entries in rules_data.items():
        if not isinstance(entries, list):
            raise GrammarError(f"{where}:{_line_of(text, head, None)}: {head} must be a list of rules")
        rules[head] = [_parse_rule(head, e, text, where, heads) for e in entries]
    start = data.get("start", "START")
    return Grammar(str(data.get("name", path.stem)), start, rules, source=where,
                   description=str(data.get("description", "")), extensions=bool(data.get("extensions", False)))
