"""Action selection: the Boltzmann sampler (Eq. 7), greedy with uniform tie-breaking,
epsilon-greedy, joint selection in coordinated states, and the one-uniform-per-agent
contract.

Statistical tests draw from fixed seeds, so they are deterministic; the threshold
p > 1e-3 is what the sampler must pass (a correct sampler fails it for 1 seed in 1000),
and each test also shows that the same counts reject a slightly wrong distribution, so
the test has the power to fail.
"""

import copy
import math

import numpy as np
import pytest
from scipy import stats
from scipy.special import softmax
from sparse_helpers import S, obs, set_individual, set_joint, tiny_env

from sparse_learners import MDPLearners, SparseTabularLearners, kernels

P_MIN = 1e-3


def weights(table, temperature=0.4):
    """The Boltzmann weights twin ``exp(Q / T)`` of a 2-D values table, as learners keep it."""
    out = np.empty_like(table)
    kernels.refresh_weights(table, out, temperature)
    return out


def choose(row, n, u, mode, temperature=0.4, epsilon=0.0):
    """``kernels.choose`` on the 1-D values ``row`` (the kernel takes a table and a row index)."""
    table = np.asarray(row, dtype=np.float64).reshape(1, -1)
    return kernels.choose(table, weights(table, temperature), 0, n, u, mode, temperature, epsilon,
                          np.empty(table.shape[1]))


def flat(ind_q):
    """The kernels' 2-D view of an individual table ``(rows, n_agents, max_actions)``."""
    return ind_q.reshape(-1, ind_q.shape[2])


def draw(row, n_draws, mode, seed, temperature=0.4, epsilon=0.0):
    table = np.asarray(row, dtype=np.float64).reshape(1, -1)
    n = table.shape[1]
    scratch = np.empty(n)
    u = np.random.default_rng(seed).random(n_draws)
    w = weights(table, temperature)
    picks = np.array([kernels.choose(table, w, 0, n, x, mode, temperature, epsilon, scratch) for x in u])
    return np.bincount(picks, minlength=n)


@pytest.mark.parametrize("row", [[400.0, 399.8, 380.0, 0.0], [-400.0, -399.8, -400.2, -420.0]])
def test_boltzmann_survives_overflowing_and_underflowing_weights(row):
    """exp(Q / T) overflows (Q = 400, T = 0.4) or underflows to 0 for every action; the
    kernel then computes the same softmax with the maximum subtracted."""
    w = weights(np.array([row]))
    assert not (0.0 < w.sum() < np.inf)
    counts = draw(row, 100_000, kernels.BOLTZMANN, seed=7, temperature=0.4)
    expected = softmax(np.array(row) / 0.4) * counts.sum()
    keep = expected > 5
    assert stats.chisquare(counts[keep], expected[keep] * counts[keep].sum() / expected[keep].sum()).pvalue > 1e-3
    assert counts[~keep].sum() <= 5


def test_learner_weights_stay_exp_of_values_over_training():
    """Every update keeps each weight equal to exp(Q / T) of its value, bit for bit."""
    from pursuit_env import close_to_coordinate, predator_prey_v0
    from sparse_learners import SparseTabularLearners

    env = predator_prey_v0.parallel_env(max_cycles=300)
    learner = SparseTabularLearners(env, coordinated=close_to_coordinate, seed=4)
    learner.learn(env, 30)
    assert np.array_equal(learner._joint_w, weights(learner._joint_q))
    assert np.array_equal(learner._ind_w, weights(learner._ind_flat))
    assert not np.array_equal(learner._ind_q, np.zeros_like(learner._ind_q))  # it did learn


def test_boltzmann_matches_softmax():
    row = [1.0, 0.6, 0.0, -0.4, 0.9]
    n_draws = 200_000
    counts = draw(row, n_draws, kernels.BOLTZMANN, seed=20040101, temperature=0.4)
    assert counts.sum() == n_draws
    expected = softmax(np.array(row) / 0.4)
    assert stats.chisquare(counts, n_draws * expected).pvalue > P_MIN
    # power: the same counts reject T = 0.5 and a shuffled assignment of the probabilities
    assert stats.chisquare(counts, n_draws * softmax(np.array(row) / 0.5)).pvalue < 1e-12
    assert stats.chisquare(counts, n_draws * expected[[4, 1, 2, 3, 0]]).pvalue < 1e-12


