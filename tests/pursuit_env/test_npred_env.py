"""The game with more than two predators, through the ParallelEnv, from constructed positions:
every rule the two-predator game leaves open for ``n > 2`` (docs/rules.md, "More than two
predators"), the observations and state of ``n`` predators, the exact state protocol and
where it stops, and the compiled model's stream.

Positions are ``(x, y)``; actions are 0 stay, 1 up (-y), 2 down (+y), 3 left (-x),
4 right (+x). Tests that need the prey to stand still use ``prey_stay_probability=1.0``.
"""

import numba
import numpy as np
import pytest

from pursuit_env import PredatorPreyEnv, rules

STAY, UP, DOWN, LEFT, RIGHT = rules.STAY, rules.UP, rules.DOWN, rules.LEFT, rules.RIGHT
DELTA = {STAY: (0, 0), UP: (0, -1), DOWN: (0, 1), LEFT: (-1, 0), RIGHT: (1, 0)}
G = 10
CAPTURE, COLLISION, FAILED, STEP = 37.5, -50.0, -5.0, -1.0


def names(n):
    return [f"predator_{i}" for i in range(n)]


def start(env, prey, *predators, seed=None):
    positions = {"prey": prey, **dict(zip(names(len(predators)), predators))}
    return env.reset(seed=seed, options={"positions": positions})


def step(env, *actions):
    return env.step(dict(zip(env.possible_agents, actions)))


def shifted(xy, action, g=G):
    dx, dy = DELTA[action]
    return ((xy[0] + dx) % g, (xy[1] + dy) % g)


def rewards_list(rewards):
    return [rewards[a] for a in sorted(rewards, key=lambda a: int(a.split("_")[1]))]


def still_env(n, **kwargs):
    return PredatorPreyEnv(n_predators=n, prey_stay_probability=1.0, **kwargs)


def assert_valid(env, captured=False):
    """No two predators on one cell; the prey on a predator's cell only after a capture."""
    pos = env.positions
    predators = [pos[a] for a in env.possible_agents]
    assert len(set(predators)) == len(predators)
    assert (pos["prey"] in predators) == captured


# -- collisions -----------------------------------------------------------------------


def test_three_way_collision():
    env = still_env(4)
    #        prey     p0 moves right  p1 moves left  p2 moves up     p3 far, stays
    start(env, (7, 7), (1, 2), (3, 2), (2, 3), (5, 5), seed=1)
    _, rewards, terms, _, infos = step(env, RIGHT, LEFT, UP, STAY)  # p0, p1, p2 all into (2, 2)
    assert rewards_list(rewards) == [COLLISION, COLLISION, COLLISION, STEP]
    assert {info["event"] for info in infos.values()} == {rules.COLLISION}
    assert infos["predator_3"]["global_reward"] == 3 * COLLISION + STEP
    assert not any(terms.values())
    assert env.positions["predator_3"] == (5, 5) and env.positions["prey"] == (7, 7)
    assert_valid(env)


def test_two_separate_collisions_in_one_step():
    env = still_env(5)
    start(env, (9, 9), (0, 0), (2, 0), (0, 5), (1, 5), (5, 2), seed=2)
    # p0, p1 into (1, 0); p3 walks into p2, which stays; p4 moves freely.
    _, rewards, _, _, infos = step(env, RIGHT, LEFT, STAY, LEFT, DOWN)
    assert rewards_list(rewards) == [COLLISION] * 4 + [STEP]
    assert infos["predator_4"]["event"] == rules.COLLISION
    assert env.positions["predator_4"] == (5, 3)
    assert_valid(env)


def test_walking_into_a_standing_predator_and_a_train_and_a_swap():
    env = still_env(4)
    start(env, (9, 9), (2, 2), (3, 2), (5, 5), (6, 5), seed=3)
    # p0 follows p1 (a train: no collision); p2 and p3 swap (no collision).
    _, rewards, _, _, infos = step(env, RIGHT, RIGHT, RIGHT, LEFT)
    assert rewards_list(rewards) == [STEP] * 4 and infos["predator_0"]["event"] == rules.NONE
    assert [env.positions[a] for a in env.possible_agents] == [(3, 2), (4, 2), (6, 5), (5, 5)]
    # p0 walks into p1, which stays: both collide; the others do not.
    _, rewards, _, _, _ = step(env, RIGHT, STAY, STAY, STAY)
    assert rewards_list(rewards) == [COLLISION, COLLISION, STEP, STEP]
    assert_valid(env)


