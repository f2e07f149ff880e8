"""PettingZoo and Gymnasium conformance, and the registrations made by ``import pursuit_env``.

The checkers report some findings as warnings only (Gymnasium's passive checker: an
observation outside its space, a NaN reward; PettingZoo's api_test: NaN or ill-shaped
observations): every UserWarning fails these tests, except that PettingZoo's checkers warn
that MultiDiscrete spaces "probably should be" Box or Discrete, and the spaces are
MultiDiscrete on purpose. ``bombardment_test`` runs from PettingZoo 1.28 (1.27's passes
``step()``'s ``None`` on as an observation).
"""

import functools
import importlib.util
import numbers
import subprocess
import sys
import types
import warnings

import gymnasium
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env

with warnings.catch_warnings():
    # Importing pettingzoo.test loads its example envs through PettingZoo's own deprecated
    # creation API (upstream, 1.27): not ours to fix, and not worth a line in every run.
    warnings.filterwarnings("ignore", "The old environment creation API", DeprecationWarning)
    from pettingzoo.test import (
        api_test,
        bombardment_test,
        max_cycles_test,
        parallel_api_test,
        parallel_seed_test,
        render_test,
        seed_test,
        state_test,
    )

import pursuit_env
from pursuit_env import PredatorPreyEnv, PredatorPreyJointEnv, predator_prey_v0

pytestmark = [
    pytest.mark.filterwarnings("error::UserWarning"),  # first: the ignores below take precedence
    pytest.mark.filterwarnings("ignore:Observation space for each agent probably should be:UserWarning"),
    pytest.mark.filterwarnings("ignore:State space for each environment probably should be:UserWarning"),
]


FORMATS = pytest.mark.parametrize("observation_format", ["multidiscrete", "box"])


@FORMATS
def test_parallel_api(observation_format):
    parallel_api_test(predator_prey_v0.parallel_env(observation_format=observation_format), num_cycles=1000)


@FORMATS
def test_aec_api(observation_format):
    api_test(predator_prey_v0.env(observation_format=observation_format), num_cycles=1000)


@FORMATS
def test_aec_seed(observation_format):
    seed_test(functools.partial(predator_prey_v0.env, observation_format=observation_format))


@FORMATS
def test_parallel_seed(observation_format):
    parallel_seed_test(functools.partial(predator_prey_v0.parallel_env, observation_format=observation_format))


@FORMATS
@pytest.mark.parametrize("n", [2, 3, 4, 8])
def test_render(monkeypatch, observation_format, n):
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    render_test(functools.partial(predator_prey_v0.env, n_predators=n, observation_format=observation_format))


@pytest.mark.skipif(tuple(map(int, pettingzoo.__version__.split(".")[:2])) < (1, 28),
                    reason=f"PettingZoo {pettingzoo.__version__}'s bombardment_test is broken (fixed in 1.28)")
@FORMATS
@pytest.mark.parametrize("n", [2, 4])
def test_bombardment(observation_format, n):
    bombardment_test(predator_prey_v0.env(n_predators=n, observation_format=observation_format))


def test_state():
    state_test(predator_prey_v0.env(), predator_prey_v0.parallel_env())


# -- max_cycles_test, made deterministic ------------------------------------------

# Prey fixed (stay probability 1) at (0, 0); predators at distance 5 from it and 10 from
# each other. In 4 steps a predator gets at most 4 closer to the prey (so never onto it:
# no capture, no failed capture) and the predators at most 8 closer to each other (so
# they never meet: no collision, hence no random relocation next to the prey).
# A stochastic prey cannot give this guarantee on the 10x10 grid: each predator must
# then start >= 8 from the prey and >= 9 from the other, which no three cells satisfy.
# With more predators the grid grows instead: predator i at (10 (i + 1), 0) on a torus of
# 10 (n + 2) cells a side keeps each 10 from the prey and from every other predator.
_FAR_APART = {"prey": (0, 0), "predator_0": (5, 0), "predator_1": (0, 5)}


def _far_apart_positions(n):
    if n == 2:
        return _FAR_APART
    return {"prey": (0, 0), **{f"predator_{i}": (10 * (i + 1), 0) for i in range(n)}}


class _FarApartEnv(PredatorPreyEnv):
    def reset(self, seed=None, options=None):
        positions = _far_apart_positions(self.n_predators)
        return super().reset(seed=seed, options={**(options or {}), "positions": positions})

    def step(self, actions):
        out = super().step(actions)
        events = {info["event"] for info in out[4].values()}
        assert events == {pursuit_env.rules.NONE}, f"max_cycles fixture broken: event {events} within {self._cycles} steps"
        return out


