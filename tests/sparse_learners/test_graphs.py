"""The coordination-graph machinery (sparse_learners.graphs) against brute force.

Random graphs are drawn from fixed seeds. Float tables (standard normal entries) have a
unique maximum almost surely, so a maximiser's joint action is compared with brute force
exactly; small-integer tables have many ties and exactly representable sums, so values
are compared with ``==`` and actions checked to be among the maximisers.
"""

import functools
import itertools
import math

import numpy as np
import pytest
from numba import njit

from sparse_learners import graphs, kernels


def brute_force(factors, agents, n_actions):
    """Every joint action of ``agents`` with its value: ``{actions tuple: value}``."""
    result = {}
    for joint in itertools.product(*(range(int(n_actions[i])) for i in agents)):
        result[joint] = graphs.value_of(factors, dict(zip(agents, joint)))
    return result


def random_groups(rng, n_agents, n_groups, max_size=3):
    """``n_groups`` distinct groups of 2 .. ``max_size`` agents (fewer if fewer exist)."""
    n_groups = min(n_groups, sum(math.comb(n_agents, k) for k in range(2, min(max_size, n_agents) + 1)))
    groups = set()
    while len(groups) < n_groups:
        size = int(rng.integers(2, max_size + 1))
        groups.add(tuple(sorted(rng.choice(n_agents, size=min(size, n_agents), replace=False).tolist())))
    return sorted(groups)


def random_factors(rng, groups, n_actions, integers=False):
    """One table per group plus one per agent (the agents' own rules)."""
    factors = []
    for group in list(groups) + [(i,) for i in range(len(n_actions))]:
        shape = tuple(int(n_actions[i]) for i in group)
        table = rng.integers(-3, 4, size=shape).astype(float) if integers else rng.standard_normal(shape)
        factors.append((group, table))
    return factors


def random_tree(rng, n_agents):
    return [tuple(sorted((i, int(rng.integers(0, i))))) for i in range(1, n_agents)]


# -- components --

def test_components_by_hand():
    assert graphs.components(6, [(0, 3), (3, 5), (1, 2)]) == [(0, 3, 5), (1, 2), (4,)]
    assert graphs.components(3, []) == [(0,), (1,), (2,)]
    assert graphs.components(4, [(0, 1, 2, 3)]) == [(0, 1, 2, 3)]
    assert graphs.components(5, [(2, 4), (0, 4), (1, 3), (1, 3)]) == [(0, 2, 4), (1, 3)]


def test_components_against_reachability():
    rng = np.random.default_rng(1)
    for _ in range(200):
        n = int(rng.integers(1, 9))
        groups = random_groups(rng, n, int(rng.integers(0, n + 1)), max_size=min(3, n)) if n > 1 else []
        found = graphs.components(n, groups)
        assert sorted(i for c in found for i in c) == list(range(n))
        # two agents share a component iff a chain of groups joins them
        adjacency = np.eye(n, dtype=bool)
        for g in groups:
            for i, j in itertools.product(g, g):
                adjacency[i, j] = True
        reach = adjacency.copy()
        for k in range(n):
            reach |= reach[:, [k]] & reach[[k], :]
        of = {i: c for c in found for i in c}
        for i, j in itertools.product(range(n), range(n)):
            assert (of[i] == of[j]) == bool(reach[i, j])
        assert found == sorted(found) and all(list(c) == sorted(c) for c in found)


# -- joint values and decisions on one table --

def test_joint_values_lay_tables_along_their_agents():
    n_actions = [2, 3, 2]
    f01 = ((0, 1), np.arange(6.0).reshape(2, 3))
    f2 = ((2,), np.array([10.0, 20.0]))
    f02 = ((0, 2), np.array([[0.5, 0.25], [0.125, 1.0]]))
    table = graphs.joint_values([f01, f2, f02], (0, 1, 2), n_actions)
    assert table.shape == (2, 3, 2)
    for a0, a1, a2 in itertools.product(range(2), range(3), range(2)):
        assert table[a0, a1, a2] == f01[1][a0, a1] + f2[1][a2] + f02[1][a0, a2]
    single = np.array([[-0.0, 1e-300], [3.0, -7.5]])
    assert graphs.joint_values([((0, 1), single)], (0, 1), [2, 2]).tobytes() == single.tobytes()


