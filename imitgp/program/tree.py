"""Programs as data: typed trees of primitive calls, controller structures, JSON.

A :class:`Node` is an operation (a registered primitive's name), its parameters
and its children; it may remember the grammar non-terminal it derives from (the
GP operators use it). A :class:`Program` groups the trees of a controller
structure (:mod:`imitgp.program.structures`: ``command``, ``free``, ``restricted``).

JSON (``best.json``) has a format version and loads back exactly; loading checks
every node (known primitive, children of the right types, parameters in range) and
names the node and parameter that is wrong.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from imitgp import registry as _registry
from imitgp.errors import ProgramError
from imitgp.program.structures import GOAL_MAX_YAW, GOAL_PARAMS, OUTPUTS, STRUCTURES, Structure, get_structure

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GOAL_MAX_YAW",
    "GOAL_PARAMS",
    "OUTPUTS",
    "STRUCTURES",
    "Node",
    "Program",
    "filtered_image_node",
    "node",
    "replace_at",
    "walk",
]

FORMAT_NAME = "imitgp-program"
FORMAT_VERSION = 1
MAX_DEPTH = 100  # levels a program file may nest: far beyond any recipe's max_depth


@dataclass(frozen=True, eq=False)
class Node:
    """One primitive call in a tree.

    Attributes
    ----------
    op : str
        The primitive's registered name.
    params : mapping
        Parameter values (window pairs as tuples of :class:`~imitgp.kinds.Window`).
    children : tuple of Node
        Inputs, in the primitive's order.
    symbol : str, optional
        The grammar non-terminal this node derives from.
    """

    op: str
    params: Mapping[str, Any] = field(default_factory=dict)
    children: tuple[Node, ...] = ()
    symbol: str | None = None

    def __post_init__(self) -> None:
        params = dict(self.params)
        if _registry.known(self.op):
            spec = _registry.get(self.op)
            params = {k: spec.params[k].normalize(v) if k in spec.params else v for k, v in params.items()}
        object.__setattr__(self, "params", MappingProxyType(params))
        object.__setattr__(self, "children", tuple(self.children))

    @property
    def primitive(self) -> _registry.Primitive:
        return _registry.get(self.op)

    @cached_property
    def hash(self) -> str:
        """Canonical hash of the subtree: op, parameters and children (not the symbol)."""
        spec = self.primitive
        params = {name: spec.params[name].to_json(value) if name in spec.params else value
                  for name, value in sorted(self.params.items())}
        text = json.dumps([self.op, params, [c.hash for c in self.children]], sort_keys=True,
                          separators=(",", ":"))
        return hashlib.blake2b(text.encode(), digest_size=12).hexdigest()

    @cached_property
    def reads_filtered(self) -> bool:
        """Whether the subtree reads ``previouslyFilteredImage`` (its value then depends on
        the detection tree too, not on the subtree alone)."""
        return (_registry.known(self.op) and self.primitive.reads_filtered) or \
            any(c.reads_filtered for c in self.children)

    @cached_property
    def size(self) -> int:
        return 1 + sum(c.size for c in self.children)

    @cached_property
    def depth(self) -> int:
        return 1 + max((c.depth for c in self.children), default=0)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Node) and self.hash == other.hash

    def __hash__(self) -> int:
        return hash(self.hash)

    # -- JSON -----------------------------------------------------------------------------

    def to_json(self) -> dict:
        spec = self.primitive
        out: dict[str, Any] = {"op": self.op}
        if self.params:
            out["params"] = {name: spec.params[name].to_json(value) for name, value in self.params.items()}
        if self.children:
            out["children"] = [c.to_json() for c in self.children]
        if self.symbol:
            out["symbol"] = self.symbol
        return out

    @classmethod
    def from_json(cls, data: Any, where: str = "tree", depth: int = 1) -> Node:
        """Build and check a tree; ProgramError names the node (path) and the problem."""
        if depth > MAX_DEPTH:
            raise ProgramError(f"{where.split('/')[0]}: the tree is nested too deep (more than {MAX_DEPTH} levels)")
        if not isinstance(data, dict) or not isinstance(data.get("op"), str):
            raise ProgramError(f"{where}: a node must be an object with an 'op' string, got {_short(data)}")
        op = data["op"]
        try:
            spec = _registry.get(op)
        except KeyError:
            raise ProgramError(f"{where}: unknown primitive {op!r}") from None
        here = f"{where}/{op}"
        unknown = set(data) - {"op", "params", "children", "symbol"}
        if unknown:
            raise ProgramError(f"{here}: unknown field {sorted(unknown)[0]!r}")
        raw = data.get("params", {})
        if not isinstance(raw, dict):
            raise ProgramError(f"{here}: params must be an object")
        params = {}
        for name, value in raw.items():
            try:
                params[name] = spec.params[name].from_json(value) if name in spec.params else value
            except ValueError as why:
                raise ProgramError(f"{here}: parameter {name}: {why}") from None
        problem = spec.check_params(params)
        if problem:
            raise ProgramError(f"{here}: {problem}")
        children_data = data.get("children", [])
        if not isinstance(children_data, list):
            raise ProgramError(f"{here}: children must be a list")
        if len(children_data) != len(spec.inputs):
            raise ProgramError(f"{here}: takes {len(spec.inputs)} inputs "
                               f"({', '.join(k.value for k in spec.inputs) or 'none'}), got {len(children_data)}")
        children = tuple(cls.from_json(child, f"{here}/{i}", depth + 1) for i, child in enumerate(children_data))
        for i, (child, kind) in enumerate(zip(children, spec.inputs)):
            if child.primitive.returns is not kind:
                raise ProgramError(f"{here}: input {i} must be {kind.value}, but {child.op} gives "
                                   f"{child.primitive.returns.value}")
        symbol = data.get("symbol")
        if symbol is not None and not isinstance(symbol, str):
            raise ProgramError(f"{here}: symbol must be a string")
        return cls(op, params, children, symbol)

    # -- printing -------------------------------------------------------------------------

    def label(self) -> str:
        """``op  name=value ...`` with short numbers (the printer's and the viewer's label)."""
        parts = [self.op]
        for name, value in self.params.items():
            parts.append(f"{name}={_format_value(value)}")
        return "  ".join(parts)

    def pretty(self) -> str:
        """The subtree as indented lines."""
        lines = [self.label()]
        for i, child in enumerate(self.children):
            last = i == len(self.children) - 1
            sub = child.pretty().splitlines()
            lines.append(("└─ " if last else "├─ ") + sub[0])
            lines.extend(("   " if last else "│  ") + line for line in sub[1:])
        return "\n".join(lines)


def _check_camera(camera: Any) -> None:
    """A program's camera is None or what ``Camera.to_dict`` writes (sizes 1..MAX_SIDE)."""
    if camera is None:
        return
    from imitgp.data.camera import Camera

    if not isinstance(camera, Mapping):
        raise ProgramError(f"camera: must be an object (width, height, fx, fy, cx, cy), got {_short(camera)}")
    try:
        Camera.from_dict(camera)
    except KeyError as missing:
        raise ProgramError(f"camera: lacks {missing} (width, height, fx, fy, cx, cy)") from None
    except (TypeError, ValueError) as why:
        raise ProgramError(f"camera: {why}") from None


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict:
    """A JSON object, refusing a key given twice (json keeps the last one silently)."""
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"key {key!r} is given twice")
        out[key] = value
    return out


