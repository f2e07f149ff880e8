"""Hand-computed tests of the four update rules (Kok & Vlassis section 3, Eq. 3-6) through
the public ``update`` / ``values``.

The env: ``agent_0`` with 2 actions, ``agent_1`` with 3, states ``[0] .. [3]``; the sparse
learner coordinates in states 2 and 3. Every test runs on growing tables (no exact state
protocol) and on exact tables. Unless a test says otherwise alpha = gamma = 1/2,
initial_q = 16 and every value, reward and share is a dyadic rational, so every
intermediate result is exactly representable and the expected values are compared with
``==``. ``initial_q = 16`` is larger than every value set, so a max that wrongly reads
another agent's or a padding column (agent_0 has 2 actions, the table 3 columns) or an
unset entry shows up in the result.
"""

import math

import numpy as np
import pytest
from sparse_helpers import S, TableEnv, joint_dict, obs, set_individual, set_joint, tiny_env

from sparse_learners import IndependentLearners, MDPLearners, SparseTabularLearners

A0, A1 = "agent_0", "agent_1"
JOINT_NEXT = [[1.0, -3.0, 6.0], [2.0, 0.0, -7.0]]  # max 6, at (0, 2)


def coordinated_from_2(state):
    return bool(state[0] >= 2)


def make(kind, exact, **kwargs):
    params = {"alpha": 0.5, "gamma": 0.5, "initial_q": 16.0}
    params.update(kwargs)
    env = tiny_env(exact)
    if kind == "il":
        return IndependentLearners(env, **params)
    if kind == "mdp":
        return MDPLearners(env, **params)
    return SparseTabularLearners(env, coordinated=coordinated_from_2, **params)


def step(learner, k, actions, rewards, k_next, *, terminated=False, global_reward=None):
    learner.update(obs(learner, k), S(k), joint_dict(learner, actions), joint_dict(learner, rewards),
                   obs(learner, k_next), S(k_next), terminated=terminated, global_reward=global_reward)


def values(learner, k):
    v = learner.values(obs(learner, k), S(k))
    return {key: a.tolist() for key, a in v.items()}


# -- Eq. 3: uncoordinated -> uncoordinated, local rewards, each agent its own max --

@pytest.mark.parametrize("kind", ["il", "sparse"])
def test_eq3_uncoordinated_to_uncoordinated(kind, exact):
    learner = make(kind, exact)
    set_individual(learner, 1, [[4.0, -2.0], [1.0, 6.0, -8.0]])  # maxima 4 and 6
    set_individual(learner, 0, [[2.0, 8.0], [0.0, -4.0, 10.0]])
    step(learner, 0, (0, 2), (3.0, -5.0), 1)
    # agent_0: 1/2 * 2 + 1/2 * (3 + 1/2 * 4) = 3.5; agent_1: 1/2 * 10 + 1/2 * (-5 + 1/2 * 6) = 4
    assert values(learner, 0) == {A0: [3.5, 8.0], A1: [0.0, -4.0, 4.0]}
    assert values(learner, 1) == {A0: [4.0, -2.0], A1: [1.0, 6.0, -8.0]}  # next state untouched


@pytest.mark.parametrize("kind", ["il", "sparse"])
def test_eq3_ignores_global_reward(kind, exact):
    """Uncoordinated updates use the local rewards; a global reward only enters joint values."""
    learner = make(kind, exact)
    set_individual(learner, 1, [[4.0, -2.0], [1.0, 6.0, -8.0]])
    set_individual(learner, 0, [[2.0, 8.0], [0.0, -4.0, 10.0]])
    step(learner, 0, (0, 2), (3.0, -5.0), 1, global_reward=1000.0)
    assert values(learner, 0) == {A0: [3.5, 8.0], A1: [0.0, -4.0, 4.0]}


def test_eq3_same_state_targets_read_before_writing(exact):
    """s -> s: both agents' targets use the values before this update (agent_1's max is
    its own entry being updated)."""
    learner = make("il", exact)
    set_individual(learner, 0, [[2.0, 4.0], [8.0, 0.0, 1.0]])
    step(learner, 0, (1, 0), (2.0, 0.0), 0)
    # agent_0: 1/2 * 4 + 1/2 * (2 + 1/2 * 4) = 4; agent_1: 1/2 * 8 + 1/2 * (0 + 1/2 * 8) = 6
    assert values(learner, 0) == {A0: [2.0, 4.0], A1: [6.0, 0.0, 1.0]}


# -- Eq. 4: coordinated -> coordinated, global reward, joint max --