def test_boltzmann_is_stable_for_large_values():
    """exp(Q / T) would overflow for Q = 1000; the sampler subtracts the max. Values
    1000 and 1000 - T ln 3 have probabilities 3/4 and 1/4."""
    t = 0.4
    row = [1000.0, 1000.0 - t * math.log(3.0), -1000.0]
    counts = draw(row, 40_000, kernels.BOLTZMANN, seed=3, temperature=t)
    assert counts[2] == 0
    assert stats.chisquare(counts[:2], 40_000 * np.array([0.75, 0.25])).pvalue > P_MIN


def test_boltzmann_inverts_the_cumulative_weights():
    """choose returns the first a with u * total < cumulative weight: for equal values,
    u in [k/n, (k+1)/n) gives action k."""
    row = np.zeros(4)
    for u, a in [(0.0, 0), (0.2499, 0), (0.2501, 1), (0.7501, 3), (1 - 2**-53, 3)]:
        assert choose(row, 4, u, kernels.BOLTZMANN, 0.4, 0.0) == a


def test_boltzmann_index_from_running_sums_is_choose():
    """kernels.boltzmann_index (the graph engine's draw, bisecting running sums of the weights)
    returns choose's Boltzmann action for every u, on rows with zero weights, repeated
    weights, one dominant weight, and u on the rounding boundary."""
    rng = np.random.default_rng(5)
    rows = [rng.exponential(size=n) for n in (1, 2, 5, 25, 125, 625)]
    rows += [np.array([0.0, 0.0, 3.0, 0.0]), np.array([1.0, 1.0, 1.0, 1.0, 1.0]), np.array([1e-300, 1.0, 1e-300]),
             np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 2.0])]
    for row in rows:
        w = row.reshape(1, -1)
        cumulative = np.cumsum(row).reshape(1, -1)  # numpy's cumsum adds left to right, as choose does
        scratch = np.empty(row.size)
        us = np.concatenate([rng.random(300), [0.0, np.nextafter(1.0, 0.0)],
                             np.cumsum(row)[:-1] / np.cumsum(row)[-1]])  # u * total on a running sum
        for u in us:
            u = float(min(u, np.nextafter(1.0, 0.0)))
            assert kernels.boltzmann_index(cumulative, 0, row.size, u) == kernels.choose(
                w, w, 0, row.size, u, kernels.BOLTZMANN, 0.4, 0.0, scratch)


def test_greedy_picks_the_maximum():
    row = np.array([0.5, -1.0, 2.0, 1.999999, 0.0])
    for u in [0.0, 0.3, 0.7, 1 - 2**-53]:
        assert choose(row, 5, u, kernels.GREEDY, 0.4, 0.0) == 2
    # only the first n entries count
    assert choose(row, 2, 0.9, kernels.GREEDY, 0.4, 0.0) == 0


def test_greedy_breaks_ties_uniformly():
    row = [3.0, 1.0, 3.0, 3.0, 0.0]
    n_draws = 60_000
    counts = draw(row, n_draws, kernels.GREEDY, seed=11)
    assert counts[1] == 0 and counts[4] == 0
    ties = counts[[0, 2, 3]]
    assert stats.chisquare(ties, np.full(3, n_draws / 3)).pvalue > P_MIN
    assert stats.chisquare(ties, n_draws * np.array([0.36, 0.32, 0.32])).pvalue < 1e-6
    # the int(u * k)-th maximal entry
    row = np.array(row)
    for u, a in [(0.0, 0), (0.33, 0), (0.34, 2), (0.66, 2), (0.67, 3), (1 - 2**-53, 3)]:
        assert choose(row, 5, u, kernels.GREEDY, 0.4, 0.0) == a


