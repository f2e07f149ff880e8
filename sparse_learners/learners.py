"""Independent, MDP (joint-action) and sparse tabular Q-learners for any PettingZoo ParallelEnv.

All three are one learner with a different answer to "which states are coordinated?":
joint values (one table over the joint action, updated with the global reward) where a
state is coordinated, each agent's own values (updated with its local reward) elsewhere,
and the four update rules of Kok & Vlassis section 3 between them
(:func:`sparse_learners.kernels.update`). Independent learners coordinate nowhere, MDP
learners everywhere.

The tables are keyed (``key=``) on the env's global ``state()`` (the default where the env
has one), on the joint observation (the tuple of every agent's observation, the default
where it has none), or, for independent learners, each agent's on its own observation.
With state keys and the *exact state protocol* (``n_states`` and ``state_from_index(i)``
on ``env.unwrapped``), every state is enumerated at construction, the predicate evaluated
once per state, and the tables sized exactly; otherwise rows are added as keys are met.
If the env also offers ``compiled_model()`` (see :mod:`sparse_learners.engine`), ``learn``
and ``evaluate`` run in the compiled engine.
"""

import contextlib
import copy
import json
import math
import zipfile
from numbers import Integral, Real

import numpy as np
from numba.core.errors import NumbaError
from pettingzoo import AECEnv, ParallelEnv

from sparse_learners import engine, kernels
from sparse_learners.spaces import (action_counts, encoder_of, has_state, key_spec, parallel_env_checked,
                                    warn_generic_loop, wrapped_refusal)

FORMAT_VERSION = 1
KEYS = ("state", "observations", "own_observation")
SHARED_KEYS = KEYS[:2]  # the keys one table key serves all agents with (the ones a CoordinatedStates holds)
_EXPLORATION = {"boltzmann": kernels.BOLTZMANN, "epsilon_greedy": kernels.EPSILON_GREEDY}
GREEDY_TIES = ("random", "first")


class Setting:
    """A hyperparameter attribute checked on every assignment (a schedule may set
    ``learner.epsilon`` between ``learn`` calls): ``check(name, value)`` returns the value to
    hold or raises, and a refused value leaves the one held before."""

    def __init__(self, check):
        self.check = check

    def __set_name__(self, owner, name):
        self.name, self.slot = name, "_" + name

    def __get__(self, learner, owner=None):
        return self if learner is None else getattr(learner, self.slot)

    def __set__(self, learner, value):
        setattr(learner, self.slot, self.check(self.name, value))


def number_in(low, high, *, low_open=False, high_open=False):
    """The check of a :class:`Setting` that is a real number in an interval (held as a float)."""
    def check(name, value):
        _check_number(name, value, low, high, low_open=low_open, high_open=high_open)
        return float(value)
    return check


def positive_integer(name, value):
    """The check of a :class:`Setting` that is a positive integer (held as an int)."""
    _check_count(name, value)
    return int(value)


def one_of(choices):
    """The check of a :class:`Setting` that is one of the strings ``choices``."""
    def check(name, value):
        if not isinstance(value, str) or value not in choices:
            raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
        return value
    return check


