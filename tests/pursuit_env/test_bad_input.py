"""Bad input raises a clear exception naming the problem, and changes nothing.

"Nothing" is the snapshot below: positions, live agents, cycle count, the generator's
state and seed. Accepted-input counterparts are checked too, so that the validation
is not simply rejecting everything.
"""

import math
import sys

import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

from pursuit_env import PredatorPreyEnv, PredatorPreyJointEnv

P0, P1 = "predator_0", "predator_1"
POSITIONS = {"prey": (5, 5), P0: (4, 5), P1: (5, 4)}


def snapshot(env):
    return (
        env.positions if env._cells is not None else None,
        list(env.agents),
        env._cycles,
        env.np_random.bit_generator.state,
        env.np_random_seed,
    )


@pytest.fixture
def env():
    env = PredatorPreyEnv()
    env.reset(seed=3)
    for _ in range(3):  # mid-episode, with a non-trivial cycle count
        env.step({P0: 0, P1: 0})
    return env


def assert_rejected(env, call, exception, match):
    before = snapshot(env)
    with pytest.raises(exception, match=match):
        call()
    assert snapshot(env) == before


# -- step -----------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [5, -1, 100, np.int64(5), np.int8(-1), np.array(7)])
@pytest.mark.parametrize("agent", [P0, P1])
def test_action_out_of_range(env, agent, bad):
    actions = {P0: 0, P1: 0, agent: bad}
    assert_rejected(env, lambda: env.step(actions), ValueError, rf"action for {agent} must be in \[0, 5\)")


@pytest.mark.parametrize("bad", [1.0, 0.0, np.float64(2.0), "1", True, False, np.bool_(True), None, [1], np.array([1])])
@pytest.mark.parametrize("agent", [P0, P1])
def test_action_of_wrong_type(env, agent, bad):
    actions = {P0: 0, P1: 0, agent: bad}
    assert_rejected(env, lambda: env.step(actions), TypeError, rf"action for {agent} must be an integer")


@pytest.mark.parametrize("good", [4, np.int64(3), np.int32(2), np.uint8(1), np.array(4)])
def test_integer_like_actions_are_accepted(env, good):
    before = env._cycles
    env.step({P0: good, P1: 0})
    assert env._cycles == before + 1


@pytest.mark.parametrize("actions", [{P0: 0}, {P1: 0}, {}])
def test_missing_agent(env, actions):
    assert_rejected(env, lambda: env.step(actions), ValueError, r"missing \[")
    if actions:
        missing = P1 if P0 in actions else P0
        with pytest.raises(ValueError, match=rf"missing \['{missing}'\]"):
            env.step(actions)


@pytest.mark.parametrize(
    "actions, unknown",
    [
        ({P0: 0, P1: 0, "predator_2": 0}, "predator_2"),
        ({P0: 0, "prey": 0}, "prey"),
        ({P0: 0, P1: 0, 0: 1}, "0"),
    ],
)
def test_unknown_agent(env, actions, unknown):
    assert_rejected(env, lambda: env.step(actions), ValueError, rf"not live or unknown \['{unknown}'\]")


@pytest.mark.parametrize("actions", [[0, 0], (0, 0), np.array([0, 0]), None, 0, "predator_0"])
def test_actions_not_a_dict(env, actions):
    assert_rejected(env, lambda: env.step(actions), TypeError, "actions must be a dict")


def test_step_before_reset():
    env = PredatorPreyEnv()
    assert_rejected(env, lambda: env.step({P0: 0, P1: 0}), RuntimeError, r"call reset\(\) first")


@pytest.mark.parametrize("what", ["state", "positions", "render"])
def test_undefined_before_reset(what):
    env = PredatorPreyEnv(render_mode="ansi")
    call = {"state": env.state, "positions": lambda: env.positions, "render": env.render}[what]
    with pytest.raises(RuntimeError, match=rf"{what} is undefined before the first reset"):
        call()


