"""CoordinationGraphLearners' rejected input: a user's context that raises or returns what
``save`` cannot write, observation keys without a state, and archives loaded with a context
of another kind or other sizes. Every rejected call changes nothing (tables, groups,
n_values and the exploration stream as before it); nothing reaches the engine with tables
its context would index beyond.

(Named test_graph_bad_input.py, not test_bad_input.py: see test_learners_bad_input.py.)
"""

import copy
import json
import re

import numpy as np
import pytest
from gymnasium import spaces
from sparse_helpers import S, SpacesEnv, TableEnv, joint_dict, obs, tiny_env

from pursuit_env import GroupContexts, PredatorPreyEnv, coordinating_pairs
from sparse_learners import CoordinationGraphLearners


class Snapshot:
    def __init__(self, learner):
        self.learner = learner
        self.tables = [t.copy() for t in learner._tables]
        self.groups = learner.groups
        self.n_values = learner.n_values
        self.rng = learner._rng.bit_generator.state
        self.episodes = learner.episodes_trained

    def assert_unchanged(self):
        learner = self.learner
        assert learner.groups == self.groups
        assert learner.n_values == self.n_values
        assert len(learner._tables) == len(self.tables)
        assert all(np.array_equal(a, b) for a, b in zip(learner._tables, self.tables))
        assert learner._rng.bit_generator.state == self.rng
        assert learner.episodes_trained == self.episodes


def three_agents():
    """agent_0 (2 actions), agent_1 (3), agent_2 (2); states [0] .. [3]; never stepped."""
    return tiny_env(n_actions=(2, 3, 2))


def pair_12_in_3(state):
    """The pair (1, 2) in state 3 (a group new there), (0, 1) elsewhere."""
    return [(1, 2)] if state[0] == 3 else [(0, 1)]


def state_context(state, group):
    return int(state[0])


def update_terminal(learner, k, actions, rewards):
    learner.update(obs(learner, k), S(k), joint_dict(learner, actions), joint_dict(learner, rewards), obs(learner, k),
                   S(k), terminated=True)


# -- a callable context that raises, or returns what save cannot write --

def raising_on_3(state, group):
    if state[0] == 3 and group == (0,):
        raise KeyError("no such cell")
    return int(state[0])


REJECTED_CALLS = {
    "values": lambda cg: cg.values(obs(cg, 3), S(3)),
    "act": lambda cg: cg.act(obs(cg, 3), S(3), explore=True),
    "update from it": lambda cg: cg.update(obs(cg, 3), S(3), joint_dict(cg, (1, 2, 0)), joint_dict(cg, (1.0, 2.0, 3.0)),
                                           obs(cg, 0), S(0), terminated=False),
    "update into it": lambda cg: cg.update(obs(cg, 0), S(0), joint_dict(cg, (1, 2, 0)), joint_dict(cg, (1.0, 2.0, 3.0)),
                                           obs(cg, 3), S(3), terminated=False),
    # a state seen for the first time, then the raising one: neither gets a row
    "update from a new state into it": lambda cg: cg.update(obs(cg, 1), S(1), joint_dict(cg, (1, 2, 0)),
                                                            joint_dict(cg, (1.0, 2.0, 3.0)), obs(cg, 3), S(3),
                                                            terminated=False),
}


@pytest.mark.parametrize("call", list(REJECTED_CALLS))
def test_a_raising_context_is_named_and_changes_nothing(call):
    """In state 3 the context raises on group (0,), after answering for the new group (1, 2):
    a RuntimeError naming the state and the group (the user's error its cause), and no
    group, row or value added, no random number drawn."""
    cg = CoordinationGraphLearners(three_agents(), coordination=pair_12_in_3, context=raising_on_3, alpha=0.5,
                                   seed=0)
    update_terminal(cg, 0, (1, 2, 0), (2.0, 4.0, 6.0))
    assert cg.groups == [(0,), (1,), (2,), (0, 1)] and cg.n_values == 6 + 2
    before = Snapshot(cg)
    message = "the context raised on state array([3]), group (0,): KeyError('no such cell')"
    with pytest.raises(RuntimeError, match=re.escape(message)) as raised:
        REJECTED_CALLS[call](cg)
    assert isinstance(raised.value.__cause__, KeyError)
    before.assert_unchanged()
    assert cg.values(obs(cg, 0), S(0))[("agent_0", "agent_1")].tolist() == [[0.0, 0.0, 0.0], [0.0, 0.0, 3.0]]


