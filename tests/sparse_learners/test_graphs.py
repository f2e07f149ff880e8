"""The coordination-graph machinery (sparse_learners.graphs) against brute force.

Random graphs are drawn from fixed seeds. Float tables (standard normal entries) have a
unique maximum almost surely, so a maximiser's joint action is compared with brute force
exactly; small-integer tables have many ties and exactly representable sums, so values
are compared with ``==`` and actions checked to be among the maximisers.
"""

import itertools
import math

import numpy as np
import pytest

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


def test_max_plus_gap_on_cyclic_graphs_is_as_documented():
    """The figures in docs/learners.md ("Max-plus on graphs with cycles"): 200 random
    connected graphs of 8 three-action agents and 14 pairs (7 independent cycles)."""
    exact, mean_gap, worst_gap = cyclic_gap_study()
    assert (exact, round(mean_gap, 4), round(worst_gap, 4)) == (184, 0.0111, 0.6101)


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
