"""# Predator-prey (Kok & Vlassis' pursuit, two predators or any number)

| Import             | `from pursuit_env import predator_prey_v0`                          |
|--------------------|---------------------------------------------------------------------|
| Actions            | Discrete(5) per agent                                               |
| Parallel API       | Yes                                                                 |
| Agents             | `agents = ['predator_0', ..., f'predator_{n - 1}']` (n = 2 default) |
| Observation shape  | (2n,) int64, MultiDiscrete([grid_size] * 2n); or float32 Box        |
| State shape        | (2n,) int64, MultiDiscrete([grid_size] * 2n)                        |
| Registered ids     | `pursuit_env/PredatorPrey-v0` (PettingZoo, aec and parallel)        |

Two predators (``n_predators=2``, the paper's game) or more hunt one prey on a toroidal
grid (10x10 by default). The prey is part of the environment and follows a fixed random
policy. A capture needs support: one predator moves onto the prey while
``capture_support`` others (default 1), already next to the prey, stay. The full rules,
and every choice the paper leaves open (also for more than two predators), are in
``docs/rules.md``; the rules themselves are the pure functions of :mod:`pursuit_env.rules`,
which this class only wraps.

### Actions
``0`` stay, ``1`` up (``-y``), ``2`` down (``+y``), ``3`` left (``-x``), ``4`` right (``+x``).

### Observations and state
A predator observes the positions of all predators relative to the prey, its own first:
``[dx_self, dy_self, dx_other, dy_other]`` with ``d = (predator - prey) mod grid_size``
(with more predators: its own, then the others' in agent order).
``state()`` is all of them in agent order (= ``predator_0``'s observation).
``observation_format="box"`` gives the same numbers as a float32
``Box(0, grid_size - 1, (4,))``, the format function approximators and most MARL libraries
take as it is; ``state()`` stays MultiDiscrete int64 in every format (it is the tabular state).
``n_states`` counts the reachable states; ``state_index`` / ``state_from_index`` are a
bijection between states and ``0 .. n_states - 1`` (see :func:`pursuit_env.rules.relative_cells_index`),
offered while ``n_states <= exact_state_limit`` (default 1,000,000: two or three predators
on 10x10); above it the env has none of the three.

### Rewards (local, per predator)
Capture: +37.5 for the capturer and each supporter. Collision: -50.0 each collider.
Unsupported move onto the prey: -5.0 for the mover. Otherwise: -1.0 each.
``infos[agent]`` holds ``"event"``, the step's outcome as an int (``rules.NONE`` 0,
``CAPTURE`` 1, ``COLLISION`` 2, ``FAILED_CAPTURE`` 3; ``rules.EVENT_NAMES[event]`` is its
name; with several outcomes in a step, the first of capture, collision, failed capture), and ``"global_reward"`` (float, the sum of local rewards): numbers only, the same keys
from ``reset()`` on (event 0, global reward 0.0 there), so vectorised clients can stack them.

### Starting state
Uniformly random valid configuration, or ``reset(options={"positions": {"prey": (x, y),
"predator_0": (x, y), "predator_1": (x, y), ...}})``. Unknown option keys are ignored.

### Episode end
Terminated on capture; truncated after ``max_cycles`` steps (default 100,000).

### Arguments
``grid_size=10, n_predators=2, capture_reward=37.5, collision_reward=-50.0,
failed_capture_reward=-5.0, step_reward=-1.0, prey_stay_probability=0.2,
max_cycles=100_000, render_mode=None, relocate_on_collision=True,
observation_format="multidiscrete", capture_support=1, exact_state_limit=1_000_000``
(``n_predators``: 2 or more, with ``n_predators + 1 <= grid_size**2 - 1``;
``capture_support``: ``0 .. min(n_predators - 1, 3)``). ``relocate_on_collision`` is a rule the paper leaves
open: colliding predators are placed on random free cells (``True``) or go back to the
cells they came from (``False``). ``render_mode="human"`` needs pygame (the ``human``
extra): ``metadata["render_modes"]`` lists it only when pygame is installed, and without
pygame ``reset`` raises ``DependencyNotInstalled`` naming the extra (as Gymnasium's
toy-text envs do at their first render).

### References
J. R. Kok and N. Vlassis, "Sparse Tabular Multiagent Q-learning", 2004.

### Version history
v0: first release; any number of predators (``n_predators``, ``capture_support``) added without changing the two-predator game.
"""

