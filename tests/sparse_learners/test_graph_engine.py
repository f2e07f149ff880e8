"""The compiled engine for CoordinationGraphLearners (sparse_learners/graph_loop.py): the
pursuit model's compiled coordination and contexts equal the Python ones on every state
tried; generic loop and engine give the same tables (every byte), statistics and
evaluations on the pursuit game for n = 2 (also SparseTabularLearners' tables), 3 and 4
and on a three-agent game of the tests' own with overlapping pairs; "auto" selects the
engine; what the engine cannot run is refused clearly, changing nothing."""

import functools
import itertools
import math
import types

import numpy as np
import pytest
from numba import njit
from numba.extending import register_jitable
from sparse_helpers import ExactTableEnv, TableEnv

from pursuit_env import GroupContexts, PredatorPreyEnv, close_to_coordinate, coordinating_pairs, rules
from pursuit_env.model import active_pairs, context_index
from sparse_learners import (CoordinationGraphLearners, IndependentLearners, MDPLearners, SparseTabularLearners, engine,
                             graph_loop, graphs, kernels)

PARAMS = {
    "boltzmann": {},
    "epsilon": {"exploration": "epsilon_greedy", "epsilon": 0.2},
    "epsilon_first_ties": {"exploration": "epsilon_greedy", "epsilon": 0.2, "greedy_ties": "first"},
    "reward_shares": {"shares": "reward", "temperature": 0.7},
    "q_shares": {"shares": "q", "temperature": 0.7, "initial_q": 0.3},
}


def table_bytes(learner):
    return [t.tobytes() for t in learner._tables]


def assert_same_stats(a, b):
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), key
        assert np.asarray(a[key]).dtype == np.asarray(b[key]).dtype, key


# -- the compiled twins of coordinating_pairs and GroupContexts.index --

def random_cells(rng, n, grid_size=10):
    """``[prey, predator_0, ...]``: distinct random cells."""
    return rng.choice(grid_size * grid_size, size=n + 1, replace=False).astype(np.int64)


def python_state(cells, grid_size=10):
    """The env's ``state()`` of ``cells``: each predator's ``(dx, dy)`` from the prey."""
    return np.array([v for c in cells[1:] for v in rules.relative_position(int(c), int(cells[0]), grid_size)])


@pytest.mark.parametrize("n", [2, 3, 4, 6])
@pytest.mark.parametrize("distance", [1, 2, 3, math.inf])  # inf: every pair coordinates
def test_compiled_coordination_and_contexts_equal_the_python_ones(n, distance):
    """On every two-predator state and on 3,000 random states for more predators: the
    compiled active_pairs names coordinating_pairs' pairs in its order, and context_index
    is GroupContexts.index for every group (pairs, single predators; both kinds of context)."""
    env = PredatorPreyEnv(n_predators=n)
    model = env.compiled_model()
    coordinate = coordinating_pairs if distance == 2 else functools.partial(coordinating_pairs, distance=distance)
    kinds = [False, True] if n <= 3 else [False]
    graphs = {whole: model.coordination_graph(coordinate, GroupContexts(n, whole_state=whole)) for whole in kinds}
    pairs = [tuple(p) for p in graphs[False].pairs]
    assert pairs == list(itertools.combinations(range(n), 2))
    if n == 2:
        all_cells = [np.array([0, *(int(r) for r in rules.index_to_relative_cells(i, 2, 100))]) for i in
                     range(env.n_states)]
    else:
        rng = np.random.default_rng(n * 10 + min(distance, 9))
        all_cells = [random_cells(rng, n) for _ in range(3000)]
    out = np.empty(len(pairs), dtype=np.int64)
    members = np.empty(n, dtype=np.int64)
    seen = set()
    for cells in all_cells:
        state = python_state(cells)
        count = active_pairs(cells, graphs[False].data, out)
        assert [pairs[p] for p in out[:count]] == coordinating_pairs(state, distance=distance)
        seen.add(count)
        for whole, graph in graphs.items():
            contexts = GroupContexts(n, whole_state=whole)
            for group in [(i,) for i in range(n)] + pairs:
                members[: len(group)] = group
                row = context_index(cells, graph.data, members, len(group))
                assert row == contexts.index(state, group)
                assert 0 <= row < contexts.count(group)
    if distance == math.inf:
        assert seen == {len(pairs)}
    else:
        assert len(seen) > 1  # the states tried include coordinated and uncoordinated ones