@pytest.mark.parametrize("kind", ["mdp", "sparse"])
def test_eq4_coordinated_to_coordinated(kind, exact):
    learner = make(kind, exact)
    set_joint(learner, 3, JOINT_NEXT)
    table = np.full((2, 3), 16.0)
    table[1, 2] = 4.0
    set_joint(learner, 2, table)
    step(learner, 2, (1, 2), (3.0, -1.0), 3)
    # R = 3 - 1 = 2; 1/2 * 4 + 1/2 * (2 + 1/2 * 6) = 4.5
    table[1, 2] = 4.5
    assert values(learner, 2) == {"joint": table.tolist()}
    assert values(learner, 3) == {"joint": JOINT_NEXT}


@pytest.mark.parametrize("kind", ["mdp", "sparse"])
def test_eq4_global_reward_overrides_the_sum(kind, exact):
    learner = make(kind, exact)
    set_joint(learner, 3, JOINT_NEXT)
    set_joint(learner, 2, np.full((2, 3), 4.0))
    step(learner, 2, (1, 2), (3.0, -1.0), 3, global_reward=10.0)
    # 1/2 * 4 + 1/2 * (10 + 1/2 * 6) = 8.5
    assert values(learner, 2)["joint"][1][2] == 8.5


def test_eq4_joint_action_is_row_major(exact):
    """The joint action (a_0, a_1) updates entry [a_0][a_1] of values()' array and nothing else."""
    learner = make("mdp", exact, initial_q=0.0)
    for a0 in range(2):
        for a1 in range(3):
            reward = 10.0 * a0 + a1
            step(learner, 0, (a0, a1), (reward, 0.0), 0, terminated=True)
    assert values(learner, 0)["joint"] == [[0.0, 0.5, 1.0], [5.0, 5.5, 6.0]]


# -- Eq. 5: coordinated -> uncoordinated, sum of the individual maxima --

def test_eq5_coordinated_to_uncoordinated(exact):
    learner = make("sparse", exact)
    set_individual(learner, 0, [[4.0, -2.0], [-1.0, -6.0, -3.0]])  # maxima 4 and -1
    set_joint(learner, 2, np.full((2, 3), 2.0))
    step(learner, 2, (0, 1), (1.0, 2.0), 0)
    # R = 3; 1/2 * 2 + 1/2 * (3 + 1/2 * (4 - 1)) = 3.25
    expected = np.full((2, 3), 2.0)
    expected[0, 1] = 3.25
    assert values(learner, 2) == {"joint": expected.tolist()}
    assert values(learner, 0) == {A0: [4.0, -2.0], A1: [-1.0, -6.0, -3.0]}


def test_eq5_global_reward_overrides_the_sum(exact):
    learner = make("sparse", exact)
    set_individual(learner, 0, [[4.0, -2.0], [-1.0, -6.0, -3.0]])
    set_joint(learner, 2, np.full((2, 3), 2.0))
    step(learner, 2, (0, 1), (1.0, 2.0), 0, global_reward=-7.0)
    # 1/2 * 2 + 1/2 * (-7 + 1/2 * 3) = -1.75
    assert values(learner, 2)["joint"][0][1] == -1.75


# -- Eq. 6: uncoordinated -> coordinated, the joint max shared among the agents --

# (shares, Q(s0) of agent_0 and agent_1, rewards, expected Q(s0) after the update of
# actions (1, 0) with gamma = 1/2 and max_a' Q(s2, a') = 6)
EQ6_CASES = {
    # 1/n each: target_i = r_i + 1/2 * 1/2 * 6 = r_i + 1.5
    "equal": ("equal", [[16.0, 2.0], [4.0, 16.0, 16.0]], (1.0, -3.0), [[16.0, 2.25], [1.25, 16.0, 16.0]]),
    # |r_i| / sum |r_j| with mixed signs: 1/4, 3/4; target_0 = 1 + 0.75, target_1 = -3 + 2.25
    "reward": ("reward", [[16.0, 2.0], [4.0, 16.0, 16.0]], (1.0, -3.0), [[16.0, 1.875], [1.625, 16.0, 16.0]]),
    # rewards summing to 0 but not all 0: |2| / 4 each, target_i = r_i + 1.5
    "reward_signed_sum_zero": ("reward", [[16.0, 2.0], [4.0, 16.0, 16.0]], (2.0, -2.0),
                               [[16.0, 2.75], [1.75, 16.0, 16.0]]),
    # all rewards 0: equal shares, target_i = 1.5
    "reward_all_zero": ("reward", [[16.0, 2.0], [4.0, 16.0, 16.0]], (0.0, 0.0), [[16.0, 1.75], [2.75, 16.0, 16.0]]),
    # |Q_i(s, a_i)| of the actions taken (-1 and 3, not the rows' maxima 8 and 16 nor
    # the magnitude 16 of an untaken entry): 1/4, 3/4; targets 1 + 0.75 and 1 + 2.25
    "q": ("q", [[8.0, -1.0], [3.0, -16.0, 16.0]], (1.0, 1.0), [[8.0, 0.375], [3.125, -16.0, 16.0]]),
    # the taken values are 0: equal shares, targets 1 + 1.5
    "q_all_zero": ("q", [[8.0, 0.0], [0.0, -16.0, 16.0]], (1.0, 1.0), [[8.0, 1.25], [1.25, -16.0, 16.0]]),
    # taken values -2 and 2 (signed sum 0): 1/2 each
    "q_signed_sum_zero": ("q", [[8.0, -2.0], [2.0, -16.0, 16.0]], (1.0, 1.0), [[8.0, 0.25], [2.25, -16.0, 16.0]]),
}


