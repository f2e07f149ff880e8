"""Where the predators must coordinate: the paper's predicate on the global state, for two
predators and for every pair of ``n``, and the pair (group) contexts a factored learner keys
its small tables on.

A global state is ``[dx_0, dy_0, dx_1, dy_1, ...]``: each predator's position relative to
the prey, as returned by ``env.state()``. ``grid_size`` must be the env's (a learner calls
these with the state alone, so on another grid pass it, e.g. with ``functools.partial``).
"""

import functools
from itertools import combinations
from numbers import Integral

import numpy as np
from numba.extending import register_jitable

from pursuit_env import rules


def _relative_cells(state, grid_size):
    """The predators' relative cells ``dy * grid_size + dx`` (prey at cell 0), as ints; a
    ValueError naming the problem unless ``state`` is a state of at least two predators on
    this grid (integer coordinates in ``[0, grid_size)``, no two predators on one cell; one
    on the prey's cell, as after a capture, is allowed)."""
    grid_size = rules.checked_grid_size(grid_size)
    values = list(state) if np.ndim(state) == 1 else None
    if values is None or len(values) < 4 or len(values) % 2 or not all(
            isinstance(v, Integral) and not isinstance(v, (bool, np.bool_)) and 0 <= v < grid_size for v in values):
        raise ValueError(f"a state is [dx_0, dy_0, dx_1, dy_1, ...] of at least two predators, integers in "
                         f"[0, {grid_size}), got {state!r}")
    cells = [int(values[2 * i + 1]) * grid_size + int(values[2 * i]) for i in range(len(values) // 2)]
    if len(set(cells)) != len(cells):
        raise ValueError(f"two predators on one cell is no state: {state!r}")
    return cells


def _close(a, b, distance, grid_size):
    """The paper's predicate for two predators at relative cells ``a`` and ``b`` (the engine
    reads it from a table of every ``(a, b)``, :func:`pursuit_env.model._close_table`)."""
    if rules.distance(a, b, grid_size) <= distance:
        return True
    return rules.distance(a, 0, grid_size) <= distance and rules.distance(b, 0, grid_size) <= distance


def close_to_coordinate(state, distance=2, grid_size=10):
    """The paper's coordination predicate (section 4), for a two-predator state.

    ``state`` is ``[dx_0, dy_0, dx_1, dy_1]``. Coordinated iff the two predators are within
    toroidal Manhattan ``distance`` of each other, or both are within ``distance`` of the
    prey. On the default 10x10 grid with ``distance=2`` it marks 1,248 of the 9,702 states.
    For ``n`` predators see :func:`coordinating_pairs`.

    Returns a Python ``bool``.
    """
    cells = _relative_cells(state, grid_size)
    if len(cells) != 2:
        raise ValueError(f"close_to_coordinate takes a two-predator state [dx_0, dy_0, dx_1, dy_1], got {len(cells)}"
                         f" predators' (for n predators: coordinating_pairs)")
    return _close(cells[0], cells[1], distance, grid_size)


def coordinating_pairs(state, distance=2, grid_size=10):
    """The paper's predicate applied to every pair of predators of an ``n``-predator state.

    Returns the list of pairs ``(i, j)``, ``i < j`` in lexicographic order, that are within
    ``distance`` of each other or both within ``distance`` of the prey. For two predators it
    is ``[(0, 1)]`` exactly when :func:`close_to_coordinate` holds, else ``[]``.
    """
    cells = _relative_cells(state, grid_size)
    return [(i, j) for i, j in combinations(range(len(cells)), 2) if _close(cells[i], cells[j], distance, grid_size)]


def n_group_states(group_size, grid_size=10):
    """Number of sub-states of a group of ``group_size`` predators: ``(N - 1)(N - 2)...(N - k)``,
    ``N = grid_size**2``; ``(N - 1)(N - 2)`` for a pair (9,702 on 10x10, whatever ``n`` is)."""
    return rules.n_states_of(grid_size, group_size)


def group_context(state, group, grid_size=10):
    """A group's own sub-state and its index, for a factored learner's per-group tables.

    ``group``: predator indices (a pair ``(i, j)``, or more), in the order wanted. Returns
    ``(sub_state, index)``: ``sub_state`` the group's relative positions, int64 ``(2 k,)``
    ``[dx_i, dy_i, dx_j, dy_j, ...]`` (for a pair of a two-predator game, the global state
    itself), and ``index`` in ``0 .. n_group_states(k) - 1``, the two-predator
    ``state_index`` of that sub-state for a pair (``rules.relative_cells_index``). Raises
    ``ValueError`` for a group with a repeated or unknown predator, or a sub-state with a
    predator on the prey (after a capture: no index).
    """
    cells = _relative_cells(state, grid_size)
    group = list(group)
    integers = all(isinstance(i, Integral) and not isinstance(i, (bool, np.bool_)) for i in group)
    if not group or not integers or len(set(group)) < len(group) or not all(0 <= i < len(cells) for i in group):
        raise ValueError(f"group must list distinct predator indices in [0, {len(cells)}), got {tuple(group)!r}")
    group = [int(i) for i in group]
    relative = [cells[i] for i in group]
    if 0 in relative:
        raise ValueError(f"no group context with a predator on the prey (after a capture): state {state!r}")
    sub_state = np.array([v for r in relative for v in (r % grid_size, r // grid_size)], dtype=np.int64)
    cells = np.array([0, *cells], dtype=np.int64)
    members = np.array(group, dtype=np.int64)
    return sub_state, group_cells_index(cells, members, len(members), _identity(grid_size), grid_size * grid_size)


@register_jitable
def group_cells_index(cells, members, size, relative, n_cells):
    """:func:`pursuit_env.rules.relative_cells_index` of the sub-state
    ``[prey, predator_{members[0]}, ..., predator_{members[size - 1]}]`` of
    ``cells = [prey, predator_0, ...]`` (int64 arrays; ``relative[prey, cell]`` the relative
    cell), without building it: the group's context index, in ``0 .. n_group_states(size) - 1``.
    :func:`group_context` and the compiled model's ``context_index`` both call it."""
    prey = cells[0]
    index = 0
    for i in range(size):
        r = relative[prey, cells[1 + members[i]]]
        rank = r - 1
        for j in range(i):
            if relative[prey, cells[1 + members[j]]] < r:
                rank -= 1
        index = index * (n_cells - 1 - i) + rank
    return index


class GroupContexts:
    """The exact contexts of ``sparse_learners.CoordinationGraphLearners`` for the
    ``n``-predator game with pair coordination (:func:`coordinating_pairs`).

    ``groups``: every pair ``(i, j)``, ``i < j``, or none with ``pairs=False`` (independent
    learners: the learner then allocates the single predators' tables only). Each group is
    keyed by its own predators' positions relative to the prey (:func:`group_context`: 9,702
    contexts for a pair, 99 for a single predator on 10x10), or, with ``whole_state=True``,
    every group by the global state (``n_group_states(n)`` contexts each; for two predators the
    tables of ``SparseTabularLearners``). The env's compiled model offers the compiled twin of
    all four (``coordination_graph`` in :mod:`pursuit_env.model`), so the engine can run them.
    """

    def __init__(self, n_predators, grid_size=10, *, whole_state=False, pairs=True):
        if isinstance(n_predators, bool) or not isinstance(n_predators, Integral) or n_predators < 2:
            raise ValueError(f"n_predators must be an integer >= 2, got {n_predators!r}")
        self.n_predators, self.grid_size = int(n_predators), rules.checked_grid_size(grid_size)
        self.whole_state = bool(whole_state)
        self.pairs = bool(pairs)
        self.groups = list(combinations(range(self.n_predators), 2)) if self.pairs else []

    def _members(self, group):
        """The predators ``group``'s context is made of; a ValueError unless ``group`` is a
        single predator or one of :attr:`groups`, ascending (the learner's groups)."""
        group = tuple(group)
        integers = all(isinstance(i, Integral) and not isinstance(i, (bool, np.bool_)) for i in group)
        if not integers or (group not in self.groups and not (len(group) == 1 and group[0] in range(self.n_predators))):
            pairs = " or a pair (i, j), i < j," if self.pairs else " (these contexts have no pairs: pairs=False)"
            raise ValueError(f"group must be a predator (i,){pairs} of {self.n_predators}, got {group!r}")
        return tuple(range(self.n_predators)) if self.whole_state else group

    def count(self, group):
        """Number of contexts of ``group``."""
        return n_group_states(len(self._members(group)), self.grid_size)

    def index(self, state, group):
        """Context index of ``group`` in ``state`` (``[dx_0, dy_0, ...]`` of ``n_predators``)."""
        if np.ndim(state) != 1 or len(state) != 2 * self.n_predators:
            raise ValueError(f"a state of {self.n_predators} predators has {2 * self.n_predators} coordinates, got"
                             f" {state!r}")
        return group_context(state, self._members(group), self.grid_size)[1]

    def __eq__(self, other):
        return isinstance(other, GroupContexts) and self._fields() == other._fields()

    def __hash__(self):
        return hash(self._fields())

    def _fields(self):
        return self.n_predators, self.grid_size, self.whole_state, self.pairs

    def __repr__(self):
        return (f"GroupContexts({self.n_predators}, grid_size={self.grid_size}, whole_state={self.whole_state},"
                f" pairs={self.pairs})")


@functools.cache
def _identity(grid_size):
    """``table[0, cell] = cell``: the relative-cell table of a prey on cell 0."""
    return np.arange(grid_size * grid_size, dtype=np.int64)[None, :]