import functools
import math
from collections.abc import Mapping, Sequence
from numbers import Integral, Real

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from pursuit_env import render as _render
from pursuit_env import rules

_N_ACTIONS, _CAPTURE = rules.N_ACTIONS, rules.CAPTURE  # module globals: read on every step
# observation_format -> dtype of the observations (the values are the same in both).
OBSERVATION_FORMATS = {"multidiscrete": np.int64, "box": np.float32}

EXACT_STATE_LIMIT = 1_000_000
"""Default ``exact_state_limit``: the most states for which the env offers the exact state
protocol (``n_states``, ``state_index``, ``state_from_index``). On 10x10 it admits two
predators (9,702 states) and three (941,094), not four (90,345,024); see docs/rules.md."""


class PredatorPreyEnv(ParallelEnv):
    """The pursuit game as a PettingZoo ParallelEnv (see the module docstring)."""

    metadata = {
        "name": "predator_prey_v0",
        # "human" only where pygame is installed, so that checkers that try every listed
        # mode (PettingZoo's render_test, Gymnasium's check_env) pass on a plain install.
        "render_modes": ["ansi", "rgb_array"] + (["human"] if _render.pygame_installed() else []),
        "render_fps": 4,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        grid_size=10,
        n_predators=2,
        capture_reward=37.5,
        collision_reward=-50.0,
        failed_capture_reward=-5.0,
        step_reward=-1.0,
        prey_stay_probability=0.2,
        max_cycles=100_000,
        render_mode=None,
        relocate_on_collision=True,
        observation_format="multidiscrete",
        capture_support=1,
        exact_state_limit=EXACT_STATE_LIMIT,
    ):
        rules.checked_grid_size(grid_size)
        if isinstance(n_predators, bool) or not isinstance(n_predators, Integral) or n_predators < 2:
            raise ValueError(f"n_predators must be an integer >= 2, got {n_predators!r}")
        grid_size, n_predators = int(grid_size), int(n_predators)  # no fixed-width numpy arithmetic below
        if n_predators + 1 > grid_size * grid_size - 1:
            raise ValueError(f"n_predators={n_predators} is too many for a {grid_size}x{grid_size} grid: the "
                             f"predators and the prey need n_predators + 1 <= grid_size**2 - 1 = "
                             f"{grid_size * grid_size - 1} cells (one left free)")
        capture_support = rules.checked_capture_support(capture_support, n_predators)
        if isinstance(exact_state_limit, bool) or not isinstance(exact_state_limit, Integral) or exact_state_limit < 0:
            raise ValueError(f"exact_state_limit must be a non-negative integer, got {exact_state_limit!r}")
        for name, value in (
            ("capture_reward", capture_reward),
            ("collision_reward", collision_reward),
            ("failed_capture_reward", failed_capture_reward),
            ("step_reward", step_reward),
        ):
            if isinstance(value, bool) or not isinstance(value, Real) or not _finite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if (
            isinstance(prey_stay_probability, bool)
            or not isinstance(prey_stay_probability, Real)
            or not 0.0 <= prey_stay_probability <= 1.0
        ):
            raise ValueError(f"prey_stay_probability must be a number in [0, 1], got {prey_stay_probability!r}")
        if isinstance(max_cycles, bool) or not isinstance(max_cycles, Integral) or max_cycles < 1:
            raise ValueError(f"max_cycles must be a positive integer, got {max_cycles!r}")
        if not isinstance(relocate_on_collision, (bool, np.bool_)):
            raise ValueError(f"relocate_on_collision must be True or False, got {relocate_on_collision!r}")
        if not isinstance(observation_format, str) or observation_format not in OBSERVATION_FORMATS:
            raise ValueError(f"observation_format must be one of {list(OBSERVATION_FORMATS)}, got {observation_format!r}")
        if render_mode is not None and (not isinstance(render_mode, str) or render_mode not in _render.RENDER_MODES):
            raise ValueError(f"render_mode must be None or one of {list(_render.RENDER_MODES)}, got {render_mode!r}")

        self.grid_size = int(grid_size)
        self.n_predators = int(n_predators)
        self.capture_reward = float(capture_reward)
        self.collision_reward = float(collision_reward)
        self.failed_capture_reward = float(failed_capture_reward)
        self.step_reward = float(step_reward)
        self.prey_stay_probability = float(prey_stay_probability)
        self.max_cycles = int(max_cycles)
        self.relocate_on_collision = bool(relocate_on_collision)
        self.capture_support = capture_support
        self.exact_state_limit = int(exact_state_limit)
        # The two-predator game of the paper steps through the scalar rules (rules.play_step,
        # measured faster); any other steps through rules.play_step_into (docs/performance.md).
        self._two_predator_path = self.n_predators == 2 and self.capture_support == 1
        self._reward_values = (self.capture_reward, self.collision_reward, self.failed_capture_reward, self.step_reward)
        # outcome_rewards[event][failed + 1][agent]: rules.local_reward of every outcome of
        # rules.step, evaluated once (the compiled and exact models take the same table);
        # _outcomes adds the global reward, so a step only looks up.
        self.outcome_rewards = rules.outcome_rewards(*self._reward_values)
        self._outcomes = [[(r0, r1, r0 + r1) for r0, r1 in by_failed] for by_failed in self.outcome_rewards]
        self.render_mode = render_mode

        # outcome_reward[outcome]: rules.outcome_reward of each predator's outcome (the n-predator path).
        self.outcome_reward = tuple(rules.outcome_reward(o, *self._reward_values) for o in range(len(rules.EVENT_NAMES)))
        self.possible_agents = [f"predator_{i}" for i in range(self.n_predators)]
        self.agents = []
        self._n_states = rules.n_states_of(self.grid_size, self.n_predators)
        self._exact = self._n_states <= self.exact_state_limit
        self._neighbor_array = np.array(rules.neighbor_table(self.grid_size), dtype=np.int64)
        self.observation_format = observation_format
        self._observation_dtype = OBSERVATION_FORMATS[observation_format]
        if self._two_predator_path:
            self._state_table = _observation_table(self.grid_size, np.int64)
            self._observation_table = _observation_table(self.grid_size, self._observation_dtype)
        else:
            self._state_table = self._observation_table = None
        n = self.n_predators
        # _observation_order[i]: where predator_i's observation takes the state's entries
        # (its own (dx, dy), then the others' in agent order).
        order = [[i, *range(i), *range(i + 1, n)] for i in range(n)]
        self._observation_order = np.array([[2 * j + k for j in row for k in (0, 1)] for row in order], dtype=np.intp)
        self._scratch = None  # the n-predator path's arrays for rules.play_step_into (see _step_any)
        self.state_space = spaces.MultiDiscrete([self.grid_size] * 2 * self.n_predators, dtype=np.int64)
        self.observation_spaces = {agent: self._observation_space() for agent in self.possible_agents}
        self.action_spaces = {agent: spaces.Discrete(rules.N_ACTIONS) for agent in self.possible_agents}

        self.np_random, self.np_random_seed = seeding.np_random()
        self._cells = None  # (prey, predator_0, predator_1, ...) cells once reset
        self._relative = None  # two-predator path: rules.relative_configuration of those cells (see _observations)
        self._state = None  # n-predator path: the global state, int64 (2 n,) (see _observations)
        self._cycles = 0
        self._window = None
        self._model_cache = None
        self._stream = None  # (np_random, its lock, rules.compiled_play_step(), the arguments after the actions)

    def __getstate__(self):
        # Copies and pickles drop the addresses of np_random's state (see step): a copy's
        # generator is another object, at another address. And the compiled model, which
        # holds compiled functions that do not pickle (compiled_model rebuilds it), and the
        # observation tables, shared by the envs of a process (__setstate__ finds them). And a
        # "human" window (it holds the pygame module): a copy opens its own when it renders.
        return {**self.__dict__, "_stream": None, "_model_cache": None, "_observation_table": None,
                "_state_table": None, "_scratch": None, "_window": None}

    def __setstate__(self, state):
        self.__dict__.update(state)
        if self._two_predator_path:
            self._state_table = _observation_table(self.grid_size, np.int64)
            self._observation_table = _observation_table(self.grid_size, self._observation_dtype)

    def _observation_space(self):
        shape = (2 * self.n_predators,)
        if self.observation_format == "box":
            return spaces.Box(0.0, self.grid_size - 1.0, shape=shape, dtype=np.float32)
        return spaces.MultiDiscrete([self.grid_size] * shape[0], dtype=np.int64)

    # -- spaces (the same objects every call, as the PettingZoo API test requires) --
    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    # -- episode --
    def reset(self, seed=None, options=None):
        """Start an episode; returns ``(observations, infos)``.

        ``options={"positions": {...}}`` fixes the start (see the module docstring);
        the arguments are validated before anything changes.
        """
        cells = self._validated_reset(options)
        if seed is not None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        if cells is None:
            if self.n_predators == 2:
                cells = rules.random_start(self.np_random, self.grid_size**2)
            else:
                start = np.empty(self.n_predators + 1, dtype=np.int64)
                rules.random_start_into(start, self.np_random, self.grid_size**2)
                cells = tuple(start.tolist())
        self._cells = cells
        g = self.grid_size
        if self._two_predator_path:
            prey, p0, p1 = cells
            self._relative = rules.relative_configuration(prey, p0, p1, g)
        else:
            self._state = _state_of(cells, g)
        self._cycles = 0
        self.agents = self.possible_agents[:]
        observations = self._observations()
        infos = {agent: {"event": rules.NONE, "global_reward": 0.0} for agent in self.agents}
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def step(self, actions):
        """Advance one step; returns ``(observations, rewards, terminations, truncations, infos)``.

        ``actions`` maps every live agent to an integer in ``[0, 5)``. A rejected
        ``actions`` raises and leaves the environment unchanged.
        """
        if not self._two_predator_path:
            return self._step_any(actions)
        n0, n1 = self.possible_agents
        # Fast path: a plain dict of two plain ints for the two live agents; anything
        # else goes through the full check, which names the problem.
        if type(actions) is dict and len(actions) == 2 and self.agents:
            a0 = actions.get(n0)
            a1 = actions.get(n1)
            if not (type(a0) is int and type(a1) is int and 0 <= a0 < _N_ACTIONS and 0 <= a1 < _N_ACTIONS):
                a0, a1 = self._validated_actions(actions)
        else:
            a0, a1 = self._validated_actions(actions)
        stream = self._stream
        if stream is None or stream[0] is not self.np_random:
            rng = self.np_random  # held in the tuple, which keeps the addressed state alive
            arguments = (*rules.bit_generator_addresses(rng), self._neighbor_array, self.grid_size,
                         self.prey_stay_probability, int(self.relocate_on_collision))
            stream = self._stream = (rng, rng.bit_generator.lock, rules.compiled_play_step(), arguments)
        _, lock, play_step, arguments = stream
        # The lock is held as Generator.random() holds it: np_random may be shared with a thread
        # (acquire/release: a third of the cost of a with-block).
        lock.acquire()
        try:
            event, failed, prey, p0, p1, relative = play_step(*self._cells, a0, a1, *arguments)
        finally:
            lock.release()
        self._cells = (prey, p0, p1)
        self._relative = relative
        self._cycles += 1

        r0, r1, global_reward = self._outcomes[event][failed + 1]
        terminated = event == _CAPTURE
        truncated = not terminated and self._cycles >= self.max_cycles
        observations = self._observations()
        rewards = {n0: r0, n1: r1}
        terminations = {n0: terminated, n1: terminated}
        truncations = {n0: truncated, n1: truncated}
        infos = {n0: {"event": event, "global_reward": global_reward},
                 n1: {"event": event, "global_reward": global_reward}}  # fmt: skip
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _step_any(self, actions):
        """:meth:`step` for any number of predators, through ``rules.play_step_into``."""
        agents = self.possible_agents
        # Fast path, as for two: a plain dict of plain ints for all the (live) agents.
        if type(actions) is dict and len(actions) == len(agents) and self.agents:
            values = [actions.get(agent) for agent in agents]
            if not all(type(a) is int and 0 <= a < _N_ACTIONS for a in values):
                values = self._validated_actions(actions)
        else:
            values = self._validated_actions(actions)
        stream = self._stream
        if stream is None or stream[0] is not self.np_random:
            rng = self.np_random
            arguments = (*rules.bit_generator_addresses(rng), self._neighbor_array, self.grid_size,
                         self.prey_stay_probability, int(self.relocate_on_collision), self.capture_support)
            stream = self._stream = (rng, rng.bit_generator.lock, rules.compiled_play_step_into(), arguments)
        _, lock, play_step_into, arguments = stream
        if self._scratch is None:
            n = self.n_predators
            self._scratch = tuple(np.zeros(size, dtype=np.int64) for size in (n + 1, n, n, 2 * n))
        cells, action_array, outcomes, state = self._scratch
        cells[:] = self._cells
        action_array[:] = values
        lock.acquire()
        try:
            event = play_step_into(cells, action_array, outcomes, state, *arguments)
        finally:
            lock.release()
        self._cells = tuple(cells.tolist())
        self._state = state.copy()
        self._cycles += 1

        reward_of = self.outcome_reward
        local = [reward_of[o] for o in outcomes.tolist()]
        global_reward = sum(local)
        terminated = event == _CAPTURE
        truncated = not terminated and self._cycles >= self.max_cycles
        observations = self._observations()
        rewards = dict(zip(agents, local))
        terminations = dict.fromkeys(agents, terminated)
        truncations = dict.fromkeys(agents, truncated)
        infos = {agent: {"event": event, "global_reward": global_reward} for agent in agents}
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    # -- state and its encoding --
    def state(self):
        """Global state ``[dx_0, dy_0, dx_1, dy_1, ...]``: predator positions relative to the prey."""
        self._require_reset("state")
        if not self._two_predator_path:
            return self._state.copy()
        return self._observation_rows(self._state_table, np.int64)[0]

    def _require_exact(self, name):
        if not self._exact:
            raise AttributeError(
                f"{name}: {self.n_predators} predators on a {self.grid_size}x{self.grid_size} grid have "
                f"{self._n_states:,} states, more than exact_state_limit={self.exact_state_limit:,}; this env does not "
                f"offer the exact state protocol (n_states, state_index, state_from_index)"
            )

    @property
    def n_states(self):
        """Number of reachable states (an AttributeError above ``exact_state_limit``: the exact
        state protocol is offered only where enumerating the states is tractable)."""
        self._require_exact("n_states")
        return self._n_states

    @property
    def state_index(self):
        """``state_index(state)``: index in ``0 .. n_states - 1`` of a global state (inverse of
        :attr:`state_from_index`; absent above ``exact_state_limit``, see :attr:`n_states`)."""
        self._require_exact("state_index")
        return self._state_index

    @property
    def state_from_index(self):
        """``state_from_index(index)``: the global state (int64 ``(2 n,)``) of a state index
        (absent above ``exact_state_limit``, see :attr:`n_states`)."""
        self._require_exact("state_from_index")
        return self._state_from_index

    def _state_index(self, state):
        n = self.n_predators
        state = np.asarray(state)
        if state.shape != (2 * n,) or state.dtype.kind not in "iu" or not self.state_space.contains(state.astype(np.int64)):
            raise ValueError(f"not a state of this environment: {state!r}")
        g = self.grid_size
        relative = [int(state[2 * i + 1]) * g + int(state[2 * i]) for i in range(n)]
        if 0 in relative or len(set(relative)) < n:
            other = "the other" if n == 2 else "another"
            raise ValueError(f"not a reachable state (a predator on the prey or on {other}): {state!r}")
        return rules.relative_cells_index((0, *relative), _relative_table(g), g * g)

    def _state_from_index(self, index):
        if isinstance(index, bool) or not isinstance(index, Integral) or not 0 <= index < self._n_states:
            raise ValueError(f"state index must be an integer in [0, {self._n_states}), got {index!r}")
        g = self.grid_size
        relative = rules.index_to_relative_cells(int(index), self.n_predators, g * g)
        return _state_of((0, *relative), g)

    def compiled_model(self):
        """The game as a compiled model for ``sparse_learners``' engine (see :mod:`pursuit_env.model`).

        Built once per set of parameters (its tables take milliseconds; learners ask for it
        on every ``learn`` and ``evaluate`` call).
        """
        from pursuit_env.model import compiled_model

        key = (self.grid_size, self.n_predators, self.prey_stay_probability, self.max_cycles, self._reward_values,
               self.relocate_on_collision, self.capture_support, self._exact)
        if self._model_cache is None or self._model_cache[0] != key:
            self._model_cache = (key, compiled_model(self))
        return self._model_cache[1]

    @property
    def positions(self):
        """Absolute ``(x, y)`` of ``prey`` and each predator, in the format ``reset`` accepts."""
        self._require_reset("positions")
        g = self.grid_size
        names = ["prey", *self.possible_agents]
        return {name: (cell % g, cell // g) for name, cell in zip(names, self._cells)}

    # -- rendering --
    def render(self):
        if self.render_mode is None:
            return None
        self._require_reset("render")
        if self.render_mode == "ansi":
            return _render.ansi(self._cells, self.grid_size)
        if self.render_mode == "rgb_array":
            return _render.rgb_array(self._cells, self.grid_size)
        if self._window is None:
            self._window = _render.HumanWindow(self.grid_size, self.metadata["render_fps"])
        self._window.draw(_render.rgb_array(self._cells, self.grid_size))
        return None

    def close(self):
        if self._window is not None:
            self._window.close()
            self._window = None

    # -- helpers --
    def _observations(self):
        """Every predator's observation, the rows of a new ``(n, 2 n)`` array of the observation
        format's dtype: on the two-predator path from the tables (:meth:`_observation_rows`),
        otherwise the entries of ``_state`` in each predator's order."""
        if not self._two_predator_path:
            rows = self._state[self._observation_order].astype(self._observation_dtype, copy=False)
            return dict(zip(self.possible_agents, rows))
        pair = self._observation_rows(self._observation_table, self._observation_dtype)
        n0, n1 = self.possible_agents
        return {n0: pair[0], n1: pair[1]}

    def _observation_rows(self, table, dtype):
        """A new ``(2, 4)`` array, row ``i`` ``predator_i``'s observation of the configuration
        ``_relative`` (which ``reset`` and ``step``, from ``rules.play_step``, keep beside
        ``_cells``): a copy of ``table``'s row, or built when the grid has no table."""
        if table is None:
            pair = _observation_pair(*rules.relative_cells(self._relative, self.grid_size), self.grid_size)
            return pair.astype(dtype, copy=False)
        return table[self._relative].copy()

    def _validated_actions(self, actions):
        """``(a_0, a_1, ...)`` as ints, or a TypeError/ValueError/RuntimeError naming what is wrong."""
        if not self.agents:
            raise RuntimeError("step() called with no live agents: call reset() first (the episode has ended or not started)")
        if not isinstance(actions, Mapping):
            raise TypeError(f"actions must be a dict mapping each live agent to an action, got {type(actions).__name__}")
        if len(actions) != len(self.agents) or any(agent not in actions for agent in self.agents):
            unknown = sorted(str(a) for a in actions if a not in self.agents)
            missing = [a for a in self.agents if a not in actions]
            raise ValueError(f"actions must name exactly the live agents {self.agents}: missing {missing}, not live or unknown {unknown}")
        return tuple(_validated_action(agent, actions[agent]) for agent in self.possible_agents)

    def _validated_reset(self, options):
        """The start cells ``options`` fix (``None``: a random start), or an exception naming
        what is wrong; changes nothing (``reset`` and the joint view's call it first)."""
        if self.render_mode == "human" and self._window is None:
            _render.require_pygame()
        if options is None:
            return None
        if not isinstance(options, Mapping):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        return self._cells_from_positions(options["positions"]) if "positions" in options else None

    def _cells_from_positions(self, positions):
        names = ["prey", *self.possible_agents]
        if not isinstance(positions, Mapping) or set(positions) != set(names):
            got = sorted(positions, key=repr) if isinstance(positions, Mapping) else type(positions).__name__
            raise ValueError(f'options["positions"] must map exactly {names} to (x, y), got {got}')
        g = self.grid_size
        cells = []
        for name in names:
            xy = positions[name]
            try:
                if not isinstance(xy, (Sequence, np.ndarray)):  # a set's or a dict's order is no (x, y)
                    raise TypeError
                x, y = xy
            except (TypeError, ValueError):
                raise ValueError(f"position of {name} must be an (x, y) pair, got {xy!r}") from None
            for v in (x, y):
                if isinstance(v, (bool, np.bool_)) or not isinstance(v, Integral) or not 0 <= v < g:
                    raise ValueError(f"position of {name} must have integer coordinates in [0, {g}), got {xy!r}")
            cells.append(int(y) * g + int(x))
        if len(set(cells)) != len(cells):
            raise ValueError(f"positions overlap: every entity needs its own cell, got {dict(positions)}")
        return tuple(cells)

    def _require_reset(self, what):
        if self._cells is None:
            raise RuntimeError(f"{what} is undefined before the first reset()")


def _finite(value):
    """Whether the real ``value`` is a finite float (an int too large for a float is not)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _validated_action(agent, action):
    """``action`` as an int in ``[0, 5)``; rejects bools, floats and out-of-range values."""
    if type(action) is not int:
        if isinstance(action, np.ndarray) and action.shape == () and action.dtype.kind in "iu":
            action = action.item()
        elif isinstance(action, (bool, np.bool_)) or not isinstance(action, Integral):
            raise TypeError(f"action for {agent} must be an integer in [0, {rules.N_ACTIONS}), got {action!r} ({type(action).__name__})")
        action = int(action)
    if not 0 <= action < rules.N_ACTIONS:
        raise ValueError(f"action for {agent} must be in [0, {rules.N_ACTIONS}), got {action}")
    return action


def _state_of(cells, grid_size):
    """The global state of ``cells = (prey, predator_0, ...)``: int64 ``(2 n,)``, each predator's
    :func:`rules.relative_position`."""
    prey = cells[0]
    return np.array([v for cell in cells[1:] for v in rules.relative_position(cell, prey, grid_size)], dtype=np.int64)


@functools.cache
def _relative_table(grid_size):
    """``table[prey, cell]``: :func:`rules.relative_cell`, int64 ``(n_cells, n_cells)``, read-only."""
    n_cells = grid_size * grid_size
    table = np.array([[rules.relative_cell(cell, prey, grid_size) for cell in range(n_cells)] for prey in range(n_cells)],
                     dtype=np.int64)
    table.flags.writeable = False
    return table


def _observation_pair(r0, r1, grid_size):
    """Observations of both predators at relative cells ``r0`` and ``r1``: int64 ``(2, 4)``, row
    ``i`` that of ``predator_i`` (its own ``(dx, dy)`` first)."""
    xy0 = rules.relative_position(r0, 0, grid_size)  # the prey on cell 0: a relative cell is a cell
    xy1 = rules.relative_position(r1, 0, grid_size)
    return np.array((xy0 + xy1, xy1 + xy0), dtype=np.int64)


@functools.cache
def _observation_table(grid_size, dtype):
    """``table[relative]``: the ``_observation_pair`` of a :func:`rules.relative_configuration`,
    ``(n_cells**2, 2, 4)`` of ``dtype``, read-only, shared by every env of the grid size and
    dtype; None above ``_OBSERVATION_TABLE_LIMIT`` rows.

    A step copies its row (one 64-byte read) instead of building two arrays from Python
    ints; 10,000 rows (640 kB, 20-40 ms to build) on the default grid.
    """
    n_configurations = grid_size**4
    if n_configurations > _OBSERVATION_TABLE_LIMIT:
        return None
    table = np.array([_observation_pair(*rules.relative_cells(relative, grid_size), grid_size)
                      for relative in range(n_configurations)]).astype(dtype)
    table.flags.writeable = False
    return table


_OBSERVATION_TABLE_LIMIT = 1 << 16  # grids up to 16 x 16 (4 MB)
