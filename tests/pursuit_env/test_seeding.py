"""Seeding: the same seed reproduces whole runs (across resets), different seeds differ,
a reset without a seed continues the stream, and every view of the game shares it."""

import copy
import pickle
import threading

import gymnasium
import numba
import numpy as np
import pytest
from gymnasium.utils import seeding

from pursuit_env import PredatorPreyEnv, PredatorPreyJointEnv, rules

P0, P1 = "predator_0", "predator_1"


def _record_parallel(env, seed, n_steps, action_seed=0):
    """Everything observable over ``n_steps`` random steps; ``reset()`` (no seed) after each end."""
    actions = np.random.default_rng(action_seed).integers(0, 5, size=(n_steps, 2))
    obs, infos = env.reset(seed=seed)
    record = [("reset", env.positions, obs[P0].tolist(), obs[P1].tolist(), infos)]
    for a0, a1 in actions.tolist():
        obs, rewards, terms, truncs, infos = env.step({P0: a0, P1: a1})
        record.append((env.positions, obs[P0].tolist(), obs[P1].tolist(), rewards, terms, truncs, infos))
        if terms[P0] or truncs[P0]:
            obs, infos = env.reset()
            record.append(("reset", env.positions, obs[P0].tolist(), obs[P1].tolist(), infos))
    return record


def _events(record):
    return [rules.EVENT_NAMES[r[-1][P0]["event"]] for r in record if r[0] != "reset"]


def test_same_seed_same_whole_run_across_resets():
    # A small grid and short episodes, so the 2,000 steps span many episodes and events.
    a = _record_parallel(PredatorPreyEnv(grid_size=4, max_cycles=50), seed=123, n_steps=2000)
    b = _record_parallel(PredatorPreyEnv(grid_size=4, max_cycles=50), seed=123, n_steps=2000)
    assert a == b
    events = _events(a)
    n_resets = sum(r[0] == "reset" for r in a)
    # The run really exercises the randomness: relocations, prey moves, several episodes.
    assert {"capture", "collision", "failed_capture", "none"} <= set(events)
    assert n_resets > 20


def test_same_seed_same_run_on_the_default_grid():
    a = _record_parallel(PredatorPreyEnv(max_cycles=300), seed=7, n_steps=2000, action_seed=1)
    b = _record_parallel(PredatorPreyEnv(max_cycles=300), seed=7, n_steps=2000, action_seed=1)
    assert a == b


def test_different_seeds_differ():
    a = _record_parallel(PredatorPreyEnv(grid_size=4, max_cycles=50), seed=1, n_steps=500)
    b = _record_parallel(PredatorPreyEnv(grid_size=4, max_cycles=50), seed=2, n_steps=500)
    assert a != b
    # Not only the start: with the start forced equal, the prey's moves still differ.
    env_a, env_b = PredatorPreyEnv(), PredatorPreyEnv()
    positions = {"prey": (5, 5), P0: (0, 0), P1: (0, 2)}
    walks = []
    for env, seed in ((env_a, 1), (env_b, 2)):
        env.reset(seed=seed, options={"positions": positions})
        walk = []
        for _ in range(50):
            env.step({P0: 0, P1: 0})
            walk.append(env.positions["prey"])
        walks.append(walk)
    assert walks[0] != walks[1]


def test_reset_without_seed_continues_the_stream():
    """reset(seed=s) then reset() draws the next start from the same generator, which is
    exactly rules.random_start on a generator seeded as Gymnasium seeds."""
    env = PredatorPreyEnv()
    rng, _ = seeding.np_random(42)
    g = env.grid_size
    env.reset(seed=42)
    starts = [env._cells]
    for _ in range(5):
        env.reset()
        starts.append(env._cells)
    expected = [rules.random_start(rng, g * g) for _ in range(6)]
    assert starts == expected
    assert len(set(starts)) == 6  # not the same start again and again
    assert env.np_random_seed == 42


def test_reset_with_seed_restarts_the_stream():
    env = PredatorPreyEnv()
    first = _record_parallel(env, seed=5, n_steps=300)
    again = _record_parallel(env, seed=5, n_steps=300)  # same env object, reseeded
    assert first == again


def test_positions_option_does_not_consume_randomness():
    """A start given by options draws nothing: the game after it is the one a fresh
    generator with the same seed gives."""
    positions = {"prey": (5, 5), P0: (0, 0), P1: (0, 2)}
    env = PredatorPreyEnv()
    env.reset(seed=11, options={"positions": positions})
    state_after_reset = env.np_random.bit_generator.state
    assert state_after_reset == seeding.np_random(11)[0].bit_generator.state


