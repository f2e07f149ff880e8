"""UtileCoordinationLearners, exactly: the statistics it keeps (hand-computed samples), the
test (against scipy's Welch test on the same samples), making a state coordinated (values
kept, other states untouched), persistence, the learned set as a predicate, bad input."""

import numpy as np
import pytest
from scipy import stats as scipy_stats
from sparse_helpers import S, TableEnv, joint_dict, obs, set_individual, tiny_env

from sparse_learners import CoordinatedStates, SparseTabularLearners, UtileCoordinationLearners
from sparse_learners.kernels import record
from sparse_learners.utile import coordination_test, dependence_test
from test_utile_games import GAME, PARAMS, PENALTY, corridor


def update(learner, k, actions, rewards):
    """One terminal update in state ``k`` (targets are the rewards)."""
    learner.update(obs(learner, k), S(k), joint_dict(learner, actions), joint_dict(learner, rewards), obs(learner, k),
                   S(k), terminated=True)


def test_statistics_are_the_global_target_relative_to_the_independent_value(exact):
    learner = UtileCoordinationLearners(tiny_env(exact), alpha=0.5, gamma=0.5, window=None)
    # Q_0(0, 0) -> 1, Q_1(0, 1) -> 2: target 2 + 4 = 6, independent value after it 1 + 2 = 3.
    update(learner, 0, (0, 1), (2.0, 4.0))
    # Q_0(0, 0) -> 0.5, Q_1(0, 1) -> 1: target 0, independent value 1.5.
    update(learner, 0, (0, 1), (0.0, 0.0))
    # Not terminal: targets r_i + gamma max_b Q_i(2, b) with Q(2) = 0: 1 and -1; Q_0(0, 1) -> 0.5 is
    # the new maximum of agent 0, Q_1(0, 2) -> -0.5: independent value 0.5 + 1 = 1.5, sample -1.5.
    learner.update(obs(learner, 0), S(0), {"agent_0": 1, "agent_1": 2}, {"agent_0": 1.0, "agent_1": -1.0},
                   obs(learner, 2), S(2), terminated=False)
    got = learner.statistics(obs(learner, 0), S(0))
    count = np.zeros((2, 3))
    count[0, 1], count[1, 2] = 2, 1
    assert np.array_equal(got["count"], count)
    assert got["mean"][0, 1] == 0.75 and got["mean"][1, 2] == -1.5
    assert got["variance"][0, 1] == (2.25**2 + 2.25**2) / 1
    assert np.isnan(got["variance"][1, 2]) and np.isnan(got["variance"][0, 0])
    assert learner.n_statistics == 3 * 6 * (4 if exact else 2)  # growing tables: states 0 and 2 seen


def test_window_forgets_exponentially():
    count, mean, spread = np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1))
    zero_values = np.zeros((1, 1))
    n_actions = np.array([1], dtype=np.int64)
    for y in (1.0, 3.0, 5.0):
        record(count, mean, spread, 0, np.zeros(1, dtype=np.int64), n_actions, np.array([y]), zero_values, 2)
    # Welford for 1 and 3 (n 2, mean 2, spread 2), then at the cap the spread is halved and
    # the new sample enters with weight 1/2: mean 2 + (5 - 2) / 2, spread 1 + 3 * 1.5.
    assert (count[0, 0], mean[0, 0], spread[0, 0]) == (2.0, 3.5, 5.5)


def fill(cells, seed=0):
    """Statistics of one state of a 2 x 2 game from ``{joint index: (n, mean, sd)}``
    normal samples (or ``{joint index: [samples]}``); also returns the samples."""
    rng = np.random.default_rng(seed)
    count, mean, spread = np.zeros((1, 4)), np.zeros((1, 4)), np.zeros((1, 4))
    n_actions = np.array([2, 2], dtype=np.int64)
    samples = {}
    for cell, given in cells.items():
        samples[cell] = np.array(given) if isinstance(given, list) else given[1] + given[2] * rng.standard_normal(given[0])
        actions = np.array(divmod(cell, 2), dtype=np.int64)
        for y in samples[cell]:
            record(count, mean, spread, 0, actions, n_actions, np.array([y, 0.0]), np.zeros((2, 2)), 0)
    return count, mean, spread, n_actions, samples