class IndexRaisingOn3:
    """Exact contexts of the three-agent env: the pair (0, 1) and the single agents keyed
    by the state; ``index`` raises in state 3."""

    groups = [(0, 1)]

    def count(self, group):
        return 4

    def index(self, state, group):
        if state[0] == 3:
            raise IndexError("cell off the grid")
        return int(state[0])


def test_a_raising_exact_context_is_named_and_changes_nothing():
    cg = CoordinationGraphLearners(three_agents(), coordination=lambda s: [(0, 1)], context=IndexRaisingOn3(),
                                   alpha=0.5, seed=0)
    before = Snapshot(cg)
    with pytest.raises(RuntimeError, match=re.escape("the context raised on state array([3]), group (0, 1):"
                                                     " IndexError('cell off the grid')")):
        cg.act(obs(cg, 3), S(3))
    before.assert_unchanged()


@pytest.mark.parametrize("key", [[0], {0}, frozenset({0}), (0, [1]), b"0", object, float("nan"),
                                 (1, np.float64("nan"))],
                         ids=["list", "set", "frozenset", "tuple of a list", "bytes", "class",
                              "NaN (equal to no key, a new row at every lookup)", "a tuple holding a NaN"])
def test_a_context_key_save_cannot_write_is_refused_at_first_use(key):
    """Unhashable keys, and hashable ones JSON cannot write back (a set, bytes, a class) or
    no lookup finds again (NaN):
    a TypeError naming the key, the state and the group, before any row is added."""
    cg = CoordinationGraphLearners(three_agents(), coordination=lambda s: [(0, 1)],
                                   context=lambda s, g: key if s[0] == 1 else int(s[0]), seed=0)
    cg.values(obs(cg, 0), S(0))
    before = Snapshot(cg)
    message = (f"the context returned {key!r} on state array([1]), group (0, 1): a key must be an int, float (not"
               " NaN), string, None or tuple of them (save writes the keys)")
    with pytest.raises(TypeError, match=re.escape(message)):
        cg.values(obs(cg, 1), S(1))
    before.assert_unchanged()


def ring(s, actions):
    """Four states around a ring, moved by the joint action; rewards of every kind of sign."""
    return (s + sum(actions) + 1) % 4, (0.5 * actions[0] - 0.25 * s, -0.25 * actions[1], 0.125 * s - actions[2]), False


def numpy_context(state, group):
    """Keys of numpy scalars: an int64 for the pair, an (int32, str_, float64) tuple for a single agent."""
    if len(group) == 2:
        return np.int64(state[0] % 2)
    return np.int32(state[0]), np.str_("single"), np.float64(group[0] / 2)


def test_numpy_context_keys_are_taken_as_python_keys(tmp_path):
    """Numpy scalars key the same rows as the Python numbers they equal, and the learner
    saves, loads and finds its rows again."""
    env = TableEnv(4, [2, 3, 2], ring, max_steps=6)
    cg = CoordinationGraphLearners(env, coordination=lambda s: [(0, 1)], context=numpy_context, seed=3)
    cg.learn(env, 20, backend="python")
    assert cg.n_values == 2 * 6 + 4 * 2
    cg.save(tmp_path / "numpy.npz")

    def python_context(state, group):
        return int(state[0] % 2) if len(group) == 2 else (int(state[0]), "single", group[0] / 2)

    for context in (numpy_context, python_context):
        loaded = CoordinationGraphLearners.load(tmp_path / "numpy.npz", coordination=lambda s: [(0, 1)],
                                                context=context)
        for k in range(4):
            mine, theirs = cg.values(obs(cg, k), S(k)), loaded.values(obs(loaded, k), S(k))
            assert mine.keys() == theirs.keys() and all(mine[g].tobytes() == theirs[g].tobytes() for g in mine)
        assert loaded.n_values == cg.n_values


# -- observation keys: no state needed --

