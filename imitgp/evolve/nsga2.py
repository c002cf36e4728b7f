"""NSGA-II operators: dominance, non-dominated sort, crowding distance, selection.

Pure functions over numpy arrays, after Deb et al. (2002), as the evolution of
Barate & Manzanera (2009, sec. 4.3) uses them: non-dominated rank, crowding
distance, binary tournament on the crowded comparison, and elitist (mu + lambda)
survival. The engine that calls them (islands, migration, phases) lives elsewhere.

Conventions (see STYLE.md):

- ``objectives`` is ``float[N, M]``, one row per individual; every objective is
  minimised.
- A row with any non-finite value (NaN, +inf or -inf) is a failed evaluation.
  :func:`sanitize` replaces the whole row by +inf, so a failed individual is
  dominated by every individual with finite objectives, two failed individuals
  are mutually non-dominated, and all failed individuals form the last front
  together. Every function here sanitises its input itself, so raw evaluator
  output can be passed directly.
- Randomness only comes from an ``rng: numpy.random.Generator`` passed in; the
  functions that take none are deterministic (ties broken by index).

References
----------
.. [1] K. Deb, A. Pratap, S. Agarwal, T. Meyarivan, "A fast and elitist
   multiobjective genetic algorithm: NSGA-II", IEEE Trans. Evol. Comput. 6(2),
   182-197, 2002.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "binary_tournament",
    "crowded_better",
    "crowding_distance",
    "dominates",
    "fronts",
    "non_dominated_sort",
    "sanitize",
    "survive",
]


# --------------------------------------------------------------------- helpers


def _as_ranks(ranks: np.ndarray, n: int | None = None) -> np.ndarray:
    """Validate a rank vector: 1-D, integer, non-negative (and of length ``n``)."""
    ranks = np.asarray(ranks)
    if ranks.ndim != 1:
        raise ValueError(f"ranks must be 1-D, got shape {ranks.shape}")
    if ranks.size and not np.issubdtype(ranks.dtype, np.integer):
        raise ValueError(f"ranks must be integers, got dtype {ranks.dtype}")
    if ranks.size and ranks.min() < 0:
        raise ValueError(f"ranks must be non-negative, got {ranks.min()}")
    if n is not None and ranks.shape[0] != n:
        raise ValueError(f"ranks has {ranks.shape[0]} entries for {n} individuals")
    return ranks.astype(np.int64, copy=False)


def _as_crowding(crowding: np.ndarray, n: int) -> np.ndarray:
    """Validate a crowding vector: 1-D float of length ``n``, no NaN."""
    crowding = np.asarray(crowding, dtype=np.float64)
    if crowding.shape != (n,):
        raise ValueError(f"crowding must have shape ({n},), got {crowding.shape}")
    if np.isnan(crowding).any():
        raise ValueError("crowding contains NaN; compute it with crowding_distance")
    return crowding


def _dominance_matrix(objectives: np.ndarray) -> np.ndarray:
    """``D[i, j]`` is True when row ``i`` dominates row ``j`` (sanitised input).

    Built one objective at a time, so the peak memory is a few ``N x N`` boolean
    arrays (about 1 MB each for N = 1000), not ``N x N x M``.
    """
    n, m = objectives.shape
    no_worse = np.ones((n, n), dtype=bool)
    better = np.zeros((n, n), dtype=bool)
    for k in range(m):
        column = objectives[:, k]
        no_worse &= column[:, None] <= column[None, :]
        better |= column[:, None] < column[None, :]
    return no_worse & better


def _front_crowding(front: np.ndarray) -> np.ndarray:
    """Crowding distance of the points of one front, ``float[n, M] -> float[n]``."""
    n, m = front.shape
    if n <= 2:
        return np.full(n, np.inf)
    distance = np.zeros(n)
    for k in range(m):
        order = np.argsort(front[:, k], kind="stable")
        values = front[order, k]
        low, high = values[0], values[-1]
        if not (np.isfinite(high) and high > low):
            # Constant (or infinite) objective: it separates no point, so it adds
            # nothing to anyone; its "boundary" points would be picked by index.
            continue
        distance[order[0]] = np.inf
        distance[order[-1]] = np.inf
        distance[order[1:-1]] += (values[2:] - values[:-2]) / (high - low)
    return distance


# ------------------------------------------------------------------ public API


def sanitize(objectives: np.ndarray) -> np.ndarray:
    """Objectives with failed evaluations made worst, ready for ranking.

    Parameters
    ----------
    objectives : array_like of float, shape (N, M)
        One row per individual, all objectives minimised. NaN (or any non-finite
        value) marks a failed evaluation.

    Returns
    -------
    ndarray of float64, shape (N, M)
        A new array: finite rows unchanged; every row holding a NaN, +inf or -inf
        replaced entirely by +inf.

    Raises
    ------
    ValueError
        If ``objectives`` is not 2-D or has no objective column.

    Notes
    -----
    +inf sorts after every finite value and compares equal to itself, so
    dominance needs no special case: a finite row dominates a failed one, and two
    failed rows are mutually non-dominated (neither is strictly better
    anywhere). The whole row is replaced, not only the bad entry, so that a
    failed individual cannot survive on an objective that was still computed
    (e.g. program size); -inf is treated as a failure too, since a minimised
    objective of -inf would dominate every real individual. The function is
    idempotent and never mutates its input.

    Examples
    --------
    >>> sanitize([[1.0, 2.0], [np.nan, 0.5]])
    array([[ 1.,  2.],
           [inf, inf]])
    """
    array = np.array(objectives, dtype=np.float64)  # always a copy
    if array.ndim != 2:
        raise ValueError(f"objectives must be 2-D (N, M), got shape {array.shape}")
    if array.shape[1] == 0:
        raise ValueError("objectives must have at least one column, got shape "
                         f"{array.shape}")
    failed = ~np.isfinite(array).all(axis=1)
    array[failed] = np.inf
    return array


def dominates(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether ``a`` Pareto-dominates ``b`` (minimisation).

    Parameters
    ----------
    a, b : array_like of float, shape (M,)
        Objective vectors of two individuals. A vector with a non-finite value
        counts as failed (all +inf, see :func:`sanitize`).

    Returns
    -------
    bool
        True when ``a`` is no worse than ``b`` in every objective and strictly
        better in at least one.

    Raises
    ------
    ValueError
        If ``a`` and ``b`` are not 1-D vectors of the same length.

    Examples
    --------
    >>> dominates([1.0, 2.0], [1.0, 3.0]), dominates([1.0, 2.0], [1.0, 2.0])
    (True, False)
    >>> dominates([5.0, 5.0], [np.nan, 0.0])
    True
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f"a and b must be 1-D of the same length, got shapes "
                         f"{a.shape} and {b.shape}")
    a, b = sanitize(a[None, :])[0], sanitize(b[None, :])[0]
    return bool(np.all(a <= b) and np.any(a < b))


def non_dominated_sort(objectives: np.ndarray) -> np.ndarray:
    """Pareto rank of every individual (Deb's fast non-dominated sort).

    Parameters
    ----------
    objectives : array_like of float, shape (N, M)
        All minimised; NaN marks a failed evaluation (see :func:`sanitize`).

    Returns
    -------
    ndarray of int64, shape (N,)
        0 for the first (non-dominated) front, 1 for the front that is
        non-dominated once the first is removed, and so on. Failed individuals
        share the last rank.

    Notes
    -----
    The dominance relation is computed as one ``N x N`` boolean matrix, then
    fronts are peeled as in [1]_: the individuals dominated by nobody form a
    front, and removing it decrements the domination counts of the rest. Time
    ``O(M N^2)``, memory ``O(N^2)`` (a few MB for N = 1000; meant for
    populations up to a few thousand). Equal rows do not dominate each other
    and so share a rank.

    References
    ----------
    .. [1] Deb et al. 2002, sec. III-A.

    Examples
    --------
    >>> non_dominated_sort([[1, 2], [2, 1], [2, 2], [np.nan, 0]])
    array([0, 0, 1, 2])
    """
    array = sanitize(objectives)
    n = array.shape[0]
    ranks = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return ranks
    dominance = _dominance_matrix(array)
    count = dominance.sum(axis=0)  # how many dominate each individual
    current = np.flatnonzero(count == 0)
    rank = 0
    while current.size:
        ranks[current] = rank
        count = count - dominance[current].sum(axis=0)
        count[ranks >= 0] = -1  # ranked: never picked again
        current = np.flatnonzero(count == 0)
        rank += 1
    return ranks


def fronts(ranks: np.ndarray) -> list[np.ndarray]:
    """Indices of the individuals of each front, best front first.

    Parameters
    ----------
    ranks : array_like of int, shape (N,)
        Non-negative ranks, e.g. from :func:`non_dominated_sort`.

    Returns
    -------
    list of ndarray of int64
        One array per distinct rank, in increasing rank; indices ascending in
        each. Empty for N = 0.

    Examples
    --------
    >>> fronts(np.array([1, 0, 1, 0, 2]))
    [array([1, 3]), array([0, 2]), array([4])]
    """
    ranks = _as_ranks(ranks)
    order = np.argsort(ranks, kind="stable")
    sorted_ranks = ranks[order]
    cuts = np.flatnonzero(np.diff(sorted_ranks)) + 1
    return [part.astype(np.int64) for part in np.split(order, cuts)] if ranks.size else []


def crowding_distance(objectives: np.ndarray, ranks: np.ndarray) -> np.ndarray:
    """Crowding distance of every individual within its front (Deb 2002).

    Parameters
    ----------
    objectives : array_like of float, shape (N, M)
        All minimised; NaN marks a failed evaluation (see :func:`sanitize`).
    ranks : array_like of int, shape (N,)
        Front of each individual, e.g. from :func:`non_dominated_sort`.

    Returns
    -------
    ndarray of float64, shape (N,)
        Larger is less crowded; ``inf`` for boundary points. Never NaN.

    Notes
    -----
    For each front and each objective, the front is sorted on that objective
    (stable sort, so ties keep index order); the two extreme points get
    ``inf`` and every other point adds ``(f[next] - f[prev]) / (f_max - f_min)``,
    the side of the cuboid formed by its neighbours normalised by the front's
    extent in that objective [1]_. The distance is the sum over objectives
    (pymoo reports the mean, i.e. this value divided by M).

    Degenerate cases, chosen as pymoo chooses them:

    - a front of one or two points: every point is a boundary, ``inf``;
    - an objective constant over the front (``f_max == f_min``), or with an
      infinite extent (a front of failed, all-``inf`` individuals): it adds 0
      to every point, boundaries included, rather than give ``inf`` to points
      chosen only by their index;
    - duplicates: neighbours in the stable order, so only one copy of a
      duplicated extreme point is a boundary (the lowest index at the low end,
      the highest at the high end) and the others get finite distances.

    References
    ----------
    .. [1] Deb et al. 2002, sec. III-B, Fig. 4.

    Examples
    --------
    >>> f = [[0.0, 4.0], [1.0, 2.0], [3.0, 1.0], [4.0, 0.0]]
    >>> crowding_distance(f, np.zeros(4, dtype=int))
    array([ inf, 1.5 , 1.25,  inf])
    """
    array = sanitize(objectives)
    ranks = _as_ranks(ranks, array.shape[0])
    distance = np.zeros(array.shape[0])
    for members in fronts(ranks):
        distance[members] = _front_crowding(array[members])
    return distance


def crowded_better(i: int, j: int, ranks: np.ndarray, crowding: np.ndarray) -> bool:
    """Deb's crowded-comparison operator: whether ``i`` is strictly better than ``j``.

    Parameters
    ----------
    i, j : int
        Indices of two individuals.
    ranks : array_like of int, shape (N,)
        Front of each individual (lower is better).
    crowding : array_like of float, shape (N,)
        Crowding distance of each individual (larger is better).

    Returns
    -------
    bool
        True when ``ranks[i] < ranks[j]``, or the ranks are equal and
        ``crowding[i] > crowding[j]``. False both ways on a tie (equal rank and
        crowding, two ``inf`` included); callers break ties themselves.

    Examples
    --------
    >>> crowded_better(0, 1, np.array([0, 1]), np.array([0.1, np.inf]))
    True
    >>> crowded_better(0, 1, np.array([0, 0]), np.array([0.1, np.inf]))
    False
    """
    ranks = _as_ranks(ranks)
    crowding = _as_crowding(crowding, ranks.shape[0])
    if ranks[i] != ranks[j]:
        return bool(ranks[i] < ranks[j])
    return bool(crowding[i] > crowding[j])


def binary_tournament(ranks: np.ndarray, crowding: np.ndarray, *, k: int,
                      rng: np.random.Generator) -> np.ndarray:
    """Select ``k`` parents by binary tournaments on the crowded comparison.

    Parameters
    ----------
    ranks : array_like of int, shape (N,)
        Front of each individual (lower is better).
    crowding : array_like of float, shape (N,)
        Crowding distance of each individual (larger is better).
    k : int
        Number of tournaments, i.e. of selected indices (>= 0).
    rng : numpy.random.Generator
        Source of all randomness: the competitors and the tie-breaking coins.

    Returns
    -------
    ndarray of int64, shape (k,)
        Index of the winner of each tournament (an individual may win several).

    Raises
    ------
    ValueError
        If ``k`` is negative, the population is empty while ``k > 0``, or
        ``ranks`` and ``crowding`` disagree in length.

    Notes
    -----
    Each tournament draws two distinct individuals uniformly at random (the
    same one twice only when N = 1); the winner is the one :func:`crowded_better`
    prefers, and a tie (same rank, same crowding) is decided by a fair coin from
    ``rng``. The draws do not depend on the ranks, so the same ``rng`` state
    and inputs always give the same winners.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> ranks, crowding = np.array([0, 1, 2]), np.array([np.inf, np.inf, np.inf])
    >>> winners = binary_tournament(ranks, crowding, k=1000, rng=rng)
    >>> bool((winners != 2).all())
    True
    """
    ranks = _as_ranks(ranks)
    n = ranks.shape[0]
    crowding = _as_crowding(crowding, n)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ValueError(f"k must be a non-negative integer, got {k!r}")
    if k == 0:
        return np.zeros(0, dtype=np.int64)
    if n == 0:
        raise ValueError(f"cannot select k={k} from an empty population")
    first = rng.integers(0, n, size=k)
    second = (first + rng.integers(1, n, size=k)) % n if n > 1 else first.copy()
    coin = rng.random(k) < 0.5
    rank_a, rank_b = ranks[first], ranks[second]
    crowd_a, crowd_b = crowding[first], crowding[second]
    a_better = (rank_a < rank_b) | ((rank_a == rank_b) & (crowd_a > crowd_b))
    b_better = (rank_b < rank_a) | ((rank_a == rank_b) & (crowd_b > crowd_a))
    winner = np.where(a_better, first, np.where(b_better, second,
                                                np.where(coin, first, second)))
    return winner.astype(np.int64)


def survive(objectives: np.ndarray, *, mu: int) -> np.ndarray:
    """Elitist (mu + lambda) survival: the ``mu`` best by rank, then crowding.

    Parameters
    ----------
    objectives : array_like of float, shape (N, M)
        Objectives of parents and offspring together, all minimised; NaN marks a
        failed evaluation (see :func:`sanitize`).
    mu : int
        Number of survivors, ``0 <= mu <= N``.

    Returns
    -------
    ndarray of int64, shape (mu,)
        Indices of the survivors, best first: by rank, then by descending
        crowding distance, then by index.

    Raises
    ------
    ValueError
        If ``mu`` is not an integer in ``[0, N]``.

    Notes
    -----
    Whole fronts are kept while they fit [1]_; the front that does not fit is
    cut by descending crowding distance (computed within that whole front, as
    in [1]_), ties going to the lower index, so the result is deterministic. A
    failed individual survives only when the finite ones number fewer than
    ``mu``.

    References
    ----------
    .. [1] Deb et al. 2002, sec. III-C, Fig. 2.

    Examples
    --------
    >>> f = [[0.0, 3.0], [1.0, 1.0], [3.0, 0.0], [2.0, 2.0], [np.nan, np.nan]]
    >>> survive(f, mu=4)
    array([0, 2, 1, 3])
    """
    array = sanitize(objectives)
    n = array.shape[0]
    if isinstance(mu, bool) or not isinstance(mu, (int, np.integer)) or not 0 <= mu <= n:
        raise ValueError(f"mu must be an integer in [0, {n}], got {mu!r}")
    ranks = non_dominated_sort(array)
    crowding = crowding_distance(array, ranks)
    order = np.lexsort((np.arange(n), -crowding, ranks))
    return order[:mu].astype(np.int64)
