"""BenchMARL: the game as a custom task (a TaskClass over TorchRL's PettingZooWrapper); MAPPO trains."""

import copy

import pytest

pytest.importorskip("torch", reason="torch not installed (make test-integrations installs it)")
pytest.importorskip("benchmarl", reason="BenchMARL not installed (make test-integrations installs it)")

from benchmarl.algorithms import MappoConfig  # noqa: E402
from benchmarl.environments.common import Task  # noqa: E402
from benchmarl.environments.pettingzoo.common import PettingZooClass  # noqa: E402
from benchmarl.experiment import Callback, Experiment, ExperimentConfig  # noqa: E402
from benchmarl.models.mlp import MlpConfig  # noqa: E402
from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402

from integ_helpers import MAX_CYCLES, assert_finite  # noqa: E402
from pursuit_env import predator_prey_v0  # noqa: E402

FRAMES = 2000
FRAMES_PER_BATCH = 1000


class PredatorPreyClass(PettingZooClass):
    """BenchMARL's PettingZoo task class, building this game instead of a built-in one.

    No global state: ``state()`` is MultiDiscrete in every format, which TorchRL one-hot
    encodes and BenchMARL's MLP critic rejects; MAPPO's critic sees all observations instead.
    """

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        config = copy.deepcopy(self.config)
        return lambda: PettingZooWrapper(
            env=predator_prey_v0.parallel_env(**config), categorical_actions=True, seed=seed, device=device,
            return_state=False,
        )

    def supports_continuous_actions(self):
        return False

    def supports_discrete_actions(self):
        return True

    def has_state(self):
        return False

    def has_render(self, env):
        return False

    @staticmethod
    def env_name():
        return "pursuit_env"


class PredatorPreyTask(Task):
    PREDATOR_PREY = None

    @staticmethod
    def associated_class():
        return PredatorPreyClass


class RecordingCallback(Callback):
    def __init__(self):
        super().__init__()
        self.losses = []
        self.episode_returns = []

    def on_train_end(self, training_td, group):
        self.losses.append({key: float(value.mean()) for key, value in training_td.items() if key.startswith("loss")})

    def on_batch_collected(self, batch):
        done = batch["next", "done"].squeeze(-1)
        self.episode_returns += batch["next", "predator", "episode_reward"][done].flatten().tolist()


def experiment_config(tmp_path):
    config = ExperimentConfig.get_from_yaml()
    config.max_n_frames = FRAMES
    config.on_policy_collected_frames_per_batch = FRAMES_PER_BATCH
    config.on_policy_n_envs_per_worker = 1
    config.on_policy_n_minibatch_iters = 1
    config.on_policy_minibatch_size = 250
    config.sampling_device = config.train_device = "cpu"
    config.evaluation = False
    config.loggers = []
    config.checkpoint_at_end = False
    config.save_folder = str(tmp_path)
    return config


def test_mappo_trains_on_the_box_format(tmp_path):
    task = PredatorPreyTask.PREDATOR_PREY.get_task(config={"max_cycles": MAX_CYCLES, "observation_format": "box"})
    config = experiment_config(tmp_path)
    recorder = RecordingCallback()
    experiment = Experiment(
        task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=config, callbacks=[recorder],
    )
    experiment.run()
    assert experiment.total_frames == FRAMES
    assert experiment.n_iters_performed == FRAMES // FRAMES_PER_BATCH
    assert len(recorder.losses) == FRAMES // FRAMES_PER_BATCH
    for losses in recorder.losses:
        assert {"loss_objective", "loss_critic", "loss_entropy"} <= set(losses)
        assert_finite("MAPPO losses", losses)
    # An episode ends at least every MAX_CYCLES frames, with a return for each of the two predators,
    # at most one capture's (37.5) and at least a collision (-50) every step.
    assert len(recorder.episode_returns) >= 2 * FRAMES // MAX_CYCLES
    assert all(-50.0 * MAX_CYCLES <= r <= 37.5 for r in recorder.episode_returns)


def test_mlp_rejects_the_one_hot_multidiscrete_observations(tmp_path):
    """docs/integrations.md's "Needs observation_format="box"", kept true: TorchRL one-hot
    encodes MultiDiscrete([10] * 4) to (4, 10), which BenchMARL's MLP refuses."""
    task = PredatorPreyTask.PREDATOR_PREY.get_task(config={"max_cycles": MAX_CYCLES})
    one_hot = r"(?s)MLP input .*OneHot\(.*shape=torch.Size\(\[2, 4, 10\]\).* has an invalid shape"
    with pytest.raises(ValueError, match=one_hot):
        Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
                   critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=experiment_config(tmp_path))