def test_step_after_capture():
    env = PredatorPreyEnv()
    env.reset(seed=0, options={"positions": POSITIONS})
    _, _, terms, _, _ = env.step({P0: 4, P1: 0})
    assert terms[P0]
    for actions in ({P0: 0, P1: 0}, {}):
        assert_rejected(env, lambda: env.step(actions), RuntimeError, "no live agents")
    # The final configuration is still readable.
    assert env.positions["prey"] == (5, 5)


def test_step_after_truncation():
    env = PredatorPreyEnv(max_cycles=2, prey_stay_probability=1.0)
    env.reset(seed=0, options={"positions": {"prey": (5, 5), P0: (0, 0), P1: (0, 2)}})
    env.step({P0: 0, P1: 0})
    _, _, _, truncs, _ = env.step({P0: 0, P1: 0})
    assert truncs[P0]
    assert_rejected(env, lambda: env.step({P0: 0, P1: 0}), RuntimeError, "no live agents")
    assert env._cycles == 2


# -- reset options ------------------------------------------------------------------


@pytest.mark.parametrize(
    "change, match",
    [
        ({"prey": (10, 0)}, r"position of prey must have integer coordinates in \[0, 10\)"),
        ({P0: (0, -1)}, rf"position of {P0} must have integer coordinates in \[0, 10\)"),
        ({P1: (3, 10)}, rf"position of {P1} must have integer coordinates"),
        ({P0: (1.5, 2)}, rf"position of {P0} must have integer coordinates"),
        ({P0: (1.0, 2)}, rf"position of {P0} must have integer coordinates"),
        ({P0: ("1", 2)}, rf"position of {P0} must have integer coordinates"),
        ({P0: (True, 2)}, rf"position of {P0} must have integer coordinates"),
        ({P0: (None, 2)}, rf"position of {P0} must have integer coordinates"),
        ({P0: (1, 2, 3)}, rf"position of {P0} must be an \(x, y\) pair"),
        ({P0: 12}, rf"position of {P0} must be an \(x, y\) pair"),
        ({P0: None}, rf"position of {P0} must be an \(x, y\) pair"),
        ({P0: {1: "a", 2: "b"}}, rf"position of {P0} must be an \(x, y\) pair"),  # a dict's keys are no pair
        ({P0: {1, 2}}, rf"position of {P0} must be an \(x, y\) pair"),  # nor is a set, in its own order
        ({P0: (5, 5)}, "positions overlap"),
        ({P1: (4, 5)}, "positions overlap"),
    ],
)
def test_reset_with_bad_position(env, change, match):
    positions = {**POSITIONS, **change}
    assert_rejected(env, lambda: env.reset(seed=99, options={"positions": positions}), ValueError, match)


@pytest.mark.parametrize(
    "positions",
    [
        {"prey": (5, 5), P0: (4, 5)},
        {**POSITIONS, "predator_2": (0, 0)},
        {"prey": (5, 5), P0: (4, 5), "predator_2": (0, 0)},
        {},
        [(5, 5), (4, 5), (5, 4)],
        None,
        {"prey": (5, 5), 0: (4, 5), P1: (5, 4)},  # keys of mixed types: named, not a failed sort
    ],
)
def test_reset_with_missing_or_extra_keys(env, positions):
    match = r"options\[\"positions\"\] must map exactly \['prey', 'predator_0', 'predator_1'\]"
    assert_rejected(env, lambda: env.reset(seed=99, options={"positions": positions}), ValueError, match)


def test_rejected_first_reset_leaves_the_env_unreset():
    env = PredatorPreyEnv()
    bad = {**POSITIONS, P1: (5, 5)}
    assert_rejected(env, lambda: env.reset(seed=1, options={"positions": bad}), ValueError, "overlap")
    assert env._cells is None and env.agents == []


def test_rejected_reset_after_episode_end_keeps_it_ended():
    env = PredatorPreyEnv()
    env.reset(seed=0, options={"positions": POSITIONS})
    env.step({P0: 4, P1: 0})
    assert_rejected(env, lambda: env.reset(seed=5, options={"positions": {}}), ValueError, "must map exactly")
    assert env.agents == []


