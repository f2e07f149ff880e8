"""Turning observations and states into table keys, and reading action spaces."""

import functools
import warnings
from numbers import Integral

import numpy as np
from gymnasium import spaces


def key_encoder(space, what):
    """A function mapping elements of ``space`` to hashable keys (tuples of ints).

    Supports ``Discrete``, ``MultiDiscrete``, ``MultiBinary``, ``Box`` of an integer dtype
    and ``Tuple`` of them; anything else (a ``Box`` of floats, ``Dict``, ...) raises a
    ``TypeError`` naming ``what``, the space and the fixes. A ``Discrete`` value must be an
    integer (a Python or numpy integer, not a bool) of the space, else ``TypeError`` or
    ``ValueError``; an array is keyed on its integers flattened in order (an array of
    another dtype than integer or bool, or a sequence holding a non-integer: ``TypeError``).
    """
    return encoder_of(key_spec(space, what))


def key_spec(space, what):
    """How :func:`key_encoder` keys ``space``, as JSON a learner archive can hold (so that
    ``load`` rebuilds the same encoder without the env): ``["discrete", start, n]``,
    ``["array"]`` or ``["tuple", [spec, ...]]``. Raises as :func:`key_encoder`."""
    if isinstance(space, spaces.Discrete):
        return ["discrete", int(space.start), int(space.n)]
    if isinstance(space, (spaces.MultiDiscrete, spaces.MultiBinary)) or (
            isinstance(space, spaces.Box) and space.dtype.kind in "iu"):
        return ["array"]
    if isinstance(space, spaces.Tuple):
        return ["tuple", [key_spec(sub, what) for sub in space.spaces]]
    kind = "a Box of floats, not discrete" if isinstance(space, spaces.Box) else "not supported"
    raise TypeError(
        f"{what} space {space!r} is {kind}: tabular learners key their tables on Discrete, MultiDiscrete, "
        f"MultiBinary or integer Box spaces (or Tuples of them); use the env's discrete observation format if it has one, or pass "
        f"an encoder returning a tuple of ints (state_encoder=, or observation_encoders= per agent)"
    )


def encoder_of(spec):
    """The encoder of a :func:`key_spec`; ``ValueError`` on anything else (a corrupt archive's)."""
    if spec[:1] == ["discrete"] and len(spec) == 3 and all(isinstance(v, int) for v in spec[1:]):
        return functools.partial(_discrete_key, spec[1], spec[1] + spec[2])
    if spec == ["array"]:
        return _array_key
    if spec[:1] == ["tuple"] and len(spec) == 2 and isinstance(spec[1], list):
        return concatenated([encoder_of(sub) for sub in spec[1]])
    raise ValueError(f"not a key spec: {spec!r}")


def concatenated(parts):
    """The encoder of a sequence whose ``i``-th element ``parts[i]`` encodes: their keys, joined."""
    return functools.partial(_concatenated_key, tuple(parts))


def _concatenated_key(parts, x):
    return tuple(v for part, sub in zip(parts, x) for v in part(sub))


def _discrete_key(low, high, x):
    """``(x,)`` for an integer ``low <= x < high`` (a 0-d integer array is one)."""
    if np.ndim(x) != 0:  # older numpy takes int() of a one-element array (deprecated since 1.25)
        raise TypeError(f"a Discrete value is a scalar, got an array of shape {np.shape(x)}")
    if isinstance(x, np.ndarray):
        x = x[()]
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, Integral):
        raise TypeError(f"a Discrete value is an integer, got {x!r}")
    if not low <= x < high:
        raise ValueError(f"{x!r} is not in the Discrete space's {low} .. {high - 1}")
    return (int(x),)


def _array_key(x):
    """The integers of an integer (or bool) array, or of a sequence of integers, flattened in
    order; a float among them is refused rather than truncated onto another value's row."""
    if isinstance(x, np.ndarray):
        if x.dtype.kind not in "iub":
            raise TypeError(f"an array key holds integers, got an array of dtype {x.dtype}")
        return tuple(x.ravel().tolist())
    values = tuple(x)
    if not all(isinstance(v, Integral) for v in values):
        raise TypeError(f"an array key holds integers, got {x!r}")
    return tuple(int(v) for v in values)


def has_state(env):
    """Whether ``env`` offers a global ``state()``, i.e. has a ``state_space`` (itself or unwrapped)."""
    return getattr(env, "state_space", None) is not None or getattr(env.unwrapped, "state_space", None) is not None


def wrapped_refusal(env):
    """Why the engine does not run ``env``, if it is a wrapper (else ``None``): the engine runs
    ``env.unwrapped.compiled_model()``, which would skip a wrapper's changes (rewards,
    actions, observations), so it runs unwrapped envs only."""
    if env is env.unwrapped:
        return None
    return (f"the engine runs env.unwrapped's compiled model, which would skip the wrapper {type(env).__name__};"
            " pass env.unwrapped to use it")


def warn_generic_loop(reason):
    """Say that ``backend="auto"`` runs the generic loop although the env has a compiled model."""
    warnings.warn(f'backend="auto" runs the generic loop (much slower): {reason}', UserWarning, stacklevel=4)


def parallel_env_checked(env):
    """``env``, or a TypeError if it is no PettingZoo env, or an AEC env (naming PettingZoo's conversion)."""
    if not (hasattr(env, "possible_agents") and hasattr(env, "action_space") and hasattr(env, "unwrapped")):
        raise TypeError(f"these learners need a PettingZoo ParallelEnv (possible_agents, action_space(agent), step, "
                        f"reset), got {type(env).__name__}")
    if hasattr(env, "agent_iter") and hasattr(env, "last"):
        name = getattr(env, "metadata", {}).get("name") or type(env).__name__
        parallelizable = getattr(env, "metadata", {}).get("is_parallelizable", False)
        hint = ("it declares is_parallelizable" if parallelizable else
                "it does not declare is_parallelizable, so its turns may not convert to simultaneous moves")
        raise TypeError(f"{name} is an AEC env (agents act in turn); these learners need a ParallelEnv: pass "
                        f"pettingzoo.utils.conversions.aec_to_parallel(env) ({hint}), or the game's own "
                        f"ParallelEnv if it has one (the compiled engine runs unwrapped envs only)")
    return env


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
