"""``imitgp primitives``, ``imitgp grammars`` and ``imitgp show``: what programs are made of, and one program."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def primitives(
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for scripts.")] = False,
    extensions: Annotated[bool, typer.Option(
        "--extensions/--paper-only", help="Include the primitives beyond the paper.")] = True,
) -> None:
    """List the registered primitives: signature, parameters with their Table 1
    distributions, and what each computes."""
    import imitgp.vision  # noqa: F401  (registers the built-in primitives)
    from imitgp.registry import primitives as all_primitives

    table = [p for p in all_primitives().values() if extensions or not p.extension]
    if as_json:
        print(json.dumps([{
            "name": p.name, "returns": p.returns.value, "inputs": [k.value for k in p.inputs],
            "symbol": p.symbol, "mode": p.mode, "extension": p.extension,
            "params": {n: spec.describe() for n, spec in p.params.items()}, "doc": p.summary,
        } for p in table], indent=2))
        return
    for symbol in sorted({p.symbol for p in table}):
        print(symbol)
        for p in sorted((p for p in table if p.symbol == symbol), key=lambda p: p.name):
            signature = f"{p.name}({', '.join(k.value for k in p.inputs)}) -> {p.returns.value}"
            print(f"  {signature}{'   [beyond the paper]' if p.extension else ''}")
            print(f"      {p.summary}")
            for name, spec in p.params.items():
                print(f"      {name}: {spec.describe()}")


def grammars(
    name: Annotated[str | None, typer.Argument(help="A shipped grammar to print (TOML), e.g. command.",
                                               show_default=False)] = None,
) -> None:
    """List the grammars shipped with imitgp, or print one (to copy and edit: recipes take a
    grammar file as \\[structure] grammar)."""
    from imitgp.errors import GrammarError
    from imitgp.program import shipped
    from imitgp.program.grammar import load_grammar

    if name is not None:
        resource = shipped.grammar(name)
        if resource is None:
            raise GrammarError(f"{name}: not a shipped grammar (shipped: {', '.join(shipped.grammars())})")
        print(resource.read_text(encoding="utf-8"), end="")
        return
    for known in shipped.grammars():
        grammar = load_grammar(known)
        print(f"{known:<22} {grammar.description}")
    print("\ncontrollers (programs, e.g. seeds = [\"reference-flow-balance\"]): " + ", ".join(shipped.controllers()))


def show(
    program: Annotated[Path, typer.Argument(help="A program JSON file, or a shipped controller's name "
                                                 "(reference-flow-balance).", show_default=False)],
    as_json: Annotated[bool, typer.Option("--json", help="Print the checked program as JSON.")] = False,
) -> None:
    """Check a program file and print it as an indented tree with its parameters."""
    from imitgp.program.tree import Program

    loaded = Program.load(program)
    if as_json:
        print(json.dumps(loaded.to_json(), indent=2))
        return
    print(loaded.pretty())
    print(f"size {loaded.size} nodes, depth {loaded.depth}, hash {loaded.hash}")