def test_greedy_first_ties_take_the_lowest_index_whatever_u():
    row = np.array([[3.0, 1.0, 3.0, 3.0, 0.0]])
    w = weights(row)
    scratch = np.empty(5)
    for u in [0.0, 0.34, 0.67, 1 - 2**-53]:
        assert kernels.choose(row, w, 0, 5, u, kernels.GREEDY, 0.4, 0.0, scratch, True) == 0
        assert kernels.choose(row, w, 0, 5, u, kernels.GREEDY, 0.4, 0.0, scratch, False) == [0, 2, 3, 3][
            [0.0, 0.34, 0.67, 1 - 2**-53].index(u)]
    assert kernels.choose(np.array([[-1.0, 2.0, 2.0]]), weights(np.array([[-1.0, 2.0, 2.0]])), 0, 3, 0.9,
                          kernels.GREEDY, 0.4, 0.0, scratch, True) == 1
    # epsilon-greedy's greedy branch breaks ties the same way; its exploration is unchanged
    assert kernels.choose(row, w, 0, 5, 0.95, kernels.EPSILON_GREEDY, 0.4, 0.5, scratch, True) == 0
    assert kernels.choose(row, w, 0, 5, 0.45, kernels.EPSILON_GREEDY, 0.4, 0.5, scratch, True) == 4


def test_epsilon_greedy_explores_at_rate_epsilon():
    """With probability epsilon a uniform action (possibly the greedy one), else greedy:
    P(greedy) = 1 - eps + eps / n, every other action eps / n."""
    eps, n, n_draws = 0.2, 4, 100_000
    row = [0.0, 5.0, 1.0, -2.0]
    counts = draw(row, n_draws, kernels.EPSILON_GREEDY, seed=5, epsilon=eps)
    non_greedy = n_draws - counts[1]
    assert stats.binomtest(int(non_greedy), n_draws, eps * (n - 1) / n).pvalue > P_MIN
    expected = np.full(n, eps / n)
    expected[1] += 1 - eps
    assert stats.chisquare(counts, n_draws * expected).pvalue > P_MIN
    # power: an exploration rate of 0.21 is rejected
    assert stats.binomtest(int(non_greedy), n_draws, 0.21 * (n - 1) / n).pvalue < 1e-3


def test_epsilon_greedy_uses_one_uniform():
    """u < eps explores with action int(u / eps * n); otherwise greedy with the rescaled
    (u - eps) / (1 - eps) breaking ties."""
    row = np.array([1.0, 7.0, 7.0, 0.0])
    mode = kernels.EPSILON_GREEDY
    for u, a in [(0.0, 0), (0.0499, 0), (0.0501, 1), (0.1501, 3), (0.2, 1), (0.5999, 1), (0.6001, 2),
                 (1 - 2**-53, 2)]:
        assert choose(row, 4, u, mode, 0.4, 0.2) == a, u
    assert all(choose(row, 4, u, mode, 0.4, 0.0) in (1, 2) for u in np.linspace(0, 0.999, 50))
    assert [choose(row, 4, u, mode, 0.4, 1.0) for u in (0.1, 0.3, 0.6, 0.9)] == [0, 1, 2, 3]