def _far_apart_parallel_env(n=2, **kwargs):
    return _FarApartEnv(prey_stay_probability=1.0, n_predators=n, grid_size=10 if n == 2 else 10 * (n + 2), **kwargs)


def _far_apart_env(n=2, **kwargs):
    return predator_prey_v0.wrap_aec(predator_prey_v0.CheckedParallelToAEC(_far_apart_parallel_env(n, **kwargs)))


@pytest.mark.parametrize("n", [2, 3, 4, 8])
def test_max_cycles(n):
    max_cycles_test(types.SimpleNamespace(parallel_env=functools.partial(_far_apart_parallel_env, n),
                                          env=functools.partial(_far_apart_env, n)))


def _layers(env):
    layers = [type(env)]
    while hasattr(env, "env"):
        env = env.env
        layers.append(type(env))
    return layers


def test_max_cycles_fixture_wraps_like_the_real_env():
    """The AEC fixture is built as predator_prey_v0.env is, so max_cycles_test sees the real stack."""
    real, fake = _layers(predator_prey_v0.env()), _layers(_far_apart_env())
    assert real[:-1] == fake[:-1]
    assert real[-1] is PredatorPreyEnv and issubclass(fake[-1], PredatorPreyEnv)


# -- registrations ----------------------------------------------------------------

needs_pettingzoo_registry = pytest.mark.skipif(
    not hasattr(pettingzoo, "make"),
    reason=f"PettingZoo {pettingzoo.__version__} has no registry (pettingzoo.make came in 1.27): nothing registered",
)


@needs_pettingzoo_registry
def test_pettingzoo_registration_parallel():
    env = pettingzoo.make("parallel", "pursuit_env/PredatorPrey-v0", grid_size=5)
    assert isinstance(env, PredatorPreyEnv) and env.grid_size == 5
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"predator_0", "predator_1"}


@needs_pettingzoo_registry
def test_pettingzoo_registration_aec():
    env = pettingzoo.make("aec", "pursuit_env/PredatorPrey-v0", max_cycles=7)
    assert _layers(env) == _layers(predator_prey_v0.env())  # the wrapped env, not raw_env
    assert isinstance(env.unwrapped, PredatorPreyEnv) and env.unwrapped.max_cycles == 7
    env.reset(seed=0)
    assert env.agent_selection == "predator_0"
    with pytest.raises(AssertionError, match="action is not in action space"):
        env.step(5)  # AssertOutOfBoundsWrapper rejects it at once, before the parallel step
    assert pursuit_env.ENV_ID in pettingzoo.parallel_registry and pursuit_env.ENV_ID in pettingzoo.aec_registry


def test_gymnasium_registration_and_check_env():
    env = gymnasium.make("pursuit_env:pursuit_env/PredatorPreyJoint-v0", grid_size=6)
    assert isinstance(env.unwrapped, PredatorPreyJointEnv)
    assert env.unwrapped.game.grid_size == 6
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.close()


def test_metadata():
    meta = PredatorPreyEnv.metadata
    assert meta["name"] == "predator_prey_v0"
    assert meta["render_modes"] == ["ansi", "rgb_array"] + (["human"] if importlib.util.find_spec("pygame") else [])
    assert meta["render_fps"] == 4
    assert meta["is_parallelizable"] is True
    aec = predator_prey_v0.env()
    assert aec.metadata["name"] == "predator_prey_v0" and aec.metadata["is_parallelizable"] is True
    assert PredatorPreyJointEnv.metadata["render_modes"] == meta["render_modes"]
    assert PredatorPreyJointEnv.metadata["render_fps"] == meta["render_fps"]


def test_spaces():
    env = PredatorPreyEnv(grid_size=7)
    for agent in env.possible_agents:
        assert env.action_space(agent) == gymnasium.spaces.Discrete(5)
        assert env.observation_space(agent) == gymnasium.spaces.MultiDiscrete([7] * 4)
        assert env.observation_space(agent).dtype == np.int64
        assert env.action_space(agent) is env.action_space(agent)
        assert env.observation_space(agent) is env.observation_space(agent)
    assert env.state_space == gymnasium.spaces.MultiDiscrete([7] * 4)
    assert env.possible_agents == ["predator_0", "predator_1"]
    assert env.agents == []  # before reset
    assert PredatorPreyEnv().max_cycles == 100_000