@pytest.mark.parametrize("case", EQ6_CASES, ids=list(EQ6_CASES))
def test_eq6_uncoordinated_to_coordinated(case, exact):
    shares, before, rewards, expected = EQ6_CASES[case]
    learner = make("sparse", exact, shares=shares)
    set_joint(learner, 2, JOINT_NEXT)
    set_individual(learner, 0, before)
    step(learner, 0, (1, 0), rewards, 2)
    assert values(learner, 0) == {A0: expected[0], A1: expected[1]}
    assert values(learner, 2) == {"joint": JOINT_NEXT}


@pytest.mark.parametrize("shares", ["equal", "reward", "q"])
def test_eq6_negative_joint_max(shares, exact):
    """A negative joint max is shared with its sign: here max Q(s2) = -2 and every scheme
    gives 1/2 (equal; |1| = |-1|; |Q| = 4 each), so target_i = r_i + 1/2 * 1/2 * (-2)."""
    learner = make("sparse", exact, shares=shares)
    set_joint(learner, 2, [[-2.0, -4.0, -8.0], [-16.0, -3.0, -5.0]])
    set_individual(learner, 0, [[4.0, 1.0], [-4.0, 2.0, 0.0]])
    step(learner, 0, (0, 0), (1.0, -1.0), 2)
    # agent_0: 1/2 * 4 + 1/2 * (1 - 0.5) = 2.25; agent_1: 1/2 * (-4) + 1/2 * (-1 - 0.5) = -2.75
    assert values(learner, 0) == {A0: [2.25, 1.0], A1: [-2.75, 2.0, 0.0]}


def test_eq6_ignores_global_reward(exact):
    learner = make("sparse", exact)
    set_joint(learner, 2, JOINT_NEXT)
    set_individual(learner, 0, [[16.0, 2.0], [4.0, 16.0, 16.0]])
    step(learner, 0, (1, 0), (1.0, -3.0), 2, global_reward=99.0)
    assert values(learner, 0) == {A0: [16.0, 2.25], A1: [1.25, 16.0, 16.0]}


# -- terminal transitions do not bootstrap; non-terminal (e.g. truncated) ones do --

@pytest.mark.parametrize("kind,k,k_next", [("il", 0, 1), ("sparse", 0, 1), ("sparse", 0, 2), ("mdp", 2, 3),
                                           ("sparse", 2, 3), ("sparse", 2, 0)],
                         ids=["eq3-il", "eq3", "eq6", "eq4-mdp", "eq4", "eq5"])
@pytest.mark.parametrize("shares", ["equal", "reward", "q"])
def test_terminal_does_not_bootstrap(kind, k, k_next, shares, exact):
    learner = make(kind, exact, shares=shares)
    # next-state values that would change every target if read
    if learner.values(obs(learner, k_next), S(k_next)).keys() == {"joint"}:
        set_joint(learner, k_next, JOINT_NEXT)
    else:
        set_individual(learner, k_next, [[4.0, -2.0], [1.0, 6.0, -8.0]])
    step(learner, k, (1, 2), (3.0, -5.0), k_next, terminated=True)
    got = values(learner, k)
    if "joint" in got:
        # 1/2 * 16 + 1/2 * (3 - 5) = 7
        assert got["joint"][1][2] == 7.0
        assert sum(row.count(16.0) for row in got["joint"]) == 5
    else:
        # 1/2 * 16 + 1/2 * r_i
        assert got == {A0: [16.0, 9.5], A1: [16.0, 16.0, 5.5]}


