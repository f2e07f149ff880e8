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
"""

import functools

import numpy as np

from pursuit_env import rules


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


def _step_towards(cell, distance, blocked_a, blocked_b, grid_size):
    """A move that brings ``cell`` one step closer (by ``distance``) without entering the
    prey's cell 0 or the blocked cells; ``STAY`` when none does (or already there)."""
    if distance[cell] == 0:
        return rules.STAY
    for action in range(1, rules.N_ACTIONS):
        nxt = rules.move(cell, action, grid_size)
        if nxt != 0 and nxt != blocked_a and nxt != blocked_b and distance[nxt] == distance[cell] - 1:
            return action
    return rules.STAY


def manual_policy(state, grid_size=10):
    """The manual policy's joint action ``(a_0, a_1)`` for a global state ``[dx_0, dy_0, dx_1, dy_1]``."""
    dx0, dy0, dx1, dy1 = (int(v) for v in state)
    c0 = dy0 * grid_size + dx0
    c1 = dy1 * grid_size + dx1
    targets, distance = _walking_distances(grid_size)
    adjacent0 = c0 in targets
    adjacent1 = c1 in targets
    if adjacent0 and adjacent1:
        # Social convention: predator_0 moves onto the prey, predator_1 (adjacent) stays.
        to_prey = next(a for a in range(1, rules.N_ACTIONS) if rules.move(c0, a, grid_size) == 0)
        return to_prey, rules.STAY
    best = None
    for k0 in range(4):
        for k1 in range(4):
            if k0 != k1:
                total = distance[k0][c0] + distance[k1][c1]
                if best is None or total < best[0]:
                    best = (total, k0, k1)
    _, k0, k1 = best
    a0 = _step_towards(c0, distance[k0], c1, c1, grid_size)
    next0 = rules.move(c0, a0, grid_size)
    a1 = _step_towards(c1, distance[k1], c0, next0, grid_size)
    return a0, a1


def manual_policy_table(env):
    """The manual policy for every state of ``env``: int64 ``(n_states, 2)``, row ``s`` the
    joint action in state ``env.state_from_index(s)``."""
    return np.array(
        [manual_policy(env.state_from_index(s), env.grid_size) for s in range(env.n_states)], dtype=np.int64
    )