def test_dependence_test_by_hand():
    # Means 1, 3, 2, -10 (cells (0,0), (0,1), (1,0), (1,1)), two samples each, within-cell
    # spreads 2, 2, 2, 0: variance 6 / (8 - 4) = 1.5 on 4 degrees of freedom. Pooled:
    # agent 0 (2, -4), agent 1 (1.5, -3.5), grand mean -1; prediction of (1, 1): -4 - 3.5 + 1
    # = -6.5, residual -3.5 (a 2 x 2 interaction: every residual is +-3.5), t = 3.5 /
    # sqrt(1.5 / 2).
    interacting = fill({0: [0.0, 2.0], 1: [2.0, 4.0], 2: [1.0, 3.0], 3: [-10.0, -10.0]})[:4]
    p = 2 * scipy_stats.t.sf(3.5 / np.sqrt(0.75), 4)
    for level, expect in ((4 * p * 1.01, True), (4 * p * 0.99, False)):
        passed, cell, residual, p_got = dependence_test(*interacting, significance=level, min_samples=4, min_gain=0.0)
        assert passed[0] == expect and cell[0] == 0
        assert residual[0] == pytest.approx(-3.5, abs=1e-12) and p_got[0] == pytest.approx(p, rel=1e-12)
    assert not dependence_test(*interacting, significance=0.5, min_samples=4, min_gain=3.5)[0][0]
    assert not dependence_test(*interacting, significance=0.5, min_samples=5, min_gain=0.0)[0][0]  # 4 dof < 5
    assert np.isnan(dependence_test(*interacting, significance=0.5, min_samples=5, min_gain=0.0)[2][0])
    # additive means 1, 3, 2, 4: no residual, nothing passes
    additive = fill({0: [0.0, 2.0], 1: [2.0, 4.0], 2: [1.0, 3.0], 3: [3.0, 5.0]})[:4]
    passed, _, residual, p_got = dependence_test(*additive, significance=0.5, min_samples=4, min_gain=0.0)
    assert not passed[0] and residual[0] == 0.0 and p_got[0] == 1.0


def test_welch_p_value_equals_scipys_on_the_same_samples():
    # Pooled over the partner's actions both agents prefer action 0 (the -5 cells weigh in
    # action 1's pool... and in action 0's too, equally; cell 3's few good samples do not
    # outweigh cell 1/2's): independent joint action 0, best other joint action 3.
    count, mean, spread, n_actions, samples = fill({0: (50, 1.0, 1.0), 1: (50, -5.0, 1.0), 2: (50, -5.0, 1.0),
                                                    3: (15, 2.0, 2.0)})
    passed, best, independent, gain, p = coordination_test(count, mean, spread, n_actions, significance=0.05,
                                                           min_samples=10, min_gain=0.0)
    assert (independent[0], best[0]) == (0, 3)
    assert gain[0] == pytest.approx(samples[3].mean() - samples[0].mean(), rel=1e-12)
    expected = scipy_stats.ttest_ind(samples[3], samples[0], equal_var=False, alternative="greater").pvalue
    assert p[0] == pytest.approx(expected, rel=1e-9)
    assert passed[0] == (expected < 0.05 / 3)
    # Bonferroni over the 3 other joint actions: a level just above / below 3 p decides.
    for level, expect in ((3 * expected * 1.01, True), (3 * expected * 0.99, False)):
        assert coordination_test(count, mean, spread, n_actions, significance=level, min_samples=10,
                                 min_gain=0.0)[0][0] == expect


