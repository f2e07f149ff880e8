"""AgileRL: its AsyncPettingZooVecEnv (subprocesses) and IPPO through its on-policy multi-agent trainer."""

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="torch not installed (make test-integrations installs it)")
pytest.importorskip("agilerl", reason="AgileRL not installed (make test-integrations installs it)")

from agilerl.algorithms import IPPO  # noqa: E402
from agilerl.training.train_multi_agent_on_policy import train_multi_agent_on_policy  # noqa: E402
from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv  # noqa: E402

from integ_helpers import EVENT_CODES, MAX_CYCLES, assert_finite  # noqa: E402
from pursuit_env import predator_prey_v0  # noqa: E402

N_ENVS = 2
MAX_STEPS = 2048


def make_game():
    return predator_prey_v0.parallel_env(max_cycles=MAX_CYCLES, observation_format="box")


@pytest.fixture
def vec_env():
    env = AsyncPettingZooVecEnv([make_game for _ in range(N_ENVS)])
    yield env
    env.close()


def test_the_vector_env_stacks_infos_into_numeric_arrays(vec_env):
    observations, infos = vec_env.reset(seed=0)
    for agent in vec_env.agents:
        assert observations[agent].shape == (N_ENVS, 4)
        assert infos[agent]["event"].tolist() == [0] * N_ENVS
    actions = {agent: np.zeros(N_ENVS, dtype=np.int64) for agent in vec_env.agents}
    for _ in range(3 * MAX_CYCLES):  # both predators stay: episodes end by truncation, envs reset themselves
        observations, rewards, terminations, truncations, infos = vec_env.step(actions)
        for agent in vec_env.agents:
            assert infos[agent]["event"].dtype.kind == "i"
            assert set(infos[agent]["event"].tolist()) <= EVENT_CODES
            assert infos[agent]["global_reward"].dtype.kind == "f"
            # On an episode's last step the env has already reset itself and the info is the reset's.
            running = ~(terminations[agent].astype(bool) | truncations[agent].astype(bool))
            team_reward = rewards["predator_0"] + rewards["predator_1"]
            np.testing.assert_array_equal(infos[agent]["global_reward"][running], team_reward[running])


def test_ippo_trains_through_the_on_policy_trainer(vec_env):
    vec_env.reset(seed=0)
    agent_ids = list(vec_env.agents)
    agent = IPPO(
        observation_spaces=[vec_env.single_observation_space(a) for a in agent_ids],
        action_spaces=[vec_env.single_action_space(a) for a in agent_ids],
        agent_ids=agent_ids,
        learn_step=256,
        batch_size=64,
        net_config={"encoder_config": {"hidden_size": [32]}, "head_config": {"hidden_size": [32]}},
    )
    # "predator_0" and "predator_1" are one homogeneous group: one shared actor and critic.
    assert list(agent.actors.keys()) == ["predator"]
    before = [p.detach().clone() for p in agent.actors["predator"].parameters()]
    population, fitnesses = train_multi_agent_on_policy(
        vec_env, "predator_prey_v0", "IPPO", [agent], max_steps=MAX_STEPS, evo_steps=1024,
        eval_steps=MAX_CYCLES, eval_loop=1, verbose=False,
    )
    trained = population[0]
    assert trained.steps >= MAX_STEPS
    assert_finite("fitness", fitnesses)
    after = list(trained.actors["predator"].parameters())
    assert any(not torch.equal(b, a) for b, a in zip(before, after)), "IPPO's learn() left the actor unchanged"
    assert_finite("actor parameters", [float(a.abs().max()) for a in after])


def test_ippo_fails_on_the_default_multidiscrete_observations():
    """docs/integrations.md's "Needs observation_format="box"", kept true: IPPO's observation
    preprocessing one-hot encodes MultiDiscrete([10] * 4) to 40 values and then fails."""
    env = AsyncPettingZooVecEnv([lambda: predator_prey_v0.parallel_env(max_cycles=MAX_CYCLES) for _ in range(N_ENVS)])
    try:
        env.reset(seed=0)
        agent_ids = list(env.agents)
        agent = IPPO(observation_spaces=[env.single_observation_space(a) for a in agent_ids],
                     action_spaces=[env.single_action_space(a) for a in agent_ids], agent_ids=agent_ids,
                     learn_step=64, batch_size=32)
        with pytest.raises(RuntimeError, match=r"shape '\[-1, 40\]' is invalid for input of size 16"):
            train_multi_agent_on_policy(env, "predator_prey_v0", "IPPO", [agent], max_steps=128, evo_steps=64,
                                        eval_steps=MAX_CYCLES, eval_loop=1, verbose=False)
    finally:
        env.close()
