"""The package's shape (DESIGN.md "Layout"): no import circle, no import from a higher layer.

Reads every module's imports with :mod:`ast` (imports under ``if TYPE_CHECKING:`` are
annotations only and do not count; imports inside functions do).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "imitgp"

# Bottom up: errors, the value kinds with the primitive registry, data; vision (registers
# primitives) and program; evaluate; evolve and sim; view; cli.
LAYERS = [
    {"imitgp", "imitgp.errors", "imitgp._files", "imitgp.kinds", "imitgp.registry"},
    {"imitgp.data"},
    {"imitgp.vision", "imitgp.program"},
    {"imitgp.evaluate"},
    {"imitgp.evolve", "imitgp.sim"},
    {"imitgp.view"},
    {"imitgp.cli", "imitgp.__main__"},
]


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _type_checking_lines(tree: ast.Module) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def import_graph() -> dict[str, dict[str, int]]:
    """``{module: {imported module: line}}`` within the package."""
    modules = _modules()
    graph: dict[str, dict[str, int]] = defaultdict(dict)
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        tree = ast.parse(path.read_text(encoding="utf-8"))
        skipped = _type_checking_lines(tree)
        for node in ast.walk(tree):
            if getattr(node, "lineno", None) in skipped:
                continue
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([node.module] if node.module else []))
                submodules = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in modules]
                # "from pkg import module" imports the module (and runs pkg/__init__ first, as
                # any import of pkg.module does: not an edge to pkg)
                targets = submodules if len(submodules) == len(node.names) else [base, *submodules]
            for target in targets:
                while target and target not in modules:  # "import imitgp.data.reader.x" -> the module
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph[name].setdefault(target, node.lineno)
    return graph


def layer_of(module: str) -> int:
    parts = module.split(".")
    for depth in (2, 1):
        head = ".".join(parts[:depth])
        for index, members in enumerate(LAYERS):
            if head in members:
                return index
    raise AssertionError(f"{module}: in no layer of DESIGN.md; add its sub-package to LAYERS")


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one member (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            advanced = False
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                    advanced = True
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_no_module_imports_from_a_higher_layer():
    upward = [f"{module} (layer {layer_of(module)}) imports {target} (layer {layer_of(target)}) on line {line}"
              for module, targets in import_graph().items() for target, line in targets.items()
              if layer_of(target) > layer_of(module)]
    assert not upward, "\n".join(upward)


def test_no_import_circle_between_modules():
    graph = {module: set(targets) for module, targets in import_graph().items()}
    assert _cycles(graph) == []


def test_no_import_circle_between_sub_packages():
    packages: dict[str, set[str]] = defaultdict(set)
    for module, targets in import_graph().items():
        for target in targets:
            a, b = ".".join(module.split(".")[:2]), ".".join(target.split(".")[:2])
            if a != b and a != "imitgp" and b != "imitgp":
                packages[a].add(b)
    assert _cycles(packages) == []


def test_the_layer_test_sees_a_circle_and_an_upward_import():
    # the checks above can fail: a made-up graph with both faults
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert layer_of("imitgp.cli.main") > layer_of("imitgp.data.reader") > layer_of("imitgp.registry")
    graph = import_graph()
    assert "imitgp.registry" in graph["imitgp.vision.scalar"]  # the parser finds real edges
    assert "imitgp.vision" in graph["imitgp.program"]  # the explicit loading of the built-ins
