"""PettingZoo module convention for the predator-prey game, version 0.

``parallel_env(**kwargs)`` returns the ParallelEnv, ``raw_env(**kwargs)`` its AEC
conversion, and ``env(**kwargs)`` the AEC env with PettingZoo's standard wrappers.
The game is documented in :mod:`pursuit_env.env` and ``docs/rules.md``.
"""

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from pursuit_env.env import PredatorPreyEnv, _validated_action


def parallel_env(**kwargs):
    """The ParallelEnv (:class:`pursuit_env.env.PredatorPreyEnv`)."""
    return PredatorPreyEnv(**kwargs)


class CheckedParallelToAEC(parallel_to_aec_wrapper):
    """PettingZoo's parallel-to-AEC conversion, checking each agent's action at its own step
    (the ParallelEnv's check). The conversion alone stores an action until the last agent
    acts: a bad one was refused only then, naming the wrong agent, and stayed stored, so every
    later step failed until ``reset``. Now it raises when given and changes nothing."""

    def step(self, action):
        agent = self.agent_selection
        if not (self.terminations[agent] or self.truncations[agent]):  # a dead agent's step takes None
            _validated_action(agent, action)
        super().step(action)


def raw_env(**kwargs):
    """The game as an unwrapped AEC env (:class:`CheckedParallelToAEC`)."""
    return CheckedParallelToAEC(parallel_env(**kwargs))


def wrap_aec(aec):
    """PettingZoo's standard wrappers, as its own envs use them: bounds-checked actions, enforced order."""
    return wrappers.OrderEnforcingWrapper(wrappers.AssertOutOfBoundsWrapper(aec))


def env(**kwargs):
    """The AEC env, wrapped as PettingZoo wraps its own (:func:`wrap_aec`)."""
    return wrap_aec(raw_env(**kwargs))