def test_test_needs_samples_a_gain_and_significance():
    # Pooled, both agents prefer action 0 (cell 0 outweighs cell 3 in its pool), yet cell 3 pays more.
    base = {0: (20, 1.0, 0.0), 1: (20, -5.0, 0.0), 2: (20, -5.0, 0.0), 3: (10, 2.0, 0.0)}
    run = lambda cells, **kw: coordination_test(*fill(cells)[:4], **{"significance": 0.01, "min_samples": 10,
                                                                    "min_gain": 0.0, **kw})
    assert run(base)[0][0]  # no variance: any gain passes
    assert run(base)[3][0] == 1.0
    assert not run(base, min_gain=1.0)[0][0]  # gain 1 is not above min_gain 1
    assert not run({**base, 3: (9, 2.0, 0.0)})[0][0]  # too few samples of the better joint action
    assert not run({**base, 3: (10, 0.5, 0.0)})[0][0]  # the independent choice is the best
    assert not run({**base, 3: (10, 2.0, 10.0)})[0][0]  # noisy: not significant
    # Only the independent choice (here cell 3) has enough samples: nothing to test.
    untestable = run({0: (5, 1.0, 0.0), 1: (5, -5.0, 0.0), 2: (5, -5.0, 0.0), 3: (10, 2.0, 0.0)})
    assert untestable[2][0] == 3 and untestable[3][0] == -np.inf and untestable[4][0] == 1.0


def penalty_statistics(learner, k):
    """Terminal updates in state ``k`` of a 2 x 2 game (global payoff split equally), in 20
    rounds (as exploration would interleave them), joint action (0, 0) tried 200 times in
    all, (0, 1) and (1, 1) 20 times, (1, 0) 10 times: pooled, both agents prefer action 0,
    yet (1, 1) pays 8 against (0, 0)'s 2."""
    payoff = {(0, 0): 2.0, (0, 1): -30.0, (1, 0): -30.0, (1, 1): 8.0}
    for round_ in range(20):
        for joint in [(0, 0)] * 10 + [(0, 1), (1, 1)] + [(1, 0)] * (round_ % 2):
            update(learner, k, joint, (payoff[joint] / 2, payoff[joint] / 2))


def test_a_coordinated_state_keeps_what_was_learned_and_other_states_keep_theirs(exact):
    learner = UtileCoordinationLearners(tiny_env(exact, n_actions=(2, 2)), alpha=0.5, gamma=0.5, window=None,
                                        min_samples=15, significance=0.01)
    for k in range(4):  # rows 0 .. 3 in visit order; state 1's row is refilled by state 3's
        set_individual(learner, k, [[k + 0.5, -k], [2.0 * k, 0.25]])
    penalty_statistics(learner, 1)
    before = {k: learner.values(obs(learner, k), S(k)) for k in range(4)}
    before_statistics = {k: str(learner.statistics(obs(learner, k), S(k))) for k in range(4)}
    statistics = learner.statistics(obs(learner, 1), S(1))
    independent_value = sum(v.max() for v in before[1].values())
    assert learner.n_values == 4 * 4 and learner.n_statistics == 3 * 4 * 4

    assert learner.test_coordination() == [(1,)]
    joint = learner.values(obs(learner, 1), S(1))["joint"]
    q0, q1 = before[1]["agent_0"], before[1]["agent_1"]
    measured = statistics["count"] >= 15
    assert measured.tolist() == [[True, True], [False, True]]
    expected = np.where(measured, statistics["mean"] + independent_value, q0[:, None] + q1[None, :])
    assert np.allclose(joint, expected, rtol=0, atol=1e-12)
    assert joint[1, 1] > joint[0, 0]  # the joint action that pays is the greedy one at once
    assert learner.act(obs(learner, 1), S(1)) == {"agent_0": 1, "agent_1": 1}
    for k in (0, 2, 3):
        after = learner.values(obs(learner, k), S(k))
        assert all(np.array_equal(after[a], before[k][a]) for a in learner.agents), k
        assert str(learner.statistics(obs(learner, k), S(k))) == before_statistics[k], k  # moved with its row
    assert learner.statistics(obs(learner, 1), S(1)) is None
    assert learner.n_values == 3 * 4 + 4 and learner.n_statistics == 3 * 3 * 4
    assert learner.coordinated_states().keys() == [(1,)]
    assert learner.test_coordination() == []  # nothing else has statistics