def test_observation_keys_act_and_report_values_without_a_state():
    """key="observations": coordination and context get the tuple of the observations, so
    act and values need no state (as for the other learners); with key="state" it is named."""
    seen = []

    def coordination(observations):
        seen.append(observations)
        return [(0, 1)] if observations[0][0] == 1 else []

    cg = CoordinationGraphLearners(tiny_env(), coordination=coordination, key="observations", alpha=0.5, seed=1)
    cg.update(obs(cg, 1), None, joint_dict(cg, (1, 2)), joint_dict(cg, (1.0, 3.0)), obs(cg, 1), None, terminated=True)
    for values in (cg.values(obs(cg, 1)), cg.values(obs(cg, 1), None)):
        assert list(values) == [("agent_0", "agent_1")]
        assert values[("agent_0", "agent_1")].tolist() == [[0.0, 0.0, 0.0], [0.0, 0.0, 2.0]]
    assert len(seen) == 1 and isinstance(seen[0], tuple) and len(seen[0]) == 2
    twin = copy.deepcopy(cg)
    for k in (0, 1):
        assert cg.act(obs(cg, k), explore=True) == twin.act(obs(twin, k), None, explore=True)
    state_keyed = CoordinationGraphLearners(tiny_env(), coordination=lambda s: [], seed=1)
    before = Snapshot(state_keyed)
    for call in (state_keyed.act, state_keyed.values):
        with pytest.raises(ValueError, match=re.escape('key="state": pass the env\'s state() beside the observations')):
            call(obs(state_keyed, 0))
    before.assert_unchanged()


# -- archives: the context's kind, groups and counts --

class StateContexts:
    """Exact contexts of the three-agent env: ``groups``, every group keyed by the state
    (``n`` contexts each)."""

    def __init__(self, groups=((0, 1),), n=4):
        self.groups, self.n = list(groups), n

    def count(self, group):
        return self.n

    def index(self, state, group):
        return int(state[0])


CONTEXTS = {"none": None, "callable": state_context, "exact": StateContexts()}
DESCRIBED = {"none": "context=None (rows keyed by the learner's key)", "callable": "a callable context",
             "exact": "an exact context object"}


def saved_learner(path, context):
    """A three-agent learner with values in state 0, saved to ``path``."""
    cg = CoordinationGraphLearners(three_agents(), coordination=lambda s: [(0, 1)], context=context, alpha=0.5,
                                   seed=2)
    update_terminal(cg, 0, (1, 2, 1), (1.0, 2.0, 3.0))
    cg.save(path)
    return cg


def load(path, kind):
    return CoordinationGraphLearners.load(path, coordination=lambda s: [(0, 1)], context=CONTEXTS[kind])


def rewrite(path, change_meta):
    with np.load(path) as archive:
        arrays = {k: archive[k] for k in archive.files}
    meta = json.loads(str(arrays.pop("meta")))
    change_meta(meta)
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)


@pytest.mark.parametrize("saved", list(CONTEXTS))
@pytest.mark.parametrize("given", list(CONTEXTS))
def test_load_takes_only_a_context_of_the_kind_saved(tmp_path, saved, given):
    path = tmp_path / "cg.npz"
    cg = saved_learner(path, CONTEXTS[saved])
    if saved != given:
        with pytest.raises(ValueError, match=re.escape(f"cg.npz: saved with {DESCRIBED[saved]}, but load() was given"
                                                       f" {DESCRIBED[given]}; pass the context the learner was built"
                                                       " with")):
            load(path, given)
        return
    loaded = load(path, given)
    assert loaded.n_values == cg.n_values
    mine, theirs = cg.values(obs(cg, 0), S(0)), loaded.values(obs(loaded, 0), S(0))
    assert mine.keys() == theirs.keys() and all(mine[g].tobytes() == theirs[g].tobytes() for g in mine)


@pytest.mark.parametrize("saved", list(CONTEXTS))
def test_archives_without_the_kind_still_load(tmp_path, saved):
    """Archives written before the kind was saved hold only ``exact_contexts``: an exact one
    loads with an exact context, another with None or a callable (it cannot tell which)."""
    path = tmp_path / "old.npz"
    cg = saved_learner(path, CONTEXTS[saved])

    def as_before(meta):
        meta["exact_contexts"] = meta.pop("context") == "exact"

    rewrite(path, as_before)
    accepted = ["exact"] if saved == "exact" else ["none", "callable"]
    for given in CONTEXTS:
        if given in accepted:
            assert load(path, given).n_values == cg.n_values
        else:
            with pytest.raises(ValueError, match=re.escape(f"saved with {' or '.join(DESCRIBED[k] for k in accepted)},"
                                                           f" but load() was given {DESCRIBED[given]}")):
                load(path, given)