def test_several_lone_movers_onto_the_prey_collide():
    """Two (or three) predators moving onto the prey together collide, even with a supporter."""
    for movers in (2, 3):
        env = still_env(4)
        prey = (5, 5)
        cells = [(4, 5), (6, 5), (5, 6)]  # left, right, below the prey
        actions = [RIGHT, LEFT, UP]
        # The last of the three neighbours stays when only two move: a would-be supporter.
        acts = actions[:movers] + [STAY] * (3 - movers)
        start(env, prey, *cells, (0, 0), seed=4)
        _, rewards, terms, _, infos = step(env, *acts, STAY)
        expected = [COLLISION] * movers + [STEP] * (3 - movers) + [STEP]
        assert rewards_list(rewards) == expected
        assert infos["predator_0"]["event"] == rules.COLLISION and not any(terms.values())
        assert_valid(env)


# -- captures -------------------------------------------------------------------------


def test_capture_with_several_supporters_rewards_the_capturer_and_every_supporter():
    env = PredatorPreyEnv(n_predators=4)  # the prey would move, but a capture ends the step
    prey = (5, 5)
    start(env, prey, (4, 5), (5, 4), (5, 6), (0, 0), seed=5)
    _, rewards, terms, truncs, infos = step(env, RIGHT, STAY, STAY, STAY)
    assert rewards_list(rewards) == [CAPTURE, CAPTURE, CAPTURE, STEP]
    assert all(terms.values()) and not any(truncs.values()) and env.agents == []
    assert {info["event"] for info in infos.values()} == {rules.CAPTURE}
    assert infos["predator_0"]["global_reward"] == 3 * CAPTURE + STEP
    assert env.positions == {"prey": prey, "predator_0": prey, "predator_1": (5, 4), "predator_2": (5, 6),
                             "predator_3": (0, 0)}
    assert_valid(env, captured=True)


def test_an_adjacent_predator_that_moves_does_not_support_nor_share_the_capture():
    env = still_env(3)
    start(env, (5, 5), (4, 5), (5, 4), (5, 6), seed=6)
    _, rewards, terms, _, _ = step(env, RIGHT, STAY, DOWN)  # p2 steps away from the prey
    assert rewards_list(rewards) == [CAPTURE, CAPTURE, STEP]
    assert all(terms.values())
    assert env.positions["predator_2"] == (5, 7)


@pytest.mark.parametrize("support, expected", [(0, rules.CAPTURE), (1, rules.CAPTURE), (2, rules.FAILED_CAPTURE)])
def test_capture_support_counts_the_staying_neighbours(support, expected):
    env = still_env(3, capture_support=support)
    start(env, (5, 5), (4, 5), (5, 4), (0, 0), seed=7)  # one staying neighbour
    _, rewards, terms, _, infos = step(env, RIGHT, STAY, STAY)
    assert infos["predator_0"]["event"] == expected
    if expected == rules.CAPTURE:
        assert rewards_list(rewards) == [CAPTURE, CAPTURE, STEP] and all(terms.values())
    else:
        assert rewards_list(rewards) == [FAILED, STEP, STEP] and not any(terms.values())
        assert_valid(env)
    # With two staying neighbours, capture_support=2 captures too.
    start(env, (5, 5), (4, 5), (5, 4), (5, 6))
    _, rewards, _, _, infos = step(env, RIGHT, STAY, STAY)
    assert infos["predator_0"]["event"] == rules.CAPTURE and rewards_list(rewards) == [CAPTURE] * 3


def test_capture_support_zero_lets_a_lone_mover_capture():
    env = still_env(2, capture_support=0)
    start(env, (5, 5), (4, 5), (0, 0), seed=8)
    _, rewards, terms, _, infos = step(env, RIGHT, STAY)
    assert infos["predator_0"] == {"event": rules.CAPTURE, "global_reward": CAPTURE + STEP}
    assert rewards_list(rewards) == [CAPTURE, STEP] and all(terms.values())


def test_a_capture_and_a_collision_in_one_step():
    """The capture ends the episode; the colliders get the collision reward and are relocated."""
    env = still_env(4)
    prey = (5, 5)
    start(env, prey, (4, 5), (5, 4), (1, 1), (3, 1), seed=9)
    _, rewards, terms, _, infos = step(env, RIGHT, STAY, RIGHT, LEFT)  # p2, p3 into (2, 1)
    assert rewards_list(rewards) == [CAPTURE, CAPTURE, COLLISION, COLLISION]
    assert {info["event"] for info in infos.values()} == {rules.CAPTURE}  # the team's event: capture first
    assert infos["predator_2"]["global_reward"] == 2 * CAPTURE + 2 * COLLISION
    assert all(terms.values())
    pos = env.positions
    assert pos["predator_0"] == prey and pos["predator_1"] == (5, 4)
    assert_valid(env, captured=True)