def walk_env():
    """The penalty game at the end of two corridors (test_utile_games.py), 16 states."""
    return corridor(PENALTY)


LEARNED = dict(seed=0, test_every=50, **PARAMS)  # makes GAME coordinated within 200 episodes


def test_save_load_round_trip_and_training_continues_alike(tmp_path):
    env = walk_env()
    learner = UtileCoordinationLearners(env, **LEARNED)
    learner.learn(env, 400)
    assert (GAME,) in learner.coordinated_states().keys()  # the test below exercises a coordinated state
    learner.save(tmp_path / "utile.npz")
    loaded = UtileCoordinationLearners.load(tmp_path / "utile.npz", env=env)
    for k in range(16):
        assert str(learner.values(obs(learner, k), S(k))) == str(loaded.values(obs(loaded, k), S(k)))
        assert str(learner.statistics(obs(learner, k), S(k))) == str(loaded.statistics(obs(loaded, k), S(k)))
    assert loaded.coordinated_states().keys() == learner.coordinated_states().keys()
    for name in ("criterion", "significance", "min_samples", "min_gain", "window", "test_every", "n_values",
                 "n_statistics"):
        assert getattr(loaded, name) == getattr(learner, name), name
    learner.learn(env, 100)
    loaded.learn(env, 100)
    assert loaded.coordinated_states().keys() == learner.coordinated_states().keys()
    for k in range(16):
        assert str(learner.values(obs(learner, k), S(k))) == str(loaded.values(obs(loaded, k), S(k)))


def test_learned_set_is_a_predicate_for_sparse_learners(tmp_path):
    env = walk_env()
    learner = UtileCoordinationLearners(env, **LEARNED)
    learner.learn(env, 400)
    states = learner.coordinated_states()
    keys = states.keys()
    assert keys and all(states(S(k[0])) for k in keys)
    assert [s.tolist() for s in states] == [list(k) for k in keys]  # MultiDiscrete states as int64 arrays
    assert sum(states(S(k)) for k in range(16)) == len(states)
    states.save(tmp_path / "states.npz")
    loaded = CoordinatedStates.load(tmp_path / "states.npz", env)
    assert loaded.keys() == keys and [s.tolist() for s in loaded] == [s.tolist() for s in states]
    sparse = SparseTabularLearners(env, coordinated=loaded)
    for k in range(16):
        assert ("joint" in sparse.values(obs(sparse, k), S(k))) == ((k,) in keys)
    assert CoordinatedStates.load(tmp_path / "states.npz")(np.array([keys[0][0]]))  # without env: int keys


def test_a_set_of_custom_keys_iterates_keys_and_loads_only_with_its_encoder(tmp_path):
    """A custom state_encoder's keys are not states: iterated as keys, and an archive of them is
    refused by load() without the encoder (it would test membership with the default encoding)."""
    env = walk_env()
    shifted = lambda state: (int(state[0]) + 100,)  # noqa: E731
    learner = UtileCoordinationLearners(env, **LEARNED, state_encoder=shifted)
    learner.learn(env, 400)
    states = learner.coordinated_states()
    assert states.custom_keys and states.keys() and all(k[0] >= 100 for k in states.keys())
    assert list(states) == states.keys() and all(states(S(k[0] - 100)) for k in states.keys())
    states.save(tmp_path / "states.npz")
    with pytest.raises(ValueError, match="saved with a custom state_encoder; pass the same to load"):
        CoordinatedStates.load(tmp_path / "states.npz", env)
    loaded = CoordinatedStates.load(tmp_path / "states.npz", env, state_encoder=shifted)
    assert [loaded(S(k)) for k in range(16)] == [states(S(k)) for k in range(16)]


