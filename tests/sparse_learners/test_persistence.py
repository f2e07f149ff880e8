"""save / load: round trips, continuing training after a load, and rejected files."""

import copy
import json
import zipfile

import numpy as np
import pytest
from gymnasium import spaces
from sparse_helpers import S, SpacesEnv, TableEnv, obs

from pursuit_env import PredatorPreyEnv, close_to_coordinate
from sparse_learners import IndependentLearners, MDPLearners, SparseTabularLearners


def walk(s, actions):
    """A growing-tables env: 7 states, the joint action moves the walker; state 6 is terminal."""
    a0, a1 = actions
    s_next = min(6, (s + a0 + 2 * a1) % 7)
    rewards = (-1.0 + 3.0 * (s_next == 6), -1.0 - 0.5 * a1)
    return s_next, rewards, s_next == 6


def walk_env():
    return TableEnv(7, [2, 3], walk, max_steps=12)


def predicate(state):
    return bool(state[0] % 3 == 1)


GROWING = {
    "il": lambda env, **kw: IndependentLearners(env, **kw),
    "mdp": lambda env, **kw: MDPLearners(env, **kw),
    "sparse": lambda env, **kw: SparseTabularLearners(env, coordinated=predicate, shares="q", **kw),
}
EXACT = {
    "il": lambda env, **kw: IndependentLearners(env, **kw),
    "mdp": lambda env, **kw: MDPLearners(env, **kw),
    "sparse": lambda env, **kw: SparseTabularLearners(env, coordinated=close_to_coordinate, shares="reward", **kw),
}


def assert_same_learner(a, b):
    assert type(a) is type(b)
    assert a.n_values == b.n_values
    assert np.array_equal(a._joint_q[: a._n_joint_rows], b._joint_q[: b._n_joint_rows])
    n = max([a._n_ind_rows] + [len(r) for r in a._obs_rows])
    assert np.array_equal(a._ind_q[:n], b._ind_q[:n])
    for name in ("alpha", "gamma", "temperature", "initial_q", "exploration", "epsilon", "shares", "greedy_ties",
                 "agents", "episodes_trained"):
        assert getattr(a, name) == getattr(b, name), name
    assert a.n_actions.tolist() == b.n_actions.tolist()


@pytest.mark.parametrize("kind", list(GROWING))
def test_round_trip_growing(kind, tmp_path):
    env = walk_env()
    learner = GROWING[kind](env, alpha=0.4, gamma=0.8, temperature=0.7, initial_q=1.5, seed=3)
    learner.learn(env, 30, backend="python")
    assert learner.n_values > 20
    path = tmp_path / "learner.npz"
    learner.save(path)
    loaded = type(learner).load(path, coordinated=predicate if kind == "sparse" else None)
    assert_same_learner(learner, loaded)
    # every state the walk visited: values, and actions (greedy and exploring: the stream is restored)
    for k in range(6):
        assert {a: v.tolist() for a, v in learner.values(obs(learner, k), S(k)).items()} == \
               {a: v.tolist() for a, v in loaded.values(obs(loaded, k), S(k)).items()}
        for explore in (False, True):
            assert learner.act(obs(learner, k), S(k), explore=explore) == loaded.act(obs(loaded, k), S(k),
                                                                                     explore=explore)


@pytest.mark.parametrize("kind", list(GROWING))
def test_continue_training_after_load_growing(kind, tmp_path):
    env = walk_env()
    learner = GROWING[kind](env, alpha=0.4, seed=5)
    learner.learn(env, 10, backend="python")
    learner.save(tmp_path / "a.npz")
    env_copy = copy.deepcopy(env)
    learner.learn(env, 25, backend="python")
    loaded = type(learner).load(tmp_path / "a.npz", coordinated=predicate if kind == "sparse" else None)
    loaded.learn(env_copy, 25, backend="python")
    assert_same_learner(learner, loaded)
    assert loaded.episodes_trained == 35


