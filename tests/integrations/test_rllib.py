"""Ray RLlib (new API stack): PPO on ParallelPettingZooEnv, one policy per predator, one train() iteration."""

import math

import pytest

pytest.importorskip("torch", reason="torch not installed (make test-integrations installs it)")
pytest.importorskip("ray.rllib", reason="ray[rllib] not installed (make test-integrations installs it)")

import ray  # noqa: E402
from ray.rllib.algorithms.ppo import PPOConfig  # noqa: E402
from ray.rllib.connectors.env_to_module import FlattenObservations  # noqa: E402
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv  # noqa: E402
from ray.tune.registry import register_env  # noqa: E402

from integ_helpers import MAX_CYCLES, assert_finite  # noqa: E402
from pursuit_env import predator_prey_v0  # noqa: E402

BATCH = 1000  # env steps in the one training iteration
AGENTS = predator_prey_v0.parallel_env().possible_agents


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def ppo_config(env_name, observation_format):
    register_env(env_name, lambda config: ParallelPettingZooEnv(
        predator_prey_v0.parallel_env(max_cycles=MAX_CYCLES, observation_format=observation_format)))
    return (
        PPOConfig()
        .environment(env_name)
        .env_runners(num_env_runners=0)
        .multi_agent(policies=set(AGENTS), policy_mapping_fn=lambda agent_id, episode, **kwargs: agent_id)
        .training(train_batch_size=BATCH, minibatch_size=250, num_epochs=2)
        .rl_module(model_config={"fcnet_hiddens": [32, 32]})
        .debugging(seed=0)
    )


def train_once(config):
    algorithm = config.build_algo()
    try:
        return algorithm.train()
    finally:
        algorithm.stop()


def assert_trained(result):
    assert result["num_env_steps_sampled_lifetime"] >= BATCH
    for agent in AGENTS:
        learner = result["learners"][agent]
        assert learner["num_module_steps_trained"] > 0
        assert_finite(f"{agent} losses", {k: learner[k] for k in ("total_loss", "policy_loss", "vf_loss")})
    runners = result["env_runners"]
    assert runners["num_episodes"] >= BATCH // MAX_CYCLES  # every episode ends within MAX_CYCLES steps
    assert math.isfinite(runners["episode_return_mean"])
    assert 1 <= runners["episode_len_mean"] <= MAX_CYCLES


def test_ppo_default_encoder_trains_on_the_box_format():
    assert_trained(train_once(ppo_config("pursuit_box", "box")))


def test_ppo_trains_on_multidiscrete_with_rllibs_flatten_connector():
    config = ppo_config("pursuit_multidiscrete", "multidiscrete").env_runners(
        env_to_module_connector=lambda env, spaces, device: FlattenObservations(multi_agent=True))
    assert_trained(train_once(config))


def test_ppo_default_encoder_has_none_for_multidiscrete():
    """docs/integrations.md's "Needs observation_format="box" for the default model", kept true."""
    with pytest.raises(ValueError, match=r"No default encoder config for obs space=MultiDiscrete\(\[10 10 10 10\]\)"):
        train_once(ppo_config("pursuit_multidiscrete_plain", "multidiscrete"))
