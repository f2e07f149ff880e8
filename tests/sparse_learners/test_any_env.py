"""The learners on ParallelEnvs nobody here wrote, and on envs without a global state.

PettingZoo's rock-paper-scissors (``rps_v2``: an AEC game converted to the parallel API,
no ``state()``), the same game through SuperSuit's ``frame_stack_v1``, and a repeated
coordination game of the tests' own without ``state()``, where the answer is known. Each
key choice is checked for what the tables are keyed on, what the predicate receives, the
table sizes, and the errors (message, and nothing changed).
"""

import warnings

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import aec_to_parallel

with warnings.catch_warnings():
    # PettingZoo deprecates importing its env modules directly (upstream); the test needs one.
    warnings.filterwarnings("ignore", "The old environment creation API", DeprecationWarning)
    from pettingzoo.classic import rps_v2

from pursuit_env import GroupContexts, close_to_coordinate, coordinating_pairs, predator_prey_v0
from sparse_learners import CoordinationGraphLearners, IndependentLearners, MDPLearners, SparseTabularLearners

CYCLES = 15  # rps_v2's default episode length (truncation)


def same_observed_move(observations):
    """A predicate on rps's joint observation: both players saw the same last move."""
    return int(observations[0]) == int(observations[1])


# learner name -> (constructor on an env, keys rps reaches: 1 at reset + 9 joint last moves)
RPS_LEARNERS = {
    "IL": (lambda env: IndependentLearners(env, seed=1), 10 * (3 + 3)),
    "MDP": (lambda env: MDPLearners(env, seed=1), 10 * 9),
    # coordinated: the 4 keys (0, 0), (1, 1), (2, 2) and the reset's (3, 3)
    "sparse": (lambda env: SparseTabularLearners(env, coordinated=same_observed_move, seed=1), 4 * 9 + 6 * (3 + 3)),
    "IL own": (lambda env: IndependentLearners(env, key="own_observation", seed=1), 2 * 4 * 3),
}


@pytest.mark.parametrize("name", list(RPS_LEARNERS))
def test_every_learner_runs_on_rps_without_extra_code(name, tmp_path):
    make, n_values = RPS_LEARNERS[name]
    env = rps_v2.parallel_env()
    learner = make(env)
    assert learner.key == ("own_observation" if name == "IL own" else "observations")  # rps has no state()
    assert learner.n_values == 0  # growing tables: nothing met yet
    stats = learner.learn(env, 200)
    assert (stats["steps"] == CYCLES).all() and not stats["terminated"].any()  # rps truncates, never terminates
    assert (stats["returns"] == 0.0).all()  # zero-sum: the global reward is 0 every step
    assert learner.n_values == n_values  # every reachable key met, sized from the spaces
    result = learner.evaluate(env, episodes=5)
    assert result["mean_steps"] == CYCLES and result["mean_return"] == 0.0
    learner.save(tmp_path / "rps.npz")
    loaded = type(learner).load(tmp_path / "rps.npz", coordinated=same_observed_move if name == "sparse" else None)
    observations, _ = env.reset(seed=3)
    assert loaded.key == learner.key and loaded.n_values == n_values
    for agent, values in learner.values(observations).items():
        np.testing.assert_array_equal(loaded.values(observations)[agent], values)
    assert loaded.act(observations).keys() == {"player_0", "player_1"}
    assert loaded.learn(env, 3)["steps"].sum() == 3 * CYCLES


def test_rps_has_no_engine_and_says_why():
    env = rps_v2.parallel_env()
    learner = MDPLearners(env, seed=0)
    with pytest.raises(ValueError, match=r"the compiled backend needs an env with the exact state protocol"):
        learner.learn(env, 1, backend="compiled")
    assert learner.n_values == 0 and learner.episodes_trained == 0


def test_the_predicate_gets_exactly_the_key():
    """With key="observations" the predicate is called with the tuple of observations in agent
    order, once per new key; with key="state", with the state."""
    seen = []

    def predicate(key):
        seen.append(key)
        return False

    env = rps_v2.parallel_env()
    learner = SparseTabularLearners(env, coordinated=predicate, seed=0)
    observations, _ = env.reset(seed=0)
    learner.act(observations)
    assert len(seen) == 1 and isinstance(seen[0], tuple) and len(seen[0]) == 2
    assert [int(o) for o in seen[0]] == [int(observations["player_0"]), int(observations["player_1"])]
    learner.act(observations)
    assert len(seen) == 1  # asked once per key

    seen.clear()
    pursuit = predator_prey_v0.parallel_env()
    SparseTabularLearners(pursuit, coordinated=predicate, seed=0)  # exact state protocol: every state at construction
    assert len(seen) == pursuit.n_states and all(s.shape == (4,) for s in seen)