def test_a_collided_supporter_does_not_support():
    """A predator walks into the staying supporter: both collide, and the mover's move onto
    the prey is a failed capture; the team's event is the collision."""
    env = still_env(3)
    start(env, (5, 5), (4, 5), (5, 4), (5, 3), seed=10)
    _, rewards, terms, _, infos = step(env, RIGHT, STAY, DOWN)  # p2 walks into p1 at (5, 4)
    assert rewards_list(rewards) == [FAILED, COLLISION, COLLISION]
    assert infos["predator_0"]["event"] == rules.COLLISION and not any(terms.values())
    assert_valid(env)


def test_a_failed_capture_alone_and_beside_a_collision():
    env = still_env(4)
    start(env, (5, 5), (5, 6), (0, 0), (2, 0), (8, 8), seed=11)
    _, rewards, _, _, infos = step(env, UP, STAY, STAY, STAY)
    assert rewards_list(rewards) == [FAILED, STEP, STEP, STEP] and infos["predator_0"]["event"] == rules.FAILED_CAPTURE
    assert_valid(env)
    start(env, (5, 5), (5, 6), (0, 0), (2, 0), (8, 8))
    _, rewards, _, _, infos = step(env, UP, RIGHT, LEFT, STAY)
    assert rewards_list(rewards) == [FAILED, COLLISION, COLLISION, STEP] and infos["predator_3"]["event"] == rules.COLLISION
    assert env.positions["predator_3"] == (8, 8)
    assert_valid(env)


# -- the prey and relocation ----------------------------------------------------------


def test_a_prey_blocked_on_all_four_sides_stays():
    env = PredatorPreyEnv(n_predators=5, prey_stay_probability=0.0)
    prey = (0, 0)  # on the corner: its neighbours wrap
    around = [shifted(prey, a) for a in (UP, DOWN, LEFT, RIGHT)]
    start(env, prey, *around, (5, 5), seed=12)
    for _ in range(200):
        _, rewards, _, _, infos = step(env, STAY, STAY, STAY, STAY, STAY)
        assert env.positions["prey"] == prey and infos["predator_0"]["event"] == rules.NONE
    # Three blocked: it always takes the free one (stay probability 0).
    start(env, prey, *around[:3], (5, 5), (6, 6))
    step(env, STAY, STAY, STAY, STAY, STAY)
    assert env.positions["prey"] == around[3]


class Scripted:
    """Serves the given draws to ``rng.random()`` and counts them."""

    def __init__(self, draws):
        self.draws, self.used = list(draws), 0

    def random(self):
        self.used += 1
        return self.draws[self.used - 1]


def cell_draw(cell, n_cells=G * G):
    return (cell + 0.5) / n_cells


def test_relocation_order_and_rejections():
    """Colliders then failed capturers are placed in agent order, each on a uniform cell free of
    the prey, of the predators that stay where they moved, and of those placed before it."""
    g, n_cells = G, G * G
    neighbors = rules.neighbor_table(g)
    prey = 55
    # p0 and p2 collide in cell 1 (from 0 and 2), p1 moves 30 -> 31, p3 fails onto the prey from 45.
    cells = np.array([prey, 0, 30, 2, 45], dtype=np.int64)
    actions = np.array([RIGHT, RIGHT, LEFT, DOWN], dtype=np.int64)
    outcomes = np.zeros(4, dtype=np.int64)
    draws = [cell_draw(31), cell_draw(prey), cell_draw(7),  # p0: p1's cell and the prey's rejected -> 7
             cell_draw(7), cell_draw(1),  # p2: p0's new cell rejected; its own collision cell is free -> 1
             cell_draw(1), cell_draw(0),  # p3 (failed capture): p2's cell rejected -> 0
             0.5]  # the prey's draw (stay probability 1)
    rng = Scripted(draws)
    event = rules.step_into(cells, actions, rng, neighbors, g, 1.0, True, 1, outcomes)
    assert event == rules.COLLISION
    assert outcomes.tolist() == [rules.COLLISION, rules.NONE, rules.COLLISION, rules.FAILED_CAPTURE]
    assert cells.tolist() == [prey, 7, 31, 1, 0]
    assert rng.used == len(draws)


