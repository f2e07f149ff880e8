"""A Gymnasium single-agent view of the game, for a central controller.

The controller picks the joint action ``MultiDiscrete([5] * n_predators)`` (``[a_0, a_1, ...]``),
observes the global state (the ParallelEnv's ``state()``), and receives the global
reward (sum of the predators' local rewards). The game itself is a wrapped
:class:`pursuit_env.env.PredatorPreyEnv`, so both views play by the same rules.
"""

import gymnasium
import numpy as np
from gymnasium import spaces

from pursuit_env.env import PredatorPreyEnv


class PredatorPreyJointEnv(gymnasium.Env):
    """Registered as ``pursuit_env/PredatorPreyJoint-v0``. Takes the ParallelEnv's arguments.

    ``info`` carries ``"event"`` and ``"global_reward"`` (as in the ParallelEnv's infos) and
    ``"local_reward_<agent>"`` for each predator: numbers only, the same keys from ``reset`` on.
    """

    metadata = {"render_modes": PredatorPreyEnv.metadata["render_modes"], "render_fps": PredatorPreyEnv.metadata["render_fps"]}

    def __init__(self, **kwargs):
        self.game = PredatorPreyEnv(**kwargs)
        self.render_mode = self.game.render_mode
        self.observation_space = self.game.state_space
        self.action_space = spaces.MultiDiscrete([self.game.action_space(a).n for a in self.game.possible_agents], dtype=np.int64)

    def reset(self, *, seed=None, options=None):
        self.game._validated_reset(options)  # reject bad options before reseeding
        super().reset(seed=seed)
        self._share_generator()
        _, infos = self.game.reset(options=options)
        return self.game.state(), self._info(infos, dict.fromkeys(self.game.possible_agents, 0.0))

    @property
    def np_random(self):
        """Gymnasium's generator, which the game draws from (one stream; setting it sets the game's too)."""
        return gymnasium.Env.np_random.fget(self)

    @np_random.setter
    def np_random(self, value):
        gymnasium.Env.np_random.fset(self, value)
        self._share_generator()

    def _share_generator(self):
        """Hand this view's generator and its seed to the game: Gymnasium's seeding drives it."""
        self.game.np_random = self.np_random
        self.game.np_random_seed = getattr(self, "np_random_seed", -1)  # Gymnasium < 1.0 keeps no seed

    def step(self, action):
        # The elements go to the ParallelEnv as they are, which checks each (a list's bool is
        # rejected there; numpy would have made ``[True, 4]`` an int array).
        n = len(self.game.possible_agents)
        elements = action.tolist() if isinstance(action, np.ndarray) and action.ndim == 1 else action
        if not isinstance(elements, (list, tuple)) or len(elements) != n:
            raise ValueError(f"joint action must have shape ({n},), got {action!r}")
        _, rewards, terminations, truncations, infos = self.game.step(dict(zip(self.game.possible_agents, elements)))
        agent = self.game.possible_agents[0]
        info = self._info(infos, rewards)
        return self.game.state(), info["global_reward"], terminations[agent], truncations[agent], info

    def _info(self, infos, rewards):
        info = dict(infos[self.game.possible_agents[0]])
        info.update({f"local_reward_{agent}": rewards[agent] for agent in self.game.possible_agents})
        return info

    def render(self):
        return self.game.render()

    def close(self):
        self.game.close()
