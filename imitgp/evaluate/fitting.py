"""Least-squares fitting inside an imitation evaluation: coefficients, output scaling, honest scores.

Why: the grammar draws window coefficients from N(0, 3) and alpha_0 from
U(-180, 180), so a window integral that does see the corridor's walls almost never
has the amplitude and offset of the driver's yaw; evolution then keeps programs
that barely steer. Two classic remedies, each a recipe option (``[learning]``):

**Coefficient fitting** (``coefficients``; local optimisation, Lamarckian). A
command output of the command tree (``directMove``'s forward or yaw input) is a
sum of *terms*: nodes linear in their coefficients
(:class:`~imitgp.registry.Linear`, the window integral) reached from the
output through ``add``, ``subtract`` and ``temporalRegularize`` only, plus a
*rest* that does not depend on those coefficients. The coefficients of all terms
of an output are fitted jointly by ridge regression (standardised features; the
penalty chosen from :data:`PENALTIES` on held-out clips) and written back into the
tree, which stays an ordinary readable program. The intercept goes into the first
term's alpha_0 (clipped to its range).

**Linear scaling** (``scaling``; Keijzer 2003). Each output gets
``slope * output + offset``, the least-squares line on the training frames (a
constant output gets slope 0 and the mean), stored as the program's ``scaling``.

**Shrinkage** (``shrinkage``, with ``scaling`` and ``folds``; off by default). Each
output's line is pulled toward the training mean: ``s * (slope * output + offset) +
(1 - s) * mean``, ``s`` chosen among :data:`SHRINKAGE` from the held-out clips' errors
(root mean square per clip): ``median``, the least median; ``mean``, the
one-standard-error rule on their mean. Why: an output whose target is mostly noise (the
corridor expert's forward speed, 30 cm/s with a wandering hand and a slowdown on a few
clips) is fitted to what the training clips happen to hold, and a full-amplitude line
adds that to held-out clips. Applied to every program evolution scores, the search
overfits the choice (no gain on the corridor); so by default (``shrinkage_on = "best"``)
evolution scores the full lines and only best.json is fitted with shrinkage, once, after
it is chosen (docs/learning.md: validation F lower on every seed).

**Cross-validated scores** (``folds``). Fitting many coefficients on the
training clips makes the training score optimistic, and evolution would select
for that optimism (seen: forward speed fitted to noise, worse than the constant
on held-out clips). With ``folds`` >= 2 the training clips are split into that
many contiguous groups; each group's commands are predicted by the fit on the
other groups, and the objectives are those out-of-fold predictions' errors. The
program kept is the fit on all training clips.

Everything is fitted on pooled training frames (sum of squared errors over all
clips; formula 3 takes a square root per clip, which least squares approximates)
and only on the frames where the command tree commands (the restricted
structure's obstacle frames). Validation and test clips use the fitted program
as it is.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from imitgp.program.tree import OUTPUTS, Node, Program, replace_at

__all__ = ["PENALTIES", "SHRINKAGE", "SHRINKAGE_RULES", "SHRINKAGE_TARGETS", "FitOptions", "Fitted", "Term",
           "fit_program", "linear_terms", "moving_mean", "terms_of"]

PENALTIES = (1e-3, 1e-2, 1e-1, 1.0, 10.0, math.inf)
"""Ridge penalties per frame on standardised features, ``inf`` being the constant (the training
mean). With folds, the one used is the largest whose held-out error is within one standard
error of the least (the "one-standard-error rule", Hastie et al. 2009, sec. 7.10): an output
is fitted only where that gains consistently across held-out clips."""
SHRINKAGE_RULES = ("none", "median", "mean")
SHRINKAGE_TARGETS = ("best", "every")
"""What shrinkage applies to (``shrinkage_on``): best.json alone, after selection, or every
program evolution scores."""
SHRINKAGE = (1.0, 0.75, 0.5, 0.25, 0.0)
"""Fractions of the linear scaling kept, the rest being the training mean (``shrinkage``), from
the most flexible to the simplest."""
# A feature or output whose spread is below this (relative to its size) counts as constant.
_FLAT = 1e-9


@dataclass(frozen=True)
class FitOptions:
    """What an imitation evaluation fits on its training clips (recipe ``[learning]``)."""

    coefficients: bool = False
    scaling: bool = False
    folds: int = 0
    shrinkage: str = "none"

    def __post_init__(self) -> None:
        if self.shrinkage not in SHRINKAGE_RULES:
            raise ValueError(f"shrinkage must be one of {', '.join(SHRINKAGE_RULES)}, got {self.shrinkage!r}")

    @property
    def any(self) -> bool:
        return self.coefficients or self.scaling


@dataclass(frozen=True)
class Term:
    """A linear node an output depends on linearly.

    Attributes
    ----------
    path : tuple of int
        Child indices from the command tree's root to the node.
    node : Node
        The linear node (its features are in the batched result by its hash).
    sign : float
        +1 or -1 (a ``subtract``'s second input flips it).
    smoothing : tuple of int
        The ``temporalRegularize`` windows between the node and the output, innermost first.
    """

    path: tuple[int, ...]
    node: Node
    sign: float
    smoothing: tuple[int, ...] = ()


def linear_terms(tree: Node, output: int) -> list[Term]:
    """The terms of ``directMove`` input ``output`` (0 forward, 1 yaw) of a command tree."""
    if tree.op != "directMove":
        return []
    terms: list[Term] = []

    def visit(current: Node, path: tuple[int, ...], sign: float, smoothing: tuple[int, ...]) -> None:
        if current.primitive.linear is not None:
            terms.append(Term(path, current, sign, smoothing))
        elif current.op in ("add", "subtract"):
            visit(current.children[0], path + (0,), sign, smoothing)
            visit(current.children[1], path + (1,), -sign if current.op == "subtract" else sign, smoothing)
        elif current.op == "temporalRegularize":
            visit(current.children[0], path + (0,), sign, (int(current.params["n"]),) + smoothing)

    visit(tree.children[output], (output,), 1.0, ())
    return terms


def terms_of(program: Program) -> tuple[Node, ...]:
    """The linear nodes of both outputs' terms (whose features fitting reads)."""
    tree = program.trees["command"]
    return tuple(t.node for output in range(len(OUTPUTS)) for t in linear_terms(tree, output))


def moving_mean(values: np.ndarray, n: int) -> np.ndarray:
    """Mean of the last ``n`` rows (fewer at the start), as ``temporalRegularize`` does."""
    values = np.asarray(values, np.float64)
    total = np.cumsum(values, axis=0)
    out = total.copy()
    out[n:] = total[n:] - total[:-n]
    counts = np.minimum(np.arange(1, len(values) + 1), n).reshape((-1,) + (1,) * (values.ndim - 1))
    return out / counts


def _term_columns(term: Term, features: np.ndarray) -> np.ndarray:
    columns = np.asarray(features, np.float64) * term.sign
    for n in term.smoothing:
        columns = moving_mean(columns, n)
    return columns


def _contribution(term: Term, features: np.ndarray) -> np.ndarray:
    intercept, coefficients = term.node.primitive.linear.coefficients(dict(term.node.params))
    return term.sign * intercept + _term_columns(term, features) @ coefficients


def _groups(clips: int, folds: int) -> list[np.ndarray]:
    """Contiguous groups of clip indices, one per fold (none when folds < 2 or clips < 2)."""
    if folds < 2 or clips < 2:
        return []
    return [g for g in np.array_split(np.arange(clips), min(folds, clips)) if len(g)]


class _Ridge:
    """Ridge regression with an unpenalised intercept, solved from per-clip Gram sums, so
    that a fit leaving some clips out costs one small solve."""

    def __init__(self, designs: Sequence[np.ndarray], goals: Sequence[np.ndarray]) -> None:
        stacked = np.vstack(designs)
        mean, spread = stacked.mean(axis=0), stacked.std(axis=0)
        self.usable = spread > _FLAT * np.maximum(np.abs(mean), 1.0)
        self.mean, self.spread = mean[self.usable], spread[self.usable]
        self.columns = len(self.mean) + 1
        self.z = [self._standard(d) for d in designs]
        self.grams = np.stack([z.T @ z for z in self.z])
        self.moments = np.stack([z.T @ g for z, g in zip(self.z, goals)])
        self.counts = np.array([len(g) for g in goals])

    def _standard(self, design: np.ndarray) -> np.ndarray:
        z = (design[:, self.usable] - self.mean) / self.spread
        return np.hstack([z, np.ones((len(design), 1))])

    def solve(self, penalty: float, leave_out: np.ndarray | None = None) -> np.ndarray:
        """Weights on the standardised columns (intercept last), without ``leave_out``'s clips."""
        gram, moment, count = self.grams.sum(axis=0), self.moments.sum(axis=0), self.counts.sum()
        if leave_out is not None and len(leave_out):
            gram = gram - self.grams[leave_out].sum(axis=0)
            moment = moment - self.moments[leave_out].sum(axis=0)
            count = count - self.counts[leave_out].sum()
        if math.isinf(penalty):  # the constant: the mean of the goal
            weights = np.zeros(self.columns)
            weights[-1] = moment[-1] / max(count, 1)
            return weights
        regular = np.full(self.columns, penalty * max(count, 1))
        regular[-1] = 1e-12 * max(count, 1)  # the intercept is not shrunk
        return np.linalg.solve(gram + np.diag(regular), moment)

    def predict(self, clip: int, weights: np.ndarray) -> np.ndarray:
        return self.z[clip] @ weights

    def unstandardised(self, weights: np.ndarray, width: int) -> tuple[np.ndarray, float]:
        """Coefficients of the raw columns and the intercept."""
        coefficients = np.zeros(width)
        coefficients[self.usable] = weights[:-1] / self.spread
        return coefficients, float(weights[-1] - self.mean @ (weights[:-1] / self.spread))


def _line(raw: np.ndarray, goal: np.ndarray) -> tuple[float, float] | None:
    """Least-squares slope and offset of ``goal`` on ``raw`` (slope 0 when raw is flat)."""
    if not len(goal):
        return None
    spread = raw.std()
    slope = 0.0 if spread <= _FLAT * max(abs(float(raw.mean())), 1.0) else \
        float(np.mean((raw - raw.mean()) * (goal - goal.mean())) / spread**2)
    offset = float(goal.mean() - slope * raw.mean())
    return (slope, offset) if np.isfinite(slope) and np.isfinite(offset) else None


def _line_of(raw, goals, masks, clips) -> tuple[float, float, float] | None:
    """The least-squares line of ``goals`` on ``raw`` over ``clips`` (commanded frames), with
    the goals' mean there: (slope, offset, mean)."""
    goal = np.concatenate([goals[c][masks[c]] for c in clips]) if clips else np.zeros(0)
    line = _line(np.concatenate([raw[c][masks[c]] for c in clips]) if clips else np.zeros(0), goal)
    return None if line is None else (line[0], line[1], float(goal.mean()))


def _shrunk(line: tuple[float, float, float], shrink: float) -> tuple[float, float]:
    """``shrink * (slope x + offset) + (1 - shrink) * mean`` as a slope and an offset."""
    slope, offset, mean = line
    return shrink * slope, shrink * offset + (1.0 - shrink) * mean


def _choose_shrinkage(fold_raw, fold_lines, goals, masks, groups, rule: str) -> float:
    """The choice among :data:`SHRINKAGE` (1: the line as fitted, 0: the mean) from the held-out
    clips' errors: ``mean``, the one-standard-error rule on their mean; ``median``, the least
    median. 1 without folds."""
    if not groups or any(line is None for line in fold_lines):
        return 1.0
    clips = [(j, c) for j, held in enumerate(groups) for c in held if masks[c].any()]
    if len(clips) < 2:
        return 1.0
    errors = np.zeros((len(SHRINKAGE), len(clips)))  # root mean square per held-out clip, as F and Y
    for k, (j, c) in enumerate(clips):
        for i, shrink in enumerate(SHRINKAGE):
            slope, offset = _shrunk(fold_lines[j], shrink)
            errors[i, k] = math.sqrt(float(np.mean((slope * fold_raw[j][c][masks[c]] + offset
                                                    - goals[c][masks[c]]) ** 2)))
    if rule == "median":  # the typical clip's error, ties to the more shrunk
        typical = np.median(errors, axis=1)
        return SHRINKAGE[max(i for i in range(len(SHRINKAGE)) if typical[i] <= typical.min())]
    return SHRINKAGE[_one_standard_error(errors)]


def _one_standard_error(errors: np.ndarray) -> int:
    """Of candidates ordered from the most flexible to the simplest, with held-out errors
    ``[candidate, fold]``, the simplest whose mean is within one standard error of the least."""
    mean = errors.mean(axis=1)
    best = int(np.argmin(mean))
    folds = errors.shape[1]
    bound = mean[best] + errors[best].std(ddof=1) / math.sqrt(folds) if folds > 1 else mean[best]
    return max(i for i in range(len(mean)) if mean[i] <= bound)


@dataclass
class Fitted:
    """What :func:`fit_program` returns.

    Attributes
    ----------
    program : Program
        The program fitted on all training clips.
    refit : bool
        Whether the command tree's coefficients changed.
    commands : list of float64[T, 2]
        Every clip's command-tree output with the fitted coefficients (before the
        scaling): the runs' with the terms' contributions replaced, which a run of the
        fitted program gives too, to rounding.
    held_out : list of float64[T, 2] or None
        With folds: every clip's command-tree output as predicted by the fit on the
        other folds (scaling applied), else None.
    """

    program: Program
    refit: bool
    commands: list[np.ndarray]
    held_out: list[np.ndarray] | None


def fit_program(program: Program, runs: Sequence, targets: Sequence[tuple[np.ndarray, np.ndarray]],
                options: FitOptions) -> Fitted:
    """Fit what ``options`` ask for (see the module docstring) on training runs.

    Parameters
    ----------
    runs : sequence of BatchedResult
        The program's valid batched results on the training clips, with the features
        of its terms (:func:`terms_of`).
    targets : sequence of (forward, yaw)
        The recorded commands of those clips (cm/s, deg/s).
    """
    tree = program.trees["command"]
    groups = _groups(len(runs), options.folds)
    masks = [np.ones(len(r.command), bool) if r.uses_command is None else np.asarray(r.uses_command, bool)
             for r in runs]
    held_out = [np.array(r.command, np.float64) for r in runs] if groups else None
    commands = [np.array(r.command, np.float64) for r in runs]
    scaling = {}
    for output, name in enumerate(OUTPUTS):
        goals = [np.asarray(t[output], np.float64) for t in targets]
        raw = [np.asarray(r.command[:, output], np.float64) for r in runs]  # all-clip fit's output
        fold_raw = [[r.copy() for r in raw] for _ in groups]  # fold k's fit's output on every clip
        terms = linear_terms(tree, output) if options.coefficients else []
        if terms:
            designs = [np.hstack([_term_columns(t, r.features[t.node.hash]) for t in terms]) for r in runs]
            rests = [raw[c] - sum(_contribution(t, runs[c].features[t.node.hash]) for t in terms)
                     for c in range(len(runs))]
            solved = _fit_terms(designs, rests, goals, masks, groups)
            if solved is not None:
                coefficients, intercept, predicted, fold_predicted = solved
                tree, applied = _write_terms(tree, terms, coefficients, intercept)
                # alpha_0 is bounded: what its range could not hold shifts the output
                raw = [rests[c] + predicted[c] + (applied - intercept) for c in range(len(runs))]
                fold_raw = [[rests[c] + fold_predicted[k][c] for c in range(len(runs))]
                            for k in range(len(groups))]
        for c, values in enumerate(raw):
            commands[c][:, output] = values
        everything = list(range(len(runs)))
        line = _line_of(raw, goals, masks, everything) if options.scaling else None
        fold_lines = []
        for k, held in enumerate(groups):
            others = [c for c in everything if c not in set(held)]
            fold_lines.append(_line_of(fold_raw[k], goals, masks, others) if options.scaling else None)
        shrink = _choose_shrinkage(fold_raw, fold_lines, goals, masks, groups, options.shrinkage) \
            if options.scaling and options.shrinkage != "none" else 1.0
        if line is not None:
            scaling[name] = _shrunk(line, shrink)
        for k, held in enumerate(groups):
            fold_line = line if not options.scaling else fold_lines[k]
            fold_line = None if fold_line is None else _shrunk(fold_line, shrink)
            for c in held:
                values = fold_raw[k][c] if fold_line is None else fold_line[0] * fold_raw[k][c] + fold_line[1]
                held_out[c][:, output] = values  # type: ignore[index]
    refit = tree is not program.trees["command"]
    fitted = program.replace(trees={**program.trees, "command": tree}) if refit else program
    if options.scaling:
        fitted = fitted.replace(scaling=scaling)
    return Fitted(fitted, refit, commands, held_out)


def _fit_terms(designs, rests, goals, masks, groups):
    """Ridge fit of one output's terms: (coefficients, intercept, per-clip predictions on all
    frames, per-fold per-clip predictions), or None when there is nothing to fit."""
    fit_designs = [d[m] for d, m in zip(designs, masks)]
    fit_goals = [(g - r)[m] for g, r, m in zip(goals, rests, masks)]
    if not sum(len(g) for g in fit_goals):
        return None
    if not all(np.isfinite(d).all() for d in fit_designs) or not all(np.isfinite(g).all() for g in fit_goals):
        return None
    ridge = _Ridge(fit_designs, fit_goals)
    full = [ridge._standard(d) for d in designs]  # every frame, for predictions
    penalty = _choose_penalty(ridge, fit_goals, groups)
    weights = ridge.solve(penalty)
    fold_weights = [ridge.solve(penalty, held) for held in groups]
    coefficients, intercept = ridge.unstandardised(weights, designs[0].shape[1])
    predicted = [z @ weights for z in full]
    fold_predicted = [[z @ w for z in full] for w in fold_weights]
    return coefficients, intercept, predicted, fold_predicted


def _choose_penalty(ridge: _Ridge, goals: Sequence[np.ndarray], groups: list[np.ndarray]) -> float:
    """The one-standard-error choice among :data:`PENALTIES` (the smallest without folds)."""
    if not groups:
        return PENALTIES[0]
    errors = np.zeros((len(PENALTIES), len(groups)))  # mean squared error per held-out fold
    for j, held in enumerate(groups):
        frames = max(sum(len(goals[c]) for c in held), 1)
        for i, penalty in enumerate(PENALTIES):
            weights = ridge.solve(penalty, held)
            errors[i, j] = sum(float(np.sum((ridge.predict(c, weights) - goals[c]) ** 2)) for c in held) / frames
    return PENALTIES[_one_standard_error(errors)]


def _write_terms(tree: Node, terms: list[Term], coefficients: np.ndarray,
                 intercept: float) -> tuple[Node, float]:
    """The tree with the terms' new coefficients, and the intercept it actually holds."""
    start, applied = 0, 0.0
    for k, term in enumerate(terms):
        linear = term.node.primitive.linear
        count = len(linear.coefficients(dict(term.node.params))[1])
        params = linear.with_coefficients(dict(term.node.params), term.sign * intercept if k == 0 else 0.0,
                                          coefficients[start:start + count])
        if k == 0:
            applied = term.sign * linear.coefficients(params)[0]
        start += count
        tree = replace_at(tree, term.path, Node(term.node.op, params, term.node.children, term.node.symbol))
    return tree, applied
