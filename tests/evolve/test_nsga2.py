"""NSGA-II operators: ranks and crowding against pymoo, failed rows, selection.

pymoo (a test-only peer) is the reference for ranks (``NonDominatedSorting``, with
both its moocore back end and its own fast non-dominated sort) and for crowding
(``get_crowding_function("cd")``, the ``calc_crowding_distance`` NSGA-II uses,
which returns ``inf`` for fronts of 1-2 points). pymoo reports the *mean* over
objectives of the normalised cuboid sides and imitgp the *sum* (Deb 2002), so
imitgp's crowding is pymoo's times M; both normalise by the front's
``f_max - f_min``. Tests that need pymoo skip without it; the rest do not.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from imitgp.evolve.nsga2 import (
    binary_tournament,
    crowded_better,
    crowding_distance,
    dominates,
    fronts,
    non_dominated_sort,
    sanitize,
    survive,
)

CASES = [  # (seed, N, M, kind)
    (seed, n, m, kind)
    for seed, (n, m) in enumerate([(10, 2), (37, 3), (64, 2), (120, 3), (200, 2), (200, 3)])
    for kind in ("continuous", "ties", "duplicates")
]


def objective_set(seed: int, n: int, m: int, kind: str) -> np.ndarray:
    """Random objectives: continuous, on a coarse grid (ties), or with duplicated rows."""
    rng = np.random.default_rng(seed)
    if kind == "continuous":
        return rng.normal(size=(n, m))
    if kind == "ties":
        return rng.integers(0, 5, size=(n, m)).astype(np.float64)
    base = rng.uniform(size=(n, m)).round(1)
    base[rng.integers(0, n, n // 3)] = base[rng.integers(0, n, n // 3)]  # duplicated rows
    return base


def with_failures(objectives: np.ndarray, seed: int) -> np.ndarray:
    """A copy with some rows failed: all NaN, one NaN, +inf or -inf."""
    rng = np.random.default_rng(1000 + seed)
    out = objectives.copy()
    rows = rng.choice(len(out), size=max(3, len(out) // 8), replace=False)
    for j, row in enumerate(rows):
        if j % 4 == 0:
            out[row] = np.nan
        else:
            out[row, rng.integers(out.shape[1])] = (np.nan, np.inf, -np.inf)[j % 4 - 1]
    return out


@pytest.fixture(scope="module")
def pymoo_ranks():
    """Reference ranks from pymoo, both back ends (moocore and pymoo's own)."""
    pytest.importorskip("pymoo", reason="pymoo (test extra) is the reference NSGA-II")
    from pymoo.util.dominator import Dominator
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    sorters = [NonDominatedSorting(), NonDominatedSorting(dominator=Dominator())]
    return lambda objectives: [s.do(objectives, return_rank=True)[1] for s in sorters]


@pytest.fixture(scope="module")
def pymoo_crowding():
    """Reference crowding of one front from pymoo (mean over objectives)."""
    pytest.importorskip("pymoo", reason="pymoo (test extra) is the reference NSGA-II")
    from pymoo.operators.survival.rank_and_crowding.metrics import get_crowding_function

    crowding = get_crowding_function("cd")

    def of_front(front: np.ndarray) -> np.ndarray:
        with warnings.catch_warnings():  # pymoo subtracts inf - inf on all-inf fronts
            warnings.simplefilter("ignore", RuntimeWarning)
            return crowding.do(front)

    return of_front


def assert_crowding_matches(mine: np.ndarray, theirs: np.ndarray, m: int) -> None:
    assert not np.isnan(mine).any()
    np.testing.assert_array_equal(np.isinf(mine), np.isinf(theirs))
    finite = np.isfinite(mine)
    np.testing.assert_allclose(mine[finite], m * theirs[finite], rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------- vs pymoo


@pytest.mark.parametrize(("seed", "n", "m", "kind"), CASES)
def test_ranks_match_pymoo(pymoo_ranks, seed, n, m, kind):
    objectives = objective_set(seed, n, m, kind)
    ranks = non_dominated_sort(objectives)
    for reference in pymoo_ranks(objectives):
        np.testing.assert_array_equal(ranks, reference)


@pytest.mark.parametrize(("seed", "n", "m", "kind"), CASES)
def test_crowding_within_each_front_matches_pymoo(pymoo_crowding, seed, n, m, kind):
    objectives = objective_set(seed, n, m, kind)
    ranks = non_dominated_sort(objectives)
    crowding = crowding_distance(objectives, ranks)
    for members in fronts(ranks):
        assert_crowding_matches(crowding[members], pymoo_crowding(objectives[members]), m)


@pytest.mark.parametrize(("seed", "n", "m", "kind"), CASES[::2])
def test_failed_rows_match_pymoo_on_sanitized_objectives(pymoo_ranks, pymoo_crowding,
                                                         seed, n, m, kind):
    objectives = with_failures(objective_set(seed, n, m, kind), seed)
    ranks = non_dominated_sort(objectives)
    crowding = crowding_distance(objectives, ranks)
    clean = sanitize(objectives)
    for reference in pymoo_ranks(clean):
        np.testing.assert_array_equal(ranks, reference)
    for members in fronts(ranks):
        assert_crowding_matches(crowding[members], pymoo_crowding(clean[members]), m)


@pytest.mark.parametrize(("seed", "n", "m", "kind"), CASES[1::3])
def test_survivors_have_pymoo_ranks_and_crowding(seed, n, m, kind):
    pytest.importorskip("pymoo", reason="pymoo (test extra) is the reference NSGA-II")
    from pymoo.core.population import Population
    from pymoo.core.problem import Problem
    from pymoo.operators.survival.rank_and_crowding import RankAndCrowding

    objectives = objective_set(seed, n, m, kind)
    mu = n // 2
    kept = survive(objectives, mu=mu)
    ranks = non_dominated_sort(objectives)
    crowding = crowding_distance(objectives, ranks)
    theirs = RankAndCrowding().do(Problem(n_var=1, n_obj=m), Population.new(F=objectives),
                                  n_survive=mu, random_state=np.random.default_rng(seed))
    # pymoo breaks crowding ties at random, so compare the (rank, crowding) multisets
    mine = sorted(zip(ranks[kept], crowding[kept], strict=True))
    ref = sorted(zip(theirs.get("rank"), m * theirs.get("crowding"), strict=True))
    np.testing.assert_array_equal([r for r, _ in mine], [r for r, _ in ref])
    np.testing.assert_allclose([c for _, c in mine], [c for _, c in ref], rtol=1e-12)


# ---------------------------------------------------------- failed evaluations


def test_sanitize_makes_whole_failed_rows_inf_without_mutating():
    raw = np.array([[1.0, 2.0], [np.nan, 0.0], [0.5, np.inf], [-np.inf, 3.0], [np.nan, np.nan]])
    before = raw.copy()
    clean = sanitize(raw)
    np.testing.assert_array_equal(raw, before)
    np.testing.assert_array_equal(clean[0], [1.0, 2.0])
    assert np.isposinf(clean[1:]).all()
    np.testing.assert_array_equal(sanitize(clean), clean)
    assert sanitize(np.zeros((0, 3))).shape == (0, 3)


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((2, 0)), np.zeros((2, 2, 2))])
def test_sanitize_rejects_bad_shapes(bad):
    with pytest.raises(ValueError, match="objectives"):
        sanitize(bad)