def test_sparse_growing_load_without_predicate_raises_on_unseen_states(tmp_path):
    env = TableEnv(7, [2, 3], walk, max_steps=12)
    learner = SparseTabularLearners(env, coordinated=predicate, seed=0)
    learner.values(obs(learner, 0), S(0))
    learner.values(obs(learner, 1), S(1))
    learner.save(tmp_path / "a.npz")
    loaded = SparseTabularLearners.load(tmp_path / "a.npz")
    assert set(loaded.values(obs(loaded, 1), S(1))) == {"joint"}  # states seen at save time work
    with pytest.raises(RuntimeError, match=r"state array\(\[4\]\).*pass coordinated= to load\(\)"):
        loaded.values(obs(loaded, 4), S(4))
    # IL and MDP learners' predicates are fixed by their class: they need none
    for cls in (IndependentLearners, MDPLearners):
        learner = cls(env, seed=0)
        learner.values(obs(learner, 0), S(0))
        learner.save(tmp_path / "b.npz")
        loaded = cls.load(tmp_path / "b.npz")
        loaded.values(obs(loaded, 4), S(4))
        assert loaded.n_values == 2 * learner.n_values


@pytest.fixture(scope="module")
def pursuit_learners():
    """Exact learners trained 30 episodes (engine), saved; and the saved files."""
    out = {}
    for kind, make in EXACT.items():
        env = PredatorPreyEnv(max_cycles=300)
        learner = make(env, seed=8)
        learner.learn(env, 30, backend="compiled")
        out[kind] = learner
    return out


@pytest.mark.parametrize("kind", list(EXACT))
def test_round_trip_exact(kind, pursuit_learners, tmp_path):
    """An exact learner loads without its predicate (every state's situation is stored)."""
    learner = copy.deepcopy(pursuit_learners[kind])
    learner.save(tmp_path / "x.npz")
    loaded = type(learner).load(tmp_path / "x.npz")
    assert_same_learner(learner, loaded)
    assert loaded._exact
    env = PredatorPreyEnv()
    for index in range(0, env.n_states, 97):
        state = env.state_from_index(index)
        o = {"predator_0": state, "predator_1": state[[2, 3, 0, 1]]}
        a, b = learner.values(o, state), loaded.values(o, state)
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
        assert learner.act(o, state, explore=True) == loaded.act(o, state, explore=True)
    ev = {b: x.evaluate(PredatorPreyEnv(max_cycles=300), 5, seed=1) for b, x in (("orig", learner), ("load", loaded))}
    assert np.array_equal(ev["orig"]["steps"], ev["load"]["steps"])


@pytest.mark.parametrize("backend", ["compiled", "python"])
@pytest.mark.parametrize("kind", list(EXACT))
def test_continue_training_after_load_exact(kind, backend, pursuit_learners, tmp_path):
    """Continuing after save/load trains exactly as continuing without: the learner's
    exploration stream and (engine) its game stream are restored; the generic loop's game
    stream is the env's own (here a copy of the env in the same state)."""
    if backend == "python":
        env = PredatorPreyEnv(max_cycles=300)
        learner = EXACT[kind](env, seed=8)
        learner.learn(env, 10, backend="python")
    else:
        learner, env = copy.deepcopy(pursuit_learners[kind]), None
    learner.save(tmp_path / "x.npz")
    env_copy = copy.deepcopy(env)
    learner.learn(env or PredatorPreyEnv(max_cycles=300), 15, backend=backend)
    loaded = type(learner).load(tmp_path / "x.npz")
    loaded.learn(env_copy or PredatorPreyEnv(max_cycles=300), 15, backend=backend)
    assert_same_learner(learner, loaded)
    assert np.array_equal(learner._joint_q, loaded._joint_q) and np.array_equal(learner._ind_q, loaded._ind_q)


def test_round_trip_before_any_training(tmp_path):
    env = PredatorPreyEnv(max_cycles=300)
    learner = SparseTabularLearners(env, coordinated=close_to_coordinate, seed=4)
    learner.save(tmp_path / "x.npz")
    loaded = SparseTabularLearners.load(tmp_path / "x.npz")
    learner.learn(env, 5, backend="compiled")
    loaded.learn(PredatorPreyEnv(max_cycles=300), 5, backend="compiled")
    assert np.array_equal(learner._ind_q, loaded._ind_q) and np.array_equal(learner._joint_q, loaded._joint_q)


def test_round_trip_observation_keys(tmp_path):
    env = SpacesEnv(spaces.Discrete(2), [spaces.Discrete(2), spaces.Discrete(3)],
                    observation_spaces=[spaces.Discrete(4), spaces.MultiDiscrete([3, 3])])
    learner = IndependentLearners(env, key="own_observation", alpha=0.5)
    o1 = {"agent_0": 1, "agent_1": np.array([2, 0])}
    o2 = {"agent_0": 3, "agent_1": np.array([0, 2])}
    learner.update(o1, 0, {"agent_0": 1, "agent_1": 2}, {"agent_0": 2.0, "agent_1": 4.0}, o2, 0, terminated=False)
    learner.save(tmp_path / "o.npz")
    loaded = IndependentLearners.load(tmp_path / "o.npz")
    assert loaded.n_values == learner.n_values == 2 * 2 + 2 * 3
    for o in (o1, o2):
        assert {a: v.tolist() for a, v in loaded.values(o, 1).items()} == \
               {a: v.tolist() for a, v in learner.values(o, 1).items()}
    assert loaded.values(o1, 0)["agent_1"].tolist() == [0.0, 0.0, 2.0]


