"""The report's pictures, drawn with matplotlib's Agg backend (no display needed).

Every figure has a fixed size in pixels (:data:`SIZES`, at :data:`DPI`), so a test can
check what was written: ``commands`` grows by :data:`COMMANDS_ROW_INCHES` per clip.
F and Y are formula (3)'s errors (cm/s, deg/s); fronts and objective curves use log
axes, as they span decades.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from imitgp.errors import ImitgpError

if TYPE_CHECKING:
    from imitgp.evolve.rundir import RunRecord
    from imitgp.view.report import ClipCommands

__all__ = [
    "COMMANDS_ROW_INCHES",
    "DPI",
    "SIZES",
    "commands_figure",
    "figure_pixels",
    "fronts_figure",
    "island_fronts_figure",
    "objectives_figure",
    "pick_generations",
]

DPI = 100
SIZES = {"fronts": (9.0, 6.5), "fronts_by_island": (12.0, 8.0), "objectives": (12.0, 5.0),
         "commands": (12.0, 1.0)}  # inches; commands: + COMMANDS_ROW_INCHES per clip
COMMANDS_ROW_INCHES = 2.6
MAX_GENERATIONS_SHOWN = 7
RECORDED = "#222222"
EVOLVED = "#d62728"
VALIDATION = "#000000"  # dashed: apart from the islands (tab10) and "all" (wide gray)
ALL = "#000000"
LABELS = {"F": "F: forward error (cm/s)", "Y": "Y: yaw error (deg/s)", "G": "G: goal reaching (s)",
          "C": "C: contact time (s)", "size": "size (nodes)"}
F_LABEL, Y_LABEL = LABELS["F"], LABELS["Y"]


def label(name: str) -> str:
    """An objective's axis label with its unit."""
    return LABELS.get(name, name)


def figure_pixels(name: str, clips: int = 0) -> tuple[int, int]:
    """(width, height) in pixels of a picture."""
    width, height = SIZES[name]
    if name == "commands":
        height += COMMANDS_ROW_INCHES * max(clips, 1)
    return round(width * DPI), round(height * DPI)


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise ImitgpError("the report needs matplotlib: pip install 'imitgp[viewer]'") from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    plt = _pyplot()
    fig.savefig(path, dpi=DPI)  # no bbox_inches: the size stays what SIZES says
    plt.close(fig)
    return path


def pick_generations(last: int, count: int = MAX_GENERATIONS_SHOWN) -> list[int]:
    """About ``count`` generations spread from 0 to ``last``, denser at the start (where
    the fronts move most, sec. 5 of the paper), always with 0 and ``last``."""
    if last <= 0:
        return [0]
    if last + 1 <= count:
        return list(range(last + 1))
    spread = np.unique(np.round(last * np.linspace(0.0, 1.0, count) ** 1.6).astype(int))
    return sorted({0, last, *spread.tolist()})


def _plain_log_ticks(ax: Any, *axes: str) -> None:
    """Log axes labelled 30, 100, 300 rather than 3x10^1, 10^2, 3x10^2."""
    from matplotlib.ticker import FuncFormatter

    formatter = FuncFormatter(lambda value, _: f"{value:g}")
    for name in axes:
        axis = ax.xaxis if name == "x" else ax.yaxis
        axis.set_major_formatter(formatter)

        def minor(value: float, _: Any, axis: Any = axis) -> str:
            lo, hi = sorted(axis.get_view_interval())
            span = math.log10(hi / lo) if lo > 0 else math.inf
            if span < 1.0:  # less than a decade: label every minor tick (60, 70, 80)
                return f"{value:g}"
            return f"{value:g}" if span < 2.5 and f"{value:.1e}"[0] in "25" else ""  # 2 and 5

        axis.set_minor_formatter(FuncFormatter(minor))


def _log_scale(ax: Any, axis: str, values: np.ndarray) -> None:
    """A log axis; symmetric-log with a linear part near 0 when an objective reaches 0 (a
    forward speed fitted exactly, say), which a log axis cannot show."""
    finite = values[np.isfinite(values)]
    setter = ax.set_xscale if axis == "x" else ax.set_yscale
    if len(finite) and finite.min() <= 0:
        positive = finite[finite > 0]
        setter("symlog", linthresh=float(positive.min()) if len(positive) else 1e-3)
        return
    setter("log")
    _plain_log_ticks(ax, axis)