def test_relocation_is_uniform_over_the_free_cells():
    """The relocated predator lands on each free cell alike (chi-square, fixed seed, p > 0.001)."""
    from collections import Counter

    from scipy import stats

    env = still_env(3)
    env.reset(seed=13)
    counts = Counter()
    others = [(0, 0), (9, 9)]
    for _ in range(9_700):
        start(env, (5, 5), (5, 6), *others)
        step(env, UP, STAY, STAY)
        counts[env.positions["predator_0"]] += 1
    free = [(x, y) for y in range(G) for x in range(G) if (x, y) not in [(5, 5), *others]]
    assert set(counts) == set(free)
    assert stats.chisquare([counts[c] for c in free]).pvalue > 0.001


def test_without_relocation_colliders_go_back_and_whoever_moved_into_their_cells_collides_too():
    env = still_env(4, relocate_on_collision=False)
    # p0 walks into the standing p1: both go back; p2 moved into p0's old cell, so it collides
    # and goes back too; p3 moved into p2's old cell: it collides as well (a cascade).
    start(env, (9, 9), (2, 2), (3, 2), (1, 2), (0, 2), seed=14)
    before = env.np_random.bit_generator.state
    _, rewards, _, _, infos = step(env, RIGHT, STAY, RIGHT, RIGHT)
    assert rewards_list(rewards) == [COLLISION] * 4 and infos["predator_0"]["event"] == rules.COLLISION
    assert [env.positions[a] for a in env.possible_agents] == [(2, 2), (3, 2), (1, 2), (0, 2)]
    replay = np.random.default_rng()
    replay.bit_generator.state = before
    replay.random()  # only the prey drew
    assert env.np_random.bit_generator.state == replay.bit_generator.state
    # A predator moving into a cell nobody returns to is not affected.
    start(env, (9, 9), (2, 2), (3, 2), (2, 5), (6, 6))
    _, rewards, _, _, _ = step(env, RIGHT, STAY, UP, LEFT)
    assert rewards_list(rewards) == [COLLISION, COLLISION, STEP, STEP]
    assert [env.positions[a] for a in env.possible_agents] == [(2, 2), (3, 2), (2, 4), (5, 6)]


# -- observations, state, state protocol ----------------------------------------------


def test_observations_list_the_own_position_first_then_the_others_in_agent_order():
    env = PredatorPreyEnv(n_predators=3)
    obs, infos = start(env, (5, 5), (4, 5), (5, 8), (7, 1), seed=15)
    assert infos == {a: {"event": rules.NONE, "global_reward": 0.0} for a in names(3)}
    # (predator - prey) mod 10: (9, 0), (0, 3), (2, 6)
    np.testing.assert_array_equal(obs["predator_0"], [9, 0, 0, 3, 2, 6])
    np.testing.assert_array_equal(obs["predator_1"], [0, 3, 9, 0, 2, 6])
    np.testing.assert_array_equal(obs["predator_2"], [2, 6, 9, 0, 0, 3])
    np.testing.assert_array_equal(env.state(), [9, 0, 0, 3, 2, 6])
    for o in (*obs.values(), env.state()):
        assert o.dtype == np.int64 and o.shape == (6,)
    assert env.observation_space("predator_2").nvec.tolist() == [G] * 6
    assert env.state_space.nvec.tolist() == [G] * 6