def test_the_model_compiles_only_its_own_coordination_and_contexts():
    model = PredatorPreyEnv(n_predators=3).compiled_model()
    assert model.coordination_graph(coordinating_pairs, GroupContexts(3)) is not None
    assert model.coordination_graph(lambda s: coordinating_pairs(s), GroupContexts(3)) is None
    assert model.coordination_graph(coordinating_pairs, GroupContexts(4)) is None
    assert model.coordination_graph(coordinating_pairs, GroupContexts(3, grid_size=5)) is None
    assert model.coordination_graph(coordinating_pairs, None) is None
    singles = GroupContexts(3, pairs=False)
    assert [tuple(p) for p in model.coordination_graph(coordinating_pairs, singles).pairs] == [(0, 1), (0, 2), (1, 2)]
    never = functools.partial(coordinating_pairs, distance=-1)
    for context in (singles, GroupContexts(3)):
        assert model.coordination_graph(never, context).pairs.shape == (0, 2)  # no pair is ever within -1


def test_singles_only_contexts_hold_il_alone_and_learn_the_tables_of_the_full_ones():
    """Independent learners at n = 3 (the scaling study's IL): pairs at distance -1 with
    GroupContexts(3, pairs=False) allocate the three single tables only (3 x 99 x 5 values),
    and learn them bit for bit as the full contexts' learner learns its single tables (whose
    pair tables stay untouched), with the same statistics, in both backends."""
    never = functools.partial(coordinating_pairs, distance=-1)
    results = []
    for pairs in (False, True):
        for backend in ("python", "compiled"):
            env = PredatorPreyEnv(n_predators=3, max_cycles=300)
            learner = CoordinationGraphLearners(env, coordination=never, context=GroupContexts(3, pairs=pairs), seed=4)
            results.append((learner, learner.learn(env, 4, backend=backend),
                            learner.evaluate(env, episodes=3, max_steps=100, seed=1, backend=backend)))
    singles = results[0][0]
    assert singles.groups == [(0,), (1,), (2,)] and singles.n_values == 3 * 99 * 5
    assert results[2][0].n_values == 3 * 99 * 5 + 3 * 9702 * 25
    for learner, stats, evaluation in results[1:]:
        assert_same_stats(stats, results[0][1])
        assert_same_stats(evaluation, results[0][2])
        for g in range(3):
            assert learner._tables[g].tobytes() == singles._tables[g].tobytes()
        assert all((t == 0).all() for t in learner._tables[3:])
    assert (singles._tables[0] != 0).sum() > 50


# -- generic loop and engine on the pursuit game --

def pursuit_learner(n, params, *, whole_state=False, max_cycles=200, seed=4):
    env = PredatorPreyEnv(n_predators=n, max_cycles=max_cycles)
    learner = CoordinationGraphLearners(env, coordination=coordinating_pairs,
                                        context=GroupContexts(n, whole_state=whole_state), seed=seed, **PARAMS[params])
    return learner, env


def run_both(make, episodes, evaluation):
    """``(learner, stats, evaluation)`` from the generic loop and from the engine."""
    results = []
    for backend in ("python", "compiled"):
        learner, env = make()
        stats = learner.learn(env, episodes, backend=backend)
        results.append((learner, stats, learner.evaluate(env, backend=backend, **evaluation)))
    return results