def test_joint_env_same_seed_same_trajectory():
    def run(seed):
        env = PredatorPreyJointEnv(grid_size=4, max_cycles=50)
        actions = np.random.default_rng(3).integers(0, 5, size=(2000, 2))
        obs, _ = env.reset(seed=seed)
        out = [obs.tolist()]
        for action in actions:
            obs, reward, terminated, truncated, info = env.step(action)
            out.append((obs.tolist(), reward, terminated, truncated, info))
            if terminated or truncated:
                obs, _ = env.reset()
                out.append(obs.tolist())
        return out

    assert run(9) == run(9)
    assert run(9) != run(10)


def test_joint_env_and_parallel_env_play_the_same_game_from_the_same_seed():
    n = 2000
    par = _record_parallel(PredatorPreyEnv(grid_size=4, max_cycles=50), seed=77, n_steps=n, action_seed=4)
    joint = PredatorPreyJointEnv(grid_size=4, max_cycles=50)
    actions = np.random.default_rng(4).integers(0, 5, size=(n, 2))
    obs, _ = joint.reset(seed=77)
    out = [("reset", joint.game.positions, obs.tolist())]
    for action in actions:
        obs, reward, terminated, truncated, info = joint.step(action)
        out.append((joint.game.positions, obs.tolist(), reward, terminated, truncated, info["event"]))
        if terminated or truncated:
            obs, _ = joint.reset()
            out.append(("reset", joint.game.positions, obs.tolist()))
    expected = []
    for r in par:
        if r[0] == "reset":
            expected.append(("reset", r[1], r[2]))
        else:
            positions, o0, _, rewards, terms, truncs, infos = r
            expected.append((positions, o0, sum(rewards.values()), terms[P0], truncs[P0], infos[P0]["event"]))
    assert out == expected


@numba.njit
def _compiled_run(prey, p0, p1, actions, rng, neighbors, grid_size, stay_probability, out):
    for t in range(actions.shape[0]):
        event, failed, prey, p0, p1 = rules.step(
            prey, p0, p1, actions[t, 0], actions[t, 1], rng, neighbors, grid_size, stay_probability
        )
        out[t, 0], out[t, 1], out[t, 2], out[t, 3], out[t, 4] = event, failed, prey, p0, p1
        if event == rules.CAPTURE:
            return t + 1
    return actions.shape[0]


def test_compiled_rules_replay_the_interpreted_env():
    """rules.step compiled by numba and the ParallelEnv consume the same stream the same
    way: from one seed and one action sequence they produce the same game, step by step."""
    g, n = 4, 3000
    neighbors = np.array(rules.neighbor_table(g), dtype=np.int64)
    actions = np.random.default_rng(5).integers(0, 5, size=(n, 2))
    env = PredatorPreyEnv(grid_size=g, max_cycles=n)
    env.reset(seed=31)
    prey, p0, p1 = env._cells
    out = np.zeros((n, 5), dtype=np.int64)
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = env.np_random.bit_generator.state  # a copy of the env's stream, as it is now
    steps = _compiled_run(prey, p0, p1, actions, rng, neighbors, g, 0.2, out)
    assert steps > 10
    events = set()
    for t in range(steps):
        _, _, _, _, infos = env.step({P0: int(actions[t, 0]), P1: int(actions[t, 1])})
        assert out[t, 0] == infos[P0]["event"], t
        assert env._cells == tuple(out[t, 2:].tolist()), t
        events.add(rules.EVENT_NAMES[infos[P0]["event"]])
    assert {"collision", "failed_capture", "none"} <= events


@pytest.mark.parametrize("bit_generator", [np.random.PCG64, np.random.MT19937, np.random.Philox, np.random.SFC64])
@pytest.mark.parametrize("grid_size, relocate_on_collision", [(4, True), (4, False), (10, True)])
def test_play_step_is_the_interpreted_step(bit_generator, grid_size, relocate_on_collision):
    """The ParallelEnv's compiled entry point draws what ``rules.step`` interpreted draws from
    a Generator of any bit generator, returns its result, and leaves the Generator in the same
    state; its ``relative`` is ``rules.relative_configuration``."""
    g = grid_size
    neighbors = rules.neighbor_table(g)
    neighbor_array = np.array(neighbors, dtype=np.int64)
    interpreted, compiled = np.random.Generator(bit_generator(9)), np.random.Generator(bit_generator(9))
    addresses = rules.bit_generator_addresses(compiled)
    choices = np.random.default_rng(2)
    play_step = rules.compiled_play_step()
    events = set()
    prey, p0, p1 = rules.random_start(choices, g * g)
    for _ in range(3000):
        a0, a1 = (int(a) for a in choices.integers(0, 5, size=2))
        expected = rules.step(prey, p0, p1, a0, a1, interpreted, neighbors, g, 0.2, relocate_on_collision)
        got = play_step(prey, p0, p1, a0, a1, *addresses, neighbor_array, g, 0.2, int(relocate_on_collision))
        assert got[:5] == expected
        event, _, prey, p0, p1 = expected
        assert got[5] == rules.relative_configuration(prey, p0, p1, g)
        assert all(type(v) is int for v in got)
        events.add(event)
        if event == rules.CAPTURE:
            prey, p0, p1 = rules.random_start(choices, g * g)
    assert events >= {rules.NONE, rules.COLLISION, rules.FAILED_CAPTURE}
    assert rules.CAPTURE in events or g == 10  # random play on 10x10 needs ~30,000 steps to capture
    assert interpreted.random() == compiled.random()


