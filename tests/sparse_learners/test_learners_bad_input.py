"""Rejected input: clear errors, and nothing half-updated (tables, sizes, streams and the
episode count are as before every rejected call).

(Named test_learners_bad_input.py, not test_bad_input.py: tests/pursuit_env has a
test_bad_input.py, and pytest's default import mode cannot collect two test modules of
the same name in directories without __init__.py.)
"""

import math

import numpy as np
import pytest
from gymnasium import spaces
from sparse_helpers import ExactTableEnv, S, SpacesEnv, TableEnv, obs, set_individual, set_joint, tiny_env

from sparse_learners import IndependentLearners, MDPLearners, SparseTabularLearners


def coordinated_from_2(state):
    return bool(state[0] >= 2)


class Snapshot:
    def __init__(self, learner):
        self.learner = learner
        self.joint = learner._joint_q.copy()
        self.ind = learner._ind_q.copy()
        self.n_values = learner.n_values
        self.rng = learner._rng.bit_generator.state
        self.episodes = learner.episodes_trained

    def assert_unchanged(self):
        learner = self.learner
        assert np.array_equal(learner._joint_q, self.joint)
        assert np.array_equal(learner._ind_q, self.ind)
        assert learner.n_values == self.n_values
        assert learner._rng.bit_generator.state == self.rng
        assert learner.episodes_trained == self.episodes


def raising_on_3(state):
    if state[0] == 3:
        raise KeyError("no such cell")
    return bool(state[0] >= 2)


