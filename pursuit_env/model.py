"""The game as a compiled model: the protocol the ``sparse_learners`` engine runs on.

A compiled model is an object with these attributes (duck-typed; ``sparse_learners``
documents the protocol in ``docs/learners.md``):

- ``n_agents``, ``n_actions`` (int64 ``(n_agents,)``), ``n_states``, ``state_size``,
  ``max_steps`` (truncation, = the env's ``max_cycles``) and ``data`` (a tuple handed
  to every function below);
- ``reset(state, rng, data)``: write a uniformly random start into ``state``
  (int64 ``(state_size,)``), drawing from the ``numpy.random.Generator`` ``rng``;
- ``step(state, actions, rng, data, rewards_out) -> bool``: advance ``state`` in place
  under ``actions`` (int64 ``(n_agents,)``), write the local rewards into
  ``rewards_out`` (float64 ``(n_agents,)``), return whether the episode terminated;
- ``index(state, data) -> int``: the state's index, equal to
  ``env.state_index(env.state())`` in the same configuration;
- ``start_state(options) -> state``: the state ``env.reset(options=options)`` starts in;
- optionally ``coordination_graph(coordination, context)``: the compiled twin of a
  coordination-graph learner's ``coordination`` and exact ``context`` (a
  :class:`CompiledGraph`), or ``None`` for ones the model does not compile. Here:
  :func:`pursuit_env.coordinating_pairs` (any ``distance``) with
  :class:`pursuit_env.coordination.GroupContexts`, via :func:`active_pairs` and
  :func:`context_index`: the same predicate as the Python ones (tabulated from it once,
  :func:`_close_table`) and the same index function.

The three functions are ``numba.njit`` compiled and call the very functions of
:mod:`pursuit_env.rules` that the ParallelEnv calls, with the same random stream: from
the same generator state, the model and the ParallelEnv play identical games. The paper's
two-predator game (``capture_support=1``) runs the scalar rules, any other the rules for
``n`` predators (``reset_any``, ``step_any``, ``index_any``); the state is the cells
``[prey, predator_0, ..., predator_{n-1}]`` either way.
"""

import functools
import itertools
from typing import Callable, NamedTuple

import numpy as np
from numba import njit

from pursuit_env import coordination, rules

# Not cache=True: numba's disk cache would not notice a change to the rules (another file);
# these functions are compiled inline into the engine's loop anyway.


class CompiledModel(NamedTuple):
    n_agents: int
    n_actions: np.ndarray
    n_states: int
    state_size: int
    max_steps: int
    data: tuple
    reset: Callable
    step: Callable
    index: Callable
    start_state: Callable
    coordination_graph: Callable = None


class CompiledGraph(NamedTuple):
    """The compiled twin of a coordination and its contexts (``docs/learners.md``,
    "Compiled model protocol"): ``pairs`` int64 ``(n_pairs, 2)``, ``data`` for both functions."""

    pairs: np.ndarray
    data: tuple
    active_pairs: Callable
    context_index: Callable


@njit(inline="always")
def reset(state, rng, data):
    """``state = [prey, predator_0, predator_1]`` cells of a uniformly random start."""
    neighbors = data[0]
    prey, p0, p1 = rules.random_start(rng, len(neighbors))
    state[0] = prey
    state[1] = p0
    state[2] = p1


@njit(inline="always")
def step(state, actions, rng, data, rewards_out):
    neighbors, grid_size, stay_probability, outcome_rewards, _, relocate_on_collision = data
    event, failed, prey, p0, p1 = rules.step(
        state[0], state[1], state[2], actions[0], actions[1], rng, neighbors, grid_size, stay_probability,
        relocate_on_collision,
    )
    state[0] = prey
    state[1] = p0
    state[2] = p1
    rewards_out[0] = outcome_rewards[event, failed + 1, 0]
    rewards_out[1] = outcome_rewards[event, failed + 1, 1]
    return event == rules.CAPTURE


@njit(inline="always")
def index(state, data):
    # rules.state_index, with the relative cells looked up in data[4] (no integer division).
    relative = data[4]
    prey = state[0]
    return rules.relative_index(relative[prey, state[1]], relative[prey, state[2]], len(relative))


@njit(inline="always")
def reset_any(state, rng, data):
    """``state = [prey, predator_0, ...]`` cells of a uniformly random start (any ``n``)."""
    rules.random_start_into(state, rng, len(data[0]))


@njit(inline="always")
def step_any(state, actions, rng, data, rewards_out):
    neighbors, grid_size, stay_probability, outcome_reward, _, relocate_on_collision, capture_support = data
    # rewards_out first holds each predator's outcome code (exact in a float), then its reward.
    event = rules.step_into(state, actions, rng, neighbors, grid_size, stay_probability, relocate_on_collision,
                            capture_support, rewards_out)
    for i in range(len(rewards_out)):
        rewards_out[i] = outcome_reward[int(rewards_out[i])]
    return event == rules.CAPTURE