def test_enumerated_ties_are_the_kernels():
    """Four maximal entries (row-major 1, 3, 4, 5): u in [j/4, (j+1)/4) picks the j-th;
    first_ties the first. The same index as kernels.choose on the joint table."""
    n_actions = [2, 3]
    table = np.array([[0.0, 5.0, 1.0], [5.0, 5.0, 5.0]])
    factors = [((0, 1), table)]
    maximal = [(0, 1), (1, 0), (1, 1), (1, 2)]
    for j, u in enumerate([0.0, 0.3, 0.5, 0.99]):
        actions, value = graphs.maximise_enumerated(factors, (0, 1), n_actions, [u, 0.7])
        assert (actions[0], actions[1]) == maximal[j] and value == 5.0
        index = kernels.choose(table.reshape(1, -1), table.reshape(1, -1), 0, 6, u, kernels.GREEDY, 1.0, 0.0,
                               np.empty(6))
        assert np.ravel_multi_index(maximal[j], (2, 3)) == index
    actions, _ = graphs.maximise_enumerated(factors, (0, 1), n_actions, [0.99, 0.99], first_ties=True)
    assert (actions[0], actions[1]) == (0, 1)


def test_boltzmann_is_eq7_over_the_joint_table():
    """Inverse CDF of exp(Q / T) at u, for a grid of u, equals the sampled joint action."""
    n_actions = [2, 3, 2]
    rng = np.random.default_rng(2)
    factors = random_factors(rng, [(0, 1), (1, 2)], n_actions)
    temperature = 0.7
    flat = graphs.joint_values(factors, (0, 1, 2), n_actions).reshape(-1)
    cumulative = np.cumsum(np.exp(flat / temperature))
    weight_factors = [(group, np.exp(table / temperature)) for group, table in factors]
    for u in np.linspace(0, 1, 97, endpoint=False):
        actions = graphs.boltzmann(factors, weight_factors, (0, 1, 2), n_actions, u, temperature)
        expected = int(np.searchsorted(cumulative, u * cumulative[-1], side="right"))
        assert np.ravel_multi_index((actions[0], actions[1], actions[2]), (2, 3, 2)) == expected


# -- exact maximisation --

@pytest.mark.parametrize("maximiser", [graphs.maximise_enumerated, graphs.variable_elimination])
def test_exact_maximisers_find_the_unique_maximum(maximiser):
    rng = np.random.default_rng(3)
    for _ in range(150):
        n = int(rng.integers(2, 7))
        n_actions = rng.integers(1, 4, size=n)
        factors = random_factors(rng, random_groups(rng, n, int(rng.integers(1, n + 2))), n_actions)
        agents = tuple(range(n))
        every = brute_force(factors, agents, n_actions)
        best = max(every, key=every.get)
        actions, value = maximiser(factors, agents, n_actions, rng.random(n))
        assert tuple(actions[i] for i in agents) == best
        assert math.isclose(value, every[best], rel_tol=0, abs_tol=1e-12)


@pytest.mark.parametrize("first_ties", [False, True])
@pytest.mark.parametrize("maximiser", [graphs.maximise_enumerated, graphs.variable_elimination])
def test_exact_maximisers_with_ties_find_a_maximum(maximiser, first_ties):
    """Integer tables: many maximisers; every one a maximiser chooses is one, and over
    the uniforms the random tie-break reaches more than one of them."""
    rng = np.random.default_rng(4)
    reached_several = 0
    for _ in range(100):
        n = int(rng.integers(2, 6))
        n_actions = rng.integers(2, 4, size=n)
        factors = random_factors(rng, random_groups(rng, n, int(rng.integers(1, n + 1))), n_actions, integers=True)
        agents = tuple(range(n))
        every = brute_force(factors, agents, n_actions)
        optimum = max(every.values())
        chosen = set()
        for _ in range(8):
            actions, value = maximiser(factors, agents, n_actions, rng.random(n), first_ties=first_ties)
            assert value == optimum and every[tuple(actions[i] for i in agents)] == optimum
            chosen.add(tuple(actions[i] for i in agents))
        if first_ties:
            assert len(chosen) == 1
        reached_several += len(chosen) > 1
    assert (reached_several > 20) == (not first_ties)


