"""Small ParallelEnvs for the sparse_learners tests, and helpers that set table values
through the public ``update`` only. (Not conftest.py: tests/pursuit_env may have a
conftest of its own, and two modules named ``conftest`` cannot both be imported.)"""

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class TableEnv(ParallelEnv):
    """A ParallelEnv given by a transition function on integer states ``0 .. n - 1``.

    The global state is ``np.array([s])`` in ``MultiDiscrete([n])``, every agent observes
    it too. ``transition(s, actions) -> (s_next, rewards, terminated)`` with ``actions``
    a tuple of ints and ``rewards`` a tuple of floats (one per agent). Episodes start in
    ``start`` (or ``options["state"]``) and are truncated after ``max_steps`` steps. If
    ``info_global_reward`` is given, ``infos[agent]["global_reward"]`` is that function
    of the local rewards (otherwise infos carry no global reward).

    This class does NOT offer the exact state protocol (no ``n_states`` /
    ``state_from_index``): learners grow their tables on it.
    """

    metadata = {"name": "table_env_v0"}

    def __init__(self, n, n_actions, transition, *, start=0, max_steps=10, info_global_reward=None,
                 action_starts=None):
        self._n = n
        self.possible_agents = [f"agent_{i}" for i in range(len(n_actions))]
        starts = action_starts or [0] * len(n_actions)
        self.action_spaces = {a: spaces.Discrete(k, start=s)
                              for a, k, s in zip(self.possible_agents, n_actions, starts)}
        self.observation_spaces = {a: spaces.MultiDiscrete([n]) for a in self.possible_agents}
        self.state_space = spaces.MultiDiscrete([n])
        self._transition = transition
        self._start = start
        self._max_steps = max_steps
        self._info_global_reward = info_global_reward
        self._action_starts = starts
        self.agents = []
        self.resets = []  # (seed, options) of every reset, for the tests

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def reset(self, seed=None, options=None):
        self.resets.append((seed, options))
        self._s = self._start if not options or "state" not in options else options["state"]
        self._t = 0
        self.agents = self.possible_agents[:]
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions):
        assert set(actions) == set(self.agents)
        acts = tuple(int(actions[a]) - s for a, s in zip(self.possible_agents, self._action_starts))
        self._s, rewards, terminated = self._transition(self._s, acts)
        self._t += 1
        truncated = not terminated and self._t >= self._max_steps
        rewards = dict(zip(self.possible_agents, (float(r) for r in rewards)))
        infos = {a: {} for a in self.possible_agents}
        if self._info_global_reward is not None:
            g = self._info_global_reward(list(rewards.values()))
            infos = {a: {"global_reward": g} for a in self.possible_agents}
        terminations = {a: terminated for a in self.possible_agents}
        truncations = {a: truncated for a in self.possible_agents}
        if terminated or truncated:
            self.agents = []
        return self._observations(), rewards, terminations, truncations, infos

    def state(self):
        return np.array([self._s])

    def _observations(self):
        return {a: np.array([self._s]) for a in self.possible_agents}


class ExactTableEnv(TableEnv):
    """:class:`TableEnv` with the exact state protocol: states ``0 .. n_exact - 1``
    (``n_exact`` defaults to ``n``; states beyond it are 'not states', e.g. terminal
    configurations)."""

    def __init__(self, n, n_actions, transition, *, n_exact=None, **kwargs):
        super().__init__(n, n_actions, transition, **kwargs)
        self._n_exact = n if n_exact is None else n_exact

    @property
    def n_states(self):
        return self._n_exact

    def state_from_index(self, index):
        return np.array([index])


class SpacesEnv(ParallelEnv):
    """A ParallelEnv that only declares spaces (enough to construct a learner and to call
    ``update`` / ``values`` / ``act`` with states of ``state_space``)."""

    metadata = {"name": "spaces_env_v0"}

    def __init__(self, state_space, action_spaces, observation_spaces=None):
        self.possible_agents = [f"agent_{i}" for i in range(len(action_spaces))]
        self.agents = []
        self.state_space = state_space
        self.action_spaces = dict(zip(self.possible_agents, action_spaces))
        obs = observation_spaces or [state_space] * len(action_spaces)
        self.observation_spaces = dict(zip(self.possible_agents, obs))

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]


def no_transition(s, actions):
    raise AssertionError("this env is not stepped")


def tiny_env(exact=False, n=4, n_actions=(2, 3), **kwargs):
    """The env of the update tests: agents ``agent_0`` (2 actions) and ``agent_1`` (3
    actions), states ``[0] .. [n - 1]``; never stepped."""
    cls = ExactTableEnv if exact else TableEnv
    return cls(n, list(n_actions), no_transition, **kwargs)


def S(k):
    """The state ``k`` of a :class:`TableEnv`."""
    return np.array([k])


def obs(learner, k):
    """Observations (every agent sees the state) in state ``k``."""
    return {a: S(k) for a in learner.agents}


def joint_dict(learner, actions):
    return dict(zip(learner.agents, actions))


def set_individual(learner, k, targets):
    """Give ``Q_i(k, .)`` the values ``targets[i]`` (a list per agent, all agents the same
    number of updates) through terminal updates: with step size alpha, a terminal update
    with reward r moves ``q`` to ``(1 - alpha) q + alpha r``; the reward is chosen so the
    result is the target. With alpha = 1/2 or 1 and dyadic targets this is exact."""
    n = max(len(t) for t in targets)
    for step in range(n):
        actions = [min(step, len(t) - 1) for t in targets]
        current = learner.values(obs(learner, k), S(k))
        rewards = []
        for agent, a, t in zip(learner.agents, actions, targets):
            rewards.append((t[a] - (1 - learner.alpha) * current[agent][a]) / learner.alpha)
        learner.update(obs(learner, k), S(k), joint_dict(learner, actions), joint_dict(learner, rewards),
                       obs(learner, k), S(k), terminated=True)
    got = learner.values(obs(learner, k), S(k))
    for agent, t in zip(learner.agents, targets):
        assert got[agent].tolist() == list(t), (got, targets)


def set_joint(learner, k, table):
    """Give ``Q(k, .)`` the values ``table`` (shape ``n_actions``) through terminal
    updates with a ``global_reward`` chosen like :func:`set_individual`'s rewards."""
    table = np.asarray(table, dtype=float)
    zero = {a: 0.0 for a in learner.agents}
    for joint in np.ndindex(table.shape):
        current = learner.values(obs(learner, k), S(k))["joint"][joint]
        r = (table[joint] - (1 - learner.alpha) * current) / learner.alpha
        learner.update(obs(learner, k), S(k), joint_dict(learner, joint), zero, obs(learner, k), S(k),
                       terminated=True, global_reward=r)
    assert np.array_equal(learner.values(obs(learner, k), S(k))["joint"], table)
