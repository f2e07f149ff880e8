"""What the learners hold: table sizes on the pursuit game (the paper's counts), which
states get joint rows, growing tables, and how states and observations become keys."""

import numpy as np
import pytest
from gymnasium import spaces
from sparse_helpers import ExactTableEnv, S, SpacesEnv, TableEnv, obs, tiny_env

from pursuit_env import PredatorPreyEnv, close_to_coordinate
from sparse_learners import IndependentLearners, MDPLearners, SparseTabularLearners
from sparse_learners.spaces import key_encoder

N_STATES = 99 * 98  # 9,702 relative configurations on the 10x10 torus
N_COORDINATED = 1248  # the paper's count for close_to_coordinate


@pytest.fixture(scope="module")
def pursuit():
    return PredatorPreyEnv()


class CountingPredicate:
    def __init__(self, predicate):
        self.predicate = predicate
        self.calls = []

    def __call__(self, state):
        self.calls.append(tuple(int(v) for v in state))
        return self.predicate(state)


def test_pursuit_sparse_table_sizes(pursuit):
    predicate = CountingPredicate(close_to_coordinate)
    learner = SparseTabularLearners(pursuit, coordinated=predicate)
    # the predicate is asked once per state, at construction
    assert len(predicate.calls) == N_STATES == len(set(predicate.calls))
    assert learner.n_values == 115_740 == N_COORDINATED * 25 + 2 * (N_STATES - N_COORDINATED) * 5
    # joint entries only for coordinated states, individual ones only for the others
    assert learner._joint_q.shape == (1248, 25)
    assert learner._ind_q.shape == (8454, 2, 5)
    n_values = learner.n_values
    for index in range(0, N_STATES, 7):
        state = pursuit.state_from_index(index)
        observations = {"predator_0": state, "predator_1": state[[2, 3, 0, 1]]}
        values = learner.values(observations, state)
        if close_to_coordinate(state):
            assert set(values) == {"joint"} and values["joint"].shape == (5, 5)
        else:
            assert set(values) == {"predator_0", "predator_1"} and values["predator_0"].shape == (5,)
    assert learner.n_values == n_values and len(predicate.calls) == N_STATES  # exact tables never grow


def test_pursuit_sparse_rows_are_distinct(pursuit):
    """Every coordinated state has its own joint row and every other state its own
    individual row (the rows are a bijection onto each table)."""
    learner = SparseTabularLearners(pursuit, coordinated=close_to_coordinate)
    coordinated = np.array([close_to_coordinate(pursuit.state_from_index(i)) for i in range(N_STATES)])
    assert coordinated.sum() == N_COORDINATED
    assert np.array_equal(learner._index_coordinated, coordinated)
    assert sorted(learner._index_row[coordinated]) == list(range(N_COORDINATED))
    assert sorted(learner._index_row[~coordinated]) == list(range(N_STATES - N_COORDINATED))


def test_pursuit_independent_table_sizes(pursuit):
    learner = IndependentLearners(pursuit)
    assert learner.n_values == 97_020 == 2 * 48_510  # the paper: 48,510 per agent
    assert learner._joint_q.shape == (0, 25)
    assert learner._ind_q.shape == (N_STATES, 2, 5)


def test_pursuit_mdp_table_sizes(pursuit):
    learner = MDPLearners(pursuit)
    assert learner.n_values == 242_550
    assert learner._joint_q.shape == (N_STATES, 25)
    assert learner._ind_q.shape == (0, 2, 5)


# -- growing tables --

def coordinated_from_2(state):
    return bool(state[0] >= 2)


def test_growing_tables_count_visited_states():
    """agent_0 has 2 actions, agent_1 3: an uncoordinated state adds 2 + 3 values, a
    coordinated one 2 * 3; revisits add nothing; the predicate is asked on first visits."""
    predicate = CountingPredicate(coordinated_from_2)
    learner = SparseTabularLearners(tiny_env(n=6), coordinated=predicate)
    assert learner.n_values == 0 and predicate.calls == []
    visits = [0, 2, 0, 2, 1, 3, 3, 0, 5, 4, 4]
    n_values = [5, 11, 11, 11, 16, 22, 22, 22, 28, 34, 34]
    for k, n in zip(visits, n_values):
        learner.values(obs(learner, k), S(k))
        assert learner.n_values == n
    assert learner.n_values == 34 == 2 * 5 + 4 * 6
    assert sorted(predicate.calls) == [(k,) for k in range(6)]
    assert learner._n_joint_rows == 4 and learner._n_ind_rows == 2


