"""The exact transition model (pursuit_env.exact) against the rule functions and the simulator.

Three kinds of check:

- exact: the model's vectorised pieces equal the rule functions of ``pursuit_env.rules``
  for every state and joint action, and whole rows equal the *exact enumeration* of
  ``rules.step``: a scripted generator feeds it the midpoint of every interval of ``u``
  on which the rules' result is constant (a uniform cell: ``n_cells`` intervals; the
  prey's draw: ``[0, p)`` and twelve equal parts of ``[p, 1)``, 12 being divisible by
  every number of free neighbours), and drops the branches a rejection sampler rejects
  (every rejection in this game rejects the same number of cells in every branch, so
  dropping and renormalising is exact);
- statistical: next-state frequencies of ``env.step`` from constructed positions against
  the model, by a chi-square test (fixed seeds, so deterministic; cells pooled in index
  order to an expected count of at least 10; p > 1e-3);
- end to end: the min-steps optimal policy, played greedily in the ParallelEnv, captures in
  its predicted expected time within 3 standard errors.
"""

import sys
from collections import Counter, defaultdict

import numpy as np
import pytest
from scipy import stats

from pursuit_env import PredatorPreyEnv, exact, rules
from sparse_learners import planning

STAY, UP, DOWN, LEFT, RIGHT = rules.STAY, rules.UP, rules.DOWN, rules.LEFT, rules.RIGHT
P0, P1 = "predator_0", "predator_1"
TERMINAL = "terminal"


@pytest.fixture(scope="module")
def env():
    return PredatorPreyEnv()


@pytest.fixture(scope="module")
def model(env):
    return exact.transition_model(env)


# -- exact enumeration of the rule functions --


class _NeedDraw(Exception):
    def __init__(self, caller, retry):
        self.caller, self.retry = caller, retry


class ScriptedRng:
    """Serves ``draws`` in order to ``rng.random()``; asked for one more, raises ``_NeedDraw`` naming
    the asking rule function and whether it is asking again (a rejection) or anew."""

    def __init__(self, draws):
        self.draws = draws
        self.served_to = []  # the frame each draw went to (kept alive, so `is` is safe)

    def random(self):
        frame = sys._getframe(1)
        if len(self.served_to) == len(self.draws):
            raise _NeedDraw(frame.f_code.co_name, bool(self.served_to) and self.served_to[-1] is frame)
        self.served_to.append(frame)
        return self.draws[len(self.served_to) - 1]


def _candidates(caller, n_cells, stay_probability):
    if caller == "random_cell":
        return [((k + 0.5) / n_cells, 1.0 / n_cells) for k in range(n_cells)]
    assert caller == "move_prey", caller
    p = stay_probability
    out = [(p / 2, p)] if p > 0 else []
    if p < 1:
        out += [(p + (1 - p) * (j + 0.5) / 12, (1 - p) / 12) for j in range(12)]
    return out


def enumerate_draws(fn, n_cells, stay_probability):
    """Exact distribution ``{fn(rng): probability}`` over the random draws of the rule functions."""
    results = defaultdict(float)
    stack = [((), 1.0)]
    while stack:
        prefix, weight = stack.pop()
        try:
            out = fn(ScriptedRng(prefix))
        except _NeedDraw as need:
            if need.retry:
                continue  # the last draw was rejected: drop the branch
            stack.extend((prefix + (u,), weight * w) for u, w in _candidates(need.caller, n_cells, stay_probability))
            continue
        results[out] += weight
    total = sum(results.values())
    return {k: v / total for k, v in results.items()}


def exact_row(env, state, a0, a1):
    """``{next state index or TERMINAL: probability}`` of one step, from ``rules.step`` alone."""
    g = env.grid_size
    r0, r1 = rules.index_to_relative(state, g)
    neighbors = rules.neighbor_table(g)

    def fn(rng):
        event, _, prey, p0, p1 = rules.step(0, r0, r1, a0, a1, rng, neighbors, g, env.prey_stay_probability,
                                            env.relocate_on_collision)
        return TERMINAL if event == rules.CAPTURE else rules.state_index(prey, p0, p1, g)

    return enumerate_draws(fn, g * g, env.prey_stay_probability)


def model_row(model, state, a0, a1):
    r = model.row(state, (a0, a1))
    dist = model.next_state_distribution(state, (a0, a1))
    out = {int(s): float(dist[s]) for s in np.flatnonzero(dist)}
    if model.terminal_probability[r] > 0:
        out[TERMINAL] = float(model.terminal_probability[r])
    return out