@pytest.mark.parametrize("keys, match", [([(16,)], r"key \(16,\) is no state of MultiDiscrete\(\[16\]\)"),
                                         ([(-1,)], r"key \(-1,\) is no state"),
                                         ([(1, 2)], r"keys of \[2\] values, but a state of MultiDiscrete")])
def test_keys_that_are_no_states_of_the_env_are_refused(tmp_path, keys, match):
    env = walk_env()
    CoordinatedStates(keys).save(tmp_path / "states.npz")  # no space given: nothing to check them against
    with pytest.raises(ValueError, match=match):
        CoordinatedStates.load(tmp_path / "states.npz", env)
    with pytest.raises(ValueError, match=match):
        CoordinatedStates(keys, env.state_space)


def test_bad_files_are_refused(tmp_path):
    env = walk_env()
    path = tmp_path / "x.npz"
    SparseTabularLearners(env, coordinated=lambda s: False).save(path)
    with pytest.raises(ValueError, match="not a UtileCoordinationLearners"):
        UtileCoordinationLearners.load(path)
    with pytest.raises(ValueError, match="coordinated-states"):
        CoordinatedStates.load(path)
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="not a readable"):
        CoordinatedStates.load(tmp_path / "junk.npz")


@pytest.mark.parametrize("kwargs,match", [
    ({"criterion": "interaction"}, "criterion"), ({"significance": 0.0}, "significance"), ({"significance": 1.0}, "significance"),
    ({"significance": float("nan")}, "significance"), ({"min_samples": 1}, "min_samples"),
    ({"min_samples": 2.5}, "min_samples"), ({"min_samples": True}, "min_samples"), ({"min_gain": -1.0}, "min_gain"),
    ({"min_gain": float("inf")}, "min_gain"), ({"window": 5}, "window"), ({"test_every": 0}, "test_every"),
    ({"alpha": 0.0}, "alpha"), ({"criterion": ["gain"]}, r"criterion must be one of \['dependence', 'gain'\]"),
])
def test_bad_hyperparameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        UtileCoordinationLearners(walk_env(), **kwargs)


@pytest.mark.parametrize("name", ["criterion", "significance", "min_samples", "min_gain", "window", "test_every"])
def test_the_test_settings_are_read_only(name):
    """They constrain each other and the statistics were gathered under them."""
    learner = UtileCoordinationLearners(walk_env(), criterion="dependence", significance=0.01, min_samples=4,
                                        min_gain=0.5, window=8, test_every=7)
    held = {"criterion": "dependence", "significance": 0.01, "min_samples": 4, "min_gain": 0.5, "window": 8,
            "test_every": 7}[name]
    with pytest.raises(AttributeError):
        setattr(learner, name, held)
    assert getattr(learner, name) == held


def test_bad_calls_raise():
    env = walk_env()
    with pytest.raises(TypeError, match="coordinated"):
        UtileCoordinationLearners(env, coordinated=lambda s: True)
    learner = UtileCoordinationLearners(env)
    with pytest.raises(ValueError, match="backend"):
        learner.learn(env, 1, backend="compiled")
    with pytest.raises(ValueError, match="episodes"):
        learner.learn(env, 0)
    assert learner.episodes_trained == 0