def test_elimination_order_predicts_the_largest_table():
    """A star on agent 0 (with 3 leaves of 4 actions): eliminating a leaf first builds
    a 2-agent table; eliminating the centre first would build 4 ** 3."""
    n_actions = [2, 4, 4, 4]
    order, largest = graphs.elimination_order([(0, 1), (0, 2), (0, 3)], (0, 1, 2, 3), n_actions)
    assert order == [1, 2, 0, 3] and largest == 8
    # a 4-cycle of 3-action agents: some elimination must join three agents
    order, largest = graphs.elimination_order([(0, 1), (1, 2), (2, 3), (0, 3)], (0, 1, 2, 3), [3] * 4)
    assert largest == 27


def test_worked_example_variable_elimination_and_max_plus():
    """Kok & Vlassis' example graph (JMLR 2006, sec. 3): four agents, Q = f12 + f13 + f34
    (agents 0-indexed here), two actions each; the numbers are ours, worked by hand.

        f01 = [[2, 0], [0, 1]]   f02 = [[0, 3], [1, 0]]   f23 = [[1, 0], [0, 4]]

    Eliminating agent 0 first: phi_12(a1, a2) = max_a0 f01(a0, a1) + f02(a0, a2)
    = [[max(2+0, 0+1), max(2+3, 0+0)], [max(0+0, 1+1), max(0+3, 1+0)]] = [[2, 5], [2, 3]];
    agent 1: phi_2(a2) = max_a1 phi_12(a1, a2) = [2, 5]; agent 2: phi_2(a2) + f23(a2, a3)
    = [[3, 2], [5, 9]], so phi_3(a3) = [5, 9]; agent 3: max 9. Backward: a3 = 1 (of [5, 9]),
    a2 = 1 (of [2, 9], column a3 = 1), a1 = 0 (of phi_12[., 1] = [5, 3]), a0 = 0 (of
    f01[., 0] + f02[., 1] = [5, 0]). Optimum (0, 0, 1, 1), value 2 + 3 + 4 = 9."""
    n_actions = [2, 2, 2, 2]
    factors = [((0, 1), np.array([[2.0, 0.0], [0.0, 1.0]])), ((0, 2), np.array([[0.0, 3.0], [1.0, 0.0]])),
               ((2, 3), np.array([[1.0, 0.0], [0.0, 4.0]]))]
    agents = (0, 1, 2, 3)
    for actions, value in [
        graphs.variable_elimination(factors, agents, n_actions, [0.5] * 4, order=[0, 1, 2, 3]),
        graphs.variable_elimination(factors, agents, n_actions, [0.5] * 4),
        graphs.maximise_enumerated(factors, agents, n_actions, [0.5] * 4),
        graphs.max_plus(factors, agents, n_actions, [0.5] * 4),
    ]:
        assert [actions[i] for i in agents] == [0, 0, 1, 1] and value == 9.0


# -- max-plus --

