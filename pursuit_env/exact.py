"""The exact transition model of the pursuit game, for planning (``sparse_learners.planning``).

:func:`transition_model` returns a :class:`TransitionModel`: the game as a finite
Markov decision process over the ``n_states`` relative states (the indices of
:func:`pursuit_env.rules.state_index`) and the ``n_actions = 5 ** 2`` joint actions
(``a = a_0 * 5 + a_1``). Row ``r = s * n_actions + a`` of every array describes the
step taken in state ``s`` under joint action ``a``:

    P(s' | s, a) = ordinary[r, s'] + sum_k mixture_weights[r, k] * mixtures[k, s']
    P(terminal | s, a) = terminal_probability[r]

and these add up to 1 for every row. ``ordinary`` (CSR ``(n_states * n_actions,
n_states)``) holds the steps where no predator is relocated: the predators' move fixes
the configuration the prey moves from, and the prey's move leads to at most 5 states.
A relocation leads to (nearly) every state, so it is not spelled out per row: the
configuration before the prey's move is then drawn from one of ``n_mixtures`` shared
distributions (with ``relocate_on_collision=False`` a collision is an ordinary step
from the unchanged configuration), and ``mixtures[k]`` (CSR ``(n_mixtures, n_states)``, each row a
distribution) is the distribution of the next state that follows from it. Mixture 0:
after a collision (the pair uniform over all valid pairs); mixture ``c`` for ``c`` in
``1 .. n_cells - 1``: predator_0 relocated after a failed capture, predator_1 at
relative cell ``c``; mixture ``n_cells - 1 + c``: predator_1 relocated, predator_0 at
``c``. ``local_rewards[r]`` and ``global_reward[r]`` are the expected rewards of the
step (here they are exact: the outcome of a step is fixed by ``(s, a)``), and
``event[r]`` is that outcome (:data:`pursuit_env.rules.CAPTURE` etc.).

Every rule comes from :mod:`pursuit_env.rules`: the moves from
:func:`~pursuit_env.rules.neighbor_table`, distances from
:func:`~pursuit_env.rules.distance`, the prey's frame from
:func:`~pursuit_env.rules.relative_cell`, state indices from
:func:`~pursuit_env.rules.relative_index`, rewards from
:func:`~pursuit_env.rules.local_reward`. Two rules are restated here as array
operations over all states at once: the outcome of the predators' move
(:func:`~pursuit_env.rules.move_predators`) and the prey's move distribution
(:func:`~pursuit_env.rules.move_prey`); ``tests/pursuit_env/test_exact.py`` checks both
against the rule functions for every state and joint action, and the whole model
against the ParallelEnv by sampling.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from pursuit_env import rules
from pursuit_env.env import PredatorPreyEnv

PREY_MOVES = (rules.UP, rules.DOWN, rules.LEFT, rules.RIGHT)
"""The prey's moves, in the order :func:`pursuit_env.rules.move_prey` scans its free neighbours."""