def test_joint_selection_unravels_row_major():
    """In a coordinated state the joint action index j is unravelled with a_0 slowest."""
    n_actions = np.array([2, 3, 4], dtype=np.int64)
    n_joint = 24
    ind_q = np.zeros((1, 3, 4))
    actions = np.empty(3, dtype=np.int64)
    scratch = np.empty(n_joint)
    for j in range(n_joint):
        joint_q = np.zeros((2, n_joint))
        joint_q[1, j] = 1.0
        kernels.select(joint_q, flat(ind_q), weights(joint_q), weights(flat(ind_q)), n_actions, True, 1,
                       np.zeros(3, dtype=np.int64), np.array([0.5, 0.1, 0.9]), kernels.GREEDY, 0.4, 0.0, actions, scratch)
        assert tuple(actions) == np.unravel_index(j, (2, 3, 4)) == (j // 12, (j // 4) % 3, j % 4)
        assert kernels.joint_index(actions, n_actions) == j


def test_act_in_a_coordinated_state_is_the_joint_argmax():
    learner = MDPLearners(tiny_env(), alpha=0.5, seed=0)
    table = np.zeros((2, 3))
    table[1, 0] = 2.0
    set_joint(learner, 0, table)
    assert learner.act(obs(learner, 0), S(0)) == {"agent_0": 1, "agent_1": 0}
    table[0, 2] = 4.0
    set_joint(learner, 0, table)
    assert learner.act(obs(learner, 0), S(0)) == {"agent_0": 0, "agent_1": 2}


def test_select_coordinated_uses_only_the_first_uniform():
    rng = np.random.default_rng(1)
    n_actions = np.array([2, 3], dtype=np.int64)
    joint_q = rng.normal(size=(1, 6))
    ind_q = np.zeros((1, 2, 3))
    scratch = np.empty(6)
    out = np.empty(2, dtype=np.int64)
    for mode in (kernels.BOLTZMANN, kernels.EPSILON_GREEDY):
        for u0 in rng.random(40):
            picks = set()
            for rest in rng.random(5):
                kernels.select(joint_q, flat(ind_q), weights(joint_q), weights(flat(ind_q)), n_actions, True, 0,
                               np.zeros(2, dtype=np.int64), np.array([u0, rest]), mode, 0.4, 0.3, out, scratch)
                picks.add(tuple(out))
            a = choose(joint_q[0], 6, u0, mode, 0.4, 0.3)
            assert picks == {(a // 3, a % 3)}


def test_select_uncoordinated_agent_i_uses_uniform_i():
    rng = np.random.default_rng(2)
    n_actions = np.array([2, 3], dtype=np.int64)
    ind_q = rng.normal(size=(3, 2, 3))
    rows = np.array([2, 2], dtype=np.int64)
    scratch = np.empty(6)
    out = np.empty(2, dtype=np.int64)
    for _ in range(100):
        u = rng.random(2)
        kernels.select(np.zeros((0, 6)), flat(ind_q), np.zeros((0, 6)), weights(flat(ind_q)), n_actions, False, 0, rows,
                       u, kernels.BOLTZMANN, 0.4, 0.0, out, scratch)
        assert out[0] == choose(ind_q[2, 0], 2, u[0], kernels.BOLTZMANN, 0.4, 0.0)
        assert out[1] == choose(ind_q[2, 1], 3, u[1], kernels.BOLTZMANN, 0.4, 0.0)


@pytest.mark.parametrize("explore", [False, True])
@pytest.mark.parametrize("exploration", ["boltzmann", "epsilon_greedy"])
def test_act_draws_one_uniform_per_agent_per_decision(explore, exploration):
    """act() consumes exactly n_agents uniforms from the learner's stream per call, in a
    coordinated state (where only the first is used) as in an uncoordinated one, and its
    actions are select()'s for exactly those uniforms."""
    learner = SparseTabularLearners(tiny_env(), coordinated=lambda s: bool(s[0] >= 2), alpha=0.5, seed=4,
                                    exploration=exploration, epsilon=0.3)
    set_individual(learner, 0, [[0.5, -0.5], [1.0, 0.0, 1.0]])
    set_joint(learner, 2, [[0.0, 1.0, 0.5], [1.0, -1.0, 0.25]])
    mode = {"boltzmann": kernels.BOLTZMANN, "epsilon_greedy": kernels.EPSILON_GREEDY}[exploration]
    mode = mode if explore else kernels.GREEDY
    for k in [0, 2, 2, 0, 2, 0, 0]:
        shadow = copy.deepcopy(learner._rng)
        got = learner.act(obs(learner, k), S(k), explore=explore)
        u = shadow.random(2)
        assert learner._rng.bit_generator.state == shadow.bit_generator.state
        values = learner.values(obs(learner, k), S(k))
        if "joint" in values:
            a = choose(values["joint"].ravel(), 6, u[0], mode, 0.4, 0.3)
            assert got == {"agent_0": a // 3, "agent_1": a % 3}
        else:
            assert got == {agent: choose(values[agent], len(values[agent]), u[i], mode, 0.4, 0.3)
                           for i, agent in enumerate(learner.agents)}


def test_act_greedy_breaks_ties_uniformly():
    learner = MDPLearners(tiny_env(), alpha=0.5, seed=9)
    set_joint(learner, 0, [[1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    counts = {}
    for _ in range(6000):
        a = learner.act(obs(learner, 0), S(0))
        key = (a["agent_0"], a["agent_1"])
        counts[key] = counts.get(key, 0) + 1
    assert set(counts) == {(0, 0), (0, 2), (1, 1)}
    assert stats.chisquare(list(counts.values()), [2000.0] * 3).pvalue > P_MIN