@pytest.mark.parametrize("cls,per_state", [(IndependentLearners, 5), (MDPLearners, 6)])
def test_growing_tables_il_and_mdp(cls, per_state):
    learner = cls(tiny_env(n=6))
    for k in [4, 1, 1, 0, 4, 5]:
        learner.values(obs(learner, k), S(k))
    assert learner.n_values == 4 * per_state


def test_growing_tables_through_learn():
    """A deterministic walk 0 -> 1 -> ... -> 7 (one action each, so no exploration): after
    an episode of 5 steps the learner holds states 0 .. 5 (the last, truncated, step
    bootstraps from state 5, so it is looked up); a terminal state is never added."""
    walk = TableEnv(8, [1, 1], lambda s, a: (s + 1, (0.0, 0.0), s + 1 == 7), max_steps=5)
    learner = SparseTabularLearners(walk, coordinated=lambda s: bool(s[0] % 2), seed=0)
    learner.learn(walk, 1, backend="python")
    # states 1, 3, 5 coordinated (1 value each), 0, 2, 4 not (2 values each)
    assert learner.n_values == 3 * 1 + 3 * 2
    walk = TableEnv(8, [1, 1], lambda s, a: (s + 1, (0.0, 0.0), s + 1 == 7), max_steps=50)
    learner = SparseTabularLearners(walk, coordinated=lambda s: bool(s[0] % 2), seed=0)
    stats = learner.learn(walk, 2, backend="python")
    assert stats["terminated"].all() and stats["steps"].tolist() == [7, 7]
    assert learner.n_values == 3 * 1 + 4 * 2  # states 0 .. 6; the terminal state 7 is not held


def test_exact_protocol_sizes_at_construction():
    learner = SparseTabularLearners(ExactTableEnv(6, [2, 3], None), coordinated=coordinated_from_2)
    assert learner.n_values == 4 * 6 + 2 * 5
    learner.values(obs(learner, 5), S(5))
    assert learner.n_values == 34
    with pytest.raises(ValueError, match="not one of the env's n_states"):
        learner.values(obs(learner, 6), S(6))
    assert learner.n_values == 34


def test_observation_keyed_independent_learners():
    env = SpacesEnv(spaces.Discrete(2), [spaces.Discrete(2), spaces.Discrete(3)],
                    observation_spaces=[spaces.Discrete(4), spaces.Discrete(9)])
    learner = IndependentLearners(env, key="own_observation", alpha=0.5, initial_q=0.0)
    assert learner.n_values == 0
    learner.values({"agent_0": 0, "agent_1": 5}, 0)
    assert learner.n_values == 5
    learner.values({"agent_0": 0, "agent_1": 6}, 0)  # a new observation of agent_1 only
    assert learner.n_values == 8
    learner.values({"agent_0": 1, "agent_1": 5}, 1)  # a new observation of agent_0; the state is ignored
    assert learner.n_values == 10
    learner.update({"agent_0": 0, "agent_1": 5}, 0, {"agent_0": 1, "agent_1": 2}, {"agent_0": 4.0, "agent_1": 8.0},
                   {"agent_0": 0, "agent_1": 6}, 0, terminated=True)
    got = learner.values({"agent_0": 0, "agent_1": 5}, 1)
    assert got["agent_0"].tolist() == [0.0, 2.0] and got["agent_1"].tolist() == [0.0, 0.0, 4.0]
    got = learner.values({"agent_0": 1, "agent_1": 6}, 0)
    assert got["agent_0"].tolist() == [0.0, 0.0] and got["agent_1"].tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="compiled backend"):
        learner.learn(env, 1, backend="compiled")


# -- encoding --

def test_key_encoder_discrete_multidiscrete_tuple():
    assert key_encoder(spaces.Discrete(5), "state")(np.int64(3)) == (3,)
    assert key_encoder(spaces.Discrete(5, start=2), "state")(4) == (4,)
    md = key_encoder(spaces.MultiDiscrete([3, 4, 5]), "state")
    assert md(np.array([2, 0, 4])) == (2, 0, 4) == md([2, 0, 4]) == md((2, 0, 4))
    assert all(type(v) is int for v in md(np.array([2, 0, 4])))
    assert key_encoder(spaces.MultiDiscrete([[2, 3], [4, 5]]), "state")(np.array([[1, 2], [3, 4]])) == (1, 2, 3, 4)
    tup = key_encoder(spaces.Tuple((spaces.Discrete(3), spaces.MultiDiscrete([2, 2]),
                                    spaces.Tuple((spaces.Discrete(4),)))), "state")
    assert tup((2, np.array([1, 0]), (3,))) == (2, 1, 0, 3)


@pytest.mark.parametrize("value,error,message", [
    (0.7, TypeError, "a Discrete value is an integer, got 0.7"),
    ("0", TypeError, "a Discrete value is an integer, got '0'"),
    (True, TypeError, "a Discrete value is an integer, got True"),
    (np.array(1.0), TypeError, "a Discrete value is an integer, got "),
    (np.array([2]), TypeError, r"a Discrete value is a scalar, got an array of shape \(1,\)"),
    (1, ValueError, r"1 is not in the Discrete space's 2 .. 4"),
    (5, ValueError, r"5 is not in the Discrete space's 2 .. 4"),
])
def test_a_discrete_key_is_an_integer_of_the_space(value, error, message):
    """No value aliases another's row (0.7 and "0" were row 0, True row 1) and none outside
    the space gets a row of its own."""
    with pytest.raises(error, match=message):
        key_encoder(spaces.Discrete(3, start=2), "state")(value)
    assert key_encoder(spaces.Discrete(3, start=2), "state")(np.array(4)) == (4,)


@pytest.mark.parametrize("value,message", [
    (np.array([0.7, 1.0]), "an array key holds integers, got an array of dtype float64"),
    ([0.7, 1], r"an array key holds integers, got \[0.7, 1\]"),
    (np.array(["0", "1"]), "an array key holds integers, got an array of dtype <U1"),
])
def test_an_array_key_holds_integers(value, message):
    """0.7 was truncated onto the row of 0."""
    encode = key_encoder(spaces.MultiDiscrete([3, 3]), "state")
    with pytest.raises(TypeError, match=message):
        encode(value)
    assert encode(np.array([1, 2], dtype=np.int8)) == encode((np.int64(1), 2)) == (1, 2)


@pytest.mark.parametrize("state_space,a,b,same", [
    (spaces.Discrete(4), 2, np.int64(2), True),
    (spaces.Discrete(4), 2, 3, False),
    (spaces.MultiDiscrete([3, 3]), np.array([1, 2]), [1, 2], True),
    (spaces.MultiDiscrete([3, 3]), np.array([1, 2]), np.array([2, 1]), False),
    (spaces.Tuple((spaces.Discrete(3), spaces.MultiDiscrete([2, 2]))), (1, np.array([0, 1])), (1, [0, 1]), True),
    (spaces.Tuple((spaces.Discrete(3), spaces.MultiDiscrete([2, 2]))), (1, np.array([0, 1])), (1, [1, 0]), False),
])
def test_state_encoding_through_a_learner(state_space, a, b, same):
    """Equal states (whatever their Python type) share a row; different states do not."""
    learner = IndependentLearners(SpacesEnv(state_space, [spaces.Discrete(2), spaces.Discrete(2)]), alpha=0.5)
    o = {"agent_0": None, "agent_1": None}
    learner.update(o, a, {"agent_0": 1, "agent_1": 0}, {"agent_0": 2.0, "agent_1": 6.0}, o, a, terminated=True)
    got = learner.values(o, b)
    expected = [[0.0, 1.0], [3.0, 0.0]] if same else [[0.0, 0.0], [0.0, 0.0]]
    assert [got["agent_0"].tolist(), got["agent_1"].tolist()] == expected
    assert learner.n_values == (4 if same else 8)