def test_good_positions_variants_are_accepted():
    env = PredatorPreyEnv()
    env.reset(options={"positions": {"prey": [9, 9], P0: (np.int64(0), np.int8(0)), P1: np.array([3, 4])}})
    assert env.positions == {"prey": (9, 9), P0: (0, 0), P1: (3, 4)}
    env.reset(options={"unknown_key": 1})  # documented: unknown option keys are ignored
    assert env.agents == [P0, P1]


# -- constructor --------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"grid_size": 2}, r"grid_size must be an integer >= 3, got 2"),
        ({"grid_size": 0}, "grid_size must be an integer >= 3"),
        ({"grid_size": -5}, "grid_size must be an integer >= 3"),
        ({"grid_size": 10.0}, "grid_size must be an integer >= 3, got 10.0"),
        ({"grid_size": "10"}, "grid_size must be an integer >= 3"),
        ({"grid_size": True}, "grid_size must be an integer >= 3"),
        ({"grid_size": None}, "grid_size must be an integer >= 3"),
        ({"n_predators": 1}, "n_predators must be an integer >= 2, got 1"),
        ({"n_predators": 2.0}, "n_predators must be an integer >= 2, got 2.0"),
        ({"n_predators": True}, "n_predators must be an integer >= 2, got True"),
        ({"capture_reward": math.nan}, "capture_reward must be a finite number, got nan"),
        ({"collision_reward": math.inf}, "collision_reward must be a finite number, got inf"),
        ({"failed_capture_reward": -math.inf}, "failed_capture_reward must be a finite number, got -inf"),
        ({"step_reward": "-1"}, "step_reward must be a finite number"),
        ({"step_reward": None}, "step_reward must be a finite number"),
        ({"capture_reward": True}, "capture_reward must be a finite number"),
        ({"prey_stay_probability": -0.1}, r"prey_stay_probability must be a number in \[0, 1\], got -0.1"),
        ({"prey_stay_probability": 1.1}, r"prey_stay_probability must be a number in \[0, 1\]"),
        ({"prey_stay_probability": math.nan}, r"prey_stay_probability must be a number in \[0, 1\]"),
        ({"prey_stay_probability": "0.2"}, r"prey_stay_probability must be a number in \[0, 1\]"),
        ({"prey_stay_probability": True}, r"prey_stay_probability must be a number in \[0, 1\]"),
        ({"max_cycles": 0}, "max_cycles must be a positive integer, got 0"),
        ({"max_cycles": -3}, "max_cycles must be a positive integer"),
        ({"max_cycles": 10.0}, "max_cycles must be a positive integer"),
        ({"max_cycles": math.inf}, "max_cycles must be a positive integer"),
        ({"max_cycles": True}, "max_cycles must be a positive integer"),
        ({"relocate_on_collision": 1}, "relocate_on_collision must be True or False, got 1"),
        ({"relocate_on_collision": "no"}, "relocate_on_collision must be True or False"),
        ({"render_mode": "rgb"}, r"render_mode must be None or one of \['ansi', 'rgb_array', 'human'\], got 'rgb'"),
        ({"render_mode": "Human"}, "render_mode must be None or one of"),
        ({"render_mode": 1}, "render_mode must be None or one of"),
        ({"render_mode": ["ansi"]}, "render_mode must be None or one of"),  # unhashable: no TypeError from a lookup
        ({"observation_format": ["box"]}, "observation_format must be one of"),
        ({"capture_reward": 10**400}, "capture_reward must be a finite number"),  # too large for a float
        # numpy integers are accepted; their fixed-width arithmetic must not wrap the limit
        ({"n_predators": np.int8(127)}, "n_predators=127 is too many for a 10x10 grid"),
        ({"n_predators": np.uint8(255)}, "n_predators=255 is too many"),
    ],
)
def test_invalid_constructor_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PredatorPreyEnv(**kwargs)
    with pytest.raises(ValueError, match=match):  # the joint env passes them through
        PredatorPreyJointEnv(**kwargs)