@pytest.fixture
def trained_learner():
    """A sparse learner on growing tables with values in states 0 (uncoordinated) and 2
    (coordinated); its predicate raises on state 3."""
    learner = SparseTabularLearners(tiny_env(), coordinated=raising_on_3, alpha=0.5, seed=0)
    set_individual(learner, 0, [[1.0, 2.0], [3.0, 4.0, 5.0]])
    set_joint(learner, 2, [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    return learner


# -- hyperparameters --

@pytest.mark.parametrize("name,value", [
    ("alpha", 0), ("alpha", 0.0), ("alpha", 1.5), ("alpha", -0.1), ("alpha", math.nan), ("alpha", True),
    ("alpha", "0.3"), ("alpha", None),
    ("gamma", 1), ("gamma", 1.0), ("gamma", -0.1), ("gamma", math.nan), ("gamma", False),
    ("temperature", 0), ("temperature", -1), ("temperature", math.nan), ("temperature", math.inf),
    ("temperature", True),
    ("epsilon", -0.1), ("epsilon", 1.1), ("epsilon", math.nan), ("epsilon", True),
    ("initial_q", math.inf), ("initial_q", -math.inf), ("initial_q", math.nan), ("initial_q", True),
])
@pytest.mark.parametrize("cls", [IndependentLearners, MDPLearners, SparseTabularLearners])
def test_invalid_hyperparameters(cls, name, value):
    kwargs = {"coordinated": coordinated_from_2} if cls is SparseTabularLearners else {}
    with pytest.raises(ValueError, match=rf"^{name} must be"):
        cls(tiny_env(), **{name: value}, **kwargs)


@pytest.mark.parametrize("name,value", [
    ("alpha", 1), ("alpha", 1e-9), ("alpha", np.float64(0.3)), ("gamma", 0), ("gamma", 0.999),
    ("temperature", 1e-6), ("temperature", 1e6), ("epsilon", 0), ("epsilon", 1), ("initial_q", -1e300),
    ("initial_q", np.int64(3)),
])
def test_boundary_hyperparameters_are_accepted(name, value):
    learner = MDPLearners(tiny_env(), **{name: value})
    assert getattr(learner, name) == float(value) and type(getattr(learner, name)) is float


def test_unknown_exploration_and_shares():
    with pytest.raises(ValueError,
                       match=r"exploration must be one of \['boltzmann', 'epsilon_greedy'\], got 'softmax'"):
        MDPLearners(tiny_env(), exploration="softmax")
    with pytest.raises(ValueError, match=r"shares must be one of \['equal', 'q', 'reward'\], got 'proportional'"):
        SparseTabularLearners(tiny_env(), coordinated=coordinated_from_2, shares="proportional")
    with pytest.raises(ValueError, match=r"key must be one of \['state', 'observations', 'own_observation'\], got 'obs'"):
        IndependentLearners(tiny_env(), key="obs")
    with pytest.raises(ValueError, match=r"greedy_ties must be one of \['random', 'first'\], got 'lowest'"):
        MDPLearners(tiny_env(), greedy_ties="lowest")
    with pytest.raises(TypeError, match="coordinated must be a callable"):
        SparseTabularLearners(tiny_env(), coordinated=True)


@pytest.mark.parametrize("name,value,message", [
    ("alpha", math.nan, "alpha must be"), ("alpha", "0.1", "alpha must be"), ("gamma", 1.0, "gamma must be"),
    ("epsilon", 1.5, "epsilon must be"),
    ("exploration", "softmax", "exploration must be one of"), ("shares", "x", "shares must be one of"),
    ("greedy_ties", "last", r"greedy_ties must be one of \['random', 'first'\], got 'last'"),
])
def test_assigned_hyperparameters_are_checked(trained_learner, name, value, message):
    """A schedule may set ``learner.epsilon`` between learn calls: a bad value is refused
    on assignment, the one held before stays, and the learner still saves and loads."""
    before = getattr(trained_learner, name)
    snapshot = Snapshot(trained_learner)
    with pytest.raises(ValueError, match=message):
        setattr(trained_learner, name, value)
    assert getattr(trained_learner, name) == before
    snapshot.assert_unchanged()


def test_assigned_hyperparameters_take_effect(tmp_path):
    learner = MDPLearners(tiny_env(), seed=0)
    learner.alpha, learner.epsilon, learner.exploration = np.float64(0.5), 1, "epsilon_greedy"
    assert (learner.alpha, learner.epsilon) == (0.5, 1.0) and type(learner.epsilon) is float
    learner.save(tmp_path / "learner.npz")
    loaded = MDPLearners.load(tmp_path / "learner.npz")
    assert (loaded.alpha, loaded.epsilon, loaded.exploration) == (0.5, 1.0, "epsilon_greedy")
    with pytest.raises(AttributeError):
        learner.temperature = 1.0  # the tables hold exp(Q / T): fixed at construction
    with pytest.raises(AttributeError):
        learner.initial_q = 5.0  # growing tables hold spare rows at it


@pytest.mark.parametrize("space", [spaces.Box(0.0, 1.0, shape=(1,)), spaces.MultiDiscrete([2, 2]),
                                   spaces.MultiBinary(2)])
def test_non_discrete_action_space(space):
    env = SpacesEnv(spaces.Discrete(3), [spaces.Discrete(2), space])
    with pytest.raises(TypeError, match="action space of agent_1 is") as error:
        MDPLearners(env)
    assert repr(space) in str(error.value) and "Discrete action spaces" in str(error.value)


# -- the predicate --

@pytest.mark.parametrize("answer", [1, 0, None, "yes", np.array([True]), 1.0])
def test_predicate_returning_a_non_bool_names_the_state(answer):
    with pytest.raises(TypeError, match=r"must return a bool, got .* on state array\(\[0\]\)"):
        SparseTabularLearners(ExactTableEnv(4, [2, 3], None), coordinated=lambda s: answer)
    learner = SparseTabularLearners(tiny_env(), coordinated=lambda s: answer if s[0] == 1 else False)
    learner.values(obs(learner, 0), S(0))
    snap = Snapshot(learner)
    with pytest.raises(TypeError, match=r"on state array\(\[1\]\)"):
        learner.values(obs(learner, 1), S(1))
    snap.assert_unchanged()


def test_predicate_returning_numpy_bool_is_accepted():
    learner = SparseTabularLearners(ExactTableEnv(4, [2, 3], None), coordinated=lambda s: s[0] >= 2)
    assert learner.n_values == 2 * 6 + 2 * 5


def test_raising_predicate_names_the_state_at_construction():
    with pytest.raises(RuntimeError, match=r"predicate raised on state array\(\[3\]\): KeyError\('no such cell'\)"):
        SparseTabularLearners(ExactTableEnv(4, [2, 3], None), coordinated=raising_on_3)


def test_raising_predicate_in_update_changes_nothing(trained_learner):
    learner = trained_learner
    snap = Snapshot(learner)
    actions, rewards = {"agent_0": 1, "agent_1": 2}, {"agent_0": 1.0, "agent_1": 1.0}
    for k, k_next in [(0, 3), (3, 0), (2, 3)]:
        with pytest.raises(RuntimeError, match=r"on state array\(\[3\]\)"):
            learner.update(obs(learner, k), S(k), actions, rewards, obs(learner, k_next), S(k_next), terminated=False)
        snap.assert_unchanged()
    for call in (lambda: learner.act(obs(learner, 3), S(3)), lambda: learner.values(obs(learner, 3), S(3)),
                 lambda: learner.act(obs(learner, 3), S(3), explore=True)):
        with pytest.raises(RuntimeError, match=r"on state array\(\[3\]\)"):
            call()
        snap.assert_unchanged()
    # nothing was remembered about state 3: the predicate is asked (and raises) again
    with pytest.raises(RuntimeError, match=r"on state array\(\[3\]\)"):
        learner.values(obs(learner, 3), S(3))


def test_raising_predicate_for_the_next_of_a_new_state_adds_no_row(trained_learner):
    """The first state is new (state 1), the next one raises: the row state 1 got is taken
    back, and no value changes (the tables' spare capacity may have grown, at initial_q)."""
    learner = trained_learner
    snap = Snapshot(learner)
    with pytest.raises(RuntimeError, match=r"on state array\(\[3\]\)"):
        learner.update(obs(learner, 1), S(1), {"agent_0": 1, "agent_1": 2}, {"agent_0": 1.0, "agent_1": 1.0},
                       obs(learner, 3), S(3), terminated=False)
    assert learner.n_values == snap.n_values and (1,) not in learner._rows
    n = len(snap.ind)
    assert np.array_equal(learner._joint_q[: len(snap.joint)], snap.joint)
    assert np.array_equal(learner._ind_q[:n], snap.ind)
    assert (learner._ind_q[n:] == learner.initial_q).all()
    assert (learner._joint_q[len(snap.joint):] == learner.initial_q).all()
    assert learner.values(obs(learner, 1), S(1)).keys() == {"agent_0", "agent_1"}
    assert all((v == learner.initial_q).all() for v in learner.values(obs(learner, 1), S(1)).values())


def test_an_own_observation_encoder_that_raises_is_named_and_adds_no_row():
    """With observation keys the first agent's new key gets a row before the second agent's
    encoder runs: its ValueError names the agent and the value, and that row is taken back."""
    def refusing_3(x):
        if int(x[0]) == 3:
            raise ValueError("bad obs")
        return (int(x[0]),)

    learner = IndependentLearners(tiny_env(), key="own_observation", observation_encoders=[lambda x: (int(x[0]),),
                                                                                           refusing_3])
    learner.values(obs(learner, 0))
    before = learner.n_values
    with pytest.raises(ValueError, match=r"cannot key the tables on observation of agent_1 array\(\[3\]\): bad obs"):
        learner.act(obs(learner, 3))
    assert learner.n_values == before and [len(rows) for rows in learner._obs_rows] == [1, 1]


def test_a_discrete_observation_sent_as_an_array_names_the_agent():
    env = SpacesEnv(spaces.Discrete(4), [spaces.Discrete(2), spaces.Discrete(3)])
    learner = IndependentLearners(env, key="own_observation")
    with pytest.raises(TypeError, match=r"cannot key the tables on observation of agent_0 array\(\[1\]\)"):
        learner.act({"agent_0": np.array([1]), "agent_1": 2})
    assert learner.n_values == 0
    assert learner.act({"agent_0": 1, "agent_1": 2}).keys() == {"agent_0", "agent_1"}


def test_multibinary_observations_are_keys():
    env = SpacesEnv(spaces.MultiBinary(3), [spaces.Discrete(2), spaces.Discrete(3)])
    learner = MDPLearners(env, key="observations")
    observations = {"agent_0": np.array([1, 0, 1], dtype=np.int8), "agent_1": np.array([0, 0, 1], dtype=np.int8)}
    learner.values(observations)
    assert list(learner._rows) == [(1, 0, 1, 0, 0, 1)] and learner.n_values == 6


def test_key_state_names_what_the_env_lacks():
    class StateButNoSpace(SpacesEnv):
        def state(self):
            return np.array([0])

    env = StateButNoSpace(None, [spaces.Discrete(2), spaces.Discrete(3)], [spaces.Discrete(4)] * 2)
    with pytest.raises(ValueError, match=r"spaces_env_v0 offers state\(\) but no state_space"):
        MDPLearners(env, key="state")


def test_raising_predicate_during_learn_names_the_state():
    env = TableEnv(4, [1, 1], lambda s, a: (s + 1, (0.0, 0.0), False), max_steps=10)
    learner = SparseTabularLearners(env, coordinated=raising_on_3, seed=0)
    with pytest.raises(RuntimeError, match=r"on state array\(\[3\]\)"):
        learner.learn(env, 1, backend="python")


# -- agents, actions and rewards --

@pytest.mark.parametrize("bad", [
    {"agent_0": S(0)},  # missing
    {"agent_0": S(0), "agent_1": S(0), "agent_2": S(0)},  # unknown
    {"agent_0": S(0), "agent_9": S(0)},  # both
])
def test_act_and_values_with_missing_or_unknown_agents(trained_learner, bad):
    learner = trained_learner
    snap = Snapshot(learner)
    for call in (learner.act, learner.values):
        with pytest.raises(ValueError, match=r"observations must have exactly the agents \['agent_0', 'agent_1'\]"):
            call(bad, S(0))
        snap.assert_unchanged()
    with pytest.raises(ValueError, match="missing"):
        learner.act(bad, S(0), explore=True)
    with pytest.raises(TypeError, match="observations must be a dict keyed by agent, got list"):
        learner.act([S(0), S(0)], S(0))
    snap.assert_unchanged()


GOOD_ACTIONS = {"agent_0": 1, "agent_1": 2}
GOOD_REWARDS = {"agent_0": 1.0, "agent_1": -1.0}


@pytest.mark.parametrize("actions,rewards,error,match", [
    ({"agent_0": 1}, GOOD_REWARDS, ValueError, r"actions must have exactly the agents.*missing \['agent_1'\]"),
    ({**GOOD_ACTIONS, "agent_2": 0}, GOOD_REWARDS, ValueError, r"actions must .*unknown \['agent_2'\]"),
    (GOOD_ACTIONS, {"agent_1": 1.0}, ValueError, r"rewards must have exactly the agents.*missing \['agent_0'\]"),
    (GOOD_ACTIONS, {**GOOD_REWARDS, "x": 0.0}, ValueError, r"rewards must .*unknown \['x'\]"),
    ({"agent_0": 2, "agent_1": 0}, GOOD_REWARDS, ValueError, r"action of agent_0 out of range: 2"),
    ({"agent_0": 0, "agent_1": -1}, GOOD_REWARDS, ValueError, r"action of agent_1 out of range: -1"),
    ({"agent_0": 1.0, "agent_1": 0}, GOOD_REWARDS, TypeError, r"action of agent_0 must be an integer, got 1.0"),
    ({"agent_0": True, "agent_1": 0}, GOOD_REWARDS, TypeError, r"action of agent_0 must be an integer, got True"),
    (GOOD_ACTIONS, {"agent_0": "a lot", "agent_1": 0.0}, ValueError, "reward of agent_0 must be a finite real number, got .a lot."),
    (GOOD_ACTIONS, {"agent_0": None, "agent_1": 0.0}, ValueError, "reward of agent_0 must be a finite real number, got None"),
    ([1, 2], GOOD_REWARDS, TypeError, "actions must be a dict keyed by agent, got list"),
])
@pytest.mark.parametrize("k,k_next", [(0, 2), (2, 0), (0, 0), (2, 2)])
def test_update_with_bad_actions_or_rewards_changes_nothing(trained_learner, actions, rewards, error, match, k,
                                                            k_next):
    learner = trained_learner
    snap = Snapshot(learner)
    with pytest.raises(error, match=match):
        learner.update(obs(learner, k), S(k), actions, rewards, obs(learner, k_next), S(k_next), terminated=False)
    snap.assert_unchanged()
    # the same call with good input does change a value (the rejection is what kept them)
    learner.update(obs(learner, k), S(k), GOOD_ACTIONS, GOOD_REWARDS, obs(learner, k_next), S(k_next), terminated=False)
    assert not (np.array_equal(learner._joint_q, snap.joint) and np.array_equal(learner._ind_q, snap.ind))


def test_update_with_bad_observations_changes_nothing(trained_learner):
    learner = trained_learner
    snap = Snapshot(learner)
    with pytest.raises(ValueError, match="observations must have exactly the agents"):
        learner.update({"agent_0": S(0)}, S(0), GOOD_ACTIONS, GOOD_REWARDS, obs(learner, 2), S(2), terminated=False)
    with pytest.raises(ValueError, match="observations must have exactly the agents"):
        learner.update(obs(learner, 0), S(0), GOOD_ACTIONS, GOOD_REWARDS, {"agent_1": S(2)}, S(2), terminated=True)
    snap.assert_unchanged()


def test_update_with_a_state_outside_exact_tables_changes_nothing():
    learner = SparseTabularLearners(ExactTableEnv(6, [2, 3], None, n_exact=4), coordinated=coordinated_from_2,
                                    alpha=0.5)
    set_individual(learner, 0, [[1.0, 2.0], [3.0, 4.0, 5.0]])
    snap = Snapshot(learner)
    for k, k_next in [(5, 0), (0, 5)]:
        with pytest.raises(ValueError, match=r"state array\(\[5\]\) is not one of the env's n_states enumerated"):
            learner.update(obs(learner, k), S(k), GOOD_ACTIONS, GOOD_REWARDS, obs(learner, k_next), S(k_next),
                           terminated=False)
        snap.assert_unchanged()


# -- learn and evaluate --

@pytest.mark.parametrize("episodes", [0, -1, 1.5, True, "3", None, np.float64(2.0)])
def test_learn_and_evaluate_need_a_positive_episode_count(trained_learner, episodes):
    learner = trained_learner
    env = TableEnv(4, [2, 3], lambda s, a: (0, (0.0, 0.0), True))
    snap = Snapshot(learner)
    with pytest.raises(ValueError, match=r"episodes must be a positive integer, got"):
        learner.learn(env, episodes)
    if episodes is not None:  # evaluate(env, None) is "no episodes given", tested below
        with pytest.raises(ValueError, match=r"episodes must be a positive integer, got"):
            learner.evaluate(env, episodes)
    snap.assert_unchanged()
    assert env.resets == []  # rejected before the env was touched


def test_evaluate_argument_errors(trained_learner):
    learner = trained_learner
    env = TableEnv(4, [2, 3], lambda s, a: (0, (0.0, 0.0), True))
    snap = Snapshot(learner)
    start = {"state": 0}
    for kwargs, match in [
        ({}, "evaluate needs episodes"),
        ({"episodes": 2, "starts": [start]}, "not both"),
        ({"starts": []}, "non-empty list of starts"),
        ({"starts": [start], "repeats": 0}, "repeats must be a positive integer"),
        ({"episodes": 2, "max_steps": 0}, "max_steps must be a positive integer"),
        ({"episodes": 2, "max_steps": 2.5}, "max_steps must be a positive integer"),
        ({"episodes": 2, "backend": "gpu"}, "backend must be"),
    ]:
        with pytest.raises(ValueError, match=match):
            learner.evaluate(env, **kwargs)
        snap.assert_unchanged()
    assert env.resets == []
    with pytest.raises(ValueError, match="backend must be"):
        learner.learn(env, 1, backend="gpu")
    snap.assert_unchanged()


def test_env_dropping_an_agent_mid_episode():
    class Dropping(TableEnv):
        def step(self, actions):
            out = super().step(actions)
            self.agents = self.possible_agents[:1]
            return out

    env = Dropping(2, [1, 1], lambda s, a: (1, (0.0, 0.0), False), max_steps=5)
    learner = MDPLearners(env, seed=0)
    with pytest.raises(RuntimeError, match=r"to act in every step until the episode ends for all of them together; after 1 step\(s\) the env.s live agents are \[.agent_0.\]"):
        learner.learn(env, 1, backend="python")


class EndingAlone(TableEnv):
    """A TableEnv whose step 1 ends the episode for ``agent_0`` only (``how``: its
    termination or its truncation), as PettingZoo envs with agents that leave early do."""

    def __init__(self, how, **kwargs):
        super().__init__(3, [2, 2], lambda s, a: ((s + 1) % 3, (1.0, 100.0), False), max_steps=6, **kwargs)
        self._how = how

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = super().step(actions)
        if self._t == 1:
            (terminations if self._how == "termination" else truncations)["agent_0"] = True
            self.agents = ["agent_1"]
        return observations, rewards, terminations, truncations, infos


@pytest.mark.parametrize("how", ["termination", "truncation"])
@pytest.mark.parametrize("cls", [IndependentLearners, MDPLearners])
def test_an_agent_ending_alone_is_refused_not_learned_as_the_end(cls, how):
    learner = cls(EndingAlone(how), seed=0)
    with pytest.raises(RuntimeError, match=r"end for every agent of \['agent_0', 'agent_1'\] together; this step "
                                           r"ended it for \['agent_0'\] only"):
        learner.learn(EndingAlone(how), 1, backend="python")
    # the step's update (rewards 1 and 100; it would not bootstrap agent_1's value) was not made
    assert not learner._joint_q.any() and not learner._ind_q.any()


@pytest.mark.parametrize("cls", [IndependentLearners, MDPLearners])
@pytest.mark.parametrize("other", [
    dict(n_actions=[2, 2]), dict(n_actions=[2, 3, 1]), dict(n_actions=[2, 3], action_starts=[1, 0])])
def test_learn_and_evaluate_refuse_an_env_of_other_action_spaces(cls, other):
    learner = cls(tiny_env(), seed=0)
    snap = Snapshot(learner)
    n_actions = other["n_actions"]
    env = TableEnv(4, n_actions, lambda s, a: (s, (0.0,) * len(n_actions), False),
                   action_starts=other.get("action_starts"))
    match = "env's agents" if len(n_actions) != 2 else "env's action spaces"
    with pytest.raises(ValueError, match=match):
        learner.learn(env, 2, backend="python")
    with pytest.raises(ValueError, match=match):
        learner.evaluate(env, 2, backend="python")
    assert env.resets == []
    snap.assert_unchanged()


@pytest.mark.parametrize("not_an_env", [None, "pursuit", 3])
def test_learners_need_a_parallel_env(not_an_env, trained_learner):
    with pytest.raises(TypeError, match="need a PettingZoo ParallelEnv"):
        IndependentLearners(not_an_env)
    snap = Snapshot(trained_learner)
    for call in (trained_learner.learn, trained_learner.evaluate):
        with pytest.raises(TypeError, match=f"got {type(not_an_env).__name__}"):
            call(not_an_env, 1)
    snap.assert_unchanged()


@pytest.mark.parametrize("rewards, global_reward, terminated, error, match", [
    ({"agent_0": math.nan, "agent_1": 0.0}, None, False, ValueError, "reward of agent_0 must be a finite real number"),
    ({"agent_0": 0.0, "agent_1": math.inf}, None, False, ValueError, "reward of agent_1 must be a finite real number"),
    ({"agent_0": 0.0, "agent_1": 10**400}, None, False, ValueError, "reward of agent_1 must be a finite real number"),
    ({"agent_0": True, "agent_1": 0.0}, None, False, ValueError, "reward of agent_0 must be a finite real number"),
    ({"agent_0": 0.0, "agent_1": 0.0}, math.inf, False, ValueError, "global_reward must be a finite real number"),
    ({"agent_0": 0.0, "agent_1": 0.0}, None, "no", TypeError, "terminated must be True or False, got 'no'"),
    ({"agent_0": 0.0, "agent_1": 0.0}, None, 1, TypeError, "terminated must be True or False"),
])
def test_update_with_non_finite_numbers_or_a_non_bool_flag_changes_nothing(trained_learner, rewards, global_reward,
                                                                             terminated, error, match):
    snap = Snapshot(trained_learner)
    with pytest.raises(error, match=match):
        trained_learner.update(obs(trained_learner, 2), S(2), {"agent_0": 0, "agent_1": 0}, rewards,
                               obs(trained_learner, 0), S(0), terminated=terminated, global_reward=global_reward)
    snap.assert_unchanged()


@pytest.mark.parametrize("name", ["alpha", "initial_q", "temperature"])
def test_integers_beyond_a_float_are_rejected_by_name(name):
    with pytest.raises(ValueError, match=f"{name} must be in"):
        IndependentLearners(tiny_env(), **{name: 10**400})


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(key="own_observation", observation_encoders=[tuple]), TypeError, "observation_encoders must be a list of 2"),
    (dict(key="own_observation", observation_encoders=[tuple, 5]), TypeError, "2 callables, one per agent"),
    (dict(key="own_observation", state_encoder=tuple), ValueError, "pass observation_encoders, not state_encoder"),
    (dict(key="state", observation_encoders=[tuple, tuple]), ValueError, 'observation_encoders apply with key="own_obs'),
    (dict(state_encoder=5), TypeError, "state_encoder must be a callable, got 5"),
])
def test_encoders_are_checked_at_construction(kwargs, error, match):
    with pytest.raises(error, match=match):
        IndependentLearners(tiny_env(), **kwargs)