def test_a_replaced_np_random_is_the_one_stepped():
    """Assigning ``env.np_random`` (as PettingZoo's seeding helpers and users do) redirects the
    draws, also after steps drew from the generator it replaces."""
    env = PredatorPreyEnv()
    env.reset(seed=1)
    env.step({P0: 1, P1: 2})
    start = {"positions": {"prey": (5, 5), "predator_0": (5, 7), "predator_1": (0, 0)}}
    env.reset(options=start)
    env.np_random = np.random.default_rng(42)
    reference = np.random.default_rng(42)
    neighbors = rules.neighbor_table(env.grid_size)
    for t in range(300):
        a0, a1 = t % 5, (t * 3) % 5
        event, _, *cells = rules.step(*env._cells, a0, a1, reference, neighbors, 10, 0.2, True)
        env.step({P0: a0, P1: a1})
        assert env._cells == tuple(cells), t
        if event == rules.CAPTURE:
            env.reset(options=start)
    assert env.np_random.bit_generator.state == reference.bit_generator.state


def test_np_random_that_is_not_a_generator_is_refused_and_changes_nothing():
    env = PredatorPreyEnv()
    env.reset(seed=3)
    env.np_random = np.random.RandomState(0)
    cells, cycles = env._cells, env._cycles
    with pytest.raises(TypeError, match="np_random must be a numpy.random.Generator, got RandomState"):
        env.step({P0: 1, P1: 1})
    assert env._cells == cells and env._cycles == cycles and env.agents == [P0, P1]


@pytest.mark.parametrize("duplicate", [copy.copy, copy.deepcopy, lambda env: pickle.loads(pickle.dumps(env))])
def test_a_copy_steps_its_own_generator(duplicate):
    """A copied or unpickled env (mid-episode, after steps) plays the same game as the
    original, each drawing from its own generator."""
    env = PredatorPreyEnv(grid_size=4, max_cycles=10_000)
    env.reset(seed=5)
    for _ in range(10):
        env.step({P0: 1, P1: 3})
    twin = duplicate(env)
    if duplicate is copy.copy:  # a shallow copy shares the generator: give it an equal one
        assert twin.np_random is env.np_random
        twin.np_random = copy.deepcopy(env.np_random)
    assert twin.np_random is not env.np_random
    for t in range(500):
        actions = {P0: t % 5, P1: (2 * t) % 5}
        first, second = env.step(actions), twin.step(actions)
        assert env._cells == twin._cells and first[1] == second[1], t
        if not env.agents:
            env.reset()
            twin.reset()
    assert env.np_random.bit_generator.state == twin.np_random.bit_generator.state


def test_step_holds_the_generators_lock_like_generator_random():
    """``np_random`` may be shared with another thread: a step waits while its lock is held."""
    env = PredatorPreyEnv()
    env.reset(seed=0)
    env.step({P0: 0, P1: 0})
    lock = env.np_random.bit_generator.lock
    stepped = threading.Event()

    def step():
        env.step({P0: 1, P1: 1})
        stepped.set()

    with lock:
        worker = threading.Thread(target=step)
        worker.start()
        assert not stepped.wait(0.3)  # blocked on the lock
    assert stepped.wait(10)
    worker.join()


def test_pickle_after_the_compiled_model_was_built():
    env = PredatorPreyEnv(grid_size=5)
    env.reset(seed=2)
    model = env.compiled_model()
    twin = pickle.loads(pickle.dumps(env))
    assert twin.positions == env.positions and twin.grid_size == 5
    assert twin.compiled_model().n_states == model.n_states


def test_joint_env_generator_set_by_hand_is_the_games():
    """Setting np_random on the Gymnasium view sets the game's (one stream), and a seeded reset
    gives the game the seed too."""
    seeds = hasattr(gymnasium.Env, "np_random_seed")  # Gymnasium >= 1.0 (the oldest supported keeps none)
    joint = PredatorPreyJointEnv()
    joint.reset(seed=5)
    assert joint.game.np_random is joint.np_random
    assert joint.game.np_random_seed == (5 if seeds else -1)
    replaced = np.random.default_rng(123)
    joint.np_random = replaced
    assert joint.game.np_random is replaced and joint.game.np_random_seed == -1
    before = replaced.bit_generator.state
    joint.step([0, 0])  # the prey's move draws from it
    assert replaced.bit_generator.state != before
