"""PettingZoo and Gymnasium conformance for any number of predators (n = 2 is also covered
by test_conformance.py), the registry's kwargs, and hypothesis invariants for random ``n``.

As in test_conformance.py (which also runs render_test, max_cycles_test and
bombardment_test for n predators), every UserWarning fails, except PettingZoo's that
MultiDiscrete spaces "probably should be" Box or Discrete.
"""

import functools
import warnings

import gymnasium
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env

try:
    from gymnasium.utils.env_match import check_environments_match
except ImportError:  # Gymnasium < 0.29
    check_environments_match = None
from hypothesis import given, settings
from hypothesis import strategies as st

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", "The old environment creation API", DeprecationWarning)
    from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test, state_test

import pursuit_env  # noqa: F401  (registers the envs)
from pursuit_env import PredatorPreyEnv, PredatorPreyJointEnv, predator_prey_v0, rules

pytestmark = [
    pytest.mark.filterwarnings("error::UserWarning"),  # first: the ignores below take precedence
    pytest.mark.filterwarnings("ignore:Observation space for each agent probably should be:UserWarning"),
    pytest.mark.filterwarnings("ignore:State space for each environment probably should be:UserWarning"),
]
N_PREDATORS = [2, 3, 4, 8]


FORMATS = pytest.mark.parametrize("observation_format", ["multidiscrete", "box"])


@FORMATS
@pytest.mark.parametrize("n", N_PREDATORS)
def test_parallel_api(n, observation_format):
    parallel_api_test(predator_prey_v0.parallel_env(n_predators=n, grid_size=5, observation_format=observation_format),
                      num_cycles=1000)


@FORMATS
@pytest.mark.parametrize("n", N_PREDATORS)
def test_aec_api(n, observation_format):
    api_test(predator_prey_v0.env(n_predators=n, grid_size=5, observation_format=observation_format), num_cycles=1000)


@FORMATS
@pytest.mark.parametrize("n", N_PREDATORS)
def test_seeds(n, observation_format):
    seed_test(functools.partial(predator_prey_v0.env, n_predators=n, observation_format=observation_format))
    parallel_seed_test(functools.partial(predator_prey_v0.parallel_env, n_predators=n,
                                         observation_format=observation_format))


@pytest.mark.parametrize("n", N_PREDATORS)
def test_state(n):
    state_test(predator_prey_v0.env(n_predators=n), predator_prey_v0.parallel_env(n_predators=n))


def _record(env, seed, n_steps):
    """Everything observable over whole episodes of random steps (``reset()`` after each end)."""
    actions = np.random.default_rng(0).integers(0, 5, size=(n_steps, env.n_predators)).tolist()
    obs, infos = env.reset(seed=seed)
    record = [("reset", env.positions, {a: o.tolist() for a, o in obs.items()}, infos)]
    for row in actions:
        obs, rewards, terms, truncs, infos = env.step(dict(zip(env.possible_agents, row)))
        record.append((env.positions, {a: o.tolist() for a, o in obs.items()}, rewards, terms, truncs, infos))
        if not env.agents:
            obs, infos = env.reset()
            record.append(("reset", env.positions, {a: o.tolist() for a, o in obs.items()}, infos))
    return record


@pytest.mark.parametrize("n", N_PREDATORS)
def test_same_seed_same_whole_run_across_resets(n):
    make = functools.partial(PredatorPreyEnv, n_predators=n, grid_size=4, max_cycles=40)
    a, b = _record(make(), 5, 1500), _record(make(), 5, 1500)
    assert a == b
    assert sum(r[0] == "reset" for r in a) > 10
    assert _record(make(), 6, 300) != a[:301]


@pytest.mark.parametrize("n", N_PREDATORS)
def test_joint_view_check_env_and_same_game(n):
    made = gymnasium.make("pursuit_env/PredatorPreyJoint-v0", n_predators=n, grid_size=5)
    check_env(made.unwrapped)  # through the registered spec: its render modes and close are checked too
    if check_environments_match is not None:  # Gymnasium >= 0.29
        kwargs = dict(n_predators=n, grid_size=5, render_mode="rgb_array", max_cycles=20)
        check_environments_match(gymnasium.make("pursuit_env/PredatorPreyJoint-v0", **kwargs),
                                 PredatorPreyJointEnv(**kwargs), num_steps=200)
    joint = made.unwrapped
    assert joint.action_space.nvec.tolist() == [5] * n
    assert joint.observation_space.shape == (2 * n,)
    # The joint view plays the ParallelEnv's game from the same seed.
    par = PredatorPreyEnv(n_predators=n, grid_size=5, max_cycles=50)
    joint = PredatorPreyJointEnv(n_predators=n, grid_size=5, max_cycles=50)
    state, _ = joint.reset(seed=3)
    par.reset(seed=3)
    for row in np.random.default_rng(1).integers(0, 5, size=(500, n)).tolist():
        state, reward, terminated, truncated, _ = joint.step(row)
        _, rewards, terms, truncs, _ = par.step(dict(zip(par.possible_agents, row)))
        assert reward == sum(rewards.values()) and terminated == terms["predator_0"]
        np.testing.assert_array_equal(state, par.state())
        if terminated or truncated:
            state, _ = joint.reset()
            par.reset()