@pytest.mark.parametrize("context,message", [
    (StateContexts([(0, 1), (1, 2)]), "the context's groups are [(0, 1), (1, 2)], the tables' [(0, 1)]"),
    (StateContexts([]), "the context's groups are [], the tables' [(0, 1)]"),
    (StateContexts(n=5), "group (0,) has a table of 4 rows, the context counts 5 for it"),
    (StateContexts([(0, 3)]), "the context's groups: unknown agent 3 in group (0, 3)"),
])
def test_load_refuses_an_exact_context_of_other_groups_or_counts(tmp_path, context, message):
    path = tmp_path / "cg.npz"
    saved_learner(path, StateContexts())
    with pytest.raises(ValueError, match=re.escape(message)):
        CoordinationGraphLearners.load(path, coordination=lambda s: [(0, 1)], context=context)


def test_load_refuses_the_pursuit_tables_with_whole_state_contexts(tmp_path):
    """Pair contexts (a predator alone has 99 contexts) loaded with whole-state contexts
    (9,702 for every group) would let the engine write beyond the single agents' tables."""
    cg = CoordinationGraphLearners(PredatorPreyEnv(), coordination=coordinating_pairs, context=GroupContexts(2), seed=0)
    cg.save(tmp_path / "pair.npz")
    with pytest.raises(ValueError, match=re.escape("pair.npz: group (0,) has a table of 99 rows, the context counts"
                                                   " 9702 for it; pass the context the learner was built with")):
        CoordinationGraphLearners.load(tmp_path / "pair.npz", coordination=coordinating_pairs,
                                       context=GroupContexts(2, whole_state=True))
    loaded = CoordinationGraphLearners.load(tmp_path / "pair.npz", coordination=coordinating_pairs,
                                            context=GroupContexts(2))
    assert loaded.n_values == cg.n_values == 2 * 99 * 5 + 9_702 * 25


def test_coordination_and_context_cannot_be_replaced_on_a_learner():
    """The tables and the cached situations follow them: a new one is a new learner."""
    cg = CoordinationGraphLearners(PredatorPreyEnv(), coordination=coordinating_pairs, context=GroupContexts(2), seed=0)
    context = cg.context
    for name, value in (("context", GroupContexts(2, whole_state=True)), ("coordination", lambda state: [])):
        with pytest.raises(AttributeError):
            setattr(cg, name, value)
    assert cg.context is context and cg.coordination is coordinating_pairs


def test_the_engine_refuses_tables_another_context_would_index_beyond():
    """A learner whose context was swapped (behind the read-only attribute) for one with other
    counts: the compiled backend refuses before anything runs (learn and evaluate alike)."""
    env = PredatorPreyEnv()
    cg = CoordinationGraphLearners(env, coordination=coordinating_pairs, context=GroupContexts(2), seed=0)
    cg._context = GroupContexts(2, whole_state=True)
    before = Snapshot(cg)
    message = ("the compiled backend cannot run this learner: group (0,) has a table of 99 rows, the context counts"
               " 9702 for it")
    with pytest.raises(ValueError, match=re.escape(message)):
        cg.learn(env, 2, backend="compiled")
    with pytest.raises(ValueError, match=re.escape(message)):
        cg.evaluate(env, 2, backend="compiled")
    before.assert_unchanged()


@pytest.mark.parametrize("terminated", ["no", 0, None])
def test_update_refuses_a_terminated_flag_that_is_not_a_bool(terminated):
    cg = CoordinationGraphLearners(three_agents(), coordination=pair_12_in_3, context=state_context, seed=0)
    cg.values(obs(cg, 0), S(0))
    snap = Snapshot(cg)
    with pytest.raises(TypeError, match=f"terminated must be True or False, got {re.escape(repr(terminated))}"):
        cg.update(obs(cg, 0), S(0), joint_dict(cg, (1, 2, 0)), joint_dict(cg, (1.0, 2.0, 3.0)), obs(cg, 1), S(1),
                  terminated=terminated)
    snap.assert_unchanged()