def node(op: str, *children: Node, symbol: str | None = None, **params: Any) -> Node:
    """Shorthand to build a node: ``node("gaussian", node("videoImage"), sigma=2.0)``."""
    return Node(op, params, children, symbol)


def walk(root: Node, prefix: str) -> Iterator[tuple[str, Node]]:
    """Pre-order ``(path, node)``; paths like ``command/directMove/0_windowsIntegralCompute``."""
    stack = [(f"{prefix}/{root.op}", root)]
    while stack:
        path, current = stack.pop()
        yield path, current
        for i in reversed(range(len(current.children))):
            child = current.children[i]
            stack.append((f"{path}/{i}_{child.op}", child))


def replace_at(tree: Node, path: tuple[int, ...], new: Node) -> Node:
    """``tree`` with the subtree at ``path`` (child indices from the root) replaced by ``new``."""
    if not path:
        return new
    children = list(tree.children)
    children[path[0]] = replace_at(children[path[0]], path[1:], new)
    return Node(tree.op, tree.params, tuple(children), tree.symbol)


def filtered_image_node(detection: Node) -> Node | None:
    """The image the detection tree integrates: the input of its first window integral."""
    for _, current in walk(detection, ""):
        if current.primitive.integrates_windows:
            return current.children[0]
    return None