def test_frame_stacked_rps_through_supersuit():
    """A SuperSuit-wrapped env (each player sees the opponent's last two moves, Discrete(16)):
    own-observation keys meet the 13 reachable stacks (reset, 3 after one move, 9 after two)."""
    supersuit = pytest.importorskip("supersuit")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = supersuit.frame_stack_v1(rps_v2.parallel_env(), 2)
    assert env.observation_space("player_0") == spaces.Discrete(16)
    learner = IndependentLearners(env, key="own_observation", seed=2)
    stats = learner.learn(env, 300)
    assert (stats["steps"] == CYCLES).all()
    assert [len(rows) for rows in learner._obs_rows] == [13, 13]
    assert learner.n_values == 2 * 13 * 3
    joint = MDPLearners(env, seed=2)
    joint.learn(env, 300)
    assert joint.n_values == len(joint._rows) * 9 and 13 < len(joint._rows) <= 13 * 13


# -- a repeated coordination game without state() -------------------------------------


class PenaltyGame(ParallelEnv):
    """Claus & Boutilier's penalty game, repeated ``rounds`` times; no ``state()``.

    Two agents, three actions each; both get ``PAYOFF[a_0][a_1]``: 10 for (0, 0) or (2, 2),
    2 for (1, 1), ``penalty`` for (0, 2) or (2, 0), 0 otherwise. Each agent observes the
    round number (``Discrete(rounds)``). The optimum is 10 a round; with a large penalty
    independent learners are drawn to the safe (1, 1).
    """

    metadata = {"name": "penalty_game_v0"}

    def __init__(self, rounds=3, penalty=-30.0):
        self.possible_agents = ["agent_0", "agent_1"]
        self.payoff = np.array([[10.0, 0.0, penalty], [0.0, 2.0, 0.0], [penalty, 0.0, 10.0]])
        self.rounds = rounds
        self.agents = []

    def observation_space(self, agent):
        return spaces.Discrete(self.rounds)

    def action_space(self, agent):
        return spaces.Discrete(3)

    def reset(self, seed=None, options=None):
        self.agents = self.possible_agents[:]
        self.round = 0
        return {a: self.round for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        reward = float(self.payoff[actions["agent_0"], actions["agent_1"]])
        self.round += 1
        done = self.round == self.rounds
        observations = {a: min(self.round, self.rounds - 1) for a in self.agents}
        rewards = {a: reward for a in self.agents}
        terminations = {a: done for a in self.agents}
        if done:
            self.agents = []
        return observations, rewards, terminations, {a: False for a in rewards}, {a: {} for a in rewards}


def test_mdp_learners_keyed_on_observations_find_the_optimum_of_a_game_without_state():
    """Over 5 seeds (epsilon-greedy exploration, so every joint action keeps being tried), MDP
    learners keyed on the joint observation reach the optimum (10 a round for both agents:
    global return 60 an episode); independent learners on the same keys reach it in none
    (they settle on the safe joint action or miscoordinate)."""
    optimum = 2 * 10.0 * 3
    mdp_returns, il_returns = [], []
    for seed in range(5):
        env = PenaltyGame()
        mdp = MDPLearners(env, seed=seed, exploration="epsilon_greedy", epsilon=0.2)
        assert mdp.key == "observations"
        mdp.learn(env, 2_000)
        mdp_returns.append(mdp.evaluate(env, episodes=3)["mean_return"])
        il = IndependentLearners(env, seed=seed, exploration="epsilon_greedy", epsilon=0.2)
        il.learn(env, 2_000)
        il_returns.append(il.evaluate(env, episodes=3)["mean_return"])
        assert mdp.n_values == 3 * 9 and il.n_values == 3 * (3 + 3)
    assert mdp_returns == [optimum] * 5
    assert max(il_returns) < optimum, il_returns


# -- errors: one message naming the problem and the fix; nothing changed -----------------


def test_state_keys_on_an_env_without_state():
    with pytest.raises(ValueError, match=r'key="state" needs env.state\(\) and env.state_space; rps_v2 does '
                                         r'not offer them: use key="observations"'):
        MDPLearners(rps_v2.parallel_env(), key="state")


def test_own_observation_keys_only_for_independent_learners():
    for cls, kwargs in ((MDPLearners, {}), (SparseTabularLearners, {"coordinated": same_observed_move})):
        with pytest.raises(ValueError, match=r'key="own_observation" gives each agent a table of its own; only '
                                             r"IndependentLearners hold no joint values"):
            cls(rps_v2.parallel_env(), key="own_observation", **kwargs)


@pytest.mark.parametrize("cls", [IndependentLearners, MDPLearners])
def test_box_of_floats_observations_are_refused_naming_the_fix(cls):
    env = predator_prey_v0.parallel_env(observation_format="box")
    with pytest.raises(TypeError, match=r"observation of predator_0 space Box\(0\.0, 9\.0, \(4,\), float32\) is a Box of "
                                        r"floats, not discrete.*discrete observation format"):
        cls(env, key="observations")
    cls(env)  # the default key is the state, which stays MultiDiscrete in the box format


def test_an_aec_env_is_refused_naming_the_conversion():
    with pytest.raises(TypeError, match=r"rps_v2 is an AEC env \(agents act in turn\); these learners need a "
                                        r"ParallelEnv: pass pettingzoo.utils.conversions.aec_to_parallel\(env\) "
                                        r"\(it declares is_parallelizable\)"):
        IndependentLearners(rps_v2.env())
    # as the message says:
    learner = IndependentLearners(aec_to_parallel(rps_v2.env()), seed=0)
    parallel = rps_v2.parallel_env()
    learner.learn(parallel, 2)
    before = learner._ind_q.copy(), learner.episodes_trained, learner._rng.bit_generator.state
    for call in (lambda: learner.learn(rps_v2.env(), 1), lambda: learner.evaluate(rps_v2.env(), 1)):
        with pytest.raises(TypeError, match="is an AEC env"):
            call()
    assert np.array_equal(before[0], learner._ind_q) and before[1:] == (learner.episodes_trained,
                                                                        learner._rng.bit_generator.state)


class JoiningEnv(PenaltyGame):
    """The penalty game whose second agent joins only after the first round."""

    def reset(self, seed=None, options=None):
        observations, infos = super().reset(seed, options)
        self.agents = self.possible_agents[:1]
        return {"agent_0": observations["agent_0"]}, {"agent_0": {}}

    def step(self, actions):
        actions = {"agent_1": 0, **actions}
        self.agents = self.possible_agents[:]
        return super().step(actions)


def test_agents_that_join_or_leave_at_different_times_are_refused():
    env = JoiningEnv()
    learner = IndependentLearners(env, seed=0)
    with pytest.raises(RuntimeError, match=r"need every agent of \['agent_0', 'agent_1'\] to act in every step .*"
                                           r"after 0 step\(s\) the env's live agents are \['agent_0'\]"):
        learner.learn(env, 1)
    assert learner.n_values == 0 and learner.episodes_trained == 0


def zero_rewards(env):
    """The pursuit game with every local reward and the global reward set to 0 (a wrapper of the tests' own)."""
    from pettingzoo.utils.wrappers import BaseParallelWrapper

    class ZeroRewards(BaseParallelWrapper):
        def step(self, actions):
            observations, rewards, terminations, truncations, infos = super().step(actions)
            infos = {agent: {**info, "global_reward": 0.0} for agent, info in infos.items()}
            return observations, dict.fromkeys(rewards, 0.0), terminations, truncations, infos

    return ZeroRewards(env)


@pytest.mark.parametrize("make", [
    lambda env: SparseTabularLearners(env, coordinated=close_to_coordinate, seed=0),
    lambda env: CoordinationGraphLearners(env, coordination=coordinating_pairs, context=GroupContexts(2), seed=0),
], ids=["sparse", "CG"])
def test_a_wrapped_env_is_never_run_by_the_engine_which_would_skip_the_wrapper(make):
    """The engine runs ``env.unwrapped``'s compiled model: on a wrapped env ``"auto"`` takes
    the generic loop, saying so (the wrapper's zero rewards are learned), and ``"compiled"``
    refuses, naming the wrapper, before anything changes."""
    wrapped = zero_rewards(predator_prey_v0.parallel_env(max_cycles=50))
    learner = make(wrapped)
    with pytest.raises(ValueError, match="would skip the wrapper ZeroRewards"):
        learner.learn(wrapped, 3, backend="compiled")
    with pytest.raises(ValueError, match="would skip the wrapper ZeroRewards"):
        learner.evaluate(wrapped, episodes=3, backend="compiled")
    assert learner.episodes_trained == 0
    with pytest.warns(UserWarning, match='backend="auto" runs the generic loop .*skip the wrapper ZeroRewards'):
        stats = learner.learn(wrapped, 3)  # "auto"
    assert (stats["returns"] == 0.0).all()  # the wrapper's rewards, not the game's
    assert all((t == 0.0).all() for t in tables(learner))  # from 0, only 0 rewards: the game's would show
    twin = make(wrapped)
    twin.learn(wrapped, 3, backend="python")
    assert all(np.array_equal(a, b) for a, b in zip(tables(learner), tables(twin)))


def tables(learner):
    """A learner's value tables (sparse: joint and individual; CG: one per rule)."""
    return learner._tables if hasattr(learner, "_tables") else (learner._joint_q, learner._ind_q)