def test_custom_state_encoder_must_be_given_again(tmp_path):
    box = spaces.Box(0.0, 1.0, shape=(1,))
    env = SpacesEnv(box, [spaces.Discrete(2), spaces.Discrete(2)])

    def encoder(x):
        return (round(float(x[0]) * 10),)

    learner = IndependentLearners(env, alpha=0.5, state_encoder=encoder)
    o = {"agent_0": None, "agent_1": None}
    learner.update(o, np.array([0.31]), {"agent_0": 1, "agent_1": 0}, {"agent_0": 2.0, "agent_1": 4.0}, o,
                   np.array([0.31]), terminated=True)
    learner.save(tmp_path / "e.npz")
    with pytest.raises(ValueError, match="custom state_encoder or observation_encoders; pass the same to load"):
        IndependentLearners.load(tmp_path / "e.npz")
    loaded = IndependentLearners.load(tmp_path / "e.npz", state_encoder=encoder)
    assert loaded.values(o, np.array([0.29]))["agent_0"].tolist() == [0.0, 1.0]
    assert loaded.n_values == 4


@pytest.mark.parametrize("cls", ["IL", "CG"])
def test_a_loaded_learner_keys_as_it_was_built(cls, tmp_path):
    """The archive holds how each key space is encoded: a loaded learner refuses what the
    one it was saved from refused (an array for a Discrete state, a state outside the
    space), and an archive from before (no key specs) keys as then, integers flattened."""
    from sparse_learners import CoordinationGraphLearners

    env = SpacesEnv(spaces.Discrete(3), [spaces.Discrete(2), spaces.Discrete(2)])
    if cls == "IL":
        learner, load = IndependentLearners(env), IndependentLearners.load
    else:
        learner = CoordinationGraphLearners(env, coordination=lambda s: [(0, 1)])
        load = lambda path: CoordinationGraphLearners.load(path, coordination=lambda s: [(0, 1)])  # noqa: E731
    o = {"agent_0": None, "agent_1": None}
    learner.values(o, 2)
    learner.save(tmp_path / "k.npz")
    loaded = load(tmp_path / "k.npz")
    for state, error in ((np.array([1]), TypeError), (3, ValueError), (1.0, TypeError)):
        for which in (learner, loaded):
            with pytest.raises(error, match="cannot key the tables on state"):
                which.values(o, state)
    assert loaded.n_values == learner.n_values
    rewrite(tmp_path / "k.npz", tmp_path / "old.npz", lambda meta: meta.pop("key_specs"))
    old_values = list(load(tmp_path / "old.npz").values(o, np.array([2])).values())
    assert old_values[0].shape == (2,) * (2 if cls == "CG" else 1)


# -- rejected files --

@pytest.fixture
def saved(tmp_path, pursuit_learners):
    path = tmp_path / "good.npz"
    pursuit_learners["sparse"].save(path)
    return path


def rewrite(path, out, change_meta=None, change_arrays=None):
    with np.load(path) as archive:
        arrays = {k: archive[k] for k in archive.files}
    meta = json.loads(str(arrays.pop("meta")))
    if change_meta:
        change_meta(meta)
    if change_arrays:
        change_arrays(arrays)
    np.savez(out, meta=np.array(json.dumps(meta)), **arrays)
    return out


def test_corrupt_file(saved, tmp_path):
    data = bytearray(saved.read_bytes())
    data[len(data) // 2] ^= 0xFF  # inside the stored tables: the zip CRC check fails
    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"corrupt.npz: not a readable learner archive \(Bad CRC-32"):
        SparseTabularLearners.load(bad)


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.5, 0.99])
def test_truncated_file(saved, tmp_path, fraction):
    data = saved.read_bytes()
    bad = tmp_path / "truncated.npz"
    bad.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(ValueError, match="truncated.npz: not a readable learner archive"):
        SparseTabularLearners.load(bad)


