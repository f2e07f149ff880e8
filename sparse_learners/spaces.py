"""Turning observations and states into table keys, and reading action spaces."""

from gymnasium import spaces


def key_encoder(space, what):
    """A function mapping elements of ``space`` to hashable keys (tuples of ints).

    Supports ``Discrete``, ``MultiDiscrete`` and ``Tuple`` of them; anything else raises
    a ``TypeError`` naming ``what`` and the space (pass an explicit encoder instead).
    """
    if isinstance(space, spaces.Discrete):
        return lambda x: (int(x),)
    if isinstance(space, spaces.MultiDiscrete):
        return lambda x: tuple(x.ravel().tolist()) if hasattr(x, "ravel") else tuple(int(v) for v in x)
    if isinstance(space, spaces.Tuple):
        parts = [key_encoder(sub, what) for sub in space.spaces]
        return lambda x: tuple(v for part, sub in zip(parts, x) for v in part(sub))
    raise TypeError(
        f"{what} space {space!r} is not Discrete, MultiDiscrete or a Tuple of them; "
        f"pass an explicit encoder returning a tuple of ints"
    )


def action_counts(env, agents):
    """``(n_actions, starts)``: each agent's number of actions and its Discrete ``start``."""
    counts, starts = [], []
    for agent in agents:
        space = env.action_space(agent)
        if not isinstance(space, spaces.Discrete):
            raise TypeError(f"action space of {agent} is {space!r}; tabular learners need Discrete action spaces")
        counts.append(int(space.n))
        starts.append(int(space.start))
    return counts, starts