@pytest.mark.parametrize("params", list(PARAMS))
def test_two_predators_engine_equals_generic_and_the_sparse_learner(params):
    """n = 2, every group keyed by the global state: generic and engine equal each other and
    SparseTabularLearners (paper's predicate) in both backends: values in every state,
    statistics, greedy evaluation. Early episodes rarely capture: two parameter sets run
    long enough to see captures (terminal updates), the others 300-step episodes."""
    long = params in ("boltzmann", "q_shares")
    episodes, max_cycles = (30, 1000) if long else (15, 300)
    evaluation = {"episodes": 10, "max_steps": 150, "seed": 2}
    (python, stats_p, eval_p), (compiled, stats_c, eval_c) = run_both(
        lambda: pursuit_learner(2, params, whole_state=True, max_cycles=max_cycles), episodes, evaluation)
    assert table_bytes(python) == table_bytes(compiled)
    assert_same_stats(stats_p, stats_c)
    assert_same_stats(eval_p, eval_c)
    if long:
        assert stats_p["terminated"].any() and not stats_p["terminated"].all()
    pair, rows = compiled._tables[2], compiled._tables[:2]
    assert (pair != PARAMS[params].get("initial_q", 0.0)).sum() > 100
    for backend in ("python", "compiled"):
        env = PredatorPreyEnv(max_cycles=max_cycles)
        sparse = SparseTabularLearners(env, coordinated=close_to_coordinate, seed=4, **PARAMS[params])
        assert_same_stats(sparse.learn(env, episodes, backend=backend), stats_c)
        assert_same_stats(sparse.evaluate(env, backend=backend, **evaluation), eval_c)
        nobody = dict.fromkeys(sparse.agents)  # observations are not used with state keys
        for index in range(env.n_states):
            values = sparse.values(nobody, env.state_from_index(index))
            if "joint" in values:
                assert pair[index].tobytes() == values["joint"].reshape(-1).tobytes(), index
            else:
                for i, agent in enumerate(sparse.agents):
                    assert rows[i][index].tobytes() == values[agent].tobytes(), (index, agent)


@pytest.mark.parametrize("distance, dedicated", [(-1, IndependentLearners), (math.inf, MDPLearners)])
def test_the_empty_and_the_complete_pursuit_graph_learn_il_and_mdp_tables_in_the_engine(distance, dedicated):
    """The presets benchmarks/core_choice.py times against the dedicated engines: pairs at
    distance -1 (never) and inf (always), every rule keyed by the global state, learn
    IndependentLearners' and MDPLearners' tables bit for bit, with the same statistics."""
    env_graph, env_dedicated = PredatorPreyEnv(max_cycles=1000), PredatorPreyEnv(max_cycles=1000)
    cg = CoordinationGraphLearners(env_graph, coordination=functools.partial(coordinating_pairs, distance=distance),
                                   context=GroupContexts(2, whole_state=True), seed=4)
    other = dedicated(env_dedicated, seed=4)
    stats = cg.learn(env_graph, 30, backend="compiled")
    assert_same_stats(stats, other.learn(env_dedicated, 30, backend="compiled"))
    assert stats["terminated"].any()
    nobody = dict.fromkeys(other.agents)
    for index in range(env_dedicated.n_states):
        values = other.values(nobody, env_dedicated.state_from_index(index))
        if dedicated is MDPLearners:
            assert cg._tables[2][index].tobytes() == values["joint"].reshape(-1).tobytes(), index
        else:
            for i, agent in enumerate(other.agents):
                assert cg._tables[i][index].tobytes() == values[agent].tobytes(), (index, agent)
    learned = cg._tables[2] if dedicated is MDPLearners else cg._tables[0]
    assert (learned != 0).sum() > 100


@pytest.mark.parametrize("n", [3, 4])
@pytest.mark.parametrize("params", ["boltzmann", "epsilon_first_ties", "reward_shares", "q_shares"])
def test_more_predators_engine_equals_generic(n, params):
    """n = 3 and 4, pair contexts (overlapping pairs, components of up to n predators)."""
    episodes = 8 if n == 3 else 5
    (python, stats_p, eval_p), (compiled, stats_c, eval_c) = run_both(
        lambda: pursuit_learner(n, params, max_cycles=150), episodes, {"episodes": 3, "max_steps": 100, "seed": 1})
    assert table_bytes(python) == table_bytes(compiled)
    assert_same_stats(stats_p, stats_c)
    assert_same_stats(eval_p, eval_c)
    initial = PARAMS[params].get("initial_q", 0.0)
    changed_pairs = [g for g, t in zip(compiled.groups, compiled._tables) if len(g) == 2 and (t != initial).any()]
    assert len(changed_pairs) >= 2