class TabularLearners:
    """Common machinery; use :class:`IndependentLearners`, :class:`MDPLearners` or
    :class:`SparseTabularLearners`.

    Args:
        env: a PettingZoo ParallelEnv with Discrete action spaces (an AEC env is refused,
            naming ``aec_to_parallel``).
        coordinated: callable ``predicate(key) -> bool``, called with exactly what the tables
            are keyed on (see ``key``).
        key: what the tables are keyed on: ``"state"`` (``env.state()``; the default when the
            env has a ``state_space``), ``"observations"`` (the tuple of every agent's
            observation in agent order; the default otherwise) or ``"own_observation"``
            (each agent's table on its own observation; :class:`IndependentLearners` only).
        alpha: learning rate in (0, 1]. gamma: discount in [0, 1).
        temperature: Boltzmann temperature T > 0 (Eq. 7).
        initial_q: the value every table entry starts at.
        exploration: ``"boltzmann"`` (the paper's) or ``"epsilon_greedy"`` (with ``epsilon``).
        greedy_ties: how a greedy choice breaks ties between maximal values: ``"random"``
            (uniformly, the default) or ``"first"`` (the lowest action index).
        shares: how Eq. 6 divides a joint value among agents: ``"equal"``, ``"reward"``, ``"q"``.
        seed: seeds the agents' exploration and, on the first ``learn``, the env.
        state_encoder: maps a key (a state, or the tuple of observations) to a tuple of ints,
            for spaces other than Discrete/MultiDiscrete/integer Box/Tuple of them.
        observation_encoders: with ``key="own_observation"``, one such function per agent.
    """

    _joint_values = True  # holds joint values somewhere, so one key serves all agents
    alpha = Setting(number_in(0.0, 1.0, low_open=True))
    gamma = Setting(number_in(0.0, 1.0, high_open=True))
    epsilon = Setting(number_in(0.0, 1.0))
    exploration = Setting(one_of(sorted(_EXPLORATION)))
    shares = Setting(one_of(sorted(kernels.SHARE_SCHEMES)))
    greedy_ties = Setting(one_of(GREEDY_TIES))

    def __init__(self, env, *, coordinated, key=None, alpha=0.3, gamma=0.9, temperature=0.4, initial_q=0.0,
                 exploration="boltzmann", epsilon=0.1, shares="equal", greedy_ties="random", seed=None,
                 state_encoder=None, observation_encoders=None):
        self._configure(env, alpha, gamma, temperature, initial_q, exploration, epsilon, shares, greedy_ties, seed)
        if not callable(coordinated):
            raise TypeError(f"coordinated must be a callable predicate on the table key, got {coordinated!r}")
        key = _checked_key(_recorded_key(key, coordinated), env, self._joint_values)
        _check_encoders(key, len(self.agents), state_encoder, observation_encoders)
        self.coordinated = coordinated
        self._n_joint_actions = int(np.prod(self.n_actions))
        self.key = key
        self._observation_keys = key == "own_observation"
        # Keys made by user encoders: load() needs the same encoders again.
        self._custom_keys = (observation_encoders if self._observation_keys else state_encoder) is not None
        if self._observation_keys:
            self._key_specs = None if self._custom_keys else [
                key_spec(env.observation_space(agent), f"observation of {agent}") for agent in self.agents]
            self._encode_observation = observation_encoders or [encoder_of(spec) for spec in self._key_specs]
        else:
            self._key_specs = None if self._custom_keys else shared_key_spec(env, key, self.agents)
            self._encode_state = state_encoder or encoder_of(self._key_specs)

        # key -> (coordinated, row); for observation keys one dict per agent, key -> row.
        self._rows = {}
        self._obs_rows = [{} for _ in self.agents]
        self._n_joint_rows = 0
        self._n_ind_rows = 0
        self._exact = False
        base = env.unwrapped
        if key == "state" and hasattr(base, "n_states") and hasattr(base, "state_from_index"):
            self._enumerate_states(base)
        self._allocate(self._n_joint_rows, self._n_ind_rows)
        self._scratch = np.empty(kernels.scratch_size(self._n_joint_actions, self.n_actions))

    def _configure(self, env, alpha, gamma, temperature, initial_q, exploration, epsilon, shares, greedy_ties, seed):
        """Check and hold the hyperparameters, read the agents and their action spaces, and
        seed the exploration and game streams (common to every tabular learner)."""
        parallel_env_checked(env)
        self._set_hyperparameters(alpha, gamma, temperature, initial_q, exploration, epsilon, shares, greedy_ties)
        self.agents = list(env.possible_agents)
        if not self.agents:
            raise ValueError("the env has no possible_agents: tabular learners need at least one agent")
        counts, self._action_starts = action_counts(env, self.agents)
        self.n_actions = np.array(counts, dtype=np.int64)
        seeds = np.random.SeedSequence(_checked_seed(seed))
        self._rng = np.random.default_rng(seeds.spawn(1)[0])
        self._env_seed = int(seeds.spawn(1)[0].generate_state(1, np.uint32)[0])
        self._engine_env_rng = None  # the engine's game stream, created on its first learn
        self.episodes_trained = 0

    def _set_hyperparameters(self, alpha, gamma, temperature, initial_q, exploration, epsilon, shares, greedy_ties):
        """Check and hold the hyperparameters (the constructor's and a loaded archive's)."""
        self.alpha, self.gamma, self.epsilon = alpha, gamma, epsilon
        _check_number("temperature", temperature, 0.0, math.inf, low_open=True, high_open=True)
        _check_number("initial_q", initial_q, -math.inf, math.inf, low_open=True, high_open=True)
        self._temperature, self._initial_q = float(temperature), float(initial_q)
        self.exploration, self.shares, self.greedy_ties = exploration, shares, greedy_ties

    @property
    def temperature(self):
        """Boltzmann temperature T (read-only: the tables keep weights ``exp(Q / T)``)."""
        return self._temperature

    @property
    def initial_q(self):
        """The value every table entry starts at (read-only: growing tables hold spare rows
        at it, which a new value would not reach)."""
        return self._initial_q

    @property
    def _first_ties(self):
        return self.greedy_ties == "first"

    # -- representation --
    @property
    def n_values(self):
        """Number of state-action values held (joint entries plus individual entries)."""
        if self._observation_keys:
            return sum(len(rows) * int(n) for rows, n in zip(self._obs_rows, self.n_actions))
        return self._n_joint_rows * self._n_joint_actions + self._n_ind_rows * int(self.n_actions.sum())

    def _enumerate_states(self, base):
        """Exact tables: every state's key, situation, and the index arrays the engine uses."""
        n_states = int(base.n_states)
        self._index_coordinated = np.zeros(n_states, dtype=np.bool_)
        self._index_row = np.zeros(n_states, dtype=np.int64)
        for index in range(n_states):
            state = base.state_from_index(index)
            coordinated, row = self._add_state(self._encode_state(state), state)
            self._index_coordinated[index] = coordinated
            self._index_row[index] = row
        self._exact = True

    def _add_state(self, key, state):
        coordinated = self._evaluate_predicate(state)
        if coordinated:
            row = self._n_joint_rows
            self._n_joint_rows += 1
        else:
            row = self._n_ind_rows
            self._n_ind_rows += 1
        self._rows[key] = (coordinated, row)
        return coordinated, row

    def _evaluate_predicate(self, state):
        try:
            answer = self.coordinated(state)
        except Exception as error:
            raise RuntimeError(f"the coordination predicate raised on state {state!r}: {error!r}") from error
        if not isinstance(answer, (bool, np.bool_)):
            raise TypeError(f"the coordination predicate must return a bool, got {answer!r} on state {state!r}")
        return bool(answer)

    def _allocate(self, joint_rows, ind_rows):
        self._joint_q = np.full((joint_rows, self._n_joint_actions), self.initial_q)
        self._set_ind_q(np.full((ind_rows, len(self.agents), int(self.n_actions.max())), self.initial_q))

    def _set_ind_q(self, ind_q):
        """Hold ``ind_q``, the 2-D view of it that the kernels index, and the weights of both
        tables (see :mod:`sparse_learners.kernels`)."""
        self._ind_q = ind_q
        self._ind_flat = ind_q.reshape(-1, ind_q.shape[2])
        self._refresh_weights()

    def _refresh_weights(self):
        """Rebuild the Boltzmann weights ``exp(Q / T)`` of both tables from their values."""
        self._joint_w = np.empty_like(self._joint_q)
        self._ind_w = np.empty_like(self._ind_flat)
        kernels.refresh_weights(self._joint_q, self._joint_w, self.temperature)
        kernels.refresh_weights(self._ind_flat, self._ind_w, self.temperature)

    # Copies and pickles must keep _ind_flat a view of _ind_q (copying both would detach them).
    def __getstate__(self):
        state = self.__dict__.copy()
        for derived in ("_ind_flat", "_joint_w", "_ind_w"):  # a view and weights: rebuilt by __setstate__
            state.pop(derived, None)
        state.pop("_start_cache", None)  # holds the env's compiled model; rebuilt on demand
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._set_ind_q(self._ind_q)

    def _grow(self):
        """Make room for the rows just added (growing tables double their capacity)."""
        if self._n_joint_rows > len(self._joint_q):
            extra = np.full((max(self._n_joint_rows, 2 * len(self._joint_q)) - len(self._joint_q),
                             self._n_joint_actions), self.initial_q)
            self._joint_q = np.concatenate([self._joint_q, extra])
            self._refresh_weights()
        n_ind = max([self._n_ind_rows] + [len(rows) for rows in self._obs_rows])
        if n_ind > len(self._ind_q):
            shape = (max(n_ind, 2 * len(self._ind_q)) - len(self._ind_q),) + self._ind_q.shape[1:]
            self._set_ind_q(np.concatenate([self._ind_q, np.full(shape, self.initial_q)]))

    def _situation(self, observations, state, ind_rows):
        """``(coordinated, joint_row)`` of a situation, writing each agent's row into ``ind_rows``.

        ``state`` is used (and needed) only with ``key="state"``. Unseen keys get rows
        (growing tables) once the predicate has answered.
        """
        if self._observation_keys:
            for i, agent in enumerate(self.agents):
                rows = self._obs_rows[i]
                key = encoded(self._encode_observation[i], observations[agent], f"observation of {agent}")
                row = rows.get(key)
                if row is None:
                    row = rows[key] = len(rows)
                    self._grow()
                ind_rows[i] = row
            return False, 0
        subject = self._subject(observations, state)
        key = encoded(self._encode_state, subject, self._key_label)
        found = self._rows.get(key)
        if found is None:
            if self._exact:
                raise ValueError(f"state {state!r} is not one of the env's n_states enumerated states")
            found = self._add_state(key, subject)
            self._grow()
        coordinated, row = found
        ind_rows.fill(row)
        return coordinated, row

    @contextlib.contextmanager
    def _rows_removed_on_error(self):
        """Rows added inside the block are removed again if it raises, so a refused call
        changes nothing (the tables' spare capacity stays, holding ``initial_q``)."""
        n_keys, n_joint, n_ind = len(self._rows), self._n_joint_rows, self._n_ind_rows
        n_own = [len(rows) for rows in self._obs_rows]
        try:
            yield
        except BaseException:
            for key in list(self._rows)[n_keys:]:
                del self._rows[key]
            for rows, n in zip(self._obs_rows, n_own):
                for key in list(rows)[n:]:
                    del rows[key]
            self._n_joint_rows, self._n_ind_rows = n_joint, n_ind
            self._rows_removed(n_ind)
            raise

    def _rows_removed(self, n_ind):
        """Called when :meth:`_rows_removed_on_error` takes rows back, the individual rows
        ``n_ind ..``; a no-op here."""

    @property
    def _key_label(self):
        """What a shared key is made of, for error messages."""
        return "state" if self.key == "state" else "joint observation"

    def _subject(self, observations, state):
        """What a key shared by all agents is made of: ``state`` (``key="state"``) or the
        tuple of the agents' observations (``key="observations"``)."""
        if self.key == "state":
            if state is None:
                raise ValueError('key="state": pass the env\'s state() beside the observations')
            return state
        return tuple(observations[agent] for agent in self.agents)

    # -- acting --
    def act(self, observations, state=None, *, explore=False):
        """Actions ``{agent: action}`` for the situation; greedy (ties as ``greedy_ties``)
        unless ``explore``. Draws from the learner's own stream. ``state``: the env's
        ``state()``, needed only with ``key="state"``."""
        self._check_agents(observations)
        mode = _EXPLORATION[self.exploration] if _checked_flag("explore", explore) else kernels.GREEDY
        ind_rows = np.empty(len(self.agents), dtype=np.int64)
        with self._rows_removed_on_error():
            coordinated, row = self._situation(observations, state, ind_rows)
        actions = np.empty(len(self.agents), dtype=np.int64)
        kernels.select(self._joint_q, self._ind_flat, self._joint_w, self._ind_w, self.n_actions, coordinated, row, ind_rows,
                       self._rng.random(len(self.agents)), mode, self.temperature, self.epsilon, actions,
                       self._scratch, self._first_ties)
        return self._action_dict(actions)

    def values(self, observations, state=None):
        """The values held for a situation (copies); ``state`` as in :meth:`act`.

        ``{"joint": array of shape (|A_1|, ..., |A_n|)}`` where joint values are used,
        else ``{agent: array of shape (|A_i|,)}``.
        """
        self._check_agents(observations)
        ind_rows = np.empty(len(self.agents), dtype=np.int64)
        with self._rows_removed_on_error():
            coordinated, row = self._situation(observations, state, ind_rows)
        if coordinated:
            return {"joint": self._joint_q[row].reshape(tuple(self.n_actions)).copy()}
        return {agent: self._ind_q[ind_rows[i], i, : self.n_actions[i]].copy() for i, agent in enumerate(self.agents)}

    def update(self, observations, state, actions, rewards, next_observations, next_state, *, terminated,
               global_reward=None):
        """One update (Eq. 3-6) from a transition, for driving the loop yourself.

        ``actions`` and ``rewards`` are dicts over the agents; ``global_reward`` defaults
        to the sum of the local rewards; a ``terminated`` transition does not bootstrap.
        ``state`` and ``next_state`` are used only with ``key="state"`` (pass None otherwise).
        """
        action_array, reward_array, global_reward = self._checked_transition(observations, actions, rewards,
                                                                             next_observations, global_reward)
        terminated = _checked_flag("terminated", terminated)
        rows = np.empty(len(self.agents), dtype=np.int64)
        next_rows = np.empty(len(self.agents), dtype=np.int64)
        with self._rows_removed_on_error():  # a refused next state takes back the state's new row
            coordinated, row = self._situation(observations, state, rows)
            if terminated:
                # No bootstrap, and no lookup (as in the loops): a terminal configuration need not be a state.
                next_coordinated, next_row = False, 0
                next_rows[:] = rows
            else:
                next_coordinated, next_row = self._situation(next_observations, next_state, next_rows)
        kernels.update(self._joint_q, self._ind_flat, self._joint_w, self._ind_w, self.n_actions, coordinated, row, rows, action_array,
                       reward_array, float(global_reward), next_coordinated, next_row, next_rows, bool(terminated),
                       self.alpha, self.gamma, kernels.SHARE_SCHEMES[self.shares], self.temperature, self._scratch)
        self._updated(coordinated, row, action_array)

    def _updated(self, coordinated, row, actions):
        """Called after every learning update with its situation and actions (after an
        uncoordinated update ``self._scratch[:n_agents]`` holds the agents' targets); a
        no-op here, the statistics of :class:`sparse_learners.utile.UtileCoordinationLearners`."""

    # -- training and evaluation --
    def learn(self, env, episodes, *, callback=None, backend="auto"):
        """Train for ``episodes`` episodes with exploration; returns per-episode statistics.

        ``backend``: ``"compiled"`` (the engine; needs the exact state protocol and
        ``compiled_model()``), ``"python"`` (the generic loop over the ParallelEnv API)
        or ``"auto"`` (compiled when available). Both give identical tables from the same
        seed. ``callback(learner, episode, stats)`` is called after every episode.
        The first call seeds the env from the learner's seed; later calls continue.

        Returns ``{"steps": int64 (episodes,), "returns": float64 (episodes,),
        "terminated": bool (episodes,)}`` (``returns``: the global reward summed).
        """
        _check_count("episodes", episodes)
        if callback is not None and not callable(callback):
            raise TypeError(f"callback must be None or callable(learner, episode, stats), got {callback!r}")
        self._check_env(env)
        model = self._model(env, backend)
        stats = _empty_stats(episodes)
        if model is not None:
            if self._engine_env_rng is None:
                self._engine_env_rng = np.random.default_rng(self._env_seed)
            chunk = 1 if callback is not None else episodes
            for first in range(0, episodes, chunk):
                part = {k: v[first : first + chunk] for k, v in stats.items()}
                try:
                    self._run_engine(model, len(part["steps"]), part, learn=True, env_rng=self._engine_env_rng,
                                     rng=self._rng, starts=None, max_steps=model.max_steps)
                except engine.ModelFault as fault:  # the episodes before it were learned, as in the generic loop
                    self.episodes_trained += fault.episodes
                    raise
                self.episodes_trained += len(part["steps"])
                if callback is not None:
                    callback(self, self.episodes_trained - 1, _episode_stats(part, 0))
            return stats
        mode = _EXPLORATION[self.exploration]
        for episode in range(episodes):
            seed = self._env_seed if self.episodes_trained == 0 else None
            self._run_python_episode(env, seed, None, mode, self._rng, True, None, stats, episode)
            self.episodes_trained += 1
            if callback is not None:
                callback(self, self.episodes_trained - 1, _episode_stats(stats, episode))
        return stats

    def evaluate(self, env, episodes=None, *, starts=None, repeats=1, max_steps=None, seed=0, backend="auto"):
        """Greedy episodes (no exploration, no learning) with their own random streams.

        Either ``episodes`` random starts, or each reset-options dict in ``starts`` run
        ``repeats`` times (in order: start 0 ``repeats`` times, then start 1, ...).
        ``max_steps`` caps an episode (default: the env's own truncation). ``seed`` seeds
        the game and the tie-breaking; the training streams are untouched.

        Returns per-episode ``steps``, ``returns``, ``terminated`` arrays and the summaries
        ``mean_steps``, ``terminated_fraction`` and ``mean_return``.
        """
        if starts is None:
            if episodes is None:
                raise ValueError("evaluate needs episodes (random starts) or starts")
            _check_count("episodes", episodes)
            n_episodes = episodes
        else:
            starts = list(starts)
            if episodes is not None or not starts:
                raise ValueError("pass either episodes or a non-empty list of starts, not both")
            _check_count("repeats", repeats)
            n_episodes = len(starts) * repeats
        if max_steps is not None:
            _check_count("max_steps", max_steps)
        self._check_env(env)
        env_seed, tie_seed = np.random.SeedSequence(_checked_seed(seed)).spawn(2)
        env_seed = int(env_seed.generate_state(1, np.uint32)[0])
        tie_rng = np.random.default_rng(tie_seed)
        stats = _empty_stats(n_episodes)
        model = self._model(env, backend)
        if model is not None:
            cap = model.max_steps if max_steps is None else min(max_steps, model.max_steps)
            start_states = None if starts is None else np.repeat(self._start_states(model, starts), repeats, axis=0)
            self._run_engine(model, n_episodes, stats, learn=False, env_rng=np.random.default_rng(env_seed),
                             rng=tie_rng, starts=start_states, max_steps=cap)
        else:
            # reset(seed=...) replaces the env's generator: keep the training stream's for afterwards.
            base = env.unwrapped
            training_rng = getattr(base, "np_random", None)
            training_state = training_rng.bit_generator.state if isinstance(training_rng, np.random.Generator) else None
            try:
                for episode in range(n_episodes):
                    options = None if starts is None else starts[episode // repeats]
                    self._run_python_episode(env, env_seed if episode == 0 else None, options, kernels.GREEDY,
                                             tie_rng, False, max_steps, stats, episode)
            finally:
                if training_rng is not None:
                    base.np_random = training_rng
                if training_state is not None:
                    training_rng.bit_generator.state = training_state
        stats["mean_steps"] = float(stats["steps"].mean())
        stats["terminated_fraction"] = float(stats["terminated"].mean())
        stats["mean_return"] = float(stats["returns"].mean())
        return stats

    def _start_states(self, model, starts):
        """``model.start_state`` of each start, remembered for the next call with equal starts
        (a protocol evaluates the same starts hundreds of times)."""
        cached = getattr(self, "_start_cache", None)
        if cached is None or cached[0] is not model or cached[1] != starts:
            states = np.array([model.start_state(s) for s in starts], dtype=np.int64)
            if states.shape != (len(starts), model.state_size):
                raise ValueError(f"the compiled model's start_state returned states of shape {states.shape[1:]},"
                                 f" not ({model.state_size},) (its state_size)")
            self._start_cache = cached = (model, copy.deepcopy(starts), states)
        return cached[2]

    def _model(self, env, backend):
        if backend not in ("auto", "compiled", "python"):
            raise ValueError(f'backend must be "auto", "compiled" or "python", got {backend!r}')
        base = env.unwrapped
        available = self._exact and hasattr(base, "compiled_model")
        if backend == "compiled" and not available:
            raise ValueError("the compiled backend needs an env with the exact state protocol and compiled_model()"
                             ' (and key="state")')
        if backend == "python" or not available:
            return None
        wrapped = wrapped_refusal(env)
        if wrapped is not None and backend == "compiled":
            raise ValueError(f"the compiled backend cannot run this env: {wrapped}, or use backend='python'")
        if wrapped is not None:
            warn_generic_loop(wrapped)
            return None
        model = base.compiled_model()
        if model.n_states != len(self._index_row) or list(model.n_actions) != list(self.n_actions):
            raise ValueError("the env's compiled model does not match this learner's tables")
        return model

    def _run_engine(self, model, n_episodes, stats, *, learn, env_rng, rng, starts, max_steps):
        mode = _EXPLORATION[self.exploration] if learn else kernels.GREEDY
        if starts is None:
            starts = np.empty((0, model.state_size), dtype=np.int64)
        run_episodes = engine.episode_runner(model.reset, model.step, model.index)
        work = engine.workspace(model.state_size, self.n_actions, self._n_joint_actions)
        fault = engine.fault_array()
        try:
            run_episodes(model.data, starts, n_episodes, max_steps, env_rng, rng, self._joint_q, self._ind_flat,
                         self._joint_w, self._ind_w, self.n_actions, self._index_coordinated, self._index_row, mode,
                         self.temperature, self.epsilon, self._first_ties, learn, self.alpha, self.gamma,
                         kernels.SHARE_SCHEMES[self.shares], *self._engine_statistics(), work, stats["steps"],
                         stats["returns"], stats["terminated"], fault)
        except NumbaError as error:  # raised while compiling, before anything ran
            raise TypeError("the compiled model's reset/step/index do not compile into the engine's loop (which"
                            " has no reference counting: they may not allocate arrays or take array views; the"
                            " compiled model protocol is in docs/learners.md); numba's error follows") from error
        engine.check_fault(fault, n_states=len(self._index_row))

    def _engine_statistics(self):
        """``(record, (count, mean, spread), window)`` for the engine's loop: whether it calls
        :func:`sparse_learners.kernels.record` after each uncoordinated update, into which
        arrays, with which window (see :meth:`_updated`). Nothing here."""
        return False, _NO_STATISTICS, 0

    def _run_python_episode(self, env, seed, options, mode, rng, learn, max_steps, stats, episode):
        """One episode through the ParallelEnv API (the generic loop); fills ``stats[episode]``."""
        n = len(self.agents)
        agents = self.agents
        observations, _ = env.reset(seed=seed, options=options)
        self._check_live_agents(env, 0)
        state_keys = self.key == "state"
        rows, next_rows = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        coordinated, row = self._situation(observations, env.state() if state_keys else None, rows)
        actions = np.empty(n, dtype=np.int64)
        uniforms = np.empty(n)
        reward_array = np.empty(n)
        share_scheme = kernels.SHARE_SCHEMES[self.shares]
        steps, episode_return, terminated = 0, 0.0, False
        while True:
            rng.random(out=uniforms)
            kernels.select(self._joint_q, self._ind_flat, self._joint_w, self._ind_w, self.n_actions, coordinated, row,
                           rows, uniforms, mode, self.temperature, self.epsilon, actions, self._scratch,
                           self._first_ties)
            observations, global_reward, terminated, ended = step_env(env, agents, self._action_dict(actions),
                                                                      reward_array)
            steps += 1
            episode_return += global_reward
            if not ended:
                self._check_live_agents(env, steps)
            capped = max_steps is not None and steps >= max_steps
            if learn:
                if terminated:
                    # No bootstrap, and no lookup: a terminal configuration need not be a state.
                    next_coordinated, next_row = False, 0
                    next_rows[:] = rows
                else:
                    next_coordinated, next_row = self._situation(observations, env.state() if state_keys else None,
                                                                 next_rows)
                kernels.update(self._joint_q, self._ind_flat, self._joint_w, self._ind_w, self.n_actions, coordinated,
                               row, rows, actions, reward_array, global_reward, next_coordinated, next_row, next_rows,
                               terminated, self.alpha, self.gamma, share_scheme, self.temperature, self._scratch)
                self._updated(coordinated, row, actions)
            if ended or capped:
                break
            if not learn:
                next_coordinated, next_row = self._situation(observations, env.state() if state_keys else None,
                                                             next_rows)
            coordinated, row = next_coordinated, next_row
            rows, next_rows = next_rows, rows
        stats["steps"][episode] = steps
        stats["returns"][episode] = episode_return
        stats["terminated"][episode] = terminated

    # -- helpers --
    def _checked_transition(self, observations, actions, rewards, next_observations, global_reward):
        """A transition given to ``update``, checked: ``(actions, rewards, global_reward)``
        as int64 and float64 ``(n_agents,)`` arrays and a float (default: the rewards' sum)."""
        self._check_agents(observations)
        self._check_agents(next_observations)
        action_array = self._action_array(actions)
        reward_array = np.array([_finite_number(f"reward of {agent}", rewards[agent])
                                 for agent in self._checked(rewards, "rewards")])
        if global_reward is None:
            return action_array, reward_array, float(kernels.reward_sum(reward_array))
        return action_array, reward_array, _finite_number("global_reward", global_reward)

    def _check_env(self, env):
        """A TypeError or ValueError unless ``env`` is a ParallelEnv with this learner's agents
        and action spaces (``learn`` and ``evaluate`` run on it)."""
        parallel_env_checked(env)
        agents = list(env.possible_agents)
        if agents != self.agents:
            raise ValueError(f"the env's agents {agents} are not this learner's {self.agents}")
        counts, starts = action_counts(env, agents)
        if counts != self.n_actions.tolist() or starts != list(self._action_starts):
            raise ValueError(f"the env's action spaces (counts {counts}, starts {starts}) are not this learner's "
                             f"(counts {self.n_actions.tolist()}, starts {list(self._action_starts)})")

    def _check_live_agents(self, env, steps):
        if len(env.agents) != len(self.agents) or set(env.agents) != set(self.agents):
            raise RuntimeError(
                f"tabular learners need every agent of {self.agents} to act in every step until the episode ends "
                f"for all of them together; after {steps} step(s) the env's live agents are {list(env.agents)} "
                "(envs whose agents leave or join at different times are not supported)")

    def _check_agents(self, mapping):
        self._checked(mapping, "observations")

    def _checked(self, mapping, what):
        if not hasattr(mapping, "keys"):
            raise TypeError(f"{what} must be a dict keyed by agent, got {type(mapping).__name__}")
        missing = [a for a in self.agents if a not in mapping]
        unknown = [a for a in mapping if a not in self.agents]
        if missing or unknown:
            raise ValueError(f"{what} must have exactly the agents {self.agents}: missing {missing}, unknown {unknown}")
        return self.agents

    def _action_dict(self, actions):
        return {agent: a + start for agent, a, start in zip(self.agents, actions.tolist(), self._action_starts)}

    def _action_array(self, actions):
        array = np.empty(len(self.agents), dtype=np.int64)
        for i, agent in enumerate(self._checked(actions, "actions")):
            a = actions[agent]
            if isinstance(a, (bool, np.bool_)) or not isinstance(a, Integral):
                raise TypeError(f"action of {agent} must be an integer, got {a!r}")
            index = int(a) - self._action_starts[i]
            if not 0 <= index < self.n_actions[i]:
                raise ValueError(f"action of {agent} out of range: {a!r}")
            array[i] = index
        return array

    # -- persistence --
    def save(self, path):
        """Write the learner to a numpy ``.npz`` archive (format version :data:`FORMAT_VERSION`)."""
        keys = list(self._rows) if not self._observation_keys else []
        meta = self._common_meta()
        meta.update({
            "key": self.key,
            "state_keys": [_plain(k) for k in keys],
            "state_situations": [list(self._rows[k]) for k in keys],
            "observation_rows": [[[_plain(k), r] for k, r in rows.items()] for rows in self._obs_rows],
        })
        arrays = {
            "joint_q": self._joint_q[: self._n_joint_rows],
            "ind_q": self._ind_q[: max([self._n_ind_rows] + [len(r) for r in self._obs_rows])],
        }
        if self._exact:
            arrays["index_coordinated"] = self._index_coordinated
            arrays["index_row"] = self._index_row
        self._archive(meta, arrays)
        arrays["meta"] = np.array(json.dumps(meta))
        with open(path, "wb") as f:
            np.savez(f, **arrays)

    def _archive(self, meta, arrays):
        """Add a subclass's own entries to the archive's header and arrays (read back by
        its ``_restore``); nothing here."""

    def _common_meta(self):
        """The archive header's fields common to every tabular learner: format, class,
        agents, hyperparameters, training progress and the streams' states."""
        return {
            "format_version": FORMAT_VERSION,
            "class": type(self).__name__,
            "agents": self.agents,
            "n_actions": self.n_actions.tolist(),
            "action_starts": self._action_starts,
            "hyperparameters": {
                "alpha": self.alpha, "gamma": self.gamma, "temperature": self.temperature,
                "initial_q": self.initial_q, "exploration": self.exploration, "epsilon": self.epsilon,
                "shares": self.shares, "greedy_ties": self.greedy_ties,
            },
            "exact": self._exact,
            "episodes_trained": self.episodes_trained,
            "rng_state": self._rng.bit_generator.state,
            "env_seed": self._env_seed,
            "custom_keys": self._custom_keys,
            "key_specs": self._key_specs,
            "engine_env_rng_state": None if self._engine_env_rng is None else self._engine_env_rng.bit_generator.state,
        }

    @classmethod
    def _read_archive(cls, path):
        """``(meta, arrays)`` of an archive written by :meth:`save` for this class; raises
        ``ValueError`` naming the problem on a corrupt, foreign or other-version file."""
        try:
            archive = np.load(path, allow_pickle=False)
            if not isinstance(archive, np.lib.npyio.NpzFile):
                raise ValueError("not an .npz archive")
            with archive:
                meta = json.loads(str(archive["meta"]))
                arrays = {name: archive[name] for name in archive.files if name != "meta"}
        except (OSError, ValueError, KeyError, json.JSONDecodeError, EOFError, zipfile.BadZipFile) as error:
            raise ValueError(f"{path}: not a readable learner archive ({error})") from error
        if not isinstance(meta, dict) or meta.get("format_version") != FORMAT_VERSION:
            version = meta.get("format_version") if isinstance(meta, dict) else None
            raise ValueError(f"{path}: format version {version!r}, this library reads {FORMAT_VERSION}")
        if meta.get("class") != cls.__name__:
            raise ValueError(f"{path} holds a {meta.get('class')}, not a {cls.__name__}")
        return meta, arrays

    @classmethod
    def load(cls, path, *, coordinated=None, state_encoder=None, observation_encoders=None):
        """Read a learner written by :meth:`save`; raises ``ValueError`` on a corrupt,
        foreign or mismatched file. ``coordinated`` is needed only to keep growing
        tables (states unseen at save time); without it such a state raises. A learner
        built with a ``state_encoder`` (or ``observation_encoders``) needs the same again."""
        if coordinated is not None and not callable(coordinated):
            raise TypeError(f"coordinated must be a callable predicate on the table key, got {coordinated!r}")
        if coordinated is not None and issubclass(cls, (IndependentLearners, MDPLearners)):
            raise TypeError(f"{cls.__name__} coordinate {'nowhere' if issubclass(cls, IndependentLearners) else 'everywhere'}"
                            " by definition; load() takes no coordinated= for them")
        meta, arrays = cls._read_archive(path)
        if meta.get("custom_keys") and state_encoder is None and observation_encoders is None:
            raise ValueError(f"{path}: saved with a custom state_encoder or observation_encoders; pass the same to load()")
        learner = cls.__new__(cls)
        try:
            learner._restore(meta, arrays, coordinated, state_encoder, observation_encoders)
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise ValueError(f"{path}: inconsistent learner archive ({error!r})") from error
        _check_encoders(learner.key, len(learner.agents), state_encoder, observation_encoders)
        return learner

    def _restore(self, meta, arrays, coordinated, state_encoder=None, observation_encoders=None):
        self._restore_common(meta)
        if coordinated is None:
            # IL and MDP learners' predicates are fixed by their class; only a sparse learner's is unknown.
            coordinated = _never if isinstance(self, IndependentLearners) else (
                _always if isinstance(self, MDPLearners) else _unknown_state)
        self.coordinated = coordinated
        self._n_joint_actions = int(np.prod(self.n_actions))
        # Archives from before key= have only "observation_keys" (own-observation keys or state keys).
        self.key = meta.get("key") or ("own_observation" if meta.get("observation_keys") else "state")
        if self.key not in KEYS:
            raise ValueError(f"unknown key {self.key!r}")
        self._observation_keys = self.key == "own_observation"
        self._rows = {tuple(k): (bool(c), int(r)) for k, (c, r) in zip(meta["state_keys"], meta["state_situations"])}
        self._obs_rows = [{tuple(k): int(r) for k, r in rows} for rows in meta["observation_rows"]]
        self._n_joint_rows = sum(1 for c, _ in self._rows.values() if c)
        self._n_ind_rows = len(self._rows) - self._n_joint_rows
        # The kernels index the tables by these rows unchecked: each table's rows 0 .. n - 1, each once.
        for rows, what in ((sorted(r for c, r in self._rows.values() if c), "joint"),
                           (sorted(r for c, r in self._rows.values() if not c), "individual"),
                           *((sorted(own.values()), f"{agent}'s") for agent, own in zip(self.agents, self._obs_rows))):
            if rows != list(range(len(rows))):
                raise ValueError(f"the stored {what} rows are not 0 .. {len(rows) - 1}, each once")
        self._joint_q = np.array(arrays["joint_q"], dtype=np.float64)
        self._set_ind_q(np.array(arrays["ind_q"], dtype=np.float64))
        n_ind = max([self._n_ind_rows] + [len(r) for r in self._obs_rows])
        if self._joint_q.shape != (self._n_joint_rows, self._n_joint_actions) or self._ind_q.shape != (
            n_ind, len(self.agents), int(self.n_actions.max())
        ):
            raise ValueError("table shapes do not match the stored states")
        if self._exact:
            self._index_coordinated = arrays["index_coordinated"].astype(np.bool_)
            self._index_row = arrays["index_row"].astype(np.int64)
            # The engine's index arrays: every stored state's situation, once.
            if (self._index_coordinated.shape != (len(self._rows),) or self._index_row.shape != (len(self._rows),)
                    or sorted(zip(self._index_coordinated.tolist(), self._index_row.tolist()))
                    != sorted(self._rows.values())):
                raise ValueError("the exact state index does not hold each stored state's row once")
        if self._observation_keys:
            self._encode_observation = observation_encoders or [
                _restored_encoder(meta, i) for i in range(len(self.agents))]
        else:
            self._encode_state = state_encoder or _restored_encoder(meta)
        self._scratch = np.empty(kernels.scratch_size(self._n_joint_actions, self.n_actions))

    def _restore_common(self, meta):
        """Set what :meth:`_common_meta` saved."""
        h = meta["hyperparameters"]
        self._set_hyperparameters(h["alpha"], h["gamma"], h["temperature"], h["initial_q"], h["exploration"],
                                  h["epsilon"], h["shares"],
                                  h.get("greedy_ties", "random"))  # archives from before the option: random ties
        self.agents = [_json_tuples(agent) for agent in meta["agents"]]  # agent names may be tuples
        self.n_actions = np.array(meta["n_actions"], dtype=np.int64)
        self._action_starts = list(meta["action_starts"])
        self._exact = bool(meta["exact"])
        self.episodes_trained = int(meta["episodes_trained"])
        self._rng = np.random.default_rng()
        self._rng.bit_generator.state = meta["rng_state"]
        self._env_seed = int(meta["env_seed"])
        self._engine_env_rng = None
        if meta.get("engine_env_rng_state") is not None:
            self._engine_env_rng = np.random.default_rng()
            self._engine_env_rng.bit_generator.state = meta["engine_env_rng_state"]
        self._custom_keys = bool(meta.get("custom_keys", False))
        self._key_specs = meta.get("key_specs")


class IndependentLearners(TabularLearners):
    """Independent learners (IL): each agent its own ``Q_i(k, a_i)``, Eq. 3 with its local reward.

    ``key``: ``"state"`` (the paper's: every agent's table over the global state),
    ``"observations"`` (over the joint observation) or ``"own_observation"`` (each agent's
    table over its own observation, as independent learners in partially observable
    envs are usually keyed; the generic loop only).
    """

    _joint_values = False

    def __init__(self, env, **kwargs):
        super().__init__(env, coordinated=_never, **kwargs)


class MDPLearners(TabularLearners):
    """MDP learners: one table over the key (the global state, or the joint observation)
    and the joint action, Eq. 4 with the global reward; the joint action is chosen once for
    all agents."""

    def __init__(self, env, **kwargs):
        super().__init__(env, coordinated=_always, **kwargs)

    @classmethod
    def from_joint_actions(cls, env, joint_actions, **kwargs):
        """A fixed policy as MDP learners, to evaluate it exactly as learned policies are.

        ``joint_actions``: int ``(n_states, n_agents)``, row ``s`` the actions (action
        indices, ``0 .. n_i - 1``) in the state of index ``s`` (needs the exact state
        protocol). The chosen joint action gets value 1, every other 0, so the greedy
        policy is ``joint_actions`` itself.
        """
        learner = cls(env, **kwargs)
        joint_actions = np.asarray(joint_actions)
        if joint_actions.dtype.kind not in "iu":
            raise TypeError(f"joint_actions must be an integer array, got dtype {joint_actions.dtype}")
        if not learner._exact or joint_actions.shape != (len(learner._index_row), len(learner.agents)):
            raise ValueError("joint_actions must have shape (n_states, n_agents) of an env with the exact state protocol")
        if (joint_actions < 0).any() or (joint_actions >= learner.n_actions).any():
            raise ValueError("joint_actions holds an action outside an agent's action space")
        flat = np.ravel_multi_index(tuple(joint_actions.T), tuple(learner.n_actions))
        learner._joint_q[:] = 0.0
        learner._joint_q[learner._index_row, flat] = 1.0
        learner._refresh_weights()
        return learner


class SparseTabularLearners(TabularLearners):
    """Sparse tabular Q-learning: joint values where ``coordinated(key)`` is true, individual
    values elsewhere, Eq. 3-6 between them (``shares`` for Eq. 6); keyed on the state or the
    joint observation."""

    def __init__(self, env, *, coordinated, **kwargs):
        super().__init__(env, coordinated=coordinated, **kwargs)


def step_env(env, agents, actions, reward_array):
    """One ``env.step(actions)`` of a generic loop: the local rewards go to ``reward_array``
    (float64, in the order of ``agents``). Returns ``(observations, global_reward,
    terminated, ended)``: the global reward is ``infos[agent]["global_reward"]`` when the env
    gives it, else the sum of the local rewards; ``ended`` is termination or truncation.
    Raises ``ValueError`` if the env's step returns a reward that is no finite number, or
    leaves out an agent (of ``rewards``, ``terminations``, ``truncations``, or of the
    ``observations`` of a step that does not end the episode; a missing info is empty)."""
    observations, rewards, terminations, truncations, infos = env.step(actions)
    for what, returned in (("rewards", rewards), ("terminations", terminations), ("truncations", truncations)):
        _check_returned(what, returned, agents)
    for i, agent in enumerate(agents):
        reward_array[i] = _finite_number(f"the env's reward of {agent}", rewards[agent])
    info = infos.get(agents[0], {}) if hasattr(infos, "get") else {}
    global_reward = (_finite_number(f"the env's infos[{agents[0]!r}]['global_reward']", info["global_reward"])
                     if "global_reward" in info else float(kernels.reward_sum(reward_array)))
    terminated = any(terminations.values())
    ended = terminated or any(truncations.values())
    if ended:
        ending = [agent for agent in agents if terminations[agent] or truncations[agent]]
        if len(ending) != len(agents):  # the joint update has no value for the agents that go on
            raise RuntimeError(f"tabular learners need the episode to end for every agent of {agents} together; "
                               f"this step ended it for {ending} only")
    else:
        _check_returned("observations", observations, agents)
    return observations, global_reward, terminated, ended


def _check_returned(what, returned, agents):
    """A ValueError unless ``returned``, a dict of an env's step, has every one of ``agents``."""
    missing = [agent for agent in agents if agent not in returned] if hasattr(returned, "keys") else agents
    if missing:
        raise ValueError(f"the env's step returned {what} without the agents {missing}")


_NO_STATISTICS = (np.zeros((0, 0)),) * 3  # the engine's statistics arguments of a learner that keeps none


def _never(state):
    return False


def _always(state):
    return True


def _recorded_key(key, coordinated):
    """``key``, or the key that a predicate recording one (``CoordinatedStates.key``) holds
    keys of when ``key`` is None; a ValueError if the two differ."""
    recorded = getattr(coordinated, "key", None)
    if recorded not in SHARED_KEYS:
        return key
    if key is not None and key != recorded:
        raise ValueError(f"coordinated= holds {recorded} keys (its .key); key={key!r} would test it on others")
    return recorded


def _checked_key(key, env, joint_values):
    """The ``key`` to use (its default for ``env`` when None), or a ValueError naming the fix."""
    if key is None:
        return "state" if has_state(env) else "observations"
    if key not in KEYS:
        raise ValueError(f"key must be one of {list(KEYS)}, got {key!r}")
    if key == "state" and not has_state(env):
        own_state = getattr(type(env.unwrapped), "state", AECEnv.state) not in (AECEnv.state, ParallelEnv.state)
        offers = "offers state() but no state_space" if own_state else "does not offer them"
        raise ValueError(f'key="state" needs env.state() and env.state_space; {_env_name(env)} {offers}: '
                         'use key="observations" (the tuple of all agents\' observations: the state of a fully '
                         'observed game)')
    if key == "own_observation" and joint_values:
        raise ValueError('key="own_observation" gives each agent a table of its own; only IndependentLearners hold '
                         'no joint values: use key="state" or key="observations" (one key for all agents)')
    return key


def _check_encoders(key, n_agents, state_encoder, observation_encoders):
    """A TypeError or ValueError unless the encoders given are the ones ``key`` uses."""
    if key == "own_observation":
        if state_encoder is not None:
            raise ValueError('key="own_observation" keys each agent on its own observation: pass observation_encoders, '
                             'not state_encoder')
        if observation_encoders is not None and (
                not isinstance(observation_encoders, (list, tuple)) or len(observation_encoders) != n_agents
                or not all(map(callable, observation_encoders))):
            raise TypeError(f"observation_encoders must be a list of {n_agents} callables, one per agent, got "
                            f"{observation_encoders!r}")
    else:
        if observation_encoders is not None:
            raise ValueError(f'observation_encoders apply with key="own_observation" only; key={key!r} is encoded by '
                             'state_encoder')
        if state_encoder is not None and not callable(state_encoder):
            raise TypeError(f"state_encoder must be a callable, got {state_encoder!r}")


def shared_key_spec(env, key, agents):
    """The :func:`~sparse_learners.spaces.key_spec` of a key all agents share: ``env.state()``
    (``key="state"``) or the tuple of the ``agents``' observations (``key="observations"``)."""
    if key == "state":
        return key_spec(_state_space(env), "state")
    return ["tuple", [key_spec(env.observation_space(agent), f"observation of {agent}") for agent in agents]]


def shared_key_encoder(env, key, agents):
    """The encoder of :func:`shared_key_spec`."""
    return encoder_of(shared_key_spec(env, key, agents))


def _restored_encoder(meta, agent=None):
    """The key encoder a loaded learner was built with (of agent ``agent``'s own observation,
    or of the shared key): rebuilt from the archive's key specs; archives from before they
    were saved key on :func:`_as_key`."""
    specs = meta.get("key_specs")
    if specs is None:
        return _as_key
    return encoder_of(specs if agent is None else specs[agent])


def encoded(encode, value, what):
    """``encode(value)``: a table key; an encoder's TypeError or ValueError again, naming ``what``."""
    try:
        return encode(value)
    except (TypeError, ValueError) as error:
        kind = TypeError if isinstance(error, TypeError) else ValueError
        raise kind(f"cannot key the tables on {what} {value!r}: {error}") from error


def _state_space(env):
    return env.state_space if getattr(env, "state_space", None) is not None else env.unwrapped.state_space


def _env_name(env):
    return getattr(env, "metadata", {}).get("name") or type(env).__name__


def _unknown_state(state):
    raise ValueError("state unseen when the learner was saved; pass coordinated= to load()")


def _plain(key):
    """A key as JSON can write it: a list, numpy scalars (a custom encoder's) as Python's."""
    return [v.item() if isinstance(v, np.generic) else v for v in key]


def _as_key(x):
    """Key of a state or observation after loading: its integers flattened in order, which
    is what :func:`sparse_learners.spaces.key_encoder` gives for the spaces it supports."""
    if isinstance(x, (tuple, list)):
        return tuple(v for part in x for v in _as_key(part))
    return tuple(int(v) for v in np.ravel(x))


def _json_tuples(x):
    """``x`` read back from JSON, its lists (JSON's tuples) as tuples again."""
    return tuple(_json_tuples(v) for v in x) if isinstance(x, list) else x


def _check_number(name, value, low, high, *, low_open=False, high_open=False):
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    number = _float(value)
    if math.isnan(number):
        raise ValueError(f"{name} must be a number, got {value!r}")
    below = number <= low if low_open else number < low
    above = number >= high if high_open else number > high
    if below or above:
        interval = f"{'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
        raise ValueError(f"{name} must be in {interval}, got {value!r}")


def _checked_seed(seed):
    """``seed`` unless it is a bool (numpy takes True for the seed 1, silently)."""
    if isinstance(seed, (bool, np.bool_)):
        raise TypeError(f"seed must be None or an integer, got {seed!r}")
    return seed


def _checked_flag(name, value):
    """``value`` as a bool, or a TypeError naming it unless it is a bool (or a 0-d bool array)."""
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype == np.bool_:
        value = value.item()
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def _finite_number(name, value):
    """``value`` as a float, or a ValueError naming it unless it is a finite real number (a
    0-d numeric array is one, as an env wrapper may return; a bool or a string is not)."""
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iuf":
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real) or not math.isfinite(_float(value)):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    return float(value)


def _float(value):
    """``float(value)``; an int beyond a float's range is the infinity of its sign."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _check_count(name, value):
    if isinstance(value, bool) or not isinstance(value, Integral) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


def _empty_stats(n):
    return {"steps": np.zeros(n, dtype=np.int64), "returns": np.zeros(n), "terminated": np.zeros(n, dtype=np.bool_)}


def _episode_stats(stats, i):
    return {"steps": int(stats["steps"][i]), "return": float(stats["returns"][i]), "terminated": bool(stats["terminated"][i])}
