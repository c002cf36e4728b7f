"""What each learning option buys: the ablation table of docs/learning.md, in one run.

For a recipe (default: the shipped corridor recipe) and a few seeds, runs the
evolution with each option set of :data:`VARIANTS` (same seeds, same budget) and
prints, per variant, the mean over seeds of best.json's held-out scores (validation,
and test when the recipe has a test set) beside the constant predictor and ridge BC
fitted on the same training clips, plus the wall time and the evaluations.

    python benchmarks/bench_learning.py                                  # corridor, seeds 1-3
    python benchmarks/bench_learning.py --recipe recipes/donkeycar.toml --seeds 1 \\
        --set evolution.population=20 --set evolution.generations=15   # the tub, smaller
    python benchmarks/bench_learning.py --variants paper,default --json out.jsonl

Every run is a real ``imitgp evolve`` (all cores) into a temporary directory.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

VARIANTS: dict[str, dict[str, dict]] = {
    "paper": {"learning": {"coefficients": False, "scaling": False, "folds": 0}},
    "scaling": {"learning": {"coefficients": False, "scaling": True, "folds": 0}},
    "scaling+folds": {"learning": {"coefficients": False, "scaling": True, "folds": 8, "shrinkage": "none"}},
    "coefficients": {"learning": {"coefficients": True, "scaling": False, "folds": 8}},
    "coef+scaling in-sample": {"learning": {"coefficients": True, "scaling": True, "folds": 0}},
    "default-noshrink": {"learning": {"shrinkage": "none"}},
    "default-shrinkmean": {"learning": {"shrinkage": "mean"}},
    "default": {},  # coefficients + scaling (shrunk) + out-of-fold scores (the recipe's [learning])
    "default+ramped": {"evolution": {"init": "ramped"}},
    "default-parammut": {"evolution": {"parameter_mutation": 0.0}},
}


def _merge(*tables: dict) -> dict:
    out: dict = {}
    for table in tables:
        for section, values in table.items():
            out.setdefault(section, {}).update(values)
    return out


def run_one(recipe: Path, overrides: dict, seed: int, directory: Path) -> dict:
    """One evolution; best.json's scores and the baselines on every held-out set."""
    from imitgp.evolve.run import evolve

    started = time.perf_counter()
    run = evolve(recipe, out=directory, seed=seed, overrides=overrides)
    wall = time.perf_counter() - started
    best = json.loads((run / "best.json").read_text())
    info = json.loads((run / "run.json").read_text())
    row = {"seed": seed, "wall_s": wall, "evaluations": info["evaluations"], "size": best["objectives"]["size"]}
    for which in ("validation", "test"):
        mine = best["objectives"].get(which)
        if not mine:
            continue
        baselines = (info.get("baselines") or {}).get(which, {})
        row[which] = {"evolved": mine, **baselines}
    return row


def _mean(rows: list[dict], which: str, who: str, key: str) -> float | None:
    values = [r[which][who][key] for r in rows if which in r and r[which][who].get(key) is not None]
    return sum(values) / len(values) if values else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--recipe", type=Path, default=ROOT / "recipes" / "corridor.toml")
    parser.add_argument("--seeds", default="1,2,3", help="comma-separated seeds (default 1,2,3)")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated, of: " + ", ".join(VARIANTS))
    parser.add_argument("--set", dest="sets", action="append", default=[],
                        help="a recipe override for every variant, TABLE.KEY=VALUE")
    parser.add_argument("--json", type=Path, help="append every run as a JSON line here")
    args = parser.parse_args(argv)
    from imitgp.evolve.recipe import parse_override

    common: dict = {}
    for text in args.sets:
        section, key, value = parse_override(text)
        common.setdefault(section, {})[key] = value
    seeds = [int(s) for s in args.seeds.split(",")]
    names = args.variants.split(",")
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        parser.error(f"unknown variant {unknown[0]!r}")
    results: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory() as scratch:
        for name in names:
            for seed in seeds:
                row = run_one(args.recipe, _merge(common, VARIANTS[name]), seed,
                              Path(scratch) / f"{name.replace(' ', '_')}-{seed}")
                row["variant"] = name
                results.setdefault(name, []).append(row)
                print(f"{name:<24} seed {seed}: " + ", ".join(
                    f"{w} Y {row[w]['evolved']['Y']:.1f}" for w in ("validation", "test") if w in row)
                    + f" ({row['wall_s']:.0f} s)", file=sys.stderr, flush=True)
                if args.json:
                    with args.json.open("a") as out:
                        out.write(json.dumps(row) + "\n")
    sets = [w for w in ("validation", "test") if any(w in r for rows in results.values() for r in rows)]
    header = f"{'variant':<24}" + "".join(f" {w + ' Y':>13} {w[:4] + ' RMSE yaw':>14} {w[:4] + ' F':>7}"
                                          for w in sets) + f" {'nodes':>6} {'evals':>7} {'wall s':>7}"
    print(f"recipe {args.recipe}, seeds {args.seeds} (means over seeds); Y, F: formula (3); RMSE per frame")
    print(header)
    first = next(iter(results.values()))
    for who in ("constant", "ridge"):
        line = f"{'(' + who + ')':<24}"
        for w in sets:
            line += f" {_mean(first, w, who, 'Y'):>13.2f} {_mean(first, w, who, 'rmse_yaw'):>14.3f}" \
                    f" {_mean(first, w, who, 'F'):>7.2f}"
        print(line)
    for name, rows in results.items():
        line = f"{name:<24}"
        for w in sets:
            line += f" {_mean(rows, w, 'evolved', 'Y'):>13.2f} {_mean(rows, w, 'evolved', 'rmse_yaw'):>14.3f}" \
                    f" {_mean(rows, w, 'evolved', 'F'):>7.2f}"
        line += (f" {sum(r['size'] for r in rows) / len(rows):>6.1f} {sum(r['evaluations'] for r in rows) / len(rows):>7.0f}"
                 f" {sum(r['wall_s'] for r in rows) / len(rows):>7.0f}")
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