def _pairs(values: Mapping[str, Any], what: str, *, bounds: bool) -> dict[str, tuple[float, float]]:
    """Checked ``{output: (a, b)}`` for scaling (slope, offset) or limits (lo < hi)."""
    out = {}
    for output, pair in dict(values).items():
        if output not in OUTPUTS:
            raise ProgramError(f"{what}: unknown output {output!r} (outputs: {', '.join(OUTPUTS)})")
        try:
            a, b = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise ProgramError(f"{what}: {output} must be two numbers, got {pair!r}") from None
        if any(isinstance(v, bool) for v in pair) or not (math.isfinite(a) and math.isfinite(b)):
            raise ProgramError(f"{what}: {output} must be two finite numbers, got {pair!r}")
        if bounds and not a < b:
            raise ProgramError(f"{what}: {output} must be [lo, hi] with lo < hi, got {pair!r}")
        out[output] = (a, b)
    return out


def _affine(value: Any, pair: tuple[float, float] | None) -> Any:
    if pair is None:
        return value
    return np.add(np.multiply(value, pair[0]), pair[1])


def _clip(value: Any, pair: tuple[float, float] | None) -> Any:
    if pair is None:
        return value
    return np.clip(value, pair[0], pair[1])


def _format_value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, tuple):  # window pairs
        return "[" + "; ".join(
            f"{w.sign} x{min(w.x1, w.x2):.2f}-{max(w.x1, w.x2):.2f} y{min(w.y1, w.y2):.2f}-"
            f"{max(w.y1, w.y2):.2f} a{w.alpha:.3g}" for w in value) + "]"
    return str(value)


def _short(data: Any) -> str:
    text = json.dumps(data) if not isinstance(data, str) else repr(data)
    return text if len(text) < 60 else text[:57] + "..."