def assert_same_distribution(a, b, atol=1e-12):
    assert set(a) == set(b), (sorted(set(a) - set(b), key=str)[:5], sorted(set(b) - set(a), key=str)[:5])
    for key in a:
        assert a[key] == pytest.approx(b[key], abs=atol), key


# -- construction --


def test_shapes_and_row_sums(model):
    n_rows = model.n_states * model.n_actions
    assert (model.n_states, model.n_actions, model.action_shape, model.n_agents) == (9702, 25, (5, 5), 2)
    assert model.ordinary.shape == (n_rows, 9702)
    assert model.mixture_weights.shape == (n_rows, model.n_mixtures)
    assert model.mixtures.shape == (model.n_mixtures, 9702) and model.n_mixtures == 199
    assert model.local_rewards.shape == (n_rows, 2) and model.global_reward.shape == (n_rows,)
    # At most 5 next states per ordinary row (the prey's stay + 4 moves), one mixture per relocation row.
    assert np.diff(model.ordinary.indptr).max() <= 5
    assert np.diff(model.mixture_weights.indptr).max() <= 1
    totals = (np.asarray(model.ordinary.sum(axis=1)).ravel()
              + model.mixture_weights @ np.asarray(model.mixtures.sum(axis=1)).ravel() + model.terminal_probability)
    np.testing.assert_allclose(totals, 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(model.mixtures.sum(axis=1)).ravel(), 1.0, rtol=0, atol=1e-12)
    planning.validate_model(model)


def test_parameters_validated_like_the_env():
    with pytest.raises(ValueError, match="grid_size"):
        exact.transition_model(grid_size=2)
    with pytest.raises(ValueError, match="prey_stay_probability"):
        exact.transition_model(prey_stay_probability=1.5)
    with pytest.raises(ValueError, match="step_reward"):
        exact.transition_model(step_reward=float("nan"))
    with pytest.raises(TypeError, match="either an env or keyword"):
        exact.transition_model(PredatorPreyEnv(), grid_size=5)
    with pytest.raises(TypeError, match="PredatorPreyEnv"):
        exact.transition_model("env")


def test_kwargs_and_env_give_the_same_model():
    a = exact.transition_model(grid_size=4, step_reward=-2.0, prey_stay_probability=0.5)
    b = exact.transition_model(PredatorPreyEnv(grid_size=4, step_reward=-2.0, prey_stay_probability=0.5))
    assert (a.ordinary != b.ordinary).nnz == 0 and (a.mixtures != b.mixtures).nnz == 0
    np.testing.assert_array_equal(a.local_rewards, b.local_rewards)
    assert a.parameters["step_reward"] == -2.0 and a.parameters["grid_size"] == 4


# -- the vectorised rules equal the rule functions --


def test_state_tables_match_rules():
    g = 10
    table = exact.state_index_table(g)
    r0, r1 = exact.relative_cells_of_states(g)
    np.testing.assert_array_equal(table[r0, r1], np.arange(rules.n_states(g)))
    assert (table[0] == -1).all() and (table[:, 0] == -1).all() and (np.diag(table) == -1).all()


class _CyclingRng:
    def __init__(self, n):
        self.k, self.n = 0, n

    def random(self):
        self.k += 1
        return ((self.k * 37) % self.n + 0.5) / self.n