def test_update_takes_numpy_scalars_and_0_d_arrays_as_a_wrapper_returns_them():
    """What learn() takes from a wrapped env (SuperSuit's reward_lambda may return 0-d
    arrays), update() takes too: the same update as from Python floats."""
    def updated(rewards, terminated):
        learner = SparseTabularLearners(tiny_env(), coordinated=coordinated_from_2, alpha=0.5, seed=0)
        learner.update(obs(learner, 2), S(2), {"agent_0": 1, "agent_1": 2}, rewards, obs(learner, 0), S(0),
                       terminated=terminated)
        return learner._joint_q.copy(), learner._ind_q.copy()

    plain = updated({"agent_0": 1.5, "agent_1": -2.0}, True)
    for rewards, terminated in (({"agent_0": np.array(1.5), "agent_1": np.float32(-2.0)}, np.array(True)),
                                ({"agent_0": np.float64(1.5), "agent_1": np.array(-2)}, np.bool_(True))):
        got = updated(rewards, terminated)
        assert np.array_equal(got[0], plain[0]) and np.array_equal(got[1], plain[1])


# -- what an env's step returns, as the generic loops read it --

class TamperedEnv(TableEnv):
    """Two agents, two actions each, three steps an episode from state 0 (the state counts
    the steps); ``tamper(returned)`` may change the five dicts of every step."""

    def __init__(self, tamper):
        super().__init__(4, [2, 2], lambda s, a: (s + 1, (1.0, 2.0), s + 1 == 3))
        self._tamper = tamper

    def step(self, actions):
        returned = list(super().step(actions))
        self._tamper(returned)
        return tuple(returned)