def test_max_plus_is_exact_on_random_trees():
    """Trees of 2-10 agents (diameter <= 9 < the default 10 rounds), pair tables and each
    agent's own table: max-plus returns the unique maximum, every time."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(2, 11))
        n_actions = rng.integers(2, 4, size=n)
        factors = random_factors(rng, random_tree(rng, n), n_actions)
        agents = tuple(range(n))
        exact, exact_value = graphs.variable_elimination(factors, agents, n_actions, rng.random(n))
        found, value = graphs.max_plus(factors, agents, n_actions, rng.random(n))
        assert found == exact and math.isclose(value, exact_value, abs_tol=1e-12)


def test_max_plus_reaches_a_fixed_point_on_trees_with_hyperedges():
    """Factor-graph trees with groups of three: still exact."""
    rng = np.random.default_rng(6)
    for _ in range(100):
        # agents 0..2k; group j = (0 or an earlier group's agent, 2j+1, 2j+2): a factor tree
        k = int(rng.integers(1, 4))
        groups = []
        for j in range(k):
            anchor = int(rng.integers(0, 2 * j + 1))
            groups.append(tuple(sorted((anchor, 2 * j + 1, 2 * j + 2))))
        n = 2 * k + 1
        n_actions = rng.integers(2, 4, size=n)
        factors = random_factors(rng, groups, n_actions)
        agents = tuple(range(n))
        exact, _ = graphs.maximise_enumerated(factors, agents, n_actions, rng.random(n))
        found, _ = graphs.max_plus(factors, agents, n_actions, rng.random(n))
        assert found == exact


def cyclic_gap_study(seed=7, n_graphs=200, n_agents=8, n_edges=14, n_actions=3, iterations=graphs.MAX_PLUS_ITERATIONS):
    """Max-plus on random cyclic pair graphs (standard normal tables, each agent's own
    table too): ``(graphs solved exactly, mean gap, worst gap)``, the gap
    ``(max - found) / (max - mean)`` of the joint table (0: optimal, 1: no better than a
    uniformly random joint action)."""
    rng = np.random.default_rng(seed)
    pairs = list(itertools.combinations(range(n_agents), 2))
    counts = np.full(n_agents, n_actions)
    agents = tuple(range(n_agents))
    exact, gaps = 0, []
    for _ in range(n_graphs):
        while True:
            chosen = [pairs[i] for i in rng.choice(len(pairs), size=n_edges, replace=False)]
            if len(graphs.components(n_agents, chosen)) == 1:
                break
        factors = random_factors(rng, chosen, counts)
        table = graphs.joint_values(factors, agents, counts)
        _, value = graphs.max_plus(factors, agents, counts, rng.random(n_agents), iterations=iterations)
        best = table.max()
        exact += bool(np.isclose(value, best, rtol=0, atol=1e-12))
        gaps.append((best - value) / (best - table.mean()))
    return exact, float(np.mean(gaps)), float(np.max(gaps))


@pytest.mark.parametrize("n_agents, n_actions, n_edges, figures", [
    (8, 3, 14, (184, 0.0111, 0.6101)),  # 7 independent cycles
    (8, 5, 28, (79, 0.1161, 0.8925)),  # the complete graph of 8 five-action agents (5 ** 8 joint actions)
])
def test_max_plus_gap_on_cyclic_graphs_is_as_documented(n_agents, n_actions, n_edges, figures):
    """Rows of the table in docs/learners.md ("Max-plus on graphs with cycles"), 200 random
    connected graphs each: (graphs solved exactly, mean gap, worst gap)."""
    exact, mean_gap, worst_gap = cyclic_gap_study(n_agents=n_agents, n_edges=n_edges, n_actions=n_actions)
    assert (exact, round(mean_gap, 4), round(worst_gap, 4)) == figures


def test_max_plus_anytime_never_worse_than_its_first_round():
    rng = np.random.default_rng(8)
    for _ in range(50):
        n_actions = np.full(6, 3)
        factors = random_factors(rng, random_groups(rng, 6, 9, max_size=2), n_actions)
        uniforms = rng.random(6)
        one = graphs.max_plus(factors, tuple(range(6)), n_actions, uniforms, iterations=1)[1]
        ten = graphs.max_plus(factors, tuple(range(6)), n_actions, uniforms)[1]
        assert ten >= one


def test_max_plus_needs_an_iteration():
    with pytest.raises(ValueError, match="at least one iteration"):
        graphs.max_plus([((0,), np.zeros(2))], (0,), [2], [0.5], iterations=0)


def test_max_plus_rejects_factors_that_do_not_fit_the_component():
    with pytest.raises(ValueError, match=r"factor 1's table has shape \(2, 2\); its group \(0, 1\) needs \(2, 3\)"):
        graphs.max_plus([((0,), np.zeros(2)), ((0, 1), np.zeros((2, 2)))], (0, 1), [2, 3], [0.5, 0.5])
    with pytest.raises(ValueError, match=r"holds agents \[2\], outside the component \(0, 1\)"):
        graphs.max_plus([((0, 2), np.zeros((2, 2)))], (0, 1), [2, 2, 2], [0.5] * 3)


def boltzmann_of_values(factors, agents, n_actions, uniforms):
    """graphs.boltzmann with the factors' weights at T = 0.4 (the factors themselves where
    they are not numbers, for graphs.boltzmann to refuse)."""
    try:
        weights = [(group, np.exp(np.asarray(table, dtype=np.float64) / 0.4)) for group, table in factors]
    except ValueError:
        weights = factors
    return graphs.boltzmann(factors, weights, agents, n_actions, uniforms[0], 0.4)


DECIDERS = [graphs.maximise_enumerated, graphs.variable_elimination, graphs.max_plus,
            functools.partial(graphs.boltzmann_max_plus, temperature=0.4), boltzmann_of_values]


@pytest.mark.parametrize("decide", DECIDERS)
@pytest.mark.parametrize("entry", [np.nan, np.inf])
def test_maximisers_refuse_a_nan_or_infinite_entry(decide, entry):
    """Neither has an order the maximisers agree on: before the check, with NaN enumeration
    and elimination gave this table's maximum as 0.5, max-plus as 1.0; with +inf max-plus's
    messages (each less its mean) became NaN."""
    table = np.array([[entry, 0.0], [1.0, 0.5]])
    with pytest.raises(ValueError, match=r"factor 1's table \(0, 1\) holds NaN or \+inf"):
        decide([((0,), np.zeros(2)), ((0, 1), table)], (0, 1), [2, 2], [0.5, 0.5])


@pytest.mark.parametrize("decide", DECIDERS)
def test_maximisers_take_minus_inf_and_tables_of_other_numbers(decide):
    """-inf masks a joint action; integer, bool and object tables of numbers are numbers."""
    for table in ([[-np.inf, 0.0], [1.0, 0.5]], np.array([[0, 0], [1, 0]]), np.array([[0.0, 0], [1, 0]], dtype=object)):
        decided = decide([((0,), np.zeros(2)), ((0, 1), np.asarray(table))], (0, 1), [2, 2], [0.5, 0.5])
        if isinstance(decided, tuple):  # a maximiser's (actions, value): the maximum, at (1, 0)
            assert decided[0] == {0: 1, 1: 0} and decided[1] == 1.0
        else:  # a Boltzmann draw
            assert set(decided) == {0, 1}
    with pytest.raises(ValueError, match=r"factor 1's table \(0, 1\) is not numbers"):
        decide([((0,), np.zeros(2)), ((0, 1), np.array([["a", "b"], ["c", "d"]]))], (0, 1), [2, 2], [0.5, 0.5])


def test_boltzmann_takes_overflowing_weights():
    """Weights may overflow to +inf (kernels.choose then recomputes them from the values)."""
    values = np.array([[0.0, 400.0], [1.0, 0.5]])
    with np.errstate(over="ignore"):
        weights = np.exp(values / 0.4)
    assert np.isinf(weights).any()
    actions = graphs.boltzmann([((0, 1), values)], [((0, 1), weights)], (0, 1), [2, 2], 0.5, 0.4)
    assert actions == {0: 0, 1: 1}


# -- the compiled kernel, as the engine calls it --

@njit(_nrt=False)
def kernel_without_reference_counting(n, action_counts, n_factors, factor_sizes, factor_positions, factor_bases,
                                      flat, uniforms, first_ties, iterations, messages, beliefs, towards, scratch,
                                      holders, acts, actions_out):
    """max_plus_kernel inside a function compiled as the engine's loop is (no NRT)."""
    return graphs.max_plus_kernel(n, action_counts, n_factors, factor_sizes, factor_positions, factor_bases, flat,
                                  uniforms, first_ties, iterations, messages, beliefs, towards, scratch, holders,
                                  acts, actions_out)