def _colors(plt: Any, generations: list[int], last: int) -> dict[int, Any]:
    cmap = plt.get_cmap("viridis")
    return {g: cmap(0.9 * g / last if last else 0.0) for g in generations}


def _draw_fronts(ax: Any, fronts: list, generations: list[int], colors: dict, *, legend: bool) -> bool:
    drawn = False
    by_generation = {f.generation: f for f in fronts}
    fronts = by_generation
    for g in generations:
        front = fronts[g]
        if not len(front):
            continue
        ax.step(front.x, front.y, where="post", color=colors[g], alpha=0.6, linewidth=1.2)
        ax.plot(front.x, front.y, "o", color=colors[g], markersize=5, markeredgecolor="white",
                markeredgewidth=0.5, label=f"generation {g} ({len(front)})")
        drawn = True
    values = [fronts[g] for g in generations if len(fronts[g])]
    for axis, column in (("x", "x"), ("y", "y")):
        _log_scale(ax, axis, np.concatenate([getattr(f, column) for f in values]) if values else np.ones(1))
    ax.grid(True, which="major", alpha=0.35)
    ax.grid(True, which="minor", alpha=0.12)
    if legend and drawn:
        ax.legend(title="front at (members)", fontsize=8, title_fontsize=8, loc="upper right")
    return drawn


def _mark_best(ax: Any, record: RunRecord, names: tuple[str, str], phase: int) -> None:
    best = record.best
    if best is None or phase != record.last_phase.index:
        return
    a, b = (best.objectives.get(n) for n in names)
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and a > 0 and b > 0:
        ax.plot([a], [b], "*", color="#ff7f0e", markersize=16, markeredgecolor="black", zorder=5,
                label=f"best.json: {names[0]} {a:.3g}, {names[1]} {b:.3g}")


def _phase_generations(record: RunRecord, phase: int | None) -> tuple[int, list[int]]:
    info = record.phase(phase)
    span = info.last - info.first
    return info.last, [info.first + g for g in pick_generations(span)]


def _phase_title(record: RunRecord, phase: int | None) -> str:
    if len(record.phases) < 2:
        return ""
    info = record.phase(phase)
    return f" (phase {info.index + 1}: {info.evaluation}, generations {info.first}-{info.last})"


def fronts_figure(record: RunRecord, path: Path, phase: int | None = None) -> Path:
    """The all-island front at a few generations of a phase, coloured by generation (Fig. 6)."""
    plt = _pyplot()
    info = record.phase(phase)
    fronts = record.fronts(phase=info.index)
    last, generations = _phase_generations(record, info.index)
    fig, ax = plt.subplots(figsize=SIZES["fronts"], layout="constrained")
    drawn = _draw_fronts(ax, fronts, generations, _colors(plt, generations, last), legend=False)
    names = fronts[0].names if fronts else info.objectives[:2]
    _mark_best(ax, record, names, info.index)
    if drawn:
        fig.legend(title="all-island front\nat (members)", fontsize=9, title_fontsize=9, loc="outside right upper")
    else:
        ax.text(0.5, 0.5, "no program evaluated successfully", ha="center", transform=ax.transAxes)
    name = record.info.get("name") or record.path.name
    ax.set_title(f"Pareto fronts by generation, all {len(record.islands)} islands: {name} "
                 f"({record.evaluations} evaluations){_phase_title(record, info.index)}")
    ax.set_xlabel(label(names[0]) + ", log")
    ax.set_ylabel(label(names[1]) + ", log")
    return _save(fig, path)


