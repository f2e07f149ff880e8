"""Property tests: from any valid start and any action sequence, every step keeps the
game's invariants, and its event is the one an independent (x, y) oracle predicts.

The event of a step depends only on the positions and actions before it (randomness
enters only through relocations and the prey's move), so the oracle predicts it exactly.
"""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pursuit_env import PredatorPreyEnv, PredatorPreyJointEnv, rules

P0, P1 = "predator_0", "predator_1"
STAY = 0
DELTA = ((0, 0), (0, -1), (0, 1), (-1, 0), (1, 0))
REWARDS = {37.5, -50.0, -5.0, -1.0}
SETTINGS = settings(max_examples=200, deadline=None)


def tdist(a, b, g):
    dx, dy = abs(a[0] - b[0]), abs(a[1] - b[1])
    return min(dx, g - dx) + min(dy, g - dy)


def moved(xy, action, g):
    return ((xy[0] + DELTA[action][0]) % g, (xy[1] + DELTA[action][1]) % g)


def oracle(prey, p0, p1, a0, a1, g):
    """``(event, failed predator or None)`` of a step, from the rules as stated."""
    n0, n1 = moved(p0, a0, g), moved(p1, a1, g)
    if n0 == n1:
        return "collision", None
    for mover, supporter, supporter_action in ((0, p1, a1), (1, p0, a0)):
        if (n0, n1)[mover] == prey:
            if supporter_action == STAY and tdist(supporter, prey, g) == 1:
                return "capture", None
            return "failed_capture", mover
    return "none", None


@st.composite
def games(draw, grid_sizes=st.sampled_from([3, 4]) | st.integers(3, 12)):
    g = draw(grid_sizes)
    cells = draw(st.lists(st.integers(0, g * g - 1), min_size=3, max_size=3, unique=True))
    prey, p0, p1 = ((c % g, c // g) for c in cells)
    if draw(st.booleans()):  # both predators next to the prey, where captures happen
        d0, d1 = draw(st.permutations([1, 2, 3, 4]))[:2]
        p0, p1 = moved(prey, d0, g), moved(prey, d1, g)
    actions = draw(st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=1, max_size=60))
    stay = draw(st.sampled_from([0.0, 0.2, 1.0]) | st.floats(0.0, 1.0))
    max_cycles = draw(st.integers(1, 80))
    seed = draw(st.integers(0, 2**32 - 1))
    return g, prey, p0, p1, actions, stay, max_cycles, seed


@SETTINGS
@given(games())
def test_every_step_keeps_the_invariants(game):
    g, prey, p0, p1, actions, stay, max_cycles, seed = game
    env = PredatorPreyEnv(grid_size=g, prey_stay_probability=stay, max_cycles=max_cycles)
    obs, _ = env.reset(seed=seed, options={"positions": {"prey": prey, P0: p0, P1: p1}})
    assert env.positions == {"prey": prey, P0: p0, P1: p1}
    for t, (a0, a1) in enumerate(actions, start=1):
        before = env.positions
        expected_event, failed = oracle(before["prey"], before[P0], before[P1], a0, a1, g)
        obs, rewards, terms, truncs, infos = env.step({P0: a0, P1: a1})
        pos = env.positions
        event = rules.EVENT_NAMES[infos[P0]["event"]]

        # Events: exactly the oracle's; the same for both agents.
        assert event == expected_event
        assert infos[P0] == infos[P1]
        # Rewards: from the allowed set, summing to the global reward, consistent with the event.
        assert set(rewards.values()) <= REWARDS
        assert infos[P0]["global_reward"] == rewards[P0] + rewards[P1]
        if event == "capture":
            assert rewards == {P0: 37.5, P1: 37.5}
        elif event == "collision":
            assert rewards == {P0: -50.0, P1: -50.0}
        elif event == "failed_capture":
            assert rewards[(P0, P1)[failed]] == -5.0 and rewards[(P1, P0)[failed]] == -1.0
        else:
            assert rewards == {P0: -1.0, P1: -1.0}
        # Termination iff capture; truncation iff the last cycle without a capture.
        assert terms == {P0: event == "capture", P1: event == "capture"}
        truncated = event != "capture" and t == max_cycles
        assert truncs == {P0: truncated, P1: truncated}

        # Cells: all distinct, except after a capture, where the mover stands on the prey
        # (which did not move) and the supporter stayed next to it.
        if event == "capture":
            assert pos["prey"] == before["prey"]
            on_prey = [a for a in (P0, P1) if pos[a] == pos["prey"]]
            assert len(on_prey) == 1
            supporter = P1 if on_prey == [P0] else P0
            assert pos[supporter] == before[supporter]
            assert tdist(pos[supporter], pos["prey"], g) == 1
        else:
            assert len(set(pos.values())) == 3
            # The prey moves at most one cell.
            assert tdist(before["prey"], pos["prey"], g) <= 1
            if stay == 1.0:
                assert pos["prey"] == before["prey"]
        # Predators not relocated end exactly where their action took them.
        if event in ("none", "capture"):
            assert pos[P0] == moved(before[P0], a0, g) and pos[P1] == moved(before[P1], a1, g)
        elif event == "failed_capture":
            stayed = (P1, P0)[failed]
            a = a1 if stayed == P1 else a0
            assert pos[stayed] == moved(before[stayed], a, g)

        # Observations and state: in their spaces, consistent with the positions.
        for agent in (P0, P1):
            assert env.observation_space(agent).contains(obs[agent])
        state = env.state()
        assert env.state_space.contains(state)
        np.testing.assert_array_equal(state, obs[P0])
        np.testing.assert_array_equal(obs[P1], obs[P0][[2, 3, 0, 1]])
        px, py = pos["prey"]
        rel = [((pos[a][0] - px) % g, (pos[a][1] - py) % g) for a in (P0, P1)]
        np.testing.assert_array_equal(state, [*rel[0], *rel[1]])
        if event != "capture":
            index = env.state_index(state)
            assert 0 <= index < env.n_states
            np.testing.assert_array_equal(env.state_from_index(index), state)

        if terms[P0] or truncs[P0]:
            assert env.agents == []
            break
        assert env.agents == [P0, P1]


@SETTINGS
@given(games(grid_sizes=st.integers(3, 6)))
def test_joint_env_reward_is_the_sum_of_local_rewards(game):
    g, prey, p0, p1, actions, stay, max_cycles, seed = game
    env = PredatorPreyJointEnv(grid_size=g, prey_stay_probability=stay, max_cycles=max_cycles)
    state, _ = env.reset(seed=seed, options={"positions": {"prey": prey, P0: p0, P1: p1}})
    for a0, a1 in actions:
        state, reward, terminated, truncated, info = env.step(np.array([a0, a1]))
        assert env.observation_space.contains(state)
        local_rewards = [info[f"local_reward_{agent}"] for agent in (P0, P1)]
        assert reward == info["global_reward"] == sum(local_rewards)
        assert set(local_rewards) <= REWARDS
        assert terminated == (info["event"] == rules.CAPTURE)
        if terminated or truncated:
            break