@dataclass(frozen=True, eq=False)
class TransitionModel:
    """The game as a finite MDP in the mixture format (see the module docstring)."""

    n_states: int
    n_actions: int
    """Joint actions per state; ``a = a_0 * action_shape[1] + a_1``."""
    action_shape: tuple
    """Actions per agent, ``(5, 5)``: ``np.unravel_index(a, action_shape)`` gives ``(a_0, a_1)``."""
    ordinary: sp.csr_matrix
    mixture_weights: sp.csr_matrix
    mixtures: sp.csr_matrix
    terminal_probability: np.ndarray
    local_rewards: np.ndarray
    global_reward: np.ndarray
    event: np.ndarray
    """int8 ``(n_states * n_actions,)``: the outcome of the predators' move (``rules.NONE`` ...)."""
    parameters: dict = field(default_factory=dict)
    """The env parameters the model was built from."""

    @property
    def n_agents(self):
        return len(self.action_shape)

    @property
    def n_mixtures(self):
        return self.mixtures.shape[0]

    def row(self, state, joint_action):
        """Row index of ``(state, joint_action)``: ``state`` in ``[0, n_states)``, ``joint_action``
        an index in ``[0, n_actions)`` or an ``(a_0, a_1)`` pair; a ValueError names anything else."""
        if not _index_below(state, self.n_states):
            raise ValueError(f"state must be an integer in [0, {self.n_states}), got {state!r}")
        if not _index_below(joint_action, self.n_actions):
            pair = tuple(joint_action) if isinstance(joint_action, (tuple, list)) or np.ndim(joint_action) == 1 else ()
            if len(pair) != len(self.action_shape) or not all(map(_index_below, pair, self.action_shape)):
                raise ValueError(f"joint_action must be an integer in [0, {self.n_actions}) or a pair of actions in "
                                 f"[0, {self.action_shape[0]}), got {joint_action!r}")
            joint_action = np.ravel_multi_index(pair, self.action_shape)
        return int(state) * self.n_actions + int(joint_action)

    def next_state_distribution(self, state, joint_action):
        """Dense ``(n_states,)`` probabilities of the next state (they sum to ``1 - P(terminal)``)."""
        r = self.row(state, joint_action)
        dist = self.ordinary[r].toarray().ravel()
        weights = self.mixture_weights[r]
        if weights.nnz:
            dist = dist + (weights @ self.mixtures).toarray().ravel()
        return dist