@dataclass(frozen=True, eq=False)
class Program:
    """A controller: its structure's trees, structure parameters and bookkeeping.

    Attributes
    ----------
    structure : {'command', 'free', 'restricted'}
    trees : mapping of str to Node
        ``command`` (and ``detection`` for ``restricted``).
    params : mapping
        The restricted structure's go-to-goal parameters (:data:`GOAL_PARAMS`).
    grammar : str, optional
        The grammar the program was generated with.
    camera : dict, optional
        The camera the program was evolved for (``Camera.to_dict()``).
    objectives, provenance : dict
        Scores and where the program comes from (run, generation, dataset).
    scaling : mapping of output to (slope, offset)
        Linear scaling of the command tree's outputs (``forward``, ``yaw``; Keijzer 2003):
        ``slope * tree + offset``, fitted by least squares on the training clips when the
        recipe asks for it. Absent outputs are not scaled.
    limits : mapping of output to (lo, hi)
        The robot's command limits (cm/s, deg/s): every command is clipped to them, in
        evaluation as on the robot. Absent outputs are not bounded.

    The program's :attr:`hash` is that of its genome (structure, trees, structure
    parameters): ``scaling`` and ``limits`` are fitted or set around it, not evolved.
    """

    structure: str
    trees: Mapping[str, Node]
    params: Mapping[str, float] = field(default_factory=dict)
    grammar: str | None = None
    camera: Mapping[str, Any] | None = None
    objectives: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    scaling: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    limits: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        shape = get_structure(self.structure)
        if set(self.trees) != set(shape.trees):
            raise ProgramError(f"a {self.structure} program has trees {', '.join(shape.trees)}, got "
                               f"{', '.join(self.trees) or 'none'}")
        for name, kind in shape.trees.items():
            root = self.trees[name]
            if root.primitive.returns is not kind:
                raise ProgramError(f"{name}: the root must give {kind.value}, {root.op} gives "
                                   f"{root.primitive.returns.value}")
            reader = next((n for _, n in walk(root, "") if n.primitive.reads_filtered), None)
            if reader is None:
                continue
            if name == shape.switch:
                raise ProgramError(f"{name}: cannot read {reader.op} (it makes it)")
            if not shape.may_read_filtered(name):
                raise ProgramError(f"{name}: {reader.op} needs the restricted structure "
                                   "(a detection tree to filter the image)")
            if filtered_image_node(self.trees[shape.switch]) is None:  # type: ignore[index]
                raise ProgramError(f"{shape.switch}: has no window integral, so there is no filtered image")
        for name, spec in shape.params.items():
            if name not in self.params:
                raise ProgramError(f"params: the {self.structure} structure needs {name}")
            problem = spec.check(self.params[name])
            if problem:
                raise ProgramError(f"params: {name} {problem}")
        _check_camera(self.camera)
        object.__setattr__(self, "trees", MappingProxyType(dict(self.trees)))
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        object.__setattr__(self, "scaling", MappingProxyType(_pairs(self.scaling, "scaling", bounds=False)))
        object.__setattr__(self, "limits", MappingProxyType(_pairs(self.limits, "limits", bounds=True)))

    def replace(self, **changes: Any) -> Program:
        """A copy with some fields changed (checked like a new program)."""
        return dataclasses.replace(self, **changes)

    def scale(self, forward: Any, yaw: Any) -> tuple[Any, Any]:
        """The command tree's outputs after :attr:`scaling` (floats or arrays alike)."""
        return _affine(forward, self.scaling.get("forward")), _affine(yaw, self.scaling.get("yaw"))

    def bound(self, forward: Any, yaw: Any) -> tuple[Any, Any]:
        """Commands clipped to :attr:`limits` (floats or arrays alike; NaN stays NaN)."""
        return _clip(forward, self.limits.get("forward")), _clip(yaw, self.limits.get("yaw"))

    @property
    def shape(self) -> Structure:
        """The description of this program's structure (its trees, parameters, switch)."""
        return STRUCTURES[self.structure]

    @property
    def size(self) -> int:
        return sum(t.size for t in self.trees.values())

    @property
    def depth(self) -> int:
        return max(t.depth for t in self.trees.values())

    @cached_property
    def hash(self) -> str:
        text = json.dumps([self.structure, {k: t.hash for k, t in sorted(self.trees.items())},
                           dict(sorted(self.params.items()))], separators=(",", ":"))
        return hashlib.blake2b(text.encode(), digest_size=12).hexdigest()

    def nodes(self) -> Iterator[tuple[str, Node]]:
        """Every ``(path, node)`` of every tree."""
        for name in self.shape.trees:
            yield from walk(self.trees[name], name)

    def pretty(self) -> str:
        """The trees as indented text, with the structure, its parameters, scaling and limits."""
        lines = [f"structure: {self.structure}" + (f"  grammar: {self.grammar}" if self.grammar else "")]
        for name, value in self.params.items():
            lines.append(f"{name}: {_format_value(value)}")
        units = {"forward": "cm/s", "yaw": "deg/s"}
        for output in OUTPUTS:
            parts = []
            if output in self.scaling:
                slope, offset = self.scaling[output]
                parts.append(f"{slope:.4g} x tree {'-' if offset < 0 else '+'} {abs(offset):.4g}")
            if output in self.limits:
                lo, hi = self.limits[output]
                parts.append(f"bounded to [{lo:g}, {hi:g}] {units[output]}")
            if parts:
                lines.append(f"{output} = " + ", ".join(parts))
        for name in self.shape.trees:
            lines.append(f"{name}:")
            lines.extend("  " + line for line in self.trees[name].pretty().splitlines())
        return "\n".join(lines)

    # -- JSON -----------------------------------------------------------------------------

    def to_json(self) -> dict:
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "structure": self.structure,
            "grammar": self.grammar,
            "units": {"forward": "cm/s", "yaw": "deg/s", "target_distance": "cm",
                      "target_direction": "deg"},
            "camera": dict(self.camera) if self.camera else None,
            "params": dict(self.params),
            "trees": {name: tree.to_json() for name, tree in self.trees.items()},
            "scaling": {k: {"slope": v[0], "offset": v[1]} for k, v in self.scaling.items()},
            "limits": {k: list(v) for k, v in self.limits.items()},
            "objectives": dict(self.objectives),
            "provenance": dict(self.provenance),
        }

    @classmethod
    def from_json(cls, data: Any, where: str = "program") -> Program:
        if not isinstance(data, dict):
            raise ProgramError(f"{where}: not a program (a JSON object is expected)")
        if data.get("format") != FORMAT_NAME:
            raise ProgramError(f"{where}: not an imitgp program (format is {data.get('format')!r})")
        version = data.get("format_version")
        if not isinstance(version, int) or version > FORMAT_VERSION:
            raise ProgramError(f"{where}: format version {version!r} is not one this imitgp reads "
                               f"(<= {FORMAT_VERSION})")
        trees_data = data.get("trees")
        if not isinstance(trees_data, dict):
            raise ProgramError(f"{where}: 'trees' must be an object")
        trees = {name: Node.from_json(tree, f"{where}: {name}") for name, tree in trees_data.items()}
        params = data.get("params") or {}
        for name, value in params.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ProgramError(f"{where}: params: {name} must be a finite number")
        scaling = data.get("scaling") or {}
        if not isinstance(scaling, dict) or not all(isinstance(v, dict) for v in scaling.values()):
            raise ProgramError(f"{where}: scaling must map outputs to {{\"slope\": a, \"offset\": b}}")
        try:
            scaling = {k: (v["slope"], v["offset"]) for k, v in scaling.items()}
        except KeyError as missing:
            raise ProgramError(f"{where}: scaling lacks {missing}") from None
        limits = data.get("limits") or {}
        if not isinstance(limits, dict) or not all(isinstance(v, list) and len(v) == 2 for v in limits.values()):
            raise ProgramError(f"{where}: limits must map outputs to [lo, hi]")
        try:
            return cls(structure=str(data.get("structure")), trees=trees, params=params,
                       grammar=data.get("grammar"), camera=data.get("camera"),
                       objectives=data.get("objectives") or {}, provenance=data.get("provenance") or {},
                       scaling=scaling, limits={k: tuple(v) for k, v in limits.items()})
        except ProgramError as error:
            raise ProgramError(f"{where}: {error}") from None

    def save(self, path: str | os.PathLike) -> Path:
        """Write the program as JSON (atomically: a temporary file renamed)."""
        from imitgp._files import atomic_write_text

        return atomic_write_text(path, json.dumps(self.to_json(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> Program:
        """Read and check a program file, or a shipped controller by name
        (``reference-flow-balance``, see :mod:`imitgp.program.shipped`); ProgramError
        (one line) when anything is wrong."""
        from imitgp.program import shipped

        try:
            text, where = shipped.read_text(path, "program")
        except ValueError as error:
            raise ProgramError(str(error)) from None
        try:
            data = json.loads(text, object_pairs_hook=_unique_keys)
        except json.JSONDecodeError as error:
            raise ProgramError(f"{where}: not valid JSON ({error})") from None
        except ValueError as error:  # a key given twice
            raise ProgramError(f"{where}: {error}") from None
        except RecursionError:
            raise ProgramError(f"{where}: nested too deep to be a program (more than {MAX_DEPTH} levels)") from None
        return cls.from_json(data, where=where)