def island_fronts_figure(record: RunRecord, path: Path, phase: int | None = None) -> Path:
    """One panel per island, the same generations, shared axes."""
    plt = _pyplot()
    islands = record.islands
    info = record.phase(phase)
    last, generations = _phase_generations(record, info.index)
    colors = _colors(plt, generations, last)
    columns = min(len(islands), 2 if len(islands) <= 4 else 3)
    rows = math.ceil(len(islands) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=SIZES["fronts_by_island"], layout="constrained",
                             sharex=True, sharey=True, squeeze=False)
    names = info.objectives[:2] if len(info.objectives) > 1 else info.objectives * 2
    for ax, island in zip(axes.flat, islands):
        _draw_fronts(ax, record.fronts(island, phase=info.index), generations, colors, legend=False)
        ax.set_title(f"island {island}", fontsize=10)
    for ax in axes.flat[len(islands):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel(label(names[0]))
    for ax in axes[:, 0]:
        ax.set_ylabel(label(names[1]))
    handles = [plt.Line2D([], [], marker="o", color=colors[g], linestyle="-", label=f"generation {g}")
               for g in generations]
    fig.legend(handles=handles, loc="outside right upper", fontsize=9, title="front at")
    fig.suptitle("Pareto fronts by island (individuals first evaluated there; log-log)"
                 + _phase_title(record, info.index))
    return _save(fig, path)


def objectives_figure(record: RunRecord, path: Path, phase: int | None = None) -> Path:
    """Each objective's best over a phase's generations: each island, all islands, validation."""
    from imitgp.evolve.rundir import ALL_ISLANDS

    plt = _pyplot()
    curves = record.curves(phase)
    gens = curves.generations
    fig, axes = plt.subplots(1, len(curves.names), figsize=SIZES["objectives"], layout="constrained",
                             squeeze=False)
    axes = axes[0]
    cmap = plt.get_cmap("tab10")
    for ax, name in zip(axes, curves.names):
        best, validation, title = curves.best[name], curves.validation[name], label(name)
        # All islands underneath, wide and light, so an island on it stays visible.
        ax.plot(gens, best[ALL_ISLANDS], color=ALL, linewidth=5.0, alpha=0.3, label="all islands", zorder=1)
        for k, island in enumerate(record.islands):
            ax.plot(gens, best[island], color=cmap(k % 10), linewidth=1.4, label=f"island {island}", zorder=2)
        if np.isfinite(validation).any():
            ax.plot(gens, validation, color=VALIDATION, linewidth=2.0, linestyle="--", marker=".",
                    label="validation (front's best)")
        values = np.concatenate([v[np.isfinite(v)] for v in (*best.values(), validation)])
        if (values > 0).any():
            _log_scale(ax, "y", values)
        ax.set_xlabel("generation")
        ax.set_ylabel(f"lowest {title}")
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlim(gens[0], max(gens[-1], gens[0] + 1))
        ax.set_title(f"best {name} so far")
    fig.legend(*axes[-1].get_legend_handles_labels(), loc="outside right upper", fontsize=9)
    validated = any(np.isfinite(v).any() for v in curves.validation.values())
    fig.suptitle(f"Objectives over generations (training set{', and validation' if validated else ''})"
                 + _phase_title(record, phase))
    return _save(fig, path)


def commands_figure(commands: list[ClipCommands], path: Path) -> Path:
    """Recorded vs evolved forward and yaw on each clip, one row per clip."""
    plt = _pyplot()
    width, height = SIZES["commands"]
    fig, axes = plt.subplots(len(commands), 2, figsize=(width, height + COMMANDS_ROW_INCHES * len(commands)),
                             layout="constrained", squeeze=False, sharex="row")
    for index, (row, clip) in enumerate(zip(axes, commands)):
        for ax, recorded, evolved, quantity, unit, score in (
                (row[0], clip.recorded_forward, clip.forward, "forward", "cm/s", clip.F),
                (row[1], clip.recorded_yaw, clip.yaw, "yaw", "deg/s", clip.Y)):
            ax.plot(clip.times_s, recorded, color=RECORDED, linewidth=1.8, label="recorded")
            ax.plot(clip.times_s, evolved, color=EVOLVED, linewidth=1.4, label="evolved (best.json)")
            ax.axhline(0.0, color="gray", linewidth=0.6, alpha=0.6)
            ax.set_ylabel(f"{quantity} ({unit})")
            letter = "F" if quantity == "forward" else "Y"
            shown = f"{score:.3g}" if math.isfinite(score) else "invalid"
            ax.set_title(f"{clip.clip} ({clip.which}): {quantity}, {letter} = {shown} {unit}", fontsize=10)
            ax.grid(True, alpha=0.3)
            if index == 0:
                ax.legend(fontsize=8, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("time in clip (s)")
    fig.suptitle("Recorded vs evolved commands (yaw: left positive)")
    return _save(fig, path)