def test_predator_outcomes_match_move_predators_for_every_state_and_action(env):
    g = env.grid_size
    r0, r1 = exact.relative_cells_of_states(g)
    adjacent = np.array([rules.distance(c, 0, g) == 1 for c in range(g * g)])
    event, failed, n0, n1 = exact.predator_outcomes(r0, r1, env._neighbor_array, adjacent)
    rng = _CyclingRng(g * g)
    neighbors = rules.neighbor_table(env.grid_size)
    for s in range(env.n_states):
        c0, c1 = int(r0[s]), int(r1[s])
        for a in range(25):
            e, f, m0, m1 = rules.move_predators(0, c0, c1, a // 5, a % 5, rng, neighbors, g)
            assert (event[s, a], failed[s, a]) == (e, f), (s, a)
            if e in (rules.NONE, rules.CAPTURE):
                assert (n0[s, a], n1[s, a]) == (m0, m1), (s, a)
            elif e == rules.FAILED_CAPTURE:  # the other predator keeps its moved-to cell
                assert (n1[s, a] if f == 0 else n0[s, a]) == (m1 if f == 0 else m0), (s, a)


@pytest.mark.parametrize("grid_size, stay", [(10, 0.2), (3, 0.0), (4, 1.0), (5, 0.35)])
def test_prey_move_matrix_matches_move_prey_for_every_configuration(grid_size, stay):
    g = grid_size
    q0, q1 = exact.relative_cells_of_states(g)
    table = exact.state_index_table(g)
    neighbors = rules.neighbor_table(g)
    matrix = exact.prey_move_matrix(q0, q1, np.array(neighbors), table, g, stay).tocsr()
    for s in range(len(q0)):
        c0, c1 = int(q0[s]), int(q1[s])

        def fn(rng):
            prey = rules.move_prey(0, c0, c1, rng, neighbors, stay)
            return rules.state_index(prey, c0, c1, g)

        want = enumerate_draws(fn, g * g, stay)
        row = matrix[s]
        got = dict(zip(row.indices.tolist(), row.data.tolist()))
        assert_same_distribution(got, want)


def test_relocation_rows_match_move_predators():
    """The shared distributions (before the prey moves) are the relocations of rules.move_predators."""
    g, n = 4, 16  # relative cell y * 4 + x, the prey at cell 0
    r0, r1 = exact.relative_cells_of_states(g)
    reloc = exact.relocation_matrix(r0, r1, n).tocsr()
    neighbors = rules.neighbor_table(g)
    cases = [
        # Collision: predator_0 at cell 1 stays, predator_1 moves left from cell 2 onto it: mixture 0.
        ((1, 2, STAY, LEFT), 0),
        # Failed capture of predator_0 (cell 1, moves left onto the prey); predator_1 stays at 6: mixture 6.
        ((1, 6, LEFT, STAY), 6),
        # Failed capture of predator_1 (cell 4, below the prey, moves up); predator_0 moves from 9 to 8:
        # mixture 15 + 8.
        ((9, 4, LEFT, UP), n - 1 + 8),
    ]
    for (c0, c1, a0, a1), k in cases:
        def fn(rng):
            _, _, m0, m1 = rules.move_predators(0, c0, c1, a0, a1, rng, neighbors, g)
            return rules.state_index(0, m0, m1, g)

        want = enumerate_draws(fn, n, 0.2)
        row = reloc[k]
        assert_same_distribution(dict(zip(row.indices.tolist(), row.data.tolist())), want)


@pytest.mark.parametrize("relocate_on_collision", [True, False])
def test_every_row_equals_the_exact_enumeration_on_a_3x3_grid(relocate_on_collision):
    env = PredatorPreyEnv(grid_size=3, prey_stay_probability=0.3, capture_reward=10.0, collision_reward=-7.0,
                          relocate_on_collision=relocate_on_collision)
    model = exact.transition_model(env)
    for s in range(model.n_states):
        for a in range(model.n_actions):
            assert_same_distribution(model_row(model, s, a // 5, a % 5), exact_row(env, s, a // 5, a % 5))


def test_rows_equal_the_exact_enumeration_on_10x10(env, model):
    rng = np.random.default_rng(1)
    events = model.event.reshape(model.n_states, model.n_actions)
    picks = []
    for event, count in ((rules.NONE, 300), (rules.CAPTURE, 24), (rules.FAILED_CAPTURE, 10), (rules.COLLISION, 1)):
        rows = np.flatnonzero(events.ravel() == event)
        picks += rng.choice(rows, size=min(count, len(rows)), replace=False).tolist()
    for r in picks:
        s, a = divmod(int(r), model.n_actions)
        assert_same_distribution(model_row(model, s, a // 5, a % 5), exact_row(env, s, a // 5, a % 5))


def test_rewards_terminal_and_events(env, model):
    values = (env.capture_reward, env.collision_reward, env.failed_capture_reward, env.step_reward)
    r0, r1 = exact.relative_cells_of_states(env.grid_size)
    adjacent = np.array([rules.distance(c, 0, env.grid_size) == 1 for c in range(env.grid_size**2)])
    event, failed, _, _ = exact.predator_outcomes(r0, r1, env._neighbor_array, adjacent)  # = move_predators
    np.testing.assert_array_equal(model.event, event.ravel())
    failed = failed.ravel()
    for event in range(4):
        for f in (-1, 0, 1):
            rows = (model.event == event) & (failed == f)
            if rows.any():
                want = [rules.local_reward(agent, event, f, *values) for agent in (0, 1)]
                np.testing.assert_array_equal(model.local_rewards[rows], np.broadcast_to(want, (rows.sum(), 2)))
    np.testing.assert_array_equal(model.global_reward, model.local_rewards.sum(axis=1))
    np.testing.assert_array_equal(model.terminal_probability, (model.event == rules.CAPTURE).astype(float))
    assert np.bincount(model.event, minlength=4).tolist()[rules.CAPTURE] == 24  # 12 adjacent pairs x 2 movers


# -- the model against the simulator --


def positions(prey, p0, p1):
    return {"positions": {"prey": prey, P0: p0, P1: p1}}


CASES = {
    # name: (start, (a0, a1), expected event, samples)
    "ordinary": (positions((5, 5), (1, 1), (8, 2)), (RIGHT, DOWN), "none", 20000),
    "swap_is_not_collision": (positions((6, 6), (1, 1), (2, 1)), (RIGHT, LEFT), "none", 20000),
    "prey_blocked_twice": (positions((0, 0), (1, 0), (0, 9)), (STAY, STAY), "none", 20000),
    "prey_blocked_after_move": (positions((0, 0), (2, 0), (0, 8)), (LEFT, DOWN), "none", 20000),
    "capture": (positions((4, 4), (3, 4), (4, 5)), (RIGHT, STAY), "capture", 300),
    "failed_capture_0": (positions((4, 4), (3, 4), (7, 7)), (RIGHT, UP), "failed_capture", 20000),
    "failed_capture_1_across_edge": (positions((9, 9), (2, 3), (9, 0)), (STAY, UP), "failed_capture", 20000),
    "failed_capture_support_moved": (positions((4, 4), (3, 4), (4, 5)), (RIGHT, DOWN), "failed_capture", 20000),
    "collision": (positions((6, 6), (1, 1), (3, 1)), (RIGHT, LEFT), "collision", 20000),
    "collision_on_prey": (positions((5, 5), (4, 5), (6, 5)), (RIGHT, LEFT), "collision", 20000),
}


def sample_next_states(env, start, actions, n, seed):
    counts = Counter()
    events = set()
    rewards = set()
    env.reset(seed=seed, options=start)
    for _ in range(n):
        env.reset(options=start)
        _, rew, term, _, info = env.step({P0: actions[0], P1: actions[1]})
        counts[TERMINAL if term[P0] else env.state_index(env.state())] += 1
        events.add(rules.EVENT_NAMES[info[P0]["event"]])
        rewards.add((rew[P0], rew[P1]))
    return counts, events, rewards


def pooled_chisquare(counts, probabilities, min_expected=10.0):
    """Chi-square p-value of ``counts`` against ``probabilities`` (dicts over outcomes), outcomes pooled
    in a fixed order (by the model only) until each bin expects ``min_expected``."""
    n = sum(counts.values())
    assert set(counts) <= set(probabilities), f"outcomes the model gives probability 0: {set(counts) - set(probabilities)}"
    keys = sorted(probabilities, key=lambda k: (-1 if k == TERMINAL else k))
    observed, expected = [], []
    o = e = 0.0
    for k in keys:
        o += counts.get(k, 0)
        e += n * probabilities[k]
        if e >= min_expected:
            observed.append(o)
            expected.append(e)
            o = e = 0.0
    if e > 0:
        if expected:
            observed[-1] += o
            expected[-1] += e
        else:
            observed.append(o)
            expected.append(e)
    if len(expected) < 2:
        return 1.0
    expected = np.array(expected) * (sum(observed) / sum(expected))  # remove rounding drift
    return stats.chisquare(observed, expected).pvalue


@pytest.mark.parametrize("name", list(CASES))
def test_simulator_frequencies_match_the_model(env, model, name):
    start, (a0, a1), event, n = CASES[name]
    env.reset(options=start)
    state = env.state_index(env.state())
    r = model.row(state, (a0, a1))
    assert rules.EVENT_NAMES[model.event[r]] == event
    counts, events, rewards = sample_next_states(env, start, (a0, a1), n, seed=list(CASES).index(name))
    assert events == {event}
    assert rewards == {tuple(model.local_rewards[r])}
    want = model_row(model, state, a0, a1)
    for view in (_whole, _first_cell, _second_cell):
        p = pooled_chisquare(_project(counts, view), _project(want, view))
        assert p > 1e-3, (name, view.__name__, p)


# Views of an outcome: the next state itself, or only one predator's relative cell (a sharper
# test of the relocations, whose next states are spread thinly over all 9,702 states).
def _whole(outcome):
    return outcome


def _first_cell(outcome):
    return outcome if outcome == TERMINAL else rules.index_to_relative(outcome, 10)[0]


def _second_cell(outcome):
    return outcome if outcome == TERMINAL else rules.index_to_relative(outcome, 10)[1]


def _project(distribution, view):
    out = defaultdict(float)
    for outcome, value in distribution.items():
        out[view(outcome)] += value
    return out


def test_simulator_matches_the_model_on_a_small_grid():
    """Non-default parameters: every joint action of a few states of a 4x4 game, pooled chi-square."""
    env = PredatorPreyEnv(grid_size=4, prey_stay_probability=0.5)
    model = exact.transition_model(env)
    rng = np.random.default_rng(7)
    for s in rng.choice(model.n_states, size=3, replace=False):
        r0, r1 = rules.index_to_relative(int(s), 4)
        start = positions((1, 2), ((1 + r0 % 4) % 4, (2 + r0 // 4) % 4), ((1 + r1 % 4) % 4, (2 + r1 // 4) % 4))
        env.reset(options=start)
        assert env.state_index(env.state()) == s
        for a in range(25):
            counts, _, _ = sample_next_states(env, start, (a // 5, a % 5), 600, seed=int(s) * 25 + a)
            p = pooled_chisquare(counts, model_row(model, int(s), a // 5, a % 5))
            assert p > 1e-3, (int(s), a, p)


# -- the optimal policy in the simulator --


def test_min_steps_policy_captures_in_its_predicted_time(env, model):
    result = planning.min_steps_policy(model)
    mean, second = planning.steps_moments(model, result.policy)
    predicted = mean.mean()
    std = np.sqrt(second.mean() - predicted**2)
    np.testing.assert_allclose(mean, result.values, atol=1e-6)
    assert 9.0 < predicted < 10.0  # 9.578 (docs/planning.md)
    table = exact.joint_action_table(model, result.policy)
    n_episodes = 4000
    lengths = np.zeros(n_episodes)
    env.reset(seed=2024)
    for episode in range(n_episodes):
        env.reset()
        steps = 0
        while env.agents:
            a0, a1 = table[env.state_index(env.state())]
            _, _, term, trunc, _ = env.step({P0: int(a0), P1: int(a1)})
            steps += 1
        assert term[P0] and not trunc[P0]
        lengths[episode] = steps
    standard_error = std / np.sqrt(n_episodes)
    assert abs(lengths.mean() - predicted) < 3 * standard_error, (lengths.mean(), predicted, standard_error)
    assert lengths.std() == pytest.approx(std, rel=0.1)


def test_joint_action_table(model):
    policy = np.arange(model.n_states, dtype=np.int64) % 25
    table = exact.joint_action_table(model, policy)
    np.testing.assert_array_equal(table[:, 0] * 5 + table[:, 1], policy)
    with pytest.raises(ValueError, match="shape"):
        exact.joint_action_table(model, policy[:-1])
    with pytest.raises(ValueError, match="outside"):
        exact.joint_action_table(model, policy + 1)


def test_row_accepts_indices_and_pairs(model):
    assert model.row(1, 0) == 25 and model.row(np.int64(1), (0, 3)) == 28 and model.row(2, np.array([1, 1])) == 56
    assert model.row(9701, np.int32(24)) == 9701 * 25 + 24


@pytest.mark.parametrize("state, joint_action, match", [
    (0, 25, "joint_action must be an integer in"),  # would alias state 1's first row
    (-1, 0, r"state must be an integer in \[0, 9702\)"),  # would wrap to the last state
    (9702, 0, "state must be an integer"),
    (1.9, 0, "state must be an integer"),
    (True, 0, "state must be an integer"),
    (0, (5, 0), "pair of actions in"),
    (0, (0, -1), "pair of actions in"),
    (0, (1,), "pair of actions in"),
    (0, 1.0, "joint_action must be an integer"),
])
def test_row_rejects_what_is_not_a_row(model, state, joint_action, match):
    with pytest.raises(ValueError, match=match):
        model.row(state, joint_action)
    with pytest.raises(ValueError, match=match):
        model.next_state_distribution(state, joint_action)