@pytest.mark.parametrize("content", [b"not a learner at all" * 10, b"\x93NUMPY garbage"])
def test_garbage_and_plain_npy_files(tmp_path, content):
    bad = tmp_path / "garbage.npz"
    bad.write_bytes(content)
    with pytest.raises(ValueError, match="not a readable learner archive"):
        SparseTabularLearners.load(bad)
    plain = tmp_path / "plain.npy"
    np.save(plain, np.arange(3))
    with pytest.raises(ValueError, match=r"plain.npy: not a readable learner archive \(not an .npz archive\)"):
        SparseTabularLearners.load(plain)
    with pytest.raises(ValueError, match="not a readable learner archive"):
        SparseTabularLearners.load(tmp_path / "missing.npz")


def test_zip_without_meta(tmp_path):
    bad = tmp_path / "nometa.npz"
    np.savez(bad, joint_q=np.zeros((1, 1)))
    with pytest.raises(ValueError, match="nometa.npz: not a readable learner archive"):
        SparseTabularLearners.load(bad)
    with zipfile.ZipFile(tmp_path / "other.npz", "w") as z:
        z.writestr("meta.npy", b"nonsense")
    with pytest.raises(ValueError, match="not a readable learner archive"):
        SparseTabularLearners.load(tmp_path / "other.npz")


@pytest.mark.parametrize("version", [0, 2, "1", None])
def test_other_format_version(saved, tmp_path, version):
    def change(meta):
        if version is None:
            del meta["format_version"]
        else:
            meta["format_version"] = version

    bad = rewrite(saved, tmp_path / "v.npz", change)
    with pytest.raises(ValueError, match=rf"v.npz: format version {version!r}, this library reads 1"):
        SparseTabularLearners.load(bad)


def test_meta_not_an_object(saved, tmp_path):
    bad = tmp_path / "list.npz"
    np.savez(bad, meta=np.array(json.dumps([1, 2])))
    with pytest.raises(ValueError, match="format version None"):
        SparseTabularLearners.load(bad)


@pytest.mark.parametrize("cls", [IndependentLearners, MDPLearners])
def test_other_learner_class(saved, cls):
    with pytest.raises(ValueError, match=rf"holds a SparseTabularLearners, not a {cls.__name__}"):
        cls.load(saved)


def test_inconsistent_archive(saved, tmp_path):
    bad = rewrite(saved, tmp_path / "shape.npz", change_arrays=lambda a: a.update(joint_q=a["joint_q"][:-1]))
    with pytest.raises(ValueError, match="inconsistent learner archive.*table shapes do not match"):
        SparseTabularLearners.load(bad)
    bad = rewrite(saved, tmp_path / "key.npz", change_meta=lambda m: m.pop("hyperparameters"))
    with pytest.raises(ValueError, match="inconsistent learner archive"):
        SparseTabularLearners.load(bad)


# -- copies --

@pytest.mark.parametrize("kind", list(GROWING))
def test_deepcopy_is_an_independent_learner(kind):
    """A deep copy trains its own tables, and what it trains is what it reports (the
    kernels write through a 2-D view of the individual table, which a copy must keep)."""
    env = walk_env()
    learner = GROWING[kind](env, alpha=0.5, seed=2)
    learner.learn(env, 5, backend="python")
    clone = copy.deepcopy(learner)
    before = {k: {a: v.tolist() for a, v in learner.values(obs(learner, k), S(k)).items()} for k in range(7)}
    clone.learn(copy.deepcopy(env), 20, backend="python")
    learner.learn(env, 20, backend="python")
    for k in range(7):
        a, b = learner.values(obs(learner, k), S(k)), clone.values(obs(clone, k), S(k))
        assert a.keys() == b.keys() and all(np.array_equal(a[x], b[x]) for x in a)
    assert any({a: v.tolist() for a, v in learner.values(obs(learner, k), S(k)).items()} != before[k]
               for k in range(7))
    # and the two are independent
    k = 0
    o = obs(clone, k)
    clone.update(o, S(k), {"agent_0": 1, "agent_1": 2}, {"agent_0": 100.0, "agent_1": 100.0}, o, S(k),
                 terminated=True)
    assert not all(np.array_equal(v, learner.values(o, S(k))[a]) for a, v in clone.values(o, S(k)).items())