def test_terminal_next_state_is_not_looked_up(exact):
    """A terminated transition needs no next situation (as in learn()'s loops): a terminal
    configuration that is not one of the enumerated states is accepted, and growing tables
    do not add a row for it."""
    learner = make("sparse", exact)
    n_values = learner.n_values
    learner.values(obs(learner, 0), S(0))
    n_after_lookup = learner.n_values
    assert n_after_lookup == (n_values if exact else 5)  # growing: one uncoordinated state, 2 + 3 values
    # S(9) is outside the env's states (the exact learner enumerated 0 .. 3 only)
    step(learner, 0, (1, 2), (3.0, -5.0), 9, terminated=True)
    assert learner.n_values == n_after_lookup
    assert values(learner, 0) == {A0: [16.0, 9.5], A1: [16.0, 16.0, 5.5]}
    if exact:
        with pytest.raises(ValueError, match="not one of the env's n_states"):
            step(learner, 0, (1, 2), (3.0, -5.0), 9, terminated=False)


# -- special hyperparameters and initial values --

def four_known_states(exact, **kwargs):
    """A sparse learner with known values in states 0, 1 (individual) and 2, 3 (joint)."""
    learner = make("sparse", exact, **kwargs)
    set_joint(learner, 3, JOINT_NEXT)
    set_joint(learner, 2, np.full((2, 3), 4.0))
    set_individual(learner, 1, [[4.0, -2.0], [1.0, 6.0, -8.0]])
    set_individual(learner, 0, [[4.0, -2.0], [1.0, 6.0, -8.0]])
    return learner


@pytest.mark.parametrize("k,k_next", [(0, 1), (2, 3), (2, 0), (0, 2)], ids=["eq3", "eq4", "eq5", "eq6"])
def test_alpha_one_replaces_the_value_by_the_target(k, k_next, exact):
    learner = four_known_states(exact, alpha=1.0)
    step(learner, k, (1, 2), (3.0, -5.0), k_next)
    got = values(learner, k)
    if (k, k_next) == (0, 1):  # r_i + 1/2 * own max
        assert got == {A0: [4.0, 5.0], A1: [1.0, 6.0, -2.0]}
    elif (k, k_next) == (2, 3):  # -2 + 1/2 * 6
        assert got["joint"][1] == [4.0, 4.0, 1.0]
    elif (k, k_next) == (2, 0):  # -2 + 1/2 * (4 + 6)
        assert got["joint"][1] == [4.0, 4.0, 3.0]
    else:  # r_i + 1/2 * 1/2 * 4 (joint max of s2 is 4)
        assert got == {A0: [4.0, 4.0], A1: [1.0, 6.0, -4.0]}


@pytest.mark.parametrize("k,k_next", [(0, 1), (2, 3), (2, 0), (0, 2)], ids=["eq3", "eq4", "eq5", "eq6"])
def test_gamma_zero_ignores_the_next_state(k, k_next, exact):
    learner = four_known_states(exact, gamma=0.0)
    step(learner, k, (1, 2), (3.0, -5.0), k_next)
    got = values(learner, k)
    if k == 0:  # 1/2 * q + 1/2 * r_i
        assert got == {A0: [4.0, 0.5], A1: [1.0, 6.0, -6.5]}
    else:  # 1/2 * 4 + 1/2 * (-2)
        assert got["joint"][1] == [4.0, 4.0, 1.0]


def test_inexact_alpha(exact):
    """alpha = 0.3: 0.3 and 0.7 are not representable, so the result is only within a few
    ulps of the decimal hand value; rel_tol=1e-12 is far above that and far below any
    formula error."""
    learner = make("sparse", exact, alpha=0.3, initial_q=4.0)
    step(learner, 2, (1, 2), (3.0, 4.0), 3)
    # 0.7 * 4 + 0.3 * (7 + 0.5 * 4) = 5.5
    assert math.isclose(values(learner, 2)["joint"][1][2], 5.5, rel_tol=1e-12)
    step(learner, 0, (1, 2), (3.0, 4.0), 1)
    # 0.7 * 4 + 0.3 * (r_i + 0.5 * 4): 4.3 and 4.6
    got = values(learner, 0)
    assert math.isclose(got[A0][1], 4.3, rel_tol=1e-12) and math.isclose(got[A1][2], 4.6, rel_tol=1e-12)
    assert got[A0][0] == 4.0 and got[A1][:2] == [4.0, 4.0]


