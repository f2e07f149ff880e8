"""PettingZoo module convention for the predator-prey game, version 0.

``parallel_env(**kwargs)`` returns the ParallelEnv, ``raw_env(**kwargs)`` its AEC
conversion, and ``env(**kwargs)`` the AEC env with PettingZoo's standard wrappers.
The game is documented in :mod:`pursuit_env.env` and ``docs/rules.md``.
"""

from pettingzoo.utils import parallel_to_aec, wrappers

from pursuit_env.env import PredatorPreyEnv


def parallel_env(**kwargs):
    """The ParallelEnv (:class:`pursuit_env.env.PredatorPreyEnv`)."""
    return PredatorPreyEnv(**kwargs)


def raw_env(**kwargs):
    """The game as an unwrapped AEC env (PettingZoo's parallel-to-AEC conversion)."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs):
    """The AEC env wrapped as PettingZoo wraps its own: order enforcing, bounds-checked actions."""
    aec = raw_env(**kwargs)
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    aec = wrappers.OrderEnforcingWrapper(aec)
    return aec