def test_valid_constructor_edge_values():
    for kwargs in (
        {"grid_size": 3},
        {"grid_size": np.int64(5)},
        {"grid_size": np.int8(12)},  # 144 cells, though 12 * 12 wraps in int8
        {"prey_stay_probability": 0},
        {"prey_stay_probability": 1},
        {"max_cycles": 1},
        {"capture_reward": np.float32(2.5), "step_reward": 0},
        {"render_mode": None},
    ):
        env = PredatorPreyEnv(**kwargs)
        env.reset(seed=0)
        _, rewards, _, _, _ = env.step({P0: 0, P1: 0})
        assert all(type(r) is float for r in rewards.values())


def test_unknown_constructor_argument():
    with pytest.raises(TypeError, match="unexpected keyword argument 'gridsize'"):
        PredatorPreyEnv(gridsize=10)


# -- joint env ----------------------------------------------------------------------


@pytest.fixture
def joint():
    env = PredatorPreyJointEnv()
    env.reset(seed=4)
    env.step([0, 0])
    return env


@pytest.mark.parametrize("action", [[0], [0, 0, 0], [[0, 0]], 0, np.zeros((2, 1), dtype=np.int64), []])
def test_joint_env_wrong_shape_action(joint, action):
    assert_rejected(joint.game, lambda: joint.step(action), ValueError, r"joint action must have shape \(2,\)")


def test_joint_env_out_of_range_and_wrong_type_actions(joint):
    assert_rejected(joint.game, lambda: joint.step([5, 0]), ValueError, r"action for predator_0 must be in \[0, 5\)")
    assert_rejected(joint.game, lambda: joint.step([0, -1]), ValueError, r"action for predator_1 must be in")
    assert_rejected(joint.game, lambda: joint.step([0.5, 1]), TypeError, "action for predator_0 must be an integer")
    # a bool beside an int: numpy would make the pair an int array, so the elements are checked as given
    assert_rejected(joint.game, lambda: joint.step([True, 4]), TypeError, "action for predator_0 must be an integer")
    assert_rejected(joint.game, lambda: joint.step(np.array([0.0, 1.0])), TypeError, "action for predator_0 must be")


@pytest.mark.parametrize("action", [[1, 4], (1, 4), np.array([1, 4]), [np.int64(1), np.uint8(4)]])
def test_joint_env_accepts_integer_sequences(joint, action):
    reference = PredatorPreyJointEnv()
    reference.reset(seed=4)
    reference.step([0, 0])
    assert joint.step(action)[1:] == reference.step([1, 4])[1:]
    assert joint.game.positions == reference.game.positions


# -- state encoding -----------------------------------------------------------------


@pytest.mark.parametrize(
    "state, match",
    [
        ([1, 0, 2], "not a state of this environment"),
        ([[1, 0], [2, 0]], "not a state of this environment"),
        ([1, 0, 2, 0, 0], "not a state of this environment"),
        ([10, 0, 2, 0], "not a state of this environment"),
        ([1, 0, 2, -1], "not a state of this environment"),
        ([1.5, 0, 2, 0], "not a state of this environment"),
        ([1.0, 0, 2, 0], "not a state of this environment"),
        (["1", "0", "2", "0"], "not a state of this environment"),
        ([True, False, False, True], "not a state of this environment"),
        (None, "not a state of this environment"),
        ([0, 0, 2, 0], "not a reachable state .*a predator on the prey"),
        ([3, 4, 0, 0], "not a reachable state"),
        ([3, 4, 3, 4], "not a reachable state .*on the other"),
    ],
)
def test_state_index_of_invalid_state(state, match):
    env = PredatorPreyEnv()
    with pytest.raises(ValueError, match=match):
        env.state_index(state)


def test_state_index_accepts_integer_arrays_and_lists():
    env = PredatorPreyEnv()
    i = env.state_index(np.array([1, 0, 2, 0], dtype=np.int64))
    assert i == env.state_index([1, 0, 2, 0]) == env.state_index(np.array([1, 0, 2, 0], dtype=np.uint8)) == 0
    assert env.state_index((9, 9, 8, 9)) == env.n_states - 1