@njit(inline="always")
def index_any(state, data):
    relative = data[4]
    return rules.relative_cells_index(state, relative, len(relative))


@njit(inline="always")
def active_pairs(state, data, out):
    """:func:`pursuit_env.coordinating_pairs` of ``state`` (cells ``[prey, predator_0, ...]``):
    writes the indices (into the lexicographic list of pairs) of the coordinating pairs into
    ``out``, in that order, and returns their count."""
    relative, close, _ = data
    prey = state[0]
    n = len(state) - 1
    count = 0
    p = 0
    for i in range(n):
        for j in range(i + 1, n):
            if close[relative[prey, state[1 + i]], relative[prey, state[1 + j]]]:
                out[count] = p
                count += 1
            p += 1
    return count


@njit(inline="always")
def context_index(state, data, group, size):
    """:meth:`pursuit_env.coordination.GroupContexts.index` of the group ``group[:size]``
    in ``state`` (cells): the index of its own sub-state, or of the whole state."""
    relative, _, whole_state = data
    if whole_state:
        return rules.relative_cells_index(state, relative, len(relative))
    return coordination.group_cells_index(state, group, size, relative, len(relative))


@functools.lru_cache(maxsize=None)
def _close_table(distance, grid_size):
    """``table[a, b]``: :func:`pursuit_env.coordination._close` (the paper's predicate) of two
    predators at relative cells ``a`` and ``b``, for every pair (bool, read-only; made once,
    about 20 ms, since a learner asks for its graph at every ``learn`` call)."""
    cells = range(grid_size * grid_size)
    table = np.array([[coordination._close(a, b, distance, grid_size) for b in cells] for a in cells], dtype=np.bool_)
    table.flags.writeable = False
    return table


def _pair_distance(function, grid_size):
    """The ``distance`` of ``function`` if it is :func:`pursuit_env.coordinating_pairs` on this
    grid (itself, or a ``functools.partial`` of it setting ``distance`` / ``grid_size`` by
    keyword), else ``None``."""
    keywords = {}
    if isinstance(function, functools.partial) and not function.args:
        function, keywords = function.func, dict(function.keywords)
    if function is not coordination.coordinating_pairs or not set(keywords) <= {"distance", "grid_size"}:
        return None
    if keywords.get("grid_size", 10) != grid_size:
        return None
    return keywords.get("distance", 2)


def compiled_model(env):
    """The :class:`CompiledModel` of a :class:`~pursuit_env.env.PredatorPreyEnv`'s parameters.

    ``n_states`` is the number of states also where the env does not offer the exact state
    protocol (beyond ``exact_state_limit``), and ``index`` their index (below ``2**63``)."""
    g = env.grid_size
    n_cells = g * g
    # outcome_rewards[event, failed + 1, agent] (the env's table of rules.local_reward) and
    # relative[prey, cell] (rules.relative_cell tabulated once).
    outcome_rewards = np.array(env.outcome_rewards)
    relative = np.array([[rules.relative_cell(cell, prey, g) for cell in range(n_cells)] for prey in range(n_cells)],
                        dtype=np.int64)
    if env._two_predator_path:
        data = (env._neighbor_array, g, env.prey_stay_probability, outcome_rewards, relative,
                env.relocate_on_collision)
        functions = reset, step, index
    else:
        data = (env._neighbor_array, g, env.prey_stay_probability, np.array(env.outcome_reward), relative,
                env.relocate_on_collision, env.capture_support)
        functions = reset_any, step_any, index_any

    def start_state(options):
        return np.array(env._cells_from_positions(options["positions"]), dtype=np.int64)

    pairs = np.array(list(itertools.combinations(range(env.n_predators), 2)), dtype=np.int64).reshape(-1, 2)

    def coordination_graph(coordinate, context):
        """The :class:`CompiledGraph` of ``coordinating_pairs`` (any distance, this grid) with
        :class:`~pursuit_env.coordination.GroupContexts` of this game, else ``None``. At a
        negative distance no pair is ever active, so the graph has none (and needs no pair tables)."""
        distance = _pair_distance(coordinate, g)
        ours = [coordination.GroupContexts(env.n_predators, g, whole_state=whole, pairs=with_pairs)
                for whole, with_pairs in itertools.product((False, True), repeat=2)]
        if distance is None or context not in ours:
            return None
        return CompiledGraph(pairs if distance >= 0 else pairs[:0], (relative, _close_table(distance, g),
                             context.whole_state), active_pairs, context_index)

    return CompiledModel(
        n_agents=env.n_predators,
        n_actions=np.full(env.n_predators, rules.N_ACTIONS, dtype=np.int64),
        n_states=env._n_states,
        state_size=env.n_predators + 1,
        max_steps=env.max_cycles,
        data=data,
        reset=functions[0],
        step=functions[1],
        index=functions[2],
        start_state=start_state,
        coordination_graph=coordination_graph,
    )