@pytest.mark.parametrize("values", ["ties", "distinct"])
def test_greedy_next_action_on_set_values_engine_equals_generic(values):
    """The engine's a* (the first maximal joint action, found by pruned enumeration) from
    tables set to multiples of 1/4 (sums exact: many exact ties between joint actions) or to
    distinct values, at n = 4 (components of up to four predators): the engine and the
    generic loop pick the same a* at every step, so they give the same tables and statistics."""
    def make():
        learner, env = pursuit_learner(4, "boltzmann", max_cycles=100)
        rng = np.random.default_rng(7)
        for table, weights in zip(learner._tables, learner._weights):
            table[...] = rng.integers(-4, 5, table.shape) / 4 if values == "ties" else rng.normal(size=table.shape)
            kernels.refresh_weights(table, weights, learner.temperature)
        return learner, env

    (python, stats_p, eval_p), (compiled, stats_c, eval_c) = run_both(make, 6, {"episodes": 3, "max_steps": 100,
                                                                               "seed": 1})
    assert table_bytes(python) == table_bytes(compiled)
    assert_same_stats(stats_p, stats_c)
    assert_same_stats(eval_p, eval_c)
    assert stats_c["steps"].sum() > 100


def test_a_one_rule_component_is_decided_on_its_row_as_its_enumeration_is():
    """graph_loop.row_decision, the engine's decision of a component of one rule (a single
    agent, or a pair in no other pair) on the rule's own row: Boltzmann takes choose's action
    from the weights for every u, u * total on a running sum included, and returns -1 (the
    enumeration then decides, with choose's fallback) when they sum to 0 or overflow; greedy
    takes the first maximum of the values. The row is read from its offset in flat tables, as
    the engine reads it, and the other table holds other numbers (a swap would be seen)."""
    rng = np.random.default_rng(11)
    rows = [rng.exponential(size=n) for n in (1, 5, 25)]
    rows += [np.array([0.0, 0.0, 3.0, 0.0]), np.ones(5), np.array([1e-300, 1.0, 1e-300]), np.array([2.0, 0, 0, 0, 0])]
    for row in rows:
        weights = np.concatenate([rng.random(3), row, rng.random(2)])
        values = rng.normal(size=weights.size)
        scratch = np.empty(row.size)
        us = np.concatenate([rng.random(200), [0.0, np.nextafter(1.0, 0.0)], np.cumsum(row)[:-1] / row.sum()])
        for u in us:
            u = float(min(u, np.nextafter(1.0, 0.0)))
            expected = kernels.choose(row.reshape(1, -1), row.reshape(1, -1), 0, row.size, u, kernels.BOLTZMANN,
                                      0.4, 0.0, scratch)
            assert graph_loop.row_decision(values, weights, 3, row.size, u, True) == expected
    for weights in (np.zeros(5), np.array([1.0, math.inf, 2.0]), np.array([1e308, 1e308, 1.0])):
        assert graph_loop.row_decision(np.ones(weights.size), weights, 0, weights.size, 0.5, True) == -1
    for row in (np.array([0.25, 0.5, 0.5, -1.0]), np.array([3.0]), rng.integers(-2, 3, 25) / 4, rng.normal(size=25)):
        values = np.concatenate([[9.0], row])
        weights = rng.exponential(size=values.size)
        assert graph_loop.row_decision(values, weights, 1, row.size, 0.9, False) == np.argmax(row)  # the first


# -- a game of the tests' own: three agents, overlapping pairs, shared context rows --

RING_STATES = 11  # state 10 is terminal
RING_PAIRS = ((0, 1), (0, 2), (1, 2))


@register_jitable
def ring_rule(s, a0, a1, a2, u):
    """Transition of the ring game: ``(s', r_0, r_1, r_2, terminated)``, non-dyadic rewards."""
    s_next = (s + a0 + 2 * a1 + 3 * a2 + (1 if u < 0.3 else 0)) % RING_STATES
    r0 = 0.37 * (a0 == a1) - 0.11 * s
    r1 = -0.23 * a1 + 0.05 * s + (0.7 if u < 0.5 else 0.0)
    r2 = 0.31 * (a1 == a2) - 0.13 * a0
    return s_next, r0, r1, r2, s_next == RING_STATES - 1


@register_jitable
def ring_pairs(s, out):
    """The pairs (indices into RING_PAIRS) coordinating in state ``s``, into ``out``; their count."""
    kind = s % 4
    if kind == 0:
        return 0
    if kind == 1:
        out[0] = 0
        return 1
    if kind == 2:
        out[0] = 2
        out[1] = 0  # overlapping, and not in lexicographic order
        return 2
    out[0] = 1
    out[1] = 2
    out[2] = 0
    return 3