def run_kernel(factors, agents, n_actions, uniforms, first_ties=False, iterations=graphs.MAX_PLUS_ITERATIONS,
               spare=0):
    """max_plus_kernel through kernel_without_reference_counting, the engine's way:
    ``spare`` extra agents, factors, slots and actions in every array (as a workspace sized
    for the largest component), which start as NaN or -1 (leftovers of other components).
    Returns ``(actions by position, value, beliefs by position)``."""
    counts, sizes, positions, bases, flat = graphs.pack_factors(factors, agents, n_actions)
    n, n_factors = len(agents), len(factors)
    work = graphs.max_plus_workspace(n + spare, n_factors + spare, positions.shape[1] + spare,
                                     int(counts.max()) + spare)
    for array in work:
        array.fill(np.nan if array.dtype == np.float64 else -1)
    padded = np.zeros((n_factors + spare, positions.shape[1] + spare), dtype=np.int64)
    padded[:n_factors, : positions.shape[1]] = positions
    actions = np.full(n + spare, -1, dtype=np.int64)
    value = kernel_without_reference_counting(
        n, np.append(counts, np.full(spare, 7)), n_factors, np.append(sizes, np.ones(spare, np.int64)), padded,
        np.append(bases, np.zeros(spare, np.int64)), np.append(flat, np.full(spare, np.nan)),
        np.append([uniforms[i] for i in agents], np.full(spare, 0.5)), first_ties, iterations, *work, actions)
    beliefs = [work[1][m, : counts[m]].copy() for m in range(n)]
    assert (actions[n:] == -1).all()
    return actions[:n], value, beliefs