@pytest.mark.parametrize("n", [3, 5, 8])
def test_observations_and_state_along_random_episodes(n):
    from gymnasium.utils.passive_env_checker import data_shares_objects

    env = PredatorPreyEnv(n_predators=n, grid_size=6, max_cycles=200)
    rng = np.random.default_rng(n)
    obs, _ = env.reset(seed=n)
    previous = None
    for _ in range(1500):
        cells = env._cells
        rel = [((c % 6 - cells[0] % 6) % 6, (c // 6 - cells[0] // 6) % 6) for c in cells[1:]]
        for i, agent in enumerate(env.possible_agents):
            others = [xy for j, xy in enumerate(rel) if j != i]
            np.testing.assert_array_equal(obs[agent], [v for xy in [rel[i], *others] for v in xy])
        state = env.state()
        np.testing.assert_array_equal(state, [v for xy in rel for v in xy])
        if previous is not None:
            assert not data_shares_objects(previous, obs)
        previous = obs
        obs, _, terms, truncs, _ = env.step({a: int(rng.integers(5)) for a in env.agents})
        if not env.agents:
            obs, _ = env.reset()


@pytest.mark.parametrize("g, n", [(3, 3), (4, 3), (3, 4), (3, 6)])
def test_state_protocol_is_a_bijection_on_every_configuration(g, n):
    """Every configuration (prey on cell 0, and on another cell) gives a state whose index is in
    ``0 .. n_states - 1``; all of them are reached, and ``state_from_index`` inverts it."""
    import itertools

    env = PredatorPreyEnv(grid_size=g, n_predators=n)
    n_cells = g * g
    assert env.n_states == int(np.prod([n_cells - i for i in range(1, n + 1)]))
    for i in range(env.n_states):
        assert env.state_index(env.state_from_index(i)) == i
    for prey in (0, n_cells - 2):
        indices = set()
        free = [c for c in range(n_cells) if c != prey]
        for predators in itertools.permutations(free, n):
            start(env, (prey % g, prey // g), *[(c % g, c // g) for c in predators])
            indices.add(env.state_index(env.state()))
        assert indices == set(range(env.n_states))


def test_three_predators_on_the_default_grid_have_941094_states():
    env = PredatorPreyEnv(n_predators=3)
    assert env.n_states == 941_094 == 99 * 98 * 97
    rng = np.random.default_rng(16)
    for i in rng.integers(0, env.n_states, size=2000).tolist() + [0, env.n_states - 1]:
        state = env.state_from_index(i)
        assert state.shape == (6,) and state.dtype == np.int64
        assert env.state_index(state) == i


def test_the_state_index_is_the_two_predator_index_for_two():
    env = PredatorPreyEnv()
    g = G
    for i in range(env.n_states):
        r0, r1 = rules.index_to_relative(i, g)
        assert rules.relative_cells_index((0, r0, r1), np.arange(g * g)[None, :], g * g) == i
        assert rules.index_to_relative_cells(i, 2, g * g) == (r0, r1)


def test_the_exact_state_protocol_stops_at_exact_state_limit():
    four = PredatorPreyEnv(n_predators=4)  # 90,345,024 states
    for name in ("n_states", "state_index", "state_from_index"):
        assert not hasattr(four, name)
        with pytest.raises(AttributeError, match="exact_state_limit=1,000,000"):
            getattr(four, name)
    three = PredatorPreyEnv(n_predators=3, exact_state_limit=941_093)
    assert not hasattr(three, "n_states")
    two = PredatorPreyEnv(exact_state_limit=9702)
    assert two.n_states == 9702
    # Without the protocol the env still plays, and its compiled model still indexes states.
    four.reset(seed=1)
    four.step({a: 0 for a in four.agents})
    assert four.compiled_model().n_states == 99 * 98 * 97 * 96


def test_bad_input_leaves_an_n_predator_env_unchanged():
    env = still_env(3)
    start(env, (5, 5), (0, 0), (2, 2), (4, 4), seed=17)
    before = (env._cells, env._cycles, env.np_random.bit_generator.state, env.agents[:])
    bad = [
        ({"predator_0": 0, "predator_1": 0}, ValueError, "missing \\['predator_2'\\]"),
        ({"predator_0": 0, "predator_1": 0, "predator_2": 5}, ValueError, "action for predator_2 must be in"),
        ({"predator_0": 0, "predator_1": 0, "predator_2": 1.0}, TypeError, "action for predator_2"),
        ({"predator_0": 0, "predator_1": 0, "predator_2": 0, "predator_3": 0}, ValueError, "predator_3"),
        ([0, 0, 0], TypeError, "must be a dict"),
    ]
    for actions, error, match in bad:
        with pytest.raises(error, match=match):
            env.step(actions)
        assert (env._cells, env._cycles, env.np_random.bit_generator.state, env.agents) == before
    with pytest.raises(ValueError, match="must map exactly"):
        env.reset(options={"positions": {"prey": (0, 0), "predator_0": (1, 1), "predator_1": (2, 1)}})
    with pytest.raises(ValueError, match="positions overlap"):
        start(env, (5, 5), (0, 0), (0, 0), (4, 4))
    assert (env._cells, env._cycles, env.np_random.bit_generator.state, env.agents) == before


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_predators=1), "n_predators must be an integer >= 2"),
        (dict(n_predators=0), "n_predators must be an integer >= 2"),
        (dict(n_predators=2.0), "n_predators must be an integer >= 2"),
        (dict(n_predators=True), "n_predators must be an integer >= 2"),
        (dict(n_predators="3"), "n_predators must be an integer >= 2"),
        (dict(n_predators=8, grid_size=3), "too many for a 3x3 grid"),
        (dict(n_predators=99), "too many for a 10x10 grid"),
        (dict(n_predators=3, capture_support=3), "capture_support must be an integer in \\[0, 2\\]"),
        (dict(n_predators=2, capture_support=2), "capture_support must be an integer in \\[0, 1\\]"),
        (dict(n_predators=8, capture_support=4), "capture_support must be an integer in \\[0, 3\\]"),
        (dict(n_predators=3, capture_support=-1), "capture_support"),
        (dict(n_predators=3, capture_support=True), "capture_support"),
        (dict(n_predators=3, capture_support=1.0), "capture_support"),
        (dict(exact_state_limit=-1), "exact_state_limit"),
        (dict(exact_state_limit=1.5), "exact_state_limit"),
    ],
)
def test_bad_constructor_arguments_name_the_problem(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PredatorPreyEnv(**kwargs)


def test_the_most_predators_a_grid_takes():
    env = PredatorPreyEnv(grid_size=3, n_predators=7, prey_stay_probability=0.0)  # 8 of 9 cells taken
    env.reset(seed=18)
    rng = np.random.default_rng(18)
    for _ in range(300):
        _, _, terms, _, _ = env.step({a: int(rng.integers(5)) for a in env.agents})
        assert_valid(env, captured=terms["predator_0"])
        if not env.agents:
            env.reset()


# -- the compiled model plays the ParallelEnv's game ----------------------------------


@numba.njit
def _model_run(reset, step, index, data, state, actions, rng, n_steps, states, rewards, terminated, indices, exact):
    rewards_out = np.zeros(actions.shape[1])
    for t in range(n_steps):
        done = step(state, actions[t], rng, data, rewards_out)
        states[t] = state
        rewards[t] = rewards_out
        terminated[t] = done
        if done:
            reset(state, rng, data)
        if exact:
            indices[t] = index(state, data)
    return t


@pytest.mark.parametrize("n, g, relocate", [(2, 10, True), (3, 10, True), (3, 4, False), (4, 10, True), (6, 5, True),
                                            (6, 10, False)])
def test_the_compiled_model_replays_the_parallel_env(n, g, relocate):
    """From the same generator state and actions the model and the ParallelEnv play the same
    game: cells, local rewards, terminations, the starts after captures and the state index."""
    env = PredatorPreyEnv(n_predators=n, grid_size=g, relocate_on_collision=relocate, max_cycles=10**9)
    model = env.compiled_model()
    assert model.n_agents == n and model.state_size == n + 1 and list(model.n_actions) == [5] * n
    n_steps = 4000
    actions = np.random.default_rng(n).integers(0, 5, size=(n_steps, n))
    env.reset(seed=19)
    state = np.array(env._cells, dtype=np.int64)
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = env.np_random.bit_generator.state
    states = np.zeros((n_steps, n + 1), dtype=np.int64)
    rewards = np.zeros((n_steps, n))
    terminated = np.zeros(n_steps, dtype=np.bool_)
    indices = np.zeros(n_steps, dtype=np.int64)
    exact = hasattr(env, "n_states")
    _model_run(model.reset, model.step, model.index, model.data, state, actions, rng, n_steps, states, rewards,
               terminated, indices, exact)
    seen = set()
    for t in range(n_steps):
        _, r, terms, _, infos = env.step(dict(zip(env.possible_agents, actions[t].tolist())))
        assert [r[a] for a in env.possible_agents] == rewards[t].tolist(), t
        assert terms["predator_0"] == terminated[t], t
        seen.add(infos["predator_0"]["event"])
        assert env._cells == tuple(states[t].tolist()), t
        if terms["predator_0"]:
            env.reset()  # the next step compares the start it drew with the model's
        if exact:
            assert env.state_index(env.state()) == indices[t], t
    assert {rules.NONE, rules.COLLISION, rules.FAILED_CAPTURE} <= seen
    assert env.np_random.bit_generator.state == rng.bit_generator.state


# -- rendering ------------------------------------------------------------------------


def test_ansi_and_rgb_draw_every_predator():
    from pursuit_env import render

    env = PredatorPreyEnv(n_predators=12, render_mode="ansi", prey_stay_probability=1.0)
    predators = [(x, 0) for x in range(10)] + [(0, 9), (9, 9)]
    start(env, (5, 5), *predators)
    expected = ["0 1 2 3 4 5 6 7 8 9", *[". " * 9 + "."] * 4, ". . . . . X . . . .", *[". " * 9 + "."] * 3,
                "a . . . . . . . . b"]
    assert env.render() == "\n".join(expected) + "\n"
    env = PredatorPreyEnv(n_predators=12, render_mode="rgb_array")
    start(env, (5, 5), *predators)
    frame = env.render()
    colors = render.entity_colors(13)
    assert colors[:3] == list(render.COLORS) and len(set(colors[3:9])) == 6
    for xy, color in zip([(5, 5), *predators], colors):
        assert tuple(frame[xy[1] * 24 + 12, xy[0] * 24 + 12]) == color
    assert render.entity_symbols(70)[-1] == "#"


def test_ansi_after_a_capture_shows_the_capturer_on_the_prey():
    env = PredatorPreyEnv(grid_size=3, n_predators=3, render_mode="ansi", prey_stay_probability=1.0)
    start(env, (1, 1), (0, 1), (1, 0), (2, 2))
    step(env, RIGHT, STAY, STAY)
    assert env.render() == ". 1 .\n. 0 .\n. . 2\n"


# -- coordinating pairs and group contexts --------------------------------------------


def test_coordinating_pairs_agrees_with_close_to_coordinate_on_every_two_predator_state():
    from pursuit_env import close_to_coordinate, coordinating_pairs

    env = PredatorPreyEnv()
    marked = 0
    for i in range(env.n_states):
        state = env.state_from_index(i)
        pairs = coordinating_pairs(state)
        assert pairs == ([(0, 1)] if close_to_coordinate(state) else [])
        marked += bool(pairs)
    assert marked == 1248


def test_coordinating_pairs_of_four_predators():
    from pursuit_env import coordinating_pairs

    # Relative cells: p0 (1, 0) and p1 (0, 1) both next to the prey; p2 (5, 5) far from all;
    # p3 (5, 7) at distance 2 from p2.
    state = [1, 0, 0, 1, 5, 5, 5, 7]
    assert coordinating_pairs(state) == [(0, 1), (2, 3)]
    assert coordinating_pairs(state, distance=1) == [(0, 1)]
    # (8, 0): distance 2 from the prey across the wrap, so p0 and p1 with it.
    assert coordinating_pairs([1, 0, 0, 1, 8, 0]) == [(0, 1), (0, 2), (1, 2)]
    assert coordinating_pairs([1, 0, 4, 4], grid_size=5) == [(0, 1)]  # on 5x5, (4, 4) is 2 from the prey (corner wrap)


def test_group_context_is_the_pairs_two_predator_state_and_index():
    from pursuit_env import group_context, n_group_states

    two = PredatorPreyEnv()
    four = PredatorPreyEnv(n_predators=4)
    assert n_group_states(2) == two.n_states == 9702 and n_group_states(3) == 941_094
    four.reset(seed=21)
    rng = np.random.default_rng(21)
    seen = set()
    for _ in range(500):
        state = four.state()
        for i, j in [(0, 1), (2, 3), (3, 0), (1, 2)]:
            sub, index = group_context(state, (i, j))
            np.testing.assert_array_equal(sub, state[[2 * i, 2 * i + 1, 2 * j, 2 * j + 1]])
            assert sub.dtype == np.int64 and index == two.state_index(sub)
            seen.add(index)
        sub, index = group_context(state, (2, 0, 3))
        assert 0 <= index < n_group_states(3)
        three = PredatorPreyEnv(n_predators=3)
        assert index == three.state_index(sub)
        _, _, terms, _, _ = four.step({a: int(rng.integers(5)) for a in four.agents})
        if not four.agents:
            four.reset()
    assert len(seen) > 1000
    with pytest.raises(ValueError, match="distinct predator indices in \\[0, 4\\)"):
        group_context(state, (1, 1))
    with pytest.raises(ValueError, match="distinct predator indices"):
        group_context(state, (0, 4))
    with pytest.raises(ValueError, match="on the prey"):
        group_context([0, 0, 1, 0], (0, 1))


# -- the manual policy ----------------------------------------------------------------


def test_the_two_predator_manual_policy_table_is_the_paper_games():
    """sha256 of ``manual_policy_table`` as the two-predator-only implementation (commit 03e05fa,
    before the generalisation) computed it, on 10x10 and 6x6."""
    import hashlib

    from pursuit_env.policies import manual_policy_table

    expected = {10: "8ea68a9fed3360779d0a7d9676a20e237c0fbba4043a8ff65904fe7bd3c9086b",
                6: "8b9de9c37e9feb7ca9e97b391addfe5b231114947828e191a3c558bfd07252c4"}
    for g, digest in expected.items():
        table = manual_policy_table(PredatorPreyEnv(grid_size=g))
        assert table.dtype == np.int64 and hashlib.sha256(table.tobytes()).hexdigest() == digest


@pytest.mark.parametrize("n, support", [(2, 1), (3, 1), (3, 2), (4, 1), (4, 2), (6, 1), (8, 2), (2, 0)])
def test_the_manual_policy_captures_without_collisions_or_failed_captures(n, support):
    """Every episode ends in a capture within 300 steps, with no collision or failed capture
    on the way (capture_support=3 is not covered: see the policy's docstring)."""
    from pursuit_env.policies import manual_policy

    env = PredatorPreyEnv(n_predators=n, capture_support=support)
    env.reset(seed=n * 10 + support)
    lengths = []
    for _ in range(60):
        steps = 0
        while env.agents:
            actions = manual_policy(env.state(), G, support)
            _, rewards, terms, _, infos = env.step(dict(zip(env.possible_agents, actions)))
            steps += 1
            assert infos["predator_0"]["event"] in (rules.NONE, rules.CAPTURE), (steps, env.positions)
            assert steps < 300, env.positions  # no deadlock
        assert terms["predator_0"]
        lengths.append(steps)
        env.reset()
    assert np.mean(lengths) < 40


def test_the_manual_policy_capture_convention_and_idle_predators():
    from pursuit_env.policies import manual_policy

    # p1 (left of the prey) and p2 (below) are adjacent: p1, the first adjacent, moves onto the prey.
    state = [5, 5, 9, 0, 0, 1]
    assert manual_policy(state) == (STAY, RIGHT, STAY)
    assert manual_policy(state, capture_support=2)[1:] == (STAY, STAY)  # waits for a third
    # Six predators: the four nearest head for the four neighbours; the two far ones wait.
    six = [5, 5, 2, 0, 0, 2, 8, 0, 0, 8, 4, 5]
    actions = manual_policy(six)
    assert actions[0] == STAY and actions[5] == STAY and all(a != STAY for a in actions[1:5])


def test_the_exact_model_refuses_other_games_than_the_two_predator_one():
    from pursuit_env import exact

    for kwargs in (dict(n_predators=3), dict(capture_support=0)):
        with pytest.raises(ValueError, match="the exact transition model is the two-predator game's"):
            exact.transition_model(**kwargs)
        with pytest.raises(ValueError, match="two-predator game's"):
            exact.transition_model(PredatorPreyEnv(**kwargs))


@pytest.mark.parametrize("duplicate", ["copy", "deepcopy", "pickle"])
def test_a_copy_of_an_n_predator_env_plays_the_same_game(duplicate):
    import copy
    import pickle

    env = PredatorPreyEnv(n_predators=4, grid_size=5)
    env.reset(seed=22)
    for _ in range(10):
        env.step({a: 1 for a in env.agents})
    twin = {"copy": copy.copy, "deepcopy": copy.deepcopy, "pickle": lambda e: pickle.loads(pickle.dumps(e))}[duplicate](env)
    if duplicate == "copy":  # a shallow copy shares the generator: give it an equal one
        assert twin.np_random is env.np_random
        twin.np_random = copy.deepcopy(env.np_random)
    assert twin.np_random is not env.np_random
    for t in range(500):
        actions = {a: (t * (i + 1)) % 5 for i, a in enumerate(env.possible_agents)}
        first, second = env.step(actions), twin.step(actions)
        assert env._cells == twin._cells and first[1] == second[1], t
        np.testing.assert_array_equal(first[0]["predator_3"], second[0]["predator_3"])
        if not env.agents:
            env.reset()
            twin.reset()
    assert env.np_random.bit_generator.state == twin.np_random.bit_generator.state


def test_close_to_coordinate_refuses_other_states_than_two_predators():
    from pursuit_env import close_to_coordinate

    with pytest.raises(ValueError, match="two-predator state .* got 3 predators'"):
        close_to_coordinate([1, 0, 0, 1, 5, 5])


# -- the learners on n predators --------------------------------------------------------


@pytest.mark.parametrize("n", [3, 4])
def test_the_learners_engine_and_generic_loop_learn_the_same_on_n_predators(n):
    """The engine compiles the n-predator model into its loop (no reference counting) and
    learns exactly what the generic loop learns through the ParallelEnv."""
    from pursuit_env import coordinating_pairs
    from sparse_learners import SparseTabularLearners

    def coordinated(state):
        return bool(coordinating_pairs(state, grid_size=4))

    results = {}
    for backend in ("compiled", "python"):
        env = PredatorPreyEnv(n_predators=n, grid_size=4, max_cycles=200)
        learners = [SparseTabularLearners(env, coordinated=coordinated, seed=3)]  # joint and individual tables
        stats = [learner.learn(env, 30, backend=backend) for learner in learners]
        results[backend] = [(lr._joint_q.copy(), lr._ind_q.copy(), s["steps"].copy()) for lr, s in zip(learners, stats)]
    for compiled, python in zip(results["compiled"], results["python"]):
        for a, b in zip(compiled, python):
            assert np.array_equal(a, b)
    assert results["compiled"][0][2].sum() > 300  # it really learned over many steps