def test_observation_keys_learn_the_same_set_and_serve_sparse_learners(tmp_path):
    env = walk_env()
    by_state = UtileCoordinationLearners(env, **LEARNED)
    by_state.learn(env, 400)
    learner = UtileCoordinationLearners(walk_env(), key="observations", **LEARNED)
    learner.learn(walk_env(), 400)
    # the key is the tuple of both observations (each the state): same learning, doubled keys
    assert learner.coordinated_states().keys() == [k + k for k in by_state.coordinated_states().keys()]
    sparse = SparseTabularLearners(env, key="observations", coordinated=learner.coordinated_states())
    for k in range(16):
        assert ("joint" in sparse.values(obs(sparse, k))) == ((k,) in by_state.coordinated_states().keys())
    # The set records its key, and loads on an env without state(), where observations are the key.
    learner.coordinated_states().save(tmp_path / "states.npz")
    stateless = walk_env()
    stateless.state_space = None
    loaded = CoordinatedStates.load(tmp_path / "states.npz", stateless)
    assert loaded.key == "observations" and loaded.keys() == learner.coordinated_states().keys()
    sparse = SparseTabularLearners(stateless, coordinated=loaded)
    assert sparse.key == "observations"
    for k in range(16):
        assert ("joint" in sparse.values(obs(sparse, k))) == ((k,) in by_state.coordinated_states().keys())


def test_a_wrapper_that_hides_the_state_space_serves_as_the_env_does():
    """Like the other learners, the utile learner and CoordinatedStates read ``state_space``
    through ``env.unwrapped`` when a wrapper does not forward it."""
    from pettingzoo.utils.wrappers import BaseParallelWrapper

    class Hiding(BaseParallelWrapper):
        def __getattr__(self, name):  # forwards everything but the state space
            if name == "state_space":
                raise AttributeError(name)
            return getattr(self.env, name)

    env = walk_env()
    wrapped = Hiding(env)
    assert getattr(wrapped, "state_space", None) is None and wrapped.unwrapped.state_space is not None
    learner = UtileCoordinationLearners(wrapped, **LEARNED)
    learner.learn(wrapped, 400)
    reference = UtileCoordinationLearners(env, **LEARNED)
    reference.learn(env, 400)
    assert learner.coordinated_states().keys() == reference.coordinated_states().keys()
    assert [s.tolist() for s in learner.coordinated_states()] == [s.tolist() for s in reference.coordinated_states()]


def test_a_learner_takes_the_key_a_coordinated_set_holds():
    """A set of observation keys makes a learner on an env with state() key on observations
    (testing states against it would coordinate nowhere); another key is refused."""
    states = CoordinatedStates([(1, 1), (2, 2)], key="observations")
    env = walk_env()
    sparse = SparseTabularLearners(env, coordinated=states)
    assert sparse.key == "observations"
    assert [("joint" in sparse.values(obs(sparse, k))) for k in range(4)] == [False, True, True, False]
    with pytest.raises(ValueError, match=r"coordinated= holds observations keys \(its .key\); key='state'"):
        SparseTabularLearners(env, key="state", coordinated=states)


def test_a_refused_update_leaves_the_learned_set_as_a_twin_learns_it():
    """The row a refused update gave its new state is taken back with its key, so the rows'
    keys stay in step and the coordination tests coordinate the states a twin does."""
    learner, twin = UtileCoordinationLearners(walk_env(), **LEARNED), UtileCoordinationLearners(walk_env(), **LEARNED)
    agents = learner.agents
    with pytest.raises(TypeError, match="cannot key the tables on state 'x'"):
        learner.update(obs(learner, 5), S(5), dict.fromkeys(agents, 0), dict.fromkeys(agents, 1.0), obs(learner, 6),
                       "x", terminated=False)
    assert learner.n_values == 0 and learner._ind_keys == []
    learner.learn(walk_env(), 400)
    twin.learn(walk_env(), 400)
    assert len(learner._ind_keys) == learner._n_ind_rows
    assert learner.coordinated_states().keys() == twin.coordinated_states().keys() != []
    for k in range(16):
        assert str(learner.values(obs(learner, k), S(k))) == str(twin.values(obs(twin, k), S(k)))
