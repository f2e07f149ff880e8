"""Where the predators must coordinate: the paper's predicate on the global state."""

from pursuit_env import rules


def close_to_coordinate(state, distance=2, grid_size=10):
    """The paper's coordination predicate (section 4).

    ``state`` is the global state ``[dx_0, dy_0, dx_1, dy_1]`` (predator positions
    relative to the prey, as returned by ``env.state()``). Coordinated iff the two
    predators are within toroidal Manhattan ``distance`` of each other, or both are
    within ``distance`` of the prey. On the default 10x10 grid with ``distance=2`` it
    marks 1,248 of the 9,702 states.

    ``grid_size`` must be the env's: a learner calls the predicate with the state alone,
    so on another grid pass e.g. ``lambda s: close_to_coordinate(s, grid_size=env.grid_size)``.

    Returns a Python ``bool``.
    """
    dx0, dy0, dx1, dy1 = (int(v) for v in state)
    c0 = dy0 * grid_size + dx0
    c1 = dy1 * grid_size + dx1
    if rules.distance(c0, c1, grid_size) <= distance:
        return True
    return rules.distance(c0, 0, grid_size) <= distance and rules.distance(c1, 0, grid_size) <= distance