@pytest.mark.parametrize("kind", ["il", "mdp", "sparse"])
def test_initial_q(kind, exact):
    learner = make(kind, exact, initial_q=-2.5)
    for k in range(4):
        for v in values(learner, k).values():
            assert np.array(v).ravel().tolist() == [-2.5] * np.array(v).size
    step(learner, 0, (1, 2), (3.0, -5.0), 1)
    # IL / sparse (Eq. 3): 1/2 * (-2.5) + 1/2 * (r_i + 1/2 * (-2.5)); MDP: with R = -2
    if kind == "mdp":
        assert values(learner, 0)["joint"][1][2] == -1.25 + 0.5 * (-2.0 - 1.25)
    else:
        assert values(learner, 0) == {A0: [-2.5, -1.25 + 0.5 * (3.0 - 1.25)],
                                      A1: [-2.5, -2.5, -1.25 + 0.5 * (-5.0 - 1.25)]}


def test_values_are_copies(exact):
    learner = make("sparse", exact)
    v = learner.values(obs(learner, 0), S(0))
    v[A0][:] = 99.0
    j = learner.values(obs(learner, 2), S(2))
    j["joint"][:] = 99.0
    assert values(learner, 0) == {A0: [16.0, 16.0], A1: [16.0, 16.0, 16.0]}
    assert values(learner, 2) == {"joint": np.full((2, 3), 16.0).tolist()}


def test_growing_and_exact_tables_agree():
    """The same transitions give the same values on growing and exact tables (a longer
    mixed sequence over all four rules, compared bitwise)."""
    rng = np.random.default_rng(7)
    transitions = [(int(rng.integers(4)), (int(rng.integers(2)), int(rng.integers(3))),
                    (float(rng.normal()), float(rng.normal())), int(rng.integers(4)), bool(rng.random() < 0.2))
                   for _ in range(300)]
    results = []
    for exact in (False, True):
        learner = make("sparse", exact, alpha=0.3, gamma=0.9, shares="q")
        for k, actions, rewards, k_next, terminated in transitions:
            step(learner, k, actions, rewards, k_next, terminated=terminated)
        results.append([values(learner, k) for k in range(4)])
    assert results[0] == results[1]


# -- the generic loop: truncation bootstraps, termination does not; infos' global reward --

def _one_step_env(terminates, **kwargs):
    """s0 -> s1 under the only joint action, local rewards (1, 3); one step per episode
    (terminated, or truncated by max_steps=1)."""
    return TableEnv(2, [1, 1], lambda s, a: (1, (1.0, 3.0), terminates), max_steps=1, **kwargs)


@pytest.mark.parametrize("terminates", [False, True], ids=["truncated", "terminated"])
def test_learn_truncation_bootstraps_termination_does_not(terminates):
    env = _one_step_env(terminates)
    learner = IndependentLearners(env, alpha=0.5, gamma=0.5, initial_q=16.0, seed=0)
    stats = learner.learn(env, 1, backend="python")
    assert stats["steps"].tolist() == [1] and stats["terminated"].tolist() == [terminates]
    assert stats["returns"].tolist() == [4.0]
    got = learner.values({"agent_0": S(0), "agent_1": S(0)}, S(0))
    if terminates:  # 1/2 * 16 + 1/2 * r_i; the terminal state is never looked up
        assert {k: v.tolist() for k, v in got.items()} == {A0: [8.5], A1: [9.5]}
        assert learner.n_values == 2
    else:  # 1/2 * 16 + 1/2 * (r_i + 1/2 * 16)
        assert {k: v.tolist() for k, v in got.items()} == {A0: [12.5], A1: [13.5]}
        assert learner.n_values == 4


@pytest.mark.parametrize("info", [None, lambda rewards: 100.0], ids=["sum", "infos"])
def test_learn_global_reward_from_infos(info):
    """The generic loop uses ``infos[agent]["global_reward"]`` when the env gives one, else
    the sum of the local rewards, for joint updates and the returned returns."""
    env = _one_step_env(True, info_global_reward=info)
    learner = MDPLearners(env, alpha=0.5, gamma=0.5, initial_q=16.0, seed=0)
    stats = learner.learn(env, 1, backend="python")
    reward = 4.0 if info is None else 100.0
    assert stats["returns"].tolist() == [reward]
    assert learner.values({"agent_0": S(0), "agent_1": S(0)}, S(0))["joint"].tolist() == [[8.0 + reward / 2]]