@pytest.mark.parametrize("groups", [
    [[0], [1], [2], [-1, 1]],  # an agent index below 0: numpy would wrap it
    [[0], [1], [2], [0, 3]],  # beyond the three agents
    [[0], [1], [2], [1, 0]],  # out of order
    [[0], [0, 1], [2], [1]],  # a single agent's table out of its place
    [[0], [1], [2], [0, 1], [0, 1]],  # a group twice
], ids=["negative", "beyond", "unsorted", "single misplaced", "twice"])
def test_load_refuses_stored_groups_the_tables_cannot_be(tmp_path, groups):
    path = tmp_path / "cg.npz"
    saved_learner(path, None)  # groups [0], [1], [2], [0, 1]
    rewrite(path, lambda meta: meta.update(groups=groups))
    with pytest.raises(ValueError, match=r"the stored groups are not every single agent, then distinct sorted groups "
                                         r"of agents in 0 \.\. 2"):
        load(path, "none")


def test_none_and_numpy_keys_of_a_custom_encoder_save_and_load(tmp_path):
    """A context returning None for a single agent (JSON's null), and the default context
    keyed by a state encoder of numpy integers: both save, load and find their rows."""
    def encoder(state):
        return tuple(np.int64(v) for v in np.ravel(state))

    env = TableEnv(4, [2, 3, 2], ring, max_steps=6)
    for context, kwargs in ((lambda s, g: None if len(g) == 1 else int(s[0]), {}), (None, {"state_encoder": encoder})):
        cg = CoordinationGraphLearners(env, coordination=lambda s: [(0, 1)], context=context, seed=3, **kwargs)
        cg.learn(env, 20, backend="python")
        cg.save(tmp_path / "k.npz")
        loaded = CoordinationGraphLearners.load(tmp_path / "k.npz", coordination=lambda s: [(0, 1)], context=context,
                                                **kwargs)
        for k in range(4):
            mine, theirs = cg.values(obs(cg, k), S(k)), loaded.values(obs(loaded, k), S(k))
            assert mine.keys() == theirs.keys() and all(mine[g].tobytes() == theirs[g].tobytes() for g in mine)
        assert loaded.n_values == cg.n_values


def named_env(names):
    """A :class:`SpacesEnv` of one-cell states whose agents are called ``names``."""
    env = SpacesEnv(spaces.MultiDiscrete([3]), [spaces.Discrete(2), spaces.Discrete(3), spaces.Discrete(4)])
    env.possible_agents = list(names)
    env.action_spaces = dict(zip(names, env.action_spaces.values()))
    env.observation_spaces = dict(zip(names, env.observation_spaces.values()))
    return env


def test_integer_agent_names_are_names_before_indices():
    """With agents named 2, 0 and 1, the group (2, 0) is the agents *named* 2 and 0 (positions
    0 and 1, 2 x 3 joint actions), not positions 2 and 0; 5 is no name and no position."""
    env = named_env([2, 0, 1])
    learner = CoordinationGraphLearners(env, coordination=lambda state: [(2, 0)], seed=0)
    values = learner.values({2: S(0), 0: S(0), 1: S(0)}, S(0))
    assert {group: table.shape for group, table in values.items()} == {(2, 0): (2, 3), (1,): (4,)}
    wrong = CoordinationGraphLearners(env, coordination=lambda state: [(2, 5)], seed=0)
    with pytest.raises(ValueError, match="unknown agent 5"):
        wrong.values({2: S(0), 0: S(0), 1: S(0)}, S(0))