@register_jitable
def ring_context(s, first, size):
    """A group's context: a few rows shared between states (pairs 5, single agents 3)."""
    return (s + first) % 5 if size == 2 else (s + first) % 3


def ring_coordination(state):
    out = np.empty(3, dtype=np.int64)
    return [RING_PAIRS[p] for p in out[: ring_pairs(int(state[0]), out)]]


class RingContexts:
    groups = list(RING_PAIRS)

    def count(self, group):
        return 5 if len(group) == 2 else 3

    def index(self, state, group):
        return ring_context(int(state[0]), group[0], len(group))


@njit
def _ring_reset(state, rng, data):
    state[0] = int(rng.random() * (RING_STATES - 1))


@njit
def _ring_step(state, actions, rng, data, rewards_out):
    s, r0, r1, r2, terminated = ring_rule(state[0], actions[0], actions[1], actions[2], rng.random())
    state[0] = s
    rewards_out[0] = r0
    rewards_out[1] = r1
    rewards_out[2] = r2
    return terminated


@njit
def _ring_index(state, data):
    return state[0]


@njit
def _ring_active_pairs(state, data, out):
    return ring_pairs(state[0], out)


@njit
def _ring_context_index(state, data, group, size):
    return ring_context(state[0], group[0], size)


class RingEnv(ExactTableEnv):
    """ring_rule as a ParallelEnv (exact state protocol) with a compiled model and graph
    drawing the same random numbers (reset: one uniform; step: one uniform)."""

    def __init__(self, max_steps=25):
        super().__init__(RING_STATES, [2, 3, 2], self._ring, n_exact=RING_STATES - 1, max_steps=max_steps)
        self.np_random = np.random.default_rng()

    def _ring(self, s, actions):
        s_next, r0, r1, r2, terminated = ring_rule(s, *actions, self.np_random.random())
        return s_next, (r0, r1, r2), terminated

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        if not options:
            options = {"state": int(self.np_random.random() * (RING_STATES - 1))}
        return super().reset(seed, options)

    def compiled_model(self):
        def coordination_graph(coordination, context):
            if coordination is not ring_coordination or not isinstance(context, RingContexts):
                return None
            return types.SimpleNamespace(pairs=np.array(RING_PAIRS, dtype=np.int64), data=(0,),
                                         active_pairs=_ring_active_pairs, context_index=_ring_context_index)

        return types.SimpleNamespace(
            n_agents=3, n_actions=np.array([2, 3, 2], dtype=np.int64), n_states=RING_STATES - 1, state_size=1,
            max_steps=self._max_steps, data=(0,), reset=_ring_reset, step=_ring_step, index=_ring_index,
            start_state=lambda options: np.array([options["state"]], dtype=np.int64),
            coordination_graph=coordination_graph)


def ring_learner(params, seed=6, **kwargs):
    env = RingEnv()
    return CoordinationGraphLearners(env, coordination=ring_coordination, context=RingContexts(), seed=seed,
                                     **{**PARAMS[params], **kwargs}), env


@pytest.mark.parametrize("params", list(PARAMS))
def test_ring_game_engine_equals_generic(params):
    """Every kind of rule interaction (a component of three agents from two overlapping
    pairs, three pairs on a cycle, rows shared between states, terminal and truncated
    endings): the same tables, statistics and evaluations, from random starts and given ones."""
    results = []
    for backend in ("python", "compiled"):
        learner, env = ring_learner(params)
        stats = learner.learn(env, 150, backend=backend)
        evaluation = learner.evaluate(RingEnv(), starts=[{"state": 1}, {"state": 6}], repeats=3, seed=3,
                                      backend=backend)
        random_starts = learner.evaluate(RingEnv(), episodes=6, seed=5, backend=backend)
        stats_more = learner.learn(env, 40, backend=backend)  # continues the same streams
        results.append((table_bytes(learner), stats, evaluation, random_starts, stats_more))
    (tables_p, *rest_p), (tables_c, *rest_c) = results
    assert tables_p == tables_c
    for a, b in zip(rest_p, rest_c):
        assert_same_stats(a, b)
    stats = rest_p[0]
    assert stats["terminated"].any() and not stats["terminated"].all()
    learner, _ = ring_learner(params)
    assert all(t.tobytes() != u for t, u in zip(learner._tables, tables_c))  # every table moved


