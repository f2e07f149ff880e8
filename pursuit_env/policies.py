"""Hand-made policies for the pursuit game.

:func:`manual_policy` is the paper's manual policy (section 4): each predator approaches the
prey, then follows it until the other predator is next to the prey too; then, by social
convention, ``predator_0`` moves onto the prey and ``predator_1`` stays, which captures it.

Two predators aiming at the same neighbour cell of the prey block each other, so the
predators aim at *different* neighbour cells: the pair of cells with the least total
distance (ties: the first pair in the order up, down, left, right). Distances are walking
distances on the torus around the prey's cell (breadth-first search), so a predator never
has to step onto the prey to reach its cell. A predator never moves onto the prey (except to
capture) and never into the other predator's current or next cell, so the policy causes
no failed capture and no collision.

For ``n`` predators the same rules, generalised: up to four predators head for distinct
neighbour cells of the prey (with more than four, the four with the least total distance do,
and the others wait where they are); once ``1 + capture_support`` predators are next to the
prey, the first of them in agent order moves onto it and every other predator stays. The
predators decide in agent order, each moving only into a cell that no predator occupies and
no earlier predator moves into, so no two destinations meet: still no collision and no
failed capture, and for two predators exactly the paper-game policy above.

Known limit: with ``capture_support=3`` (all four neighbours needed) the three predators
already next to the prey leave it one free side, and the prey, fleeing through it, can draw
the formation along a row while the fourth predator, behind it, never gets past them: the
policy may then not capture at all. With ``capture_support`` up to 2 every tested episode
captures (``tests/pursuit_env/test_npred_env.py``).
"""

import functools
import itertools

import numpy as np

from pursuit_env import rules
from pursuit_env.coordination import _relative_cells


@functools.lru_cache(maxsize=8)
def _walking_distances(grid_size):
    """``(targets, distance)``: the prey's 4 neighbour cells (relative frame, prey at cell 0)
    and ``distance[k][cell]``, the fewest moves from ``cell`` to ``targets[k]`` avoiding cell 0."""
    n_cells = grid_size * grid_size
    targets = tuple(rules.move(0, action, grid_size) for action in (rules.UP, rules.DOWN, rules.LEFT, rules.RIGHT))
    distance = []
    for target in targets:
        d = [-1] * n_cells
        d[target] = 0
        frontier = [target]
        while frontier:
            following = []
            for cell in frontier:
                for action in range(1, rules.N_ACTIONS):
                    nxt = rules.move(cell, action, grid_size)
                    if nxt != 0 and d[nxt] < 0:
                        d[nxt] = d[cell] + 1
                        following.append(nxt)
            frontier = following
        distance.append(tuple(d))
    return targets, tuple(distance)


def _step_towards(cell, distance, blocked, grid_size):
    """A move that brings ``cell`` one step closer (by ``distance``) without entering the
    prey's cell 0 or a cell of ``blocked``; ``STAY`` when none does (or already there)."""
    if distance[cell] == 0:
        return rules.STAY
    for action in range(1, rules.N_ACTIONS):
        nxt = rules.move(cell, action, grid_size)
        if nxt != 0 and nxt not in blocked and distance[nxt] == distance[cell] - 1:
            return action
    return rules.STAY


def manual_policy(state, grid_size=10, capture_support=1):
    """The manual policy's joint action ``(a_0, ..., a_{n-1})`` for a global state
    ``[dx_0, dy_0, dx_1, dy_1, ...]`` of any number of predators (see the module docstring).

    ``capture_support`` must be the env's: the policy captures once ``1 + capture_support``
    predators stand next to the prey.
    """
    cells = _relative_cells(state, grid_size)
    n = len(cells)
    if 0 in cells:
        raise ValueError(f"a predator is on the prey (the episode has ended): no action in {state!r}")
    capture_support = rules.checked_capture_support(capture_support, n)
    targets, distance = _walking_distances(grid_size)
    adjacent = [i for i, cell in enumerate(cells) if cell in targets]
    actions = [rules.STAY] * n
    if len(adjacent) >= 1 + capture_support:
        # Social convention: the first adjacent predator moves onto the prey, everyone else stays.
        mover = adjacent[0]
        actions[mover] = next(a for a in range(1, rules.N_ACTIONS) if rules.move(cells[mover], a, grid_size) == 0)
        return tuple(actions)
    goal = _assignment(cells, distance)
    taken = set(cells)  # never into another predator's cell (even one it leaves), nor into a cell claimed before
    for i, cell in enumerate(cells):
        if goal[i] is None:
            continue  # an idle predator (more than four): it waits where it is
        actions[i] = _step_towards(cell, distance[goal[i]], taken, grid_size)
        taken.add(rules.move(cell, actions[i], grid_size))
    return tuple(actions)


def _assignment(cells, distance):
    """``goal[i]``: the prey's neighbour (index into the targets) predator ``i`` heads for, or None.

    Distinct neighbours, with the least total walking distance: every predator gets one when
    there are at most four (ties: the first assignment in the order up, down, left, right of
    ``predator_0``'s, then ``predator_1``'s, ...), else the four predators with the least total
    (ties: the first in agent order).
    """
    n = len(cells)
    best = None
    if n <= 4:
        for chosen in itertools.permutations(range(4), n):
            total = sum(distance[k][cell] for k, cell in zip(chosen, cells))
            if best is None or total < best[0]:
                best = (total, chosen)
        return list(best[1])
    for hunters in itertools.permutations(range(n), 4):  # hunters[k] heads for target k
        total = sum(distance[k][cells[i]] for k, i in enumerate(hunters))
        if best is None or total < best[0]:
            best = (total, hunters)
    goal = [None] * n
    for k, i in enumerate(best[1]):
        goal[i] = k
    return goal


def manual_policy_table(env):
    """The manual policy for every state of ``env`` (an env with the exact state protocol):
    int64 ``(n_states, n_predators)``, row ``s`` the joint action in state ``env.state_from_index(s)``."""
    return np.array(
        [manual_policy(env.state_from_index(s), env.grid_size, env.capture_support) for s in range(env.n_states)],
        dtype=np.int64,
    )