def test_tuple_agent_names_survive_save_and_load(tmp_path):
    """JSON has no tuples: the archive's agent names come back as the env's tuples."""
    names = [(0, "red"), (1, "blue"), (2, "green")]
    env = named_env(names)
    learner = CoordinationGraphLearners(env, coordination=lambda state: [((0, "red"), (2, "green"))], seed=0)
    observations = dict.fromkeys(names, S(1))
    actions = {names[0]: 1, names[1]: 2, names[2]: 3}
    learner.update(observations, S(1), actions, dict.fromkeys(names, 1.0), observations, S(1), terminated=True)
    learner.save(tmp_path / "named.npz")
    loaded = CoordinationGraphLearners.load(tmp_path / "named.npz", coordination=learner.coordination)
    assert loaded.agents == names
    assert loaded.act(observations, S(1)) == learner.act(observations, S(1))
    saved, restored = learner.values(observations, S(1)), loaded.values(observations, S(1))
    assert list(restored) == list(saved) == [((0, "red"), (2, "green")), ((1, "blue"),)]
    assert all(np.array_equal(restored[group], saved[group]) for group in saved)
    assert saved[((0, "red"), (2, "green"))][1, 3] != 0.0  # the update is in the tables compared


# -- exploration the maximiser cannot follow, settings, exact contexts' counts --

def chain_env():
    """Three agents of three actions each, states [0] .. [3]; every step ends the episode."""
    return TableEnv(4, [3, 3, 3], lambda s, a: (s, (0.0, 0.0, 0.0), True))


def chain(state):
    return [(0, 1), (1, 2)]


@pytest.mark.parametrize("call", ["act", "learn"])
def test_refused_exact_boltzmann_exploration_changes_nothing(call):
    """The chain's one component has 27 joint actions, more than the limit: exact Boltzmann
    exploration is refused before a random number is drawn or a row kept."""
    cg = CoordinationGraphLearners(chain_env(), coordination=chain, maximiser="exact", enumeration_limit=20,
                                   exploration="boltzmann", seed=0)
    before = Snapshot(cg)
    with pytest.raises(ValueError, match="27 joint actions, more than enumeration_limit=20"):
        if call == "act":
            cg.act(obs(cg, 2), S(2), explore=True)
        else:
            cg.learn(chain_env(), 1, backend="python")
    before.assert_unchanged()
    assert cg.n_values == 0 and cg._situations == {}
    cg.enumeration_limit = 27  # now enumerable: the refused call never happened
    assert set(cg.act(obs(cg, 2), S(2), explore=True)) == set(cg.agents)


@pytest.mark.parametrize("name,value,message", [
    ("maximiser", "best", r"maximiser must be one of \['auto', 'exact', 'max_plus'\], got 'best'"),
    ("enumeration_limit", 0, "enumeration_limit must be a positive integer, got 0"),
    ("enumeration_limit", 2.5, "enumeration_limit must be a positive integer, got 2.5"),
    ("max_plus_iterations", True, "max_plus_iterations must be a positive integer, got True"),
    ("alpha", float("nan"), "alpha must be a number"),
])
def test_assigned_settings_are_checked(name, value, message):
    cg = CoordinationGraphLearners(chain_env(), coordination=chain)
    before = getattr(cg, name)
    with pytest.raises(ValueError, match=message):
        setattr(cg, name, value)
    assert getattr(cg, name) == before


class CountedContexts:
    """Exact contexts of the pair (0, 1) whose count is ``count``."""

    groups = [(0, 1)]

    def __init__(self, count):
        self._count = count

    def count(self, group):
        return self._count if len(group) == 2 else 4

    def index(self, state, group):
        return 0


@pytest.mark.parametrize("count", [-1, 0, 2.7, "3", True, np.float64(3.0)])
def test_an_exact_context_count_that_is_no_positive_integer_is_refused(count):
    with pytest.raises(ValueError, match=re.escape(f"the context's count((0, 1)) must be a positive integer,"
                                                   f" got {count!r}")):
        CoordinationGraphLearners(three_agents(), coordination=lambda s: [(0, 1)], context=CountedContexts(count))


def test_an_exact_context_count_of_numpy_integers_is_taken():
    cg = CoordinationGraphLearners(three_agents(), coordination=lambda s: [(0, 1)],
                                   context=CountedContexts(np.int64(3)))
    assert cg.n_values == 4 * (2 + 3 + 2) + 3 * 6


def test_a_group_naming_an_agent_twice_says_so():
    cg = CoordinationGraphLearners(three_agents(), coordination=lambda s: [(0, 0)])
    with pytest.raises(ValueError, match=re.escape("group (0, 0) names an agent twice")):
        cg.values(obs(cg, 0), S(0))