@pytest.mark.parametrize("n", [2, 3, 8])
def test_box_format_spaces_and_values(n):
    """The box format: float32 Box(0, g - 1, (2 n,)) observations holding the multidiscrete
    format's numbers, step by step; state() and its space stay int64 MultiDiscrete."""
    box = PredatorPreyEnv(grid_size=7, observation_format="box", n_predators=n)
    ints = PredatorPreyEnv(grid_size=7, n_predators=n)
    space = box.observation_space("predator_0")
    assert space == gymnasium.spaces.Box(0.0, 6.0, shape=(2 * n,), dtype=np.float32)
    assert box.state_space == ints.state_space
    obs_box, _ = box.reset(seed=3)
    obs_int, _ = ints.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(300):
        for agent in box.possible_agents:
            assert obs_box[agent].dtype == np.float32 and space.contains(obs_box[agent])
            np.testing.assert_array_equal(obs_box[agent], obs_int[agent].astype(np.float32))
        assert box.state().dtype == np.int64
        np.testing.assert_array_equal(box.state(), ints.state())
        actions = {agent: int(rng.integers(5)) for agent in box.possible_agents}
        obs_box, _, terms, truncs, _ = box.step(actions)
        obs_int, *_ = ints.step(actions)
        if not box.agents:
            obs_box, _ = box.reset()
            obs_int, _ = ints.reset()


def test_unknown_observation_format_is_refused():
    with pytest.raises(ValueError, match="observation_format must be one of"):
        PredatorPreyEnv(observation_format="onehot")


def _info_types(info):
    return {key: type(value) for key, value in info.items()}


def _assert_stackable(infos_seen):
    """Every info a number or bool, with the same keys and types in every step and reset."""
    first = _info_types(infos_seen[0])
    for info in infos_seen:
        assert all(isinstance(v, (numbers.Number, bool)) for v in info.values()), info
        assert _info_types(info) == first, (info, first)


@FORMATS
def test_infos_are_numbers_with_the_same_keys_from_reset_on(observation_format):
    """Vectorised clients stack infos into arrays: no None, no strings, and reset's infos
    have the step's keys (parallel, AEC and joint views), over episodes with every event."""
    env = PredatorPreyEnv(grid_size=4, max_cycles=30, observation_format=observation_format)
    seen, events = [], set()
    _, infos = env.reset(seed=5)
    seen += infos.values()
    rng = np.random.default_rng(5)
    for _ in range(3000):
        _, _, _, _, infos = env.step({agent: int(rng.integers(5)) for agent in env.agents})
        seen += infos.values()
        events |= {info["event"] for info in infos.values()}
        if not env.agents:
            _, infos = env.reset()
            seen += infos.values()
    assert events == set(range(len(pursuit_env.rules.EVENT_NAMES)))
    _assert_stackable(seen)

    aec = predator_prey_v0.env(grid_size=4, max_cycles=30, observation_format=observation_format)
    aec.reset(seed=5)
    seen = [aec.infos[agent] for agent in aec.agents]
    for agent in aec.agent_iter(2000):
        _, _, terminated, truncated, info = aec.last()
        seen.append(info)
        aec.step(None if terminated or truncated else int(rng.integers(5)))
    _assert_stackable(seen)

    joint = PredatorPreyJointEnv(grid_size=4, max_cycles=30)
    _, info = joint.reset(seed=5)
    seen = [info]
    for _ in range(1000):
        _, _, terminated, truncated, info = joint.step(rng.integers(0, 5, size=2))
        seen.append(info)
        if terminated or truncated:
            _, info = joint.reset()
            seen.append(info)
    _assert_stackable(seen)


_WITHOUT_PYGAME = """
import sys, warnings
sys.modules["pygame"] = None  # as if pygame were not installed
warnings.simplefilter("ignore")
import gymnasium, pytest
from gymnasium.error import DependencyNotInstalled
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import render_test
import pursuit_env
from pursuit_env import PredatorPreyEnv, predator_prey_v0
assert PredatorPreyEnv.metadata["render_modes"] == ["ansi", "rgb_array"]
check_env(gymnasium.make("pursuit_env/PredatorPreyJoint-v0").unwrapped)
render_test(predator_prey_v0.env)
try:
    PredatorPreyEnv(render_mode="human").reset()
except DependencyNotInstalled as error:
    assert "sparse-pursuit[human]" in str(error)
else:
    raise AssertionError("human rendering without pygame was accepted")
print("ok")
"""


def test_checkers_pass_without_pygame():
    """Without pygame, "human" is not listed, so check_env and render_test pass as they are,
    and asking for it names the extra."""
    result = subprocess.run([sys.executable, "-c", _WITHOUT_PYGAME], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr
