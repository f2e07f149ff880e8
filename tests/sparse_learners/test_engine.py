"""The compiled engine and the generic loop agree bit for bit (tables, statistics,
evaluation), and the pursuit game's compiled model agrees with its ParallelEnv step by step.

Episodes are capped at 300 steps (max_cycles) so that the early, nearly random episodes
stay short; a few dozen episodes visit thousands of states and all four update rules.
"""

import functools
import sys
import types

import numpy as np
import pytest
from numba import njit
from numba.extending import register_jitable
from sparse_helpers import ExactTableEnv, TableEnv

from pursuit_env import PredatorPreyEnv, close_to_coordinate, rules
from sparse_learners import IndependentLearners, MDPLearners, SparseTabularLearners

EPISODES = 40
MAX_CYCLES = 300
SEED = 11

CONFIGS = {
    "il": (IndependentLearners, {}),
    "mdp": (MDPLearners, {}),
    "sparse_equal": (SparseTabularLearners, {"coordinated": close_to_coordinate, "shares": "equal"}),
    "sparse_reward": (SparseTabularLearners, {"coordinated": close_to_coordinate, "shares": "reward"}),
    "sparse_q": (SparseTabularLearners, {"coordinated": close_to_coordinate, "shares": "q"}),
    "il_epsilon": (IndependentLearners, {"exploration": "epsilon_greedy", "epsilon": 0.2}),
    "mdp_epsilon": (MDPLearners, {"exploration": "epsilon_greedy", "epsilon": 0.2}),
    "sparse_epsilon": (SparseTabularLearners, {"coordinated": close_to_coordinate, "exploration": "epsilon_greedy",
                                               "epsilon": 0.2, "shares": "q"}),
    "mdp_epsilon_first_ties": (MDPLearners, {"exploration": "epsilon_greedy", "epsilon": 0.2, "greedy_ties": "first"}),
}


def make(config, seed=SEED):
    cls, kwargs = CONFIGS[config]
    env = PredatorPreyEnv(max_cycles=MAX_CYCLES)
    return cls(env, seed=seed, **kwargs), env


def snapshot(learner):
    return learner._joint_q.copy(), learner._ind_q.copy()


def assert_same_stats(a, b):
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), key
        assert np.asarray(a[key]).dtype == np.asarray(b[key]).dtype, key


@functools.cache
def trained(config, backend, chunks=(EPISODES,)):
    """Tables and concatenated stats after learning ``chunks`` episodes (one learn call per chunk)."""
    learner, env = make(config)
    parts = [learner.learn(env, n, backend=backend) for n in chunks]
    stats = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return snapshot(learner), stats, learner.episodes_trained


@pytest.mark.parametrize("config", list(CONFIGS))
def test_compiled_and_python_learn_identical_tables(config):
    (joint_c, ind_c), stats_c, n_c = trained(config, "compiled")
    (joint_p, ind_p), stats_p, n_p = trained(config, "python")
    assert np.array_equal(joint_c, joint_p)
    assert np.array_equal(ind_c, ind_p)
    assert_same_stats(stats_c, stats_p)
    assert n_c == n_p == EPISODES
    # the comparison is not vacuous: the tables moved, in joint and individual parts as the learner has them
    initial, _ = make(config)
    if initial._joint_q.size:
        assert (joint_c != initial._joint_q).sum() > 100
    if initial._ind_q.size:
        assert (ind_c != initial._ind_q).sum() > 100
    assert stats_c["steps"].sum() > 2000


def test_explorations_matter_on_pursuit():
    """The agreement above is not two backends ignoring a parameter alike: each exploration
    gives different tables. (In these 40 episodes the three share schemes give identical
    tables: both predators get the same local reward on nearly every step, so
    |r_i| / sum_j |r_j| = 1/2, their values of the actions taken are mostly equal, and a
    joint row's max stays 0 until all 25 joint actions have been tried, so Eq. 6 backs up
    0 whatever the shares. The walk game below shows the schemes apart.)"""
    assert not np.array_equal(trained("sparse_equal", "compiled")[0][1], trained("sparse_epsilon", "compiled")[0][1])
    assert not np.array_equal(trained("il", "compiled")[0][1], trained("il_epsilon", "compiled")[0][1])
    assert not np.array_equal(trained("mdp", "compiled")[0][0], trained("mdp_epsilon", "compiled")[0][0])


# -- the engine on a compiled model other than pursuit's --

@register_jitable
def walk_rule(s, a0, a1, u, n):
    """A random walk on 0 .. n - 1 with asymmetric local rewards; n - 1 is terminal."""
    s_next = (s + a0 + 2 * a1 + (1 if u < 0.3 else 0)) % n
    r0 = a0 - 1.0 + (2.0 if s_next == 0 else 0.0)
    r1 = -0.5 * a1 + (1.5 if u < 0.5 else 0.0)
    return s_next, r0, r1, s_next == n - 1


@njit
def _walk_reset(state, rng, data):
    state[0] = int(rng.random() * (data[0] - 1))


@njit
def _walk_step(state, actions, rng, data, rewards_out):
    s, r0, r1, terminated = walk_rule(state[0], actions[0], actions[1], rng.random(), data[0])
    state[0] = s
    rewards_out[0] = r0
    rewards_out[1] = r1
    return terminated


@njit
def _walk_index(state, data):
    return state[0]


class WalkEnv(ExactTableEnv):
    """walk_rule as a ParallelEnv with the exact state protocol and a compiled model that
    draws the same random numbers (reset: one uniform; step: one uniform)."""

    def __init__(self, n=8, max_steps=20):
        super().__init__(n, [2, 3], self._walk, max_steps=max_steps)
        self.np_random = np.random.default_rng()

    def _walk(self, s, actions):
        s_next, r0, r1, terminated = walk_rule(s, actions[0], actions[1], self.np_random.random(), self._n)
        return s_next, (r0, r1), terminated

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        if not options:
            options = {"state": int(self.np_random.random() * (self._n - 1))}
        return super().reset(seed, options)

    def compiled_model(self):
        return types.SimpleNamespace(
            n_agents=2, n_actions=np.array([2, 3], dtype=np.int64), n_states=self._n, state_size=1,
            max_steps=self._max_steps, data=(self._n,), reset=_walk_reset, step=_walk_step, index=_walk_index,
            start_state=lambda options: np.array([options["state"]], dtype=np.int64))


WALK_CONFIGS = {
    "il": lambda env: IndependentLearners(env, seed=3, temperature=1.0),
    "mdp": lambda env: MDPLearners(env, seed=3, temperature=1.0),
    "equal": lambda env: SparseTabularLearners(env, coordinated=lambda s: bool(s[0] % 2), seed=3, temperature=1.0),
    "reward": lambda env: SparseTabularLearners(env, coordinated=lambda s: bool(s[0] % 2), seed=3, temperature=1.0,
                                                shares="reward"),
    "q": lambda env: SparseTabularLearners(env, coordinated=lambda s: bool(s[0] % 2), seed=3, temperature=1.0,
                                           shares="q"),
}


def test_engine_on_another_compiled_model():
    """The engine is generic over the compiled-model protocol: on a small random walk with
    asymmetric rewards both backends agree for every learner and share scheme, and the
    three share schemes all give different tables."""
    tables = {}
    for name, make_learner in WALK_CONFIGS.items():
        results = []
        for backend in ("compiled", "python"):
            env = WalkEnv()
            learner = make_learner(env)
            stats = learner.learn(env, 60, backend=backend)
            evaluation = learner.evaluate(WalkEnv(), starts=[{"state": 0}, {"state": 3}], repeats=3, seed=1,
                                          backend=backend)
            results.append((snapshot(learner), stats, evaluation))
        (a, stats_a, eval_a), (b, stats_b, eval_b) = results
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]), name
        assert_same_stats(stats_a, stats_b)
        assert_same_stats(eval_a, eval_b)
        assert stats_a["terminated"].any() and not stats_a["terminated"].all()
        tables[name] = a
    for x, y in [("equal", "reward"), ("equal", "q"), ("reward", "q")]:
        assert not np.array_equal(tables[x][1], tables[y][1]), (x, y)


@njit
def _allocating_step(state, actions, rng, data, rewards_out):
    scratch = np.zeros(2)  # the protocol forbids this: the engine's loop has no reference counting
    scratch[0] = rng.random()
    s, r0, r1, terminated = walk_rule(state[0], actions[0], actions[1], scratch[0], data[0])
    state[0] = s
    rewards_out[0] = r0
    rewards_out[1] = r1
    return terminated


class AllocatingWalkEnv(WalkEnv):
    def compiled_model(self):
        return types.SimpleNamespace(**{**vars(super().compiled_model()), "step": _allocating_step})


def test_a_compiled_model_that_allocates_is_refused_clearly():
    env = AllocatingWalkEnv()
    learner = MDPLearners(env, seed=3)
    before = snapshot(learner)
    with pytest.raises(TypeError, match="compiled model's reset/step/index do not compile into the engine's loop"):
        learner.learn(env, 5, backend="compiled")
    after = snapshot(learner)
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])
    assert learner.episodes_trained == 0
    learner.learn(env, 5, backend="python")  # the generic loop still serves it
    assert learner.episodes_trained == 5


def test_auto_backend_is_the_engine_on_pursuit():
    learner, env = make("sparse_equal")
    stats = learner.learn(env, EPISODES)  # backend="auto"
    (joint_c, ind_c), stats_c, _ = trained("sparse_equal", "compiled")
    assert np.array_equal(learner._joint_q, joint_c) and np.array_equal(learner._ind_q, ind_c)
    assert_same_stats(stats, stats_c)
    with pytest.raises(RuntimeError, match="before the first reset"):
        env.state()  # the ParallelEnv itself was never reset: the engine ran the model


def test_different_seeds_differ():
    (_, ind), _, _ = trained("sparse_equal", "compiled")
    learner, env = make("sparse_equal", seed=SEED + 1)
    learner.learn(env, EPISODES, backend="compiled")
    assert not np.array_equal(learner._ind_q, ind)


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_learn_in_chunks_equals_one_call(backend):
    (joint, ind), stats, _ = trained("sparse_q", backend)
    (joint2, ind2), stats2, n = trained("sparse_q", backend, (15, 1, EPISODES - 16))
    assert np.array_equal(joint, joint2) and np.array_equal(ind, ind2)
    assert_same_stats(stats, stats2)
    assert n == EPISODES


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_callback_once_per_episode_without_changing_the_result(backend):
    learner, env = make("sparse_reward")
    calls = []

    def callback(cb_learner, episode, episode_stats):
        assert cb_learner is learner
        calls.append((episode, episode_stats, cb_learner.episodes_trained))

    first = learner.learn(env, 3, backend=backend)
    stats = learner.learn(env, EPISODES - 3, callback=callback, backend=backend)
    assert [c[0] for c in calls] == list(range(3, EPISODES))
    assert [c[2] for c in calls] == list(range(4, EPISODES + 1))  # called after the episode is counted
    assert [c[1] for c in calls] == [
        {"steps": int(s), "return": float(r), "terminated": bool(t)}
        for s, r, t in zip(stats["steps"], stats["returns"], stats["terminated"])
    ]
    (joint, ind), ref, _ = trained("sparse_reward", "compiled")
    assert np.array_equal(learner._joint_q, joint) and np.array_equal(learner._ind_q, ind)
    assert_same_stats({k: np.concatenate([first[k], stats[k]]) for k in stats}, ref)


@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_a_callback_that_is_not_callable_is_refused_before_any_episode(backend):
    learner, env = make("sparse_reward")
    with pytest.raises(TypeError, match="callback must be None or callable"):
        learner.learn(env, 3, callback="x", backend=backend)
    assert learner.episodes_trained == 0 and not learner._joint_q.any() and not learner._ind_q.any()


@pytest.fixture(scope="module")
def evaluated_learner():
    learner, env = make("sparse_equal")
    learner.learn(env, 2000, backend="compiled")  # enough for greedy episodes that capture
    return learner


def test_evaluate_random_starts_agree(evaluated_learner):
    learner = evaluated_learner
    before, rng_state = snapshot(learner), learner._rng.bit_generator.state
    results = {b: learner.evaluate(PredatorPreyEnv(max_cycles=MAX_CYCLES), 12, seed=5, backend=b)
               for b in ("compiled", "python")}
    assert_same_stats(results["compiled"], results["python"])
    assert results["compiled"]["terminated"].any()  # some greedy episodes capture
    assert results["compiled"]["mean_steps"] == results["compiled"]["steps"].mean()
    # evaluation neither learns nor touches the training stream
    assert all(np.array_equal(a, b) for a, b in zip(before, snapshot(learner)))
    assert learner._rng.bit_generator.state == rng_state
    # a different evaluation seed gives different games
    other = learner.evaluate(PredatorPreyEnv(max_cycles=MAX_CYCLES), 12, seed=6, backend="compiled")
    assert not np.array_equal(other["steps"], results["compiled"]["steps"])


@pytest.mark.parametrize("max_steps", [None, 15])
def test_evaluate_given_starts_with_repeats_agree(evaluated_learner, max_steps):
    learner = evaluated_learner
    starts = [
        {"positions": {"prey": (5, 5), "predator_0": (0, 0), "predator_1": (9, 2)}},
        {"positions": {"prey": (2, 7), "predator_0": (2, 6), "predator_1": (4, 7)}},
        {"positions": {"prey": (0, 0), "predator_0": (3, 3), "predator_1": (7, 1)}},
    ]
    results = {b: learner.evaluate(PredatorPreyEnv(max_cycles=MAX_CYCLES), starts=starts, repeats=4, seed=2,
                                   max_steps=max_steps, backend=b) for b in ("compiled", "python")}
    assert_same_stats(results["compiled"], results["python"])
    steps = results["compiled"]["steps"]
    assert len(steps) == 12
    cap = MAX_CYCLES if max_steps is None else max_steps
    assert steps.max() <= cap
    if max_steps is not None:
        assert ((steps == cap) & ~results["compiled"]["terminated"]).any()  # some episodes were cut
    # the repeats of one start share the start but not the prey's moves: not all equal
    assert len(set(steps.tolist())) > 1


@pytest.mark.parametrize("relocate_on_collision", [True, False])
def test_compiled_model_agrees_with_the_env_step_by_step(relocate_on_collision):
    """From the same generator state the model and the ParallelEnv play the same game:
    cells, rewards, termination and the state index, over many random steps on a small
    grid (where captures, collisions and failed captures all happen), under either
    collision rule."""
    env = PredatorPreyEnv(grid_size=4, max_cycles=10_000, relocate_on_collision=relocate_on_collision)
    model = env.compiled_model()
    g = env.grid_size
    assert model.n_states == env.n_states and list(model.n_actions) == [5, 5] and model.max_steps == 10_000
    env.reset(seed=123)
    model_rng = np.random.default_rng(123)
    state = np.empty(model.state_size, dtype=np.int64)
    model.reset(state, model_rng, model.data)
    policy = np.random.default_rng(0)
    rewards = np.empty(2)
    events = {}

    def cells():
        p = env.positions
        return [p[name][1] * g + p[name][0] for name in ("prey", "predator_0", "predator_1")]

    assert state.tolist() == cells()
    for _ in range(6000):
        a = policy.integers(0, 5, size=2)
        _, env_rewards, terminations, truncations, infos = env.step({"predator_0": int(a[0]), "predator_1": int(a[1])})
        terminated = model.step(state, a.astype(np.int64), model_rng, model.data, rewards)
        assert state.tolist() == cells()
        assert rewards.tolist() == [env_rewards["predator_0"], env_rewards["predator_1"]]
        assert bool(terminated) == terminations["predator_0"] == terminations["predator_1"]
        events[infos["predator_0"]["event"]] = events.get(infos["predator_0"]["event"], 0) + 1
        if terminated:
            env.reset()
            model.reset(state, model_rng, model.data)
            assert state.tolist() == cells()
        assert not truncations["predator_0"]
        assert model.index(state, model.data) == env.state_index(env.state())
    assert set(events) == {rules.NONE, rules.CAPTURE, rules.COLLISION, rules.FAILED_CAPTURE}, events
    assert model_rng.bit_generator.state == env.np_random.bit_generator.state


def test_the_collision_rule_reaches_the_engine():
    """The same seeds learn different tables under the two collision rules, and the engine
    still equals the generic loop under the non-default one."""
    tables = {}
    for relocate in (True, False):
        for backend in ("compiled", "python"):
            env = PredatorPreyEnv(max_cycles=MAX_CYCLES, relocate_on_collision=relocate)
            learner = MDPLearners(env, seed=SEED)
            learner.learn(env, 20, backend=backend)
            tables[relocate, backend] = learner._joint_q.copy()
    assert np.array_equal(tables[False, "compiled"], tables[False, "python"])
    assert np.array_equal(tables[True, "compiled"], tables[True, "python"])
    assert not np.array_equal(tables[True, "compiled"], tables[False, "compiled"])


def test_compiled_model_start_state():
    env = PredatorPreyEnv()
    model = env.compiled_model()
    options = {"positions": {"prey": (5, 5), "predator_0": (0, 0), "predator_1": (9, 2)}}
    env.reset(options=options)
    start = model.start_state(options)
    assert start.tolist() == [55, 0, 29]
    assert model.index(start, model.data) == env.state_index(env.state())


def test_compiled_backend_needs_a_compiled_model():
    growing = TableEnv(2, [1, 1], lambda s, a: (0, (0.0, 0.0), True))
    exact = ExactTableEnv(2, [1, 1], lambda s, a: (0, (0.0, 0.0), True))
    for env in (growing, exact):
        learner = MDPLearners(env, seed=0)
        before = snapshot(learner)
        with pytest.raises(ValueError, match=r"compiled backend needs an env with the exact state protocol and "
                                             r"compiled_model\(\)"):
            learner.learn(env, 1, backend="compiled")
        with pytest.raises(ValueError, match="compiled backend"):
            learner.evaluate(env, 1, backend="compiled")
        assert all(np.array_equal(a, b) for a, b in zip(before, snapshot(learner)))
        assert learner.episodes_trained == 0
        # "auto" falls back to the generic loop
        assert learner.learn(env, 2)["steps"].tolist() == [1, 1]
    with pytest.raises(ValueError, match='backend must be "auto", "compiled" or "python"'):
        learner.learn(growing, 1, backend="numba")


def test_compiled_model_must_match_the_tables():
    """A learner built on one grid cannot run the engine on another grid's model."""
    learner = IndependentLearners(PredatorPreyEnv(grid_size=4), seed=0)
    with pytest.raises(ValueError, match="does not match"):
        learner.learn(PredatorPreyEnv(grid_size=5), 1, backend="compiled")


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_evaluate_leaves_the_training_streams_alone(backend):
    """evaluate reseeds the game for itself; training afterwards continues as if it had not run."""
    interrupted, plain = PredatorPreyEnv(max_cycles=300), PredatorPreyEnv(max_cycles=300)
    a, b = MDPLearners(interrupted, seed=5), MDPLearners(plain, seed=5)
    a.learn(interrupted, 15, backend=backend)
    a.evaluate(interrupted, episodes=3, max_steps=40, backend=backend, seed=11)
    a.learn(interrupted, 15, backend=backend)
    b.learn(plain, 30, backend=backend)
    assert np.array_equal(a._joint_q, b._joint_q)


def test_the_engine_keeps_no_reference_to_the_generators_it_is_given():
    """The compiled loop runs without reference counting; its entry point must still release
    the Generators numba holds for the call (each learn/evaluate call passes two)."""
    learner, env = make("sparse_equal")
    learner.learn(env, 1, backend="compiled")  # compiled, and the engine's game stream created
    streams = (learner._rng, learner._engine_env_rng)
    before = [sys.getrefcount(g) for g in streams]
    for _ in range(20):
        learner.learn(env, 1, backend="compiled")
    assert [sys.getrefcount(g) for g in streams] == before
    evaluation_stream = np.random.default_rng(0)
    before = sys.getrefcount(evaluation_stream)
    model = env.compiled_model()
    stats = {"steps": np.zeros(3, np.int64), "returns": np.zeros(3), "terminated": np.zeros(3, bool)}
    for _ in range(20):
        learner._run_engine(model, 3, stats, learn=False, env_rng=evaluation_stream, rng=evaluation_stream,
                            starts=None, max_steps=50)
    assert sys.getrefcount(evaluation_stream) == before


def test_first_ties_evaluate_alike_in_both_backends_and_differ_from_random_ties():
    """Untrained (all values equal), greedy with first-index ties always stays (action 0): no
    episode captures; random ties make the greedy policy a random walk that sometimes does."""
    starts = [{"positions": {"prey": (5, 5), "predator_0": (4, 5), "predator_1": (5, 4)}}]
    results = {}
    for ties in ("first", "random"):
        learner, env = make("mdp", seed=3)
        learner.greedy_ties = ties
        results[ties] = {b: learner.evaluate(env, starts=starts, repeats=20, max_steps=50, seed=1, backend=b)
                         for b in ("compiled", "python")}
        assert_same_stats(results[ties]["compiled"], results[ties]["python"])
    assert not results["first"]["compiled"]["terminated"].any()
    assert (results["first"]["compiled"]["steps"] == 50).all()
    assert results["random"]["compiled"]["terminated"].any()