def test_weights_twins_and_their_overflow_engine_equals_generic():
    """Boltzmann weighs a joint action by the product of its rules' weights twins
    (exp(rho / T), kept up to date by every update). At T = 0.002 the ring's values overflow
    them: both paths then fall back to exp((Q - max Q) / T) over the joint values, alike."""
    results = []
    for backend in ("python", "compiled"):
        learner, env = ring_learner("boltzmann", temperature=0.002, initial_q=0.5)
        stats = learner.learn(env, 60, backend=backend)
        results.append((learner, stats))
    (python, stats_p), (compiled, stats_c) = results
    assert table_bytes(python) == table_bytes(compiled)
    assert_same_stats(stats_p, stats_c)
    for learner in (python, compiled):
        for table, weights in zip(learner._tables, learner._weights):
            expected = np.empty_like(table)
            kernels.refresh_weights(table, expected, learner.temperature)
            assert weights.tobytes() == expected.tobytes()
    assert any(np.isinf(w).any() for w in compiled._weights)  # the fallback was needed


@pytest.mark.parametrize("params", list(PARAMS))
@pytest.mark.parametrize("maximiser, limit", [("auto", 6), ("max_plus", graphs.ENUMERATION_LIMIT)])
def test_ring_game_with_max_plus_engine_equals_generic(params, maximiser, limit):
    """Max-plus in the engine: the ring's three-agent component (12 joint actions) beyond an
    enumeration limit of 6, or every component with maximiser="max_plus" (Boltzmann beyond
    the limit from max-plus beliefs, greedy and a* by max-plus, epsilon-greedy's uniform
    joint action): the same tables, statistics and evaluations as the generic loop."""
    results = []
    for backend in ("python", "compiled"):
        learner, env = ring_learner(params, maximiser=maximiser, enumeration_limit=limit, max_plus_iterations=4)
        stats = learner.learn(env, 120, backend=backend)
        evaluation = learner.evaluate(RingEnv(), episodes=6, seed=5, backend=backend)
        results.append((table_bytes(learner), stats, evaluation))
    (tables_p, *rest_p), (tables_c, *rest_c) = results
    assert tables_p == tables_c
    for a, b in zip(rest_p, rest_c):
        assert_same_stats(a, b)
    if maximiser == "auto":  # exploring from max-plus beliefs is not Eq. 7: the tables differ from enumeration's
        enumerated, _ = ring_learner(params)
        enumerated.learn(RingEnv(), 120, backend="compiled")
        assert table_bytes(enumerated) != tables_c


@pytest.mark.parametrize("params", ["boltzmann", "epsilon", "q_shares"])
def test_pursuit_beyond_the_enumeration_limit_engine_equals_generic(params):
    """Four predators with an enumeration limit of 25 joint actions: every component of three
    or four predators runs max-plus, in both paths alike."""
    def make():
        env = PredatorPreyEnv(n_predators=4, max_cycles=120)
        return CoordinationGraphLearners(env, coordination=coordinating_pairs, context=GroupContexts(4), seed=4,
                                         enumeration_limit=25, **PARAMS[params]), env
    (python, stats_p, eval_p), (compiled, stats_c, eval_c) = run_both(make, 5,
                                                                      {"episodes": 3, "max_steps": 80, "seed": 1})
    assert table_bytes(python) == table_bytes(compiled)
    assert_same_stats(stats_p, stats_c)
    assert_same_stats(eval_p, eval_c)