def test_kernel_without_reference_counting_is_max_plus_bit_for_bit():
    """Random pair graphs (cycles included) with every agent's own table, random and tied
    (integer) tables, both tie rules, 1-12 rounds: the kernel compiled into a no-NRT
    function, in oversized work arrays full of garbage, returns max_plus's actions and the
    same value bits. (max_plus wraps the same kernel, so this tests the compilation without
    reference counting, the work arrays and the packing, not max-plus itself; the tests
    above check max-plus against exact maxima.)"""
    rng = np.random.default_rng(9)
    for trial in range(200):
        n = int(rng.integers(1, 8))
        n_actions = rng.integers(1, 5, size=n)
        groups = random_groups(rng, n, int(rng.integers(0, 2 * n)), max_size=2) if n > 1 else []
        factors = random_factors(rng, groups, n_actions, integers=trial % 2 == 1)
        uniforms, first_ties, iterations = rng.random(n), bool(trial % 4 >= 2), int(rng.integers(1, 13))
        agents = tuple(range(n))
        expected, value = graphs.max_plus(factors, agents, n_actions, uniforms, first_ties, iterations)
        actions, kernel_value, _ = run_kernel(factors, agents, n_actions, uniforms, first_ties, iterations, spare=2)
        assert [expected[i] for i in agents] == actions.tolist()
        assert np.float64(kernel_value).tobytes() == np.float64(value).tobytes()
        assert value == graphs.value_of(factors, expected)


def test_max_plus_pairs_equal_the_any_size_path():
    """The kernel has a fast path for pair factors. Each pair (i, j) given a one-action
    agent d of its own, placed first (d < i < j: the dummies are agents 0 .. P - 1, the
    original agents shifted by P) with table[0, a_i, a_j] = the pair's, goes through the
    any-size path with the same sums (d's messages are 0): the same actions of the original
    agents (each d takes action 0) and the same value bits, on random cyclic graphs."""
    rng = np.random.default_rng(12)
    for trial in range(100):
        n = int(rng.integers(2, 8))
        n_actions = rng.integers(1, 5, size=n)
        factors = random_factors(rng, random_groups(rng, n, int(rng.integers(1, 2 * n)), max_size=2), n_actions,
                                 integers=trial % 2 == 1)
        shift = sum(len(group) == 2 for group, _ in factors)
        padded, d = [], 0
        for group, table in factors:
            if len(group) == 2:
                padded.append(((d, group[0] + shift, group[1] + shift), table[None]))
                d += 1
            else:
                padded.append(((group[0] + shift,), table))
        padded_actions = [1] * shift + list(n_actions)
        uniforms = rng.random(n)
        expected, value = graphs.max_plus(factors, tuple(range(n)), n_actions, uniforms)
        found, padded_value = graphs.max_plus(padded, tuple(range(shift + n)), padded_actions,
                                              np.concatenate([np.full(shift, 0.5), uniforms]))
        assert found == {d: 0 for d in range(shift)} | {i + shift: a for i, a in expected.items()}
        assert np.float64(padded_value).tobytes() == np.float64(value).tobytes()