def _index_below(value, bound):
    """Whether ``value`` is an integer (not a bool) in ``[0, bound)``."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)) and 0 <= value < bound


def transition_model(env=None, **kwargs):
    """The exact :class:`TransitionModel` of a game.

    ``env``: a :class:`~pursuit_env.env.PredatorPreyEnv` whose parameters to use, or
    ``None`` to build one from ``kwargs`` (``grid_size=10, capture_reward=37.5,
    collision_reward=-50.0, failed_capture_reward=-5.0, step_reward=-1.0,
    prey_stay_probability=0.2, relocate_on_collision=True``), validated as the env's constructor validates them.
    Two predators only (``n_predators=2``, ``capture_support=1``): other games raise ``ValueError``.
    """
    if env is None:
        env = PredatorPreyEnv(**kwargs)
    elif kwargs:
        raise TypeError("pass either an env or keyword parameters, not both")
    elif not isinstance(env, PredatorPreyEnv):
        raise TypeError(f"env must be a PredatorPreyEnv, got {type(env).__name__}")
    if env.n_predators != 2 or env.capture_support != 1:
        raise ValueError(f"the exact transition model is the two-predator game's (n_predators=2, capture_support=1);"
                         f" got n_predators={env.n_predators}, capture_support={env.capture_support}")

    g = env.grid_size
    n_cells = g * g
    n_states = env.n_states
    n_moves = rules.N_ACTIONS
    n_actions = n_moves * n_moves
    neighbors = np.array(rules.neighbor_table(g), dtype=np.int64)  # (n_cells, 5)
    index_of = state_index_table(g)  # (n_cells, n_cells), -1 where not a state
    r0, r1 = relative_cells_of_states(g)  # (n_states,) each
    adjacent = np.array([rules.distance(c, 0, g) == 1 for c in range(n_cells)])  # prey at cell 0

    # Outcome of every (state, joint action): rules.move_predators with the prey at cell 0.
    event, failed, pre0, pre1 = predator_outcomes(r0, r1, neighbors, adjacent)  # (n_states, n_actions) each
    event = event.ravel()
    failed = failed.ravel()
    pre0 = pre0.ravel()
    pre1 = pre1.ravel()

    outcome_rewards = np.array(env.outcome_rewards)  # [event, failed + 1, agent], from rules.local_reward
    local_rewards = outcome_rewards[event, failed + 1]  # (rows, 2)

    # The prey's move from every configuration (q_0, q_1), as an (n_states, n_states) matrix.
    prey_move = prey_move_matrix(r0, r1, neighbors, index_of, g, env.prey_stay_probability)

    n_rows = n_states * n_actions
    rows = np.arange(n_rows)
    collision = event == rules.COLLISION
    # Without relocation the colliding predators go back where they came from: an ordinary step.
    collision_relocates = collision if env.relocate_on_collision else np.zeros_like(collision)
    collision_returns = collision & ~collision_relocates
    pre0[collision_returns] = np.repeat(r0, n_actions)[collision_returns]
    pre1[collision_returns] = np.repeat(r1, n_actions)[collision_returns]
    # Ordinary steps: the configuration before the prey's move is (pre0, pre1).
    plain = (event == rules.NONE) | collision_returns
    before = sp.csr_matrix(
        (np.ones(int(plain.sum())), (rows[plain], index_of[pre0[plain], pre1[plain]])), shape=(n_rows, n_states)
    )
    ordinary = (before @ prey_move).tocsr()

    # Relocations: mixture 0 after a collision, 1..n_cells-1 / n_cells..2n_cells-2 after a failed
    # capture of predator_0 / predator_1, indexed by the other predator's cell.
    fail = event == rules.FAILED_CAPTURE
    mixture_of = np.full(n_rows, -1, dtype=np.int64)
    mixture_of[collision_relocates] = 0
    fail0 = fail & (failed == 0)
    fail1 = fail & (failed == 1)
    mixture_of[fail0] = pre1[fail0]
    mixture_of[fail1] = n_cells - 1 + pre0[fail1]
    relocated = mixture_of >= 0
    n_mixtures = 2 * n_cells - 1
    mixture_weights = sp.csr_matrix(
        (np.ones(int(relocated.sum())), (rows[relocated], mixture_of[relocated])), shape=(n_rows, n_mixtures)
    )
    mixtures = (relocation_matrix(r0, r1, n_cells) @ prey_move).tocsr()

    terminal_probability = (event == rules.CAPTURE).astype(np.float64)
    for m in (ordinary, mixture_weights, mixtures):
        m.sum_duplicates()
        m.sort_indices()
    return TransitionModel(
        n_states=n_states,
        n_actions=n_actions,
        action_shape=(n_moves, n_moves),
        ordinary=ordinary,
        mixture_weights=mixture_weights,
        mixtures=mixtures,
        terminal_probability=terminal_probability,
        local_rewards=local_rewards,
        global_reward=local_rewards.sum(axis=1),
        event=event.astype(np.int8),
        parameters=dict(grid_size=g, capture_reward=env.capture_reward, collision_reward=env.collision_reward,
                        failed_capture_reward=env.failed_capture_reward, step_reward=env.step_reward,
                        prey_stay_probability=env.prey_stay_probability,
                        relocate_on_collision=env.relocate_on_collision),
    )


def joint_action_table(model, policy):
    """A policy of joint-action indices ``(n_states,)`` as per-agent actions, int64 ``(n_states, n_agents)``:
    the table ``MDPLearners.from_joint_actions`` and ``manual_policy_table`` use."""
    policy = np.asarray(policy)
    if policy.shape != (model.n_states,) or policy.dtype.kind not in "iu":
        raise ValueError(f"policy must be integer joint-action indices of shape ({model.n_states},), got {policy.dtype} {policy.shape}")
    if (policy < 0).any() or (policy >= model.n_actions).any():
        raise ValueError(f"policy holds a joint action outside [0, {model.n_actions})")
    return np.stack(np.unravel_index(policy, model.action_shape), axis=1).astype(np.int64)


# -- the pieces, exposed for the tests --


def state_index_table(grid_size):
    """``table[r_0, r_1]``: :func:`rules.relative_index` of relative cells ``(r_0, r_1)``, -1 where not a state."""
    n_cells = grid_size * grid_size
    table = np.full((n_cells, n_cells), -1, dtype=np.int64)
    for a in range(1, n_cells):
        for b in range(1, n_cells):
            if a != b:
                table[a, b] = rules.relative_index(a, b, n_cells)
    return table


def relative_cells_of_states(grid_size):
    """``(r_0, r_1)``: int64 arrays, the relative cells of every state index (:func:`rules.index_to_relative`)."""
    pairs = np.array([rules.index_to_relative(i, grid_size) for i in range(rules.n_states(grid_size))], dtype=np.int64)
    return pairs[:, 0].copy(), pairs[:, 1].copy()


def predator_outcomes(r0, r1, neighbors, adjacent):
    """:func:`rules.move_predators` for states ``(r0, r1)`` (relative cells, prey at cell 0) and every
    joint action, before relocation.

    Returns ``(event, failed, n0, n1)``, int64 arrays ``(len(r0), n_actions)``: the event
    code, the predator whose unsupported move failed (-1 if none), and the cells the
    predators' actions lead to (a relocated predator's cell is left as that cell).
    ``adjacent[c]``: whether cell ``c`` is at distance 1 from the prey.
    """
    n_moves = neighbors.shape[1]
    a0 = np.repeat(np.arange(n_moves), n_moves)  # joint action a = a0 * 5 + a1
    a1 = np.tile(np.arange(n_moves), n_moves)
    n0 = neighbors[r0[:, None], a0[None, :]]
    n1 = neighbors[r1[:, None], a1[None, :]]
    collision = n0 == n1
    onto0 = ~collision & (n0 == 0)
    onto1 = ~collision & ~onto0 & (n1 == 0)
    capture = (onto0 & (a1 == rules.STAY)[None, :] & adjacent[r1][:, None]) | (
        onto1 & (a0 == rules.STAY)[None, :] & adjacent[r0][:, None]
    )
    event = np.full(n0.shape, rules.NONE, dtype=np.int64)
    event[collision] = rules.COLLISION
    event[(onto0 | onto1) & ~capture] = rules.FAILED_CAPTURE
    event[capture] = rules.CAPTURE
    failed = np.full(n0.shape, -1, dtype=np.int64)
    failed[onto0 & ~capture] = 0
    failed[onto1 & ~capture] = 1
    return event, failed, n0, n1


def prey_move_matrix(q0, q1, neighbors, index_of, grid_size, stay_probability):
    """CSR ``(n_states, n_states)``: row ``index_of[q0, q1]`` is :func:`rules.move_prey`'s distribution
    of the next state when the prey (at cell 0) moves with the predators at ``(q0, q1)``.

    The prey stays with ``stay_probability``, else moves to each free neighbour with
    probability ``(1 - stay_probability) / n_free``; with none free it stays. Moving to
    ``m`` puts the prey's frame at ``m``: the next state is the predators' cells relative to ``m``.
    """
    n_states = len(q0)
    source = index_of[q0, q1]
    targets = [neighbors[0, move] for move in PREY_MOVES]
    free = np.stack([(m != q0) & (m != q1) for m in targets])  # (4, n_states)
    n_free = free.sum(axis=0)
    move_probability = np.where(n_free > 0, (1.0 - stay_probability) / np.maximum(n_free, 1), 0.0)
    rows = [source]
    cols = [source]
    data = [stay_probability + np.where(n_free == 0, 1.0 - stay_probability, 0.0)]
    for k, m in enumerate(targets):
        ok = free[k]
        rows.append(source[ok])
        cols.append(index_of[rules.relative_cell(q0[ok], m, grid_size), rules.relative_cell(q1[ok], m, grid_size)])
        data.append(move_probability[ok])
    matrix = sp.csr_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(n_states, n_states))
    matrix.eliminate_zeros()
    return matrix


def relocation_matrix(r0, r1, n_cells):
    """CSR ``(2 * n_cells - 1, n_states)``: the configuration before the prey's move after a relocation.

    Row 0, a collision: ``rules.random_cell`` places predator_0 uniformly on a cell other
    than the prey's, then predator_1 on a cell other than the prey's and predator_0's, so
    the pair is uniform over all states. Row ``c``: predator_0 uniform over the cells other
    than the prey's and ``c``, predator_1 at ``c``; row ``n_cells - 1 + c``: the same with
    the predators exchanged. State ``i`` has relative cells ``(r0[i], r1[i])``.
    """
    n_states = len(r0)
    rows = np.concatenate([np.zeros(n_states, dtype=np.int64), r1, n_cells - 1 + r0])
    cols = np.concatenate([np.arange(n_states)] * 3)
    data = np.concatenate([np.full(n_states, 1.0 / n_states), np.full(2 * n_states, 1.0 / (n_cells - 2))])
    return sp.csr_matrix((data, (rows, cols)), shape=(2 * n_cells - 1, n_states))