def test_eight_predators_run_in_the_engine(monkeypatch):
    """n = 8 (components of up to 5^8 joint actions: max-plus beyond the default limit of
    5^6): the engine's tables equal the generic loop's after a few short episodes (in which
    max-plus decided, counted in the generic loop), and a longer compiled training learns to
    capture."""
    calls = []
    for name in ("max_plus", "boltzmann_max_plus"):
        real = getattr(graphs, name)
        monkeypatch.setattr(graphs, name, lambda *a, real=real, name=name, **k: calls.append(name) or real(*a, **k))

    def make():
        env = PredatorPreyEnv(n_predators=8, max_cycles=40)
        return CoordinationGraphLearners(env, coordination=coordinating_pairs, context=GroupContexts(8),
                                         seed=2), env
    (python, stats_p, _), (compiled, stats_c, _) = run_both(make, 3, {"episodes": 2, "max_steps": 30, "seed": 1})
    assert "max_plus" in calls and "boltzmann_max_plus" in calls
    assert table_bytes(python) == table_bytes(compiled)
    assert_same_stats(stats_p, stats_c)
    learner, env = make()
    env = PredatorPreyEnv(n_predators=8, max_cycles=1000)
    learner.learn(env, 300, backend="compiled")
    greedy = learner.evaluate(env, episodes=50, max_steps=1000, seed=3, backend="compiled")
    assert greedy["terminated"].mean() > 0.9


def test_ring_share_schemes_differ():
    """The reward and Q share schemes change the tables here (so the tests above see them)."""
    tables = {}
    for params in ("boltzmann", "reward_shares", "q_shares"):
        learner, env = ring_learner(params, temperature=0.7, initial_q=0.3)
        learner.learn(env, 100, backend="compiled")
        tables[params] = table_bytes(learner)
    assert len({tuple(t) for t in tables.values()}) == 3


def test_save_load_then_engine_equals_uninterrupted(tmp_path):
    straight, env = ring_learner("q_shares")
    straight.learn(env, 60, backend="compiled")
    first, env = ring_learner("q_shares")
    first.learn(env, 30, backend="compiled")
    first.save(tmp_path / "cg.npz")
    loaded = CoordinationGraphLearners.load(tmp_path / "cg.npz", coordination=ring_coordination,
                                            context=RingContexts())
    loaded.learn(env, 30, backend="compiled")
    assert table_bytes(loaded) == table_bytes(straight)


# -- backend selection and refusals --

def test_auto_selects_the_engine(monkeypatch):
    calls = []
    runner = engine.graph_episode_runner

    def counting(*functions):
        calls.append(functions)
        return runner(*functions)

    monkeypatch.setattr(engine, "graph_episode_runner", counting)
    learner, env = ring_learner("boltzmann")
    learner.learn(env, 3)
    learner.evaluate(env, episodes=2)
    assert len(calls) == 2
    other, env = ring_learner("boltzmann")
    other.learn(env, 3, backend="python")
    assert len(calls) == 2 and table_bytes(other) == table_bytes(learner)


REFUSALS = {
    "no exact context": (dict(context=lambda state, group: int(state[0])), "exact context object"),
    "no compiled twin": (dict(coordination=lambda s: ring_coordination(s)), "no compiled twin"),
    "exact beyond the limit": (dict(maximiser="exact", enumeration_limit=6), "no variable elimination"),
}


@pytest.mark.parametrize("case", list(REFUSALS))
def test_what_the_engine_cannot_run_is_refused_and_auto_runs_the_generic_loop(case):
    kwargs, message = REFUSALS[case]
    env = RingEnv()
    base = dict(coordination=ring_coordination, context=RingContexts(), seed=6)
    learner = CoordinationGraphLearners(env, **{**base, **kwargs})
    before = table_bytes(learner)
    with pytest.raises(ValueError, match=message):
        learner.learn(env, 5, backend="compiled")
    with pytest.raises(ValueError, match=message):
        learner.evaluate(env, episodes=2, backend="compiled")
    assert table_bytes(learner) == before and learner.episodes_trained == 0
    if case != "exact beyond the limit":  # exact Boltzmann itself refuses components beyond the limit
        reference = CoordinationGraphLearners(RingEnv(), **{**base, **kwargs})
        assert_same_stats(learner.learn(env, 5), reference.learn(RingEnv(), 5, backend="python"))


def test_an_env_without_a_compiled_model_is_refused():
    env = TableEnv(4, [2, 2], lambda s, a: ((s + 1) % 4, (0.0, 0.0), False))
    one_pair = types.SimpleNamespace(groups=[(0, 1)], count=lambda group: 1, index=lambda state, group: 0)
    learner = CoordinationGraphLearners(env, coordination=lambda s: [], context=one_pair, seed=0)
    with pytest.raises(ValueError, match="no compiled_model"):
        learner.learn(env, 1, backend="compiled")