# -- Boltzmann beyond enumeration: sampling the beliefs --

def test_boltzmann_max_plus_on_separate_agents_is_eq7_by_hand():
    """Only single-agent factors: Q(a) = Q_0(a_0) + Q_1(a_1) separates, so Eq. 7's joint is
    the product of exp(Q_i / T) per agent, and each belief is Q_i minus its mean (same
    distribution). T = 0.5, Q_0 = T ln [1, 3] (P = 1/4, 3/4), Q_1 = T ln [1, 2, 5]
    (P = 1/8, 2/8, 5/8): agent 0 takes 1 iff u_0 >= 1/4; agent 1 takes 0 below 1/8, 1 below
    3/8, else 2."""
    temperature = 0.5
    factors = [((0,), temperature * np.log([1.0, 3.0])), ((1,), temperature * np.log([1.0, 2.0, 5.0]))]
    for u0, u1 in itertools.product((np.arange(64) + 0.5) / 64, repeat=2):
        actions = graphs.boltzmann_max_plus(factors, (0, 1), [2, 3], [u0, u1], temperature)
        assert actions == {0: int(u0 >= 1 / 4), 1: int(u1 >= 1 / 8) + int(u1 >= 3 / 8)}


def test_boltzmann_max_plus_on_separate_agents_is_each_agents_choose():
    """Random single-agent tables on components up to 6 agents: each agent's action is the
    kernels' Boltzmann choose on its own table minus its mean (summed left to right), with
    its own uniform, bit for bit."""
    rng = np.random.default_rng(10)
    for _ in range(200):
        n = int(rng.integers(1, 7))
        n_actions = rng.integers(1, 6, size=n)
        factors = random_factors(rng, [], n_actions)
        uniforms, temperature = rng.random(n), float(rng.uniform(0.1, 2.0))
        actions = graphs.boltzmann_max_plus(factors, tuple(range(n)), n_actions, uniforms, temperature)
        for i, (_, table) in enumerate(factors):
            belief = (table - sum(table.tolist()) / len(table)).reshape(1, -1)
            weights = np.exp(belief / temperature)
            assert actions[i] == kernels.choose(belief, weights, 0, len(table), uniforms[i], kernels.BOLTZMANN,
                                                temperature, 0.0, np.empty(len(table)))


def test_boltzmann_max_plus_samples_the_product_of_the_belief_distributions():
    """A 4-cycle of 3-action agents with their own tables, T = 0.5: over 20,000 draws (fixed
    seed) every joint action's frequency is within 4 standard errors of the product of the
    agents' Boltzmann distributions over their final beliefs (which is not Eq. 7's joint:
    the test also sees them differ)."""
    rng = np.random.default_rng(11)
    n_actions, temperature, draws = np.full(4, 3), 0.5, 20_000
    factors = random_factors(rng, [(0, 1), (1, 2), (2, 3), (0, 3)], n_actions)
    agents = (0, 1, 2, 3)
    _, _, beliefs = run_kernel(factors, agents, n_actions, rng.random(4))
    marginals = [np.exp(b / temperature) / np.exp(b / temperature).sum() for b in beliefs]
    expected = np.einsum("a,b,c,d->abcd", *marginals).reshape(-1)
    counts = np.zeros(81)
    for uniforms in rng.random((draws, 4)):
        actions = graphs.boltzmann_max_plus(factors, agents, n_actions, uniforms, temperature)
        counts[np.ravel_multi_index(tuple(actions[i] for i in agents), (3, 3, 3, 3))] += 1
    frequencies = counts / draws
    assert np.all(np.abs(frequencies - expected) <= 4 * np.sqrt(expected * (1 - expected) / draws) + 1e-12)
    joint = np.exp(graphs.joint_values(factors, agents, n_actions).reshape(-1) / temperature)
    assert np.abs(joint / joint.sum() - expected).max() > 0.05


def test_boltzmann_max_plus_needs_a_positive_temperature():
    with pytest.raises(ValueError, match="temperature > 0, got 0.0"):
        graphs.boltzmann_max_plus([((0,), np.zeros(2))], (0,), [2], [0.5], 0.0)


if __name__ == "__main__":
    # The tables of docs/learners.md ("Max-plus on graphs with cycles"):
    # python tests/sparse_learners/test_graphs.py
    print("agents actions pairs rounds exact mean_gap worst_gap")
    for n_agents, n_actions, n_edges, iterations in [(8, 3, 14, 1), (8, 3, 14, 3), (8, 3, 14, 10), (8, 3, 14, 30),
                                                     (8, 3, 28, 10), (6, 5, 9, 10), (6, 5, 15, 10), (8, 5, 14, 10),
                                                     (8, 5, 28, 10)]:
        exact, mean_gap, worst_gap = cyclic_gap_study(n_agents=n_agents, n_edges=n_edges, n_actions=n_actions,
                                                      iterations=iterations)
        print(f"{n_agents} {n_actions} {n_edges} {iterations} {exact}/200 {mean_gap:.4f} {worst_gap:.4f}")


# -- rejected factor lists: the maximisers would read them silently wrong --

T32 = np.array([[0.0, 9.0], [1.0, 0.0], [2.0, 0.0]])  # shape (3, 2): agent 1 (3 actions) on axis 0


@pytest.mark.parametrize("factors, agents, match", [
    ([((1, 0), T32)], (0, 1), r"factor 0's group must be distinct agents in ascending order, got \(1, 0\)"),
    ([((0, 0), np.zeros((2, 2)))], (0,), r"factor 0's group must be distinct agents in ascending order, got \(0, 0\)"),
    ([((), np.zeros(()))], (0, 1), "factor 0's group must be distinct agents"),
    ([((0, 1), np.zeros((3, 2)))], (0, 1), r"factor 0's table has shape \(3, 2\); its group \(0, 1\) needs \(2, 3\)"),
    ([((0, 1), T32.T)], (1, 0), r"agents must be distinct and ascending, got \(1, 0\)"),
    ([((0, 2), np.zeros((2, 2)))], (0, 1), r"holds agents \[2\], outside the component \(0, 1\)"),
], ids=["unsorted group", "repeated agent", "empty group", "table of another shape", "unsorted agents", "outside"])
def test_every_maximiser_refuses_factors_it_would_misread(factors, agents, match):
    n_actions, uniforms = [2, 3, 2], [0.5] * 3
    weights = [(g, np.exp(t)) for g, t in factors]
    calls = {
        "joint_values": lambda: graphs.joint_values(factors, agents, n_actions),
        "enumerated": lambda: graphs.maximise_enumerated(factors, agents, n_actions, uniforms),
        "elimination": lambda: graphs.variable_elimination(factors, agents, n_actions, uniforms),
        "max_plus": lambda: graphs.max_plus(factors, agents, n_actions, uniforms),  # a repeated agent: heap corruption
        "boltzmann_max_plus": lambda: graphs.boltzmann_max_plus(factors, agents, n_actions, uniforms, 1.0),
        "boltzmann": lambda: graphs.boltzmann(factors, weights, agents, n_actions, 0.5, 1.0),
    }
    for name, call in calls.items():
        with pytest.raises(ValueError, match=match):
            call()


@pytest.mark.parametrize("groups, match", [([(-1, 0)], r"got \(-1, 0\)"), ([(0, 3)], r"got \(0, 3\)"),
                                           ([()], r"got \(\)")])
def test_components_refuse_agents_outside_the_graph(groups, match):
    with pytest.raises(ValueError, match=r"a group must hold agents in 0 \.\. 2, " + match):
        graphs.components(3, groups)


@pytest.mark.parametrize("temperature", [0.0, -1.0, math.nan])
def test_boltzmann_needs_a_positive_temperature(temperature):
    factors = [((0,), np.zeros(2))]
    with pytest.raises(ValueError, match="temperature > 0"):
        graphs.boltzmann(factors, factors, (0,), [2], 0.5, temperature)


@pytest.mark.parametrize("iterations", [1.5, True, 0])
def test_max_plus_needs_a_whole_number_of_iterations(iterations):
    with pytest.raises(ValueError, match=r"at least one iteration \(an integer\)"):
        graphs.max_plus([((0,), np.zeros(2))], (0,), [2], [0.5], iterations=iterations)