@pytest.mark.skipif(not hasattr(pettingzoo, "make"),
                    reason=f"PettingZoo {pettingzoo.__version__} has no registry (pettingzoo.make came in 1.27)")
def test_registry_takes_the_n_predator_kwargs():
    env = pettingzoo.make("parallel", "pursuit_env/PredatorPrey-v0", n_predators=4)
    assert isinstance(env, PredatorPreyEnv) and env.possible_agents == [f"predator_{i}" for i in range(4)]
    obs, _ = env.reset(seed=0)
    assert set(obs) == set(env.possible_agents) and obs["predator_3"].shape == (8,)
    aec = pettingzoo.make("aec", "pursuit_env/PredatorPrey-v0", n_predators=3, capture_support=2)
    assert aec.unwrapped.n_predators == 3 and aec.unwrapped.capture_support == 2
    joint = gymnasium.make("pursuit_env:pursuit_env/PredatorPreyJoint-v0", n_predators=5)
    assert joint.action_space.nvec.tolist() == [5] * 5
    with pytest.raises(ValueError, match="n_predators must be an integer >= 2"):
        pettingzoo.make("parallel", "pursuit_env/PredatorPrey-v0", n_predators=1)


# -- invariants for random n ---------------------------------------------------------


@st.composite
def games(draw):
    g = draw(st.integers(3, 8))
    n = draw(st.integers(2, min(8, g * g - 2)))
    support = draw(st.integers(0, min(n - 1, 3)))
    relocate = draw(st.booleans())
    stay = draw(st.sampled_from([0.0, 0.2, 1.0]))
    seed = draw(st.integers(0, 2**32 - 1))
    actions = draw(st.lists(st.lists(st.integers(0, 4), min_size=n, max_size=n), min_size=1, max_size=60))
    return g, n, support, relocate, stay, seed, actions


CAPTURE, COLLISION, FAILED, NONE = rules.CAPTURE, rules.COLLISION, rules.FAILED_CAPTURE, rules.NONE
REWARDS = {CAPTURE: 37.5, COLLISION: -50.0, FAILED: -5.0, NONE: -1.0}


@given(games())
@settings(max_examples=150, deadline=None)
def test_every_step_keeps_the_invariants(game):
    """No two predators on one cell after a step; the prey on a predator's cell only after a
    capture (then on the capturer's); each reward is one of the four, consistent with the
    team's event (capture > collision > failed capture > none) and the global reward."""
    g, n, support, relocate, stay, seed, actions = game
    env = PredatorPreyEnv(grid_size=g, n_predators=n, capture_support=support, relocate_on_collision=relocate,
                          prey_stay_probability=stay)
    env.reset(seed=seed)
    for row in actions:
        before = env.positions
        _, rewards, terms, truncs, infos = env.step(dict(zip(env.possible_agents, row)))
        pos = env.positions
        predators = [pos[a] for a in env.possible_agents]
        assert len(set(predators)) == n
        local = [rewards[a] for a in env.possible_agents]
        counts = {event: sum(r == value for r in local) for event, value in REWARDS.items()}
        assert sum(counts.values()) == n
        event = infos["predator_0"]["event"]
        assert all(info == {"event": event, "global_reward": sum(local)} for info in infos.values())
        assert terms["predator_0"] == (event == CAPTURE) == (counts[CAPTURE] > 0)
        assert (pos["prey"] in predators) == (event == CAPTURE)
        if event == CAPTURE:
            assert counts[CAPTURE] >= 1 + support and counts[FAILED] == 0
            assert pos["prey"] == before["prey"]
        assert (counts[COLLISION] >= 2) == (counts[COLLISION] > 0)
        assert counts[FAILED] <= 1
        expected = (CAPTURE if counts[CAPTURE] else COLLISION if counts[COLLISION]
                    else FAILED if counts[FAILED] else NONE)
        assert event == expected
        if not relocate and counts[COLLISION]:
            colliders = [a for a, r in zip(env.possible_agents, local) if r == REWARDS[COLLISION]]
            assert all(pos[a] == before[a] for a in colliders)
        if not env.agents:
            env.reset()