def reward_of_agent_0(value):
    def tamper(returned):
        returned[1]["agent_0"] = value
    return tamper


def global_reward(value):
    def tamper(returned):
        returned[4] = {a: {"global_reward": value} for a in returned[4]}
    return tamper


def without(position, agent="agent_1"):
    def tamper(returned):
        returned[position] = {a: v for a, v in returned[position].items() if a != agent}
    return tamper


TAMPERED_STEPS = {
    "NaN reward": (reward_of_agent_0(math.nan), "the env's reward of agent_0 must be a finite real number, got nan"),
    "infinite reward": (reward_of_agent_0(math.inf), "the env's reward of agent_0 must be a finite real number"),
    "None reward": (reward_of_agent_0(None), "the env's reward of agent_0 must be a finite real number, got None"),
    "NaN global reward": (global_reward(math.nan),
                          r"the env's infos\['agent_0'\]\['global_reward'\] must be a finite real number, got nan"),
    "array global reward": (global_reward(np.array([1.0, 2.0])), r"\['global_reward'\] must be a finite real number"),
    "string global reward": (global_reward("3"), r"\['global_reward'\] must be a finite real number, got '3'"),
    "rewards without an agent": (without(1), r"the env's step returned rewards without the agents \['agent_1'\]"),
    "terminations without an agent": (without(2), r"returned terminations without the agents \['agent_1'\]"),
    "observations without an agent": (without(0), r"returned observations without the agents \['agent_1'\]"),
}


def graph_learner(env, **kwargs):
    from sparse_learners import CoordinationGraphLearners

    return CoordinationGraphLearners(env, coordination=lambda s: [(0, 1)] if s[0] == 1 else [], **kwargs)


@pytest.mark.parametrize("make", [IndependentLearners, MDPLearners, graph_learner], ids=["IL", "MDP", "CG"])
@pytest.mark.parametrize("case", list(TAMPERED_STEPS))
def test_a_bad_step_of_the_env_is_named_before_any_value_changes(make, case):
    """The loop refuses what update() refuses, at the step that returns it: the values of
    the steps before it stay, none is poisoned (no NaN anywhere)."""
    tamper, message = TAMPERED_STEPS[case]
    learner = make(TamperedEnv(tamper), key="observations" if "observations" in case else None, seed=0)
    with pytest.raises(ValueError, match=message):
        learner.learn(TamperedEnv(tamper), 1, backend="python")
    tables = learner._tables if hasattr(learner, "_tables") else [learner._joint_q, learner._ind_q]
    assert all(np.isfinite(table).all() for table in tables)
    assert learner.episodes_trained == 0


def test_infos_without_an_agent_are_empty_infos():
    """A missing info carries no global reward: the loop sums the local rewards."""
    env = TamperedEnv(lambda returned: returned.__setitem__(4, {}))
    learner = MDPLearners(env, alpha=1.0, gamma=0.5, seed=0)
    stats = learner.learn(env, 1, backend="python")
    assert stats["returns"].tolist() == [9.0] and stats["terminated"].tolist() == [True]


class NoAgentsEnv(TableEnv):
    def __init__(self):
        super().__init__(2, [], lambda s, a: (s, (), True))


@pytest.mark.parametrize("make", [IndependentLearners, MDPLearners, graph_learner], ids=["IL", "MDP", "CG"])
def test_an_env_without_agents_is_refused(make):
    with pytest.raises(ValueError, match="the env has no possible_agents: tabular learners need at least one agent"):
        make(NoAgentsEnv())


@pytest.mark.parametrize("seed", [True, np.bool_(False)])
def test_a_bool_seed_is_refused(seed):
    with pytest.raises(TypeError, match="seed must be None or an integer, got"):
        MDPLearners(tiny_env(), seed=seed)
    learner = MDPLearners(tiny_env(), seed=0)
    with pytest.raises(TypeError, match="seed must be None or an integer, got"):
        learner.evaluate(tiny_env(), 1, seed=seed)


@pytest.mark.parametrize("make", [MDPLearners, graph_learner], ids=["MDP", "CG"])
def test_explore_must_be_a_bool(make):
    learner = make(TamperedEnv(lambda returned: None), seed=0)
    before = learner._rng.bit_generator.state
    with pytest.raises(TypeError, match="explore must be True or False, got 'no'"):
        learner.act(obs(learner, 0), S(0), explore="no")
    assert learner._rng.bit_generator.state == before and learner.n_values == 0


# -- a fixed policy's table, and the predicates load takes --

def test_a_fixed_policy_is_its_table():
    env = tiny_env(exact=True)
    table = np.array([[0, 2], [1, 0], [1, 1], [0, 0]])
    learner = MDPLearners.from_joint_actions(env, table)
    for k in range(4):
        assert learner.act(obs(learner, k), S(k)) == {"agent_0": table[k, 0], "agent_1": table[k, 1]}


@pytest.mark.parametrize("table,error,message", [
    (np.zeros((4, 2), dtype=bool), TypeError, "joint_actions must be an integer array, got dtype bool"),
    (np.zeros((4, 2)), TypeError, "joint_actions must be an integer array, got dtype float64"),
    (np.full((4, 2), "0"), TypeError, "joint_actions must be an integer array, got dtype <U1"),
    (np.zeros((3, 2), dtype=int), ValueError, r"joint_actions must have shape \(n_states, n_agents\)"),
    (np.array([[0, 3]] * 4), ValueError, "joint_actions holds an action outside an agent's action space"),
])
def test_a_bad_fixed_policy_table_is_refused(table, error, message):
    with pytest.raises(error, match=message):
        MDPLearners.from_joint_actions(tiny_env(exact=True), table)


def test_load_refuses_a_predicate_that_is_not_callable(tmp_path):
    from sparse_learners import CoordinationGraphLearners

    SparseTabularLearners(tiny_env(), coordinated=coordinated_from_2).save(tmp_path / "s.npz")
    with pytest.raises(TypeError, match="coordinated must be a callable predicate on the table key, got 5"):
        SparseTabularLearners.load(tmp_path / "s.npz", coordinated=5)
    CoordinationGraphLearners(tiny_env(), coordination=lambda s: []).save(tmp_path / "cg.npz")
    with pytest.raises(TypeError, match="coordination must be a callable returning the groups of a state, got None"):
        CoordinationGraphLearners.load(tmp_path / "cg.npz", coordination=None)