@pytest.mark.parametrize(("seed", "n", "m", "kind"), CASES)
def test_failed_rows_rank_last_together_with_finite_crowding(seed, n, m, kind):
    objectives = with_failures(objective_set(seed, n, m, kind), seed)
    failed = ~np.isfinite(objectives).all(axis=1)
    ranks = non_dominated_sort(objectives)
    assert len(set(ranks[failed])) == 1
    assert ranks[failed][0] > ranks[~failed].max()
    crowding = crowding_distance(objectives, ranks)
    assert not np.isnan(crowding).any()


def test_failed_individuals_are_mutually_non_dominated_and_dominated_by_any_finite():
    assert not dominates([np.nan, 1.0], [np.nan, np.nan])
    assert not dominates([np.nan, np.nan], [np.inf, 0.0])
    assert dominates([1e300, 1e300], [np.nan, -5.0])
    assert not dominates([np.nan, -5.0], [1e300, 1e300])


def test_failed_front_crowding_is_zero_or_boundary():
    three = np.full((3, 2), np.nan)
    np.testing.assert_array_equal(crowding_distance(three, non_dominated_sort(three)), 0.0)
    two = np.array([[0.0, 1.0], [np.nan, 1.0], [np.inf, np.inf]])
    ranks = non_dominated_sort(two)
    np.testing.assert_array_equal(ranks, [0, 1, 1])
    assert np.isposinf(crowding_distance(two, ranks)).all()


# ------------------------------------------------------- dominance and ranking