def test_discrete_action_start():
    """Actions are reported and accepted in the space's own range (Discrete(3, start=-1):
    -1, 0, 1); values index 0 is the action ``start``."""
    env = TableEnv(2, [3, 2], None, action_starts=[-1, 5])
    learner = MDPLearners(env, alpha=0.5, seed=0)
    learner.update(obs(learner, 0), S(0), {"agent_0": 1, "agent_1": 5}, {"agent_0": 4.0, "agent_1": 0.0},
                   obs(learner, 0), S(0), terminated=True)
    assert learner.values(obs(learner, 0), S(0))["joint"].tolist() == [[0, 0], [0, 0], [2.0, 0]]
    assert learner.act(obs(learner, 0), S(0)) == {"agent_0": 1, "agent_1": 5}
    for _ in range(20):
        a = learner.act(obs(learner, 0), S(0), explore=True)
        assert a["agent_0"] in (-1, 0, 1) and a["agent_1"] in (5, 6)
    with pytest.raises(ValueError, match="out of range"):
        learner.update(obs(learner, 0), S(0), {"agent_0": 2, "agent_1": 5}, {"agent_0": 0.0, "agent_1": 0.0},
                       obs(learner, 0), S(0), terminated=True)


@pytest.mark.parametrize("cls", [IndependentLearners, MDPLearners])
def test_unsupported_state_space_raises_naming_it(cls):
    box = spaces.Box(low=0.0, high=1.0, shape=(2,))
    with pytest.raises(TypeError, match=r"state space Box\(") as error:
        cls(SpacesEnv(box, [spaces.Discrete(2), spaces.Discrete(2)]))
    assert "is a Box of floats, not discrete" in str(error.value) and "state_encoder=" in str(error.value)


def test_unsupported_observation_space_raises_naming_it():
    env = SpacesEnv(spaces.Discrete(2), [spaces.Discrete(2), spaces.Discrete(2)],
                    observation_spaces=[spaces.Discrete(2), spaces.Box(0.0, 1.0, shape=(3,))])
    with pytest.raises(TypeError, match=r"observation of agent_1 space Box\("):
        IndependentLearners(env, key="own_observation")


def test_explicit_state_encoder():
    """A Box state with an encoder rounding to a tenth: 0.11 and 0.12 are one key, 0.26 another."""
    box = spaces.Box(low=0.0, high=1.0, shape=(1,))
    env = SpacesEnv(box, [spaces.Discrete(2), spaces.Discrete(2)])
    encoder_calls = []

    def encoder(x):
        encoder_calls.append(x)
        return (round(float(x[0]) * 10),)

    learner = SparseTabularLearners(env, coordinated=lambda s: bool(s[0] > 0.2), state_encoder=encoder, alpha=0.5)
    o = {"agent_0": None, "agent_1": None}
    learner.update(o, np.array([0.11]), {"agent_0": 1, "agent_1": 1}, {"agent_0": 2.0, "agent_1": 2.0},
                   o, np.array([0.26]), terminated=False)
    assert learner.n_values == 4 + 4  # (1,) uncoordinated: 2 + 2; (3,) coordinated: 2 * 2
    assert learner.values(o, np.array([0.12]))["agent_0"].tolist() == [0.0, 1.0]
    assert set(learner.values(o, np.array([0.26]))) == {"joint"}
    assert learner.n_values == 8 and len(encoder_calls) == 4


def test_observation_encoders():
    box = spaces.Box(low=0.0, high=1.0, shape=(1,))
    env = SpacesEnv(spaces.Discrete(1), [spaces.Discrete(2), spaces.Discrete(2)], observation_spaces=[box, box])
    enc = [lambda x: (int(x[0] > 0.5),), lambda x: (int(x[0] * 4),)]
    learner = IndependentLearners(env, key="own_observation", observation_encoders=enc, alpha=0.5)
    learner.values({"agent_0": np.array([0.1]), "agent_1": np.array([0.1])}, 0)
    learner.values({"agent_0": np.array([0.2]), "agent_1": np.array([0.3])}, 0)  # agent_1: int(1.2) = 1, new
    assert learner.n_values == 2 + 2 * 2