@pytest.mark.parametrize("index", [-1, 9702, 10**6, 1.0, 0.5, True, "3", None, np.int64(9702)])
def test_state_from_index_out_of_range(index):
    env = PredatorPreyEnv()
    with pytest.raises(ValueError, match=r"state index must be an integer in \[0, 9702\)"):
        env.state_from_index(index)


def test_state_from_index_accepts_numpy_integers():
    env = PredatorPreyEnv()
    np.testing.assert_array_equal(env.state_from_index(np.int64(9701)), [9, 9, 8, 9])
    np.testing.assert_array_equal(env.state_from_index(0), [1, 0, 2, 0])


def test_joint_env_rejected_reset_keeps_the_stream():
    env = PredatorPreyJointEnv()
    env.reset(seed=3)
    before = env.np_random.bit_generator.state
    with pytest.raises(ValueError, match="positions"):
        env.reset(seed=99, options={"positions": {"prey": (0, 0)}})
    assert env.np_random.bit_generator.state == before


def test_joint_env_rejected_human_reset_keeps_the_stream(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # a plain install: import pygame -> ImportError
    env = PredatorPreyJointEnv(render_mode="human")
    before, game_stream = env.np_random.bit_generator.state, env.game.np_random
    with pytest.raises(DependencyNotInstalled, match="pygame"):
        env.reset(seed=99)
    assert env.np_random.bit_generator.state == before and env.game.np_random is game_stream


@pytest.mark.parametrize("make", [PredatorPreyEnv, PredatorPreyJointEnv])
def test_options_must_be_a_mapping(make):
    env = make()
    env.reset(seed=3)
    game = env if isinstance(env, PredatorPreyEnv) else env.game
    before = snapshot(game)
    with pytest.raises(TypeError, match="options must be a dict or None, got int"):
        env.reset(seed=5, options=5)
    assert snapshot(game) == before


# -- the coordination predicates, contexts and the manual policy --------------------

from pursuit_env import GroupContexts, close_to_coordinate, coordinating_pairs, group_context  # noqa: E402
from pursuit_env.policies import manual_policy  # noqa: E402

NOT_STATES = {
    "a coordinate below 0 (would wrap to another cell)": [-1, 0, 1, 0],
    "a coordinate beyond the grid": [10, 0, 1, 0],
    "an odd length": [1, 0, 2, 0, 3],
    "one predator": [1, 0],
    "a float coordinate": [1.5, 0, 2, 0],
    "a bool coordinate": [True, 0, 2, 0],
    "two predators on one cell": [1, 0, 1, 0],
    "not a sequence": 5,
}


@pytest.mark.parametrize("name", list(NOT_STATES))
def test_functions_of_a_state_refuse_what_is_no_state(name):
    state = NOT_STATES[name]
    match = "two predators on one cell" if "one cell" in name else r"a state is \[dx_0, dy_0, dx_1, dy_1, \.\.\.\]"
    for call in (lambda: close_to_coordinate(state), lambda: coordinating_pairs(state),
                 lambda: group_context(state, (0, 1)), lambda: manual_policy(state)):
        with pytest.raises(ValueError, match=match):
            call()


def test_functions_of_a_state_take_numpy_states_and_a_capture():
    state = np.array([9, 0, 9, 2], dtype=np.int32)  # two apart across the edge
    assert close_to_coordinate(state) is True and coordinating_pairs(state) == [(0, 1)]
    assert coordinating_pairs([0, 0, 5, 5, 5, 6]) == [(1, 2)]  # predator 0 on the prey, after a capture
    with pytest.raises(ValueError, match="a predator is on the prey"):
        manual_policy([0, 0, 5, 5])


@pytest.mark.parametrize("support", [-1, 2, 1.0, True])
def test_manual_policy_refuses_a_capture_support_the_game_cannot_have(support):
    with pytest.raises(ValueError, match=r"capture_support must be an integer in \[0, 1\] with 2 predators"):
        manual_policy([1, 0, 5, 5], capture_support=support)


@pytest.mark.parametrize("group", [(0, 9), (0, 0), (), (1, 0), (0, 1, 2), (0.0, 1.0), (True,), (False, True),
                                   (np.bool_(False), 1)])
def test_group_contexts_refuse_groups_of_no_table(group):
    """Floats and bools compare equal to the indices of a table's group (0.0 == 0, True == 1)
    but are none: refused in both kinds of contexts, as group_context refuses them."""
    contexts = GroupContexts(3)
    whole = GroupContexts(3, whole_state=True)
    for call in (lambda: contexts.count(group), lambda: contexts.index([1, 0, 2, 0, 3, 0], group),
                 lambda: whole.count(group), lambda: whole.index([1, 0, 2, 0, 3, 0], group)):
        with pytest.raises(ValueError, match=r"group must be a predator \(i,\) or a pair \(i, j\), i < j, of 3"):
            call()


@pytest.mark.parametrize("group", [(0.9, 1.7), ("0", "2"), (True, 2), (np.bool_(False), 1)])
def test_group_context_refuses_indices_that_are_no_integers(group):
    with pytest.raises(ValueError, match=r"group must list distinct predator indices in \[0, 3\)"):
        group_context(np.array([1, 0, 2, 0, 5, 5]), group)


@pytest.mark.parametrize("grid_size", [2, 2.0, True, "10"])
def test_the_state_functions_refuse_a_grid_the_env_refuses(grid_size):
    for call in (lambda: manual_policy([1, 0, 1, 1], grid_size=grid_size),
                 lambda: coordinating_pairs([1, 0, 1, 1], grid_size=grid_size),
                 lambda: group_context([1, 0, 1, 1], (0,), grid_size=grid_size)):
        with pytest.raises(ValueError, match="grid_size must be an integer >= 3"):
            call()


def test_group_contexts_without_pairs_refuse_a_pair_and_differ_from_those_with():
    singles = GroupContexts(3, pairs=False)
    assert singles.groups == [] and singles.count((1,)) == 99
    for call in (lambda: singles.count((0, 1)), lambda: singles.index([1, 0, 2, 0, 3, 0], (0, 1))):
        with pytest.raises(ValueError, match=r"group must be a predator \(i,\) \(these contexts have no pairs: "
                                             r"pairs=False\) of 3, got \(0, 1\)"):
            call()
    assert singles != GroupContexts(3) and hash(singles) != hash(GroupContexts(3))
    assert "pairs=False" in repr(singles)


def test_group_contexts_refuse_a_state_of_another_game_and_bad_arguments():
    with pytest.raises(ValueError, match="a state of 3 predators has 6 coordinates"):
        GroupContexts(3, whole_state=True).index([1, 0, 2, 0, 3, 0, 4, 0], (0, 1))
    for kwargs in ({"grid_size": 2.7}, {"grid_size": -1}, {"grid_size": True}):
        with pytest.raises(ValueError, match="grid_size must be an integer >= 3"):
            GroupContexts(3, **kwargs)
    assert GroupContexts(np.int64(3)) == GroupContexts(3)  # numpy integers, as the env takes them


# -- the AEC env --

@pytest.mark.parametrize("make", ["env", "raw_env"])
@pytest.mark.parametrize("n", [2, 3])
def test_aec_env_refuses_a_bad_action_at_its_own_step_and_plays_on(make, n):
    """Each agent's action is checked when given (PettingZoo's conversion alone stored it and
    failed at the last agent's step, naming the first, and then at every step until reset)."""
    from pursuit_env import predator_prey_v0

    env, twin = (getattr(predator_prey_v0, make)(n_predators=n) for _ in range(2))
    env.reset(seed=3)
    twin.reset(seed=3)
    for k in range(n):
        agent = f"predator_{k}"
        assert env.agent_selection == agent
        bad = (TypeError, AssertionError) if make == "env" else TypeError  # env: PettingZoo's bounds check first
        with pytest.raises(bad, match=f"action for {agent} must be an integer|action is not in action space"):
            env.step(True)
        assert env.agent_selection == agent  # refused, nothing stored
        env.step(k % 5)
        twin.step(k % 5)
    assert env.unwrapped.positions == twin.unwrapped.positions and env.rewards == twin.rewards