def test_dominates():
    assert dominates([1.0, 2.0], [1.0, 3.0])
    assert dominates([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    assert not dominates([1.0, 2.0], [1.0, 2.0])
    assert not dominates([1.0, 3.0], [2.0, 2.0])
    assert not dominates([2.0, 2.0], [1.0, 3.0])
    with pytest.raises(ValueError, match="same length"):
        dominates([1.0, 2.0], [1.0, 2.0, 3.0])


@pytest.mark.parametrize(("seed", "n", "m", "kind"), CASES[:9])
def test_ranks_satisfy_the_front_definition(seed, n, m, kind):
    """Independent of pymoo: nobody in a front is dominated by its own or a later front,
    and everyone past the first is dominated by someone in the front just before."""
    objectives = with_failures(objective_set(seed, n, m, kind), seed)
    ranks = non_dominated_sort(objectives)
    assert ranks.dtype == np.int64 and ranks.min() == 0
    for j in range(n):
        dominators = {int(ranks[i]) for i in range(n) if dominates(objectives[i], objectives[j])}
        assert all(r < ranks[j] for r in dominators)
        assert ranks[j] == 0 or ranks[j] - 1 in dominators


def test_equal_rows_share_a_rank_and_empty_population():
    ranks = non_dominated_sort([[1.0, 1.0], [1.0, 1.0], [2.0, 2.0], [2.0, 2.0]])
    np.testing.assert_array_equal(ranks, [0, 0, 1, 1])
    assert non_dominated_sort(np.zeros((0, 2))).shape == (0,)
    assert fronts(np.zeros(0, dtype=int)) == []
    assert survive(np.zeros((0, 2)), mu=0).shape == (0,)


def test_fronts_partition_by_increasing_rank():
    parts = fronts(np.array([2, 0, 1, 0, 2, 5]))
    assert [p.tolist() for p in parts] == [[1, 3], [2], [0, 4], [5]]
    with pytest.raises(ValueError, match="non-negative"):
        fronts(np.array([0, -1]))
    with pytest.raises(ValueError, match="integers"):
        fronts(np.array([0.0, 1.0]))


# ----------------------------------------------------------------- crowding


def test_crowding_by_hand_and_degenerate_fronts():
    front = np.array([[0.0, 4.0], [1.0, 2.0], [3.0, 1.0], [4.0, 0.0]])
    zeros = np.zeros(4, dtype=int)
    np.testing.assert_allclose(crowding_distance(front, zeros), [np.inf, 1.5, 1.25, np.inf])
    assert np.isposinf(crowding_distance([[1.0, 1.0]], [0])).all()
    assert np.isposinf(crowding_distance([[1.0, 1.0], [1.0, 1.0]], [0, 0])).all()
    # a constant objective adds nothing, even to its "boundary" points
    line = np.array([[0.0, 7.0], [1.0, 7.0], [3.0, 7.0], [4.0, 7.0]])
    np.testing.assert_allclose(crowding_distance(line, zeros), [np.inf, 0.75, 0.75, np.inf])
    np.testing.assert_array_equal(crowding_distance(np.ones((5, 3)), np.zeros(5, int)), 0.0)
    with pytest.raises(ValueError, match="entries"):
        crowding_distance(front, np.zeros(3, dtype=int))


def test_crowding_duplicated_extreme_is_one_boundary():
    # ranks given by hand: one objective, so the stable order is easy to read
    zeros = np.zeros(4, dtype=int)
    low = crowding_distance([[0.0], [0.0], [1.0], [2.0]], zeros)
    np.testing.assert_allclose(low, [np.inf, 0.5, 1.0, np.inf])  # first copy at the low end
    high = crowding_distance([[0.0], [1.0], [2.0], [2.0]], zeros)
    np.testing.assert_allclose(high, [np.inf, 1.0, 0.5, np.inf])  # last copy at the high end


# ------------------------------------------------------------------ selection


def test_crowded_better():
    ranks, crowding = np.array([0, 1, 0, 0]), np.array([0.5, np.inf, 2.0, 2.0])
    assert crowded_better(0, 1, ranks, crowding)  # lower rank beats any crowding
    assert not crowded_better(1, 0, ranks, crowding)
    assert crowded_better(2, 0, ranks, crowding)  # same rank: larger crowding
    assert not crowded_better(2, 3, ranks, crowding)  # a tie, both ways
    assert not crowded_better(3, 2, ranks, crowding)
    both_inf = np.array([np.inf, np.inf])
    assert not crowded_better(0, 1, np.array([0, 0]), both_inf)


def test_tournament_prefers_lower_rank_then_larger_crowding():
    rng = np.random.default_rng(0)
    # two individuals always meet each other: the better one always wins
    assert (binary_tournament(np.array([1, 0]), np.array([np.inf, 0.0]), k=200, rng=rng) == 1).all()
    assert (binary_tournament(np.array([0, 0]), np.array([0.1, 0.2]), k=200, rng=rng) == 1).all()
    # the unique worst individual can never win
    ranks, crowding = np.array([0, 0, 1, 1, 2]), np.array([np.inf, 1.0, np.inf, 3.0, np.inf])
    winners = binary_tournament(ranks, crowding, k=5000, rng=rng)
    assert 4 not in winners
    counts = np.bincount(winners, minlength=5)
    assert counts[0] > counts[1] > counts[2] > counts[3]


def test_tournament_breaks_ties_with_the_rng():
    winners = binary_tournament(np.zeros(2, int), np.ones(2), k=4000,
                                rng=np.random.default_rng(1))
    assert 0.45 < winners.mean() < 0.55


def test_tournament_is_reproducible_with_a_fixed_seed():
    objectives = objective_set(3, 100, 2, "ties")
    ranks = non_dominated_sort(objectives)
    crowding = crowding_distance(objectives, ranks)
    a = binary_tournament(ranks, crowding, k=100, rng=np.random.default_rng(42))
    b = binary_tournament(ranks, crowding, k=100, rng=np.random.default_rng(42))
    c = binary_tournament(ranks, crowding, k=100, rng=np.random.default_rng(43))
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.int64 and a.shape == (100,)
    assert not np.array_equal(a, c)


def test_tournament_edge_cases():
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(binary_tournament(np.array([0]), np.array([np.inf]), k=3,
                                                    rng=rng), [0, 0, 0])
    assert binary_tournament(np.zeros(0, int), np.zeros(0), k=0, rng=rng).shape == (0,)
    with pytest.raises(ValueError, match="empty"):
        binary_tournament(np.zeros(0, int), np.zeros(0), k=1, rng=rng)
    with pytest.raises(ValueError, match="k must"):
        binary_tournament(np.zeros(2, int), np.ones(2), k=-1, rng=rng)
    with pytest.raises(ValueError, match="NaN"):
        binary_tournament(np.zeros(2, int), np.array([1.0, np.nan]), k=1, rng=rng)


@pytest.mark.parametrize(("seed", "n", "m", "kind"), CASES)
def test_survive_keeps_whole_first_fronts_then_most_crowded(seed, n, m, kind):
    objectives = with_failures(objective_set(seed, n, m, kind), seed)
    ranks = non_dominated_sort(objectives)
    crowding = crowding_distance(objectives, ranks)
    for mu in (0, 1, n // 3, n // 2, n - 1, n):
        kept = survive(objectives, mu=mu)
        assert kept.dtype == np.int64 and len(kept) == mu == len(set(kept.tolist()))
        if mu == 0:
            continue
        cut = ranks[kept].max()
        assert set(np.flatnonzero(ranks < cut)) <= set(kept.tolist())  # whole better fronts
        assert not (ranks[kept] > cut).any()
        left_out = np.setdiff1d(np.flatnonzero(ranks == cut), kept)
        if left_out.size:
            cut_kept = kept[ranks[kept] == cut]
            assert crowding[cut_kept].min() >= crowding[left_out].max()


def test_survive_orders_best_first_and_breaks_ties_by_index():
    objectives = [[0.0, 3.0], [1.0, 1.0], [3.0, 0.0], [2.0, 2.0], [np.nan, np.nan]]
    np.testing.assert_array_equal(survive(objectives, mu=5), [0, 2, 1, 3, 4])
    np.testing.assert_array_equal(survive(objectives, mu=2), [0, 2])
    # six identical individuals: all crowding 0, the lowest indices survive
    np.testing.assert_array_equal(survive(np.ones((6, 2)), mu=3), [0, 1, 2])


def test_survive_prefers_every_finite_individual_to_a_failed_one():
    objectives = np.array([[np.nan, 0.0], [5.0, 5.0], [np.inf, np.inf], [9.0, 9.0]])
    np.testing.assert_array_equal(survive(objectives, mu=2), [1, 3])


def test_survive_is_deterministic():
    objectives = objective_set(5, 150, 3, "duplicates")
    np.testing.assert_array_equal(survive(objectives, mu=60), survive(objectives.copy(), mu=60))


@pytest.mark.parametrize("mu", [-1, 4, 1.5, True])
def test_survive_rejects_bad_mu(mu):
    with pytest.raises(ValueError, match="mu must"):
        survive(np.zeros((3, 2)), mu=mu)