def test_greedy_ties_are_saved_and_old_archives_break_ties_at_random(tmp_path):
    env = walk_env()
    learner = MDPLearners(env, seed=2, greedy_ties="first")
    learner.learn(env, 3)
    learner.save(tmp_path / "first.npz")
    assert MDPLearners.load(tmp_path / "first.npz").greedy_ties == "first"
    old = rewrite(tmp_path / "first.npz", tmp_path / "old.npz",
                  change_meta=lambda m: m["hyperparameters"].pop("greedy_ties"))
    assert MDPLearners.load(old).greedy_ties == "random"


# -- archives whose contents the kernels would trust --

@pytest.mark.parametrize("name, value, match", [
    ("alpha", float("nan"), "alpha must be a number"), ("alpha", -1.0, r"alpha must be in \(0.0, 1.0\]"),
    ("alpha", "0.3", "alpha must be a number"), ("gamma", 5.0, "gamma must be in"),
    ("temperature", 0.0, "temperature must be in"), ("temperature", -1.0, "temperature must be in"),
    ("epsilon", 7.0, "epsilon must be in"), ("exploration", "softmax", "exploration must be one of"),
    ("shares", "nope", "shares must be one of"), ("greedy_ties", ["first"], "greedy_ties must be one of"),
])
def test_hyperparameters_of_an_archive_are_checked(saved, tmp_path, name, value, match):
    bad = rewrite(saved, tmp_path / "h.npz", change_meta=lambda m: m["hyperparameters"].update({name: value}))
    with pytest.raises(ValueError, match=f"inconsistent learner archive.*{match}"):
        SparseTabularLearners.load(bad)


def test_rows_of_an_archive_are_checked(tmp_path):
    env = walk_env()
    learner = GROWING["sparse"](env, seed=3)
    learner.learn(env, 10, backend="python")
    learner.save(tmp_path / "a.npz")

    def move(index, by):
        def change(meta):
            coordinated = [c for c, _ in meta["state_situations"]]
            k = coordinated.index(index == "joint")  # the first state of that kind
            meta["state_situations"][k][1] += by
        return change

    for kind in ("joint", "individual"):
        for by, what in ((1000, "beyond the table"), (1, "two states on one row")):
            bad = rewrite(tmp_path / "a.npz", tmp_path / "r.npz", change_meta=move(kind, by))
            with pytest.raises(ValueError, match=f"the stored {kind} rows are not 0 .. "):
                SparseTabularLearners.load(bad, coordinated=predicate)


def test_exact_state_index_of_an_archive_is_checked(saved, tmp_path):
    def beyond(arrays):
        index_row = arrays["index_row"].copy()
        index_row[0] += 10**6  # an individual or joint row past its table
        arrays["index_row"] = index_row

    def flipped(arrays):
        arrays["index_coordinated"] = ~arrays["index_coordinated"].astype(bool)

    for change in (beyond, flipped, lambda a: a.update(index_row=a["index_row"][:-1])):
        bad = rewrite(saved, tmp_path / "i.npz", change_arrays=change)
        with pytest.raises(ValueError, match="the exact state index does not hold each stored state's row once"):
            SparseTabularLearners.load(bad)


@pytest.mark.parametrize("cls", [IndependentLearners, MDPLearners])
def test_fixed_predicate_learners_take_no_predicate_on_load(cls, tmp_path):
    env = walk_env()
    cls(env, seed=0).save(tmp_path / "f.npz")
    with pytest.raises(TypeError, match=f"{cls.__name__} coordinate .* by definition; load.. takes no coordinated="):
        cls.load(tmp_path / "f.npz", coordinated=lambda state: True)


def test_keys_of_a_custom_encoder_holding_numpy_integers_save_and_load(tmp_path):
    """A state_encoder may return numpy integers (a key equal to its Python twin); save
    writes them as Python ints and the loaded learner finds the same rows."""
    def numpy_encoder(state):
        return tuple(np.int64(v) for v in np.ravel(state))

    env = walk_env()
    learner = SparseTabularLearners(env, coordinated=predicate, state_encoder=numpy_encoder, seed=1)
    learner.learn(env, 10, backend="python")
    learner.save(tmp_path / "n.npz")
    loaded = SparseTabularLearners.load(tmp_path / "n.npz", coordinated=predicate, state_encoder=numpy_encoder)
    assert_same_learner(learner, loaded)
    for k in range(7):
        mine, theirs = learner.values(obs(learner, k), S(k)), loaded.values(obs(loaded, k), S(k))
        assert mine.keys() == theirs.keys() and all(np.array_equal(mine[a], theirs[a]) for a in mine)
    assert loaded.n_values == learner.n_values
