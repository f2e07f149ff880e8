"""SuperSuit 3.11 + Stable-Baselines3 PPO: the ParallelEnv as a vector env (docs/integrations.md)."""

import numpy as np
import pytest

ss = pytest.importorskip("supersuit", reason="SuperSuit not installed (make test-integrations installs it)")
sb3 = pytest.importorskip("stable_baselines3", reason="stable-baselines3 not installed (make test-integrations installs it)")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor  # noqa: E402

from integ_helpers import MAX_CYCLES, assert_finite  # noqa: E402
from pursuit_env import predator_prey_v0  # noqa: E402

N_COPIES = 4  # copies of the game; each predator is one vector-env slot, so 8 slots
TIMESTEPS = 2048


@pytest.fixture(autouse=True)
def sb3_log_dir(tmp_path, monkeypatch):
    """SB3's logger makes a folder per learn() (in /tmp unless $SB3_LOGDIR says where): pytest's temporary one."""
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path))


def vec_env(env):
    """The documented path: one slot per agent, copies concatenated, SB3's VecMonitor for episode returns."""
    env = ss.pettingzoo_env_to_vec_env_v1(env)
    env = ss.concat_vec_envs_v1(env, N_COPIES, num_cpus=0, base_class="stable_baselines3")
    return VecMonitor(env)


def train(env):
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=256, n_epochs=2, policy_kwargs={"net_arch": [32, 32]})
    model.learn(total_timesteps=TIMESTEPS)
    return model


def assert_trained(model, max_length=MAX_CYCLES):
    assert model.num_timesteps >= TIMESTEPS
    losses = {key: value for key, value in model.logger.name_to_value.items() if key.endswith("loss")}
    assert {"train/loss", "train/value_loss", "train/policy_gradient_loss"} <= set(losses)
    assert_finite("losses", losses)
    assert model.logger.name_to_value["train/n_updates"] > 0
    # Episodes of MAX_CYCLES steps at most: 256 steps per slot end at least two per slot.
    episodes = list(model.ep_info_buffer)
    assert len(episodes) >= 2 * 2 * N_COPIES
    assert all(1 <= episode["l"] <= max_length for episode in episodes)
    assert_finite("episode returns", [episode["r"] for episode in episodes])


def test_ppo_trains_on_the_default_multidiscrete_observations():
    env = vec_env(predator_prey_v0.parallel_env(max_cycles=MAX_CYCLES))
    assert env.num_envs == 2 * N_COPIES
    model = train(env)
    assert_trained(model)
    env.close()


def test_dtype_flatten_and_black_death_wrap_the_box_format_and_ppo_trains():
    env = predator_prey_v0.parallel_env(max_cycles=MAX_CYCLES, observation_format="box")
    env = ss.black_death_v3(ss.flatten_v0(ss.dtype_v0(env, np.float32)))
    observations, infos = env.reset(seed=0)
    for agent, observation in observations.items():
        assert observation.dtype == np.float32 and observation.shape == (4,)
        assert env.observation_space(agent).contains(observation)
    venv = vec_env(env)
    model = train(venv)
    # black_death_v3 keeps the agents one more step after they are done (all at once here:
    # a capture or the truncation ends both), with zero observations and reward.
    assert_trained(model, max_length=MAX_CYCLES + 1)
    venv.close()


# -- what docs/integrations.md says does not work, kept true --

def test_sb3_cannot_seed_supersuits_vector_env():
    env = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(predator_prey_v0.parallel_env()), 1, num_cpus=0,
                                base_class="stable_baselines3")
    with pytest.raises(AttributeError, match="'ConcatVecEnv' object has no attribute 'seed'"):
        PPO("MlpPolicy", env, seed=0)
    env.close()


@pytest.mark.parametrize("wrap, message", [
    (lambda env: ss.dtype_v0(env, np.float32), "'MultiDiscrete' object has no attribute 'low'"),
    (lambda env: ss.flatten_v0(env), "'MultiDiscrete' object has no attribute 'low'"),
    (ss.black_death_v3, "black death must be Box spaces"),
])
def test_supersuits_box_wrappers_refuse_the_default_format(wrap, message):
    with pytest.raises((AttributeError, AssertionError, ValueError), match=message):
        wrap(predator_prey_v0.parallel_env()).reset(seed=0)


def test_black_death_keeps_both_predators_one_step_past_the_truncation():
    """On the documented stack, staying predators (no capture, no collision) play episodes of
    max_cycles steps and one more of black death, with zero rewards."""
    env = predator_prey_v0.parallel_env(max_cycles=5, observation_format="box")
    venv = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(ss.flatten_v0(ss.dtype_v0(env, np.float32))))
    venv.reset(seed=0)
    lengths, rewards, length = [], [], 0
    for _ in range(24):
        _, reward, terminated, truncated, _ = venv.step(np.zeros(2, dtype=np.int64))
        length += 1
        rewards.append(reward.tolist())
        if (terminated | truncated).all():
            lengths.append(length)
            length = 0
    assert lengths == [6, 6, 6, 6]
    assert rewards == ([[-1.0, -1.0]] * 5 + [[0.0, 0.0]]) * 4
    venv.close()


def test_black_death_alone_steps_the_env_past_its_end():
    env = ss.black_death_v3(predator_prey_v0.parallel_env(max_cycles=2, observation_format="box"))
    env.reset(seed=0)
    for _ in range(2):
        env.step({agent: 0 for agent in env.agents})
    with pytest.raises(RuntimeError, match="step\\(\\) called with no live agents"):
        env.step({agent: 0 for agent in env.agents})
