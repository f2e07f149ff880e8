"""The compiled graph engine on component shapes the pursuit game never makes: agents with
one action or with different numbers of actions (no compiled-in action count), a level of
the enumeration with no rule of its own, long chains; and copies of a learner. Each against
the generic loop, bit for bit.

One compiled model serves every shape: its functions are module-level and read the game
(action counts, pairs) from ``data``, so the engine compiles them once and caches the loop."""

import os
import subprocess
import sys
import types
from copy import deepcopy

import numpy as np
import pytest
from numba import njit
from sparse_helpers import ExactTableEnv

from sparse_learners import CoordinationGraphLearners

N_STATES = 7  # state 6 is terminal

SHAPES = {
    # pairs (0, 1), (0, 3), (2, 3): the level of agent 2 holds no rule, after one that does
    "empty level": ((2, 3, 2, 2), ((0, 1), (0, 3), (2, 3))),
    "one-action middle": ((2, 1, 2), ((0, 1), (1, 2))),
    # a chain through one-action agents: the earlier levels' values outnumber the component's
    "one-action chain": ((3, 1, 1, 1, 1, 1, 1, 1, 3), tuple((i, i + 1) for i in range(8))),
}


@njit
def _rule(s, actions, u, rewards):
    """``(s', terminated)``; rewards depend on neighbouring agents' actions and the state."""
    n = len(actions)
    total = 0
    for i in range(n):
        total += actions[i] * (i + 1)
    s_next = (s + total + (1 if u < 0.3 else 0)) % N_STATES
    for i in range(n):
        rewards[i] = 0.37 * (actions[i] == actions[(i + 1) % n]) - 0.11 * s * (i + 1) / n \
            + (0.7 if u < 0.5 else 0.0) * (i == 1)
    return s_next, s_next == N_STATES - 1


@njit
def _active(s, n_pairs, out):
    """States 1, 4 coordinate every pair, 2, 5 the first pair only, 0, 3 none."""
    if s % 3 == 0:
        return 0
    if s % 3 == 1:
        for p in range(n_pairs):
            out[p] = p
        return n_pairs
    out[0] = 0
    return 1


@njit
def _reset(state, rng, data):
    state[0] = int(rng.random() * (N_STATES - 1))


@njit
def _step(state, actions, rng, data, rewards_out):
    s, terminated = _rule(state[0], actions, rng.random(), rewards_out)
    state[0] = s
    return terminated


@njit
def _index(state, data):
    return state[0]


@njit
def _active_pairs(state, data, out):
    return _active(state[0], data[0], out)


@njit
def _context(s, first, size):
    """A group's context in state ``s``: 5 per pair, 3 per single agent (``first`` its lowest agent)."""
    return (s + first) % (5 if size == 2 else 3)


@njit
def _context_index(state, data, group, size):
    return _context(state[0], group[0], size)


class Contexts:
    def __init__(self, pairs):
        self.groups = list(pairs)

    def count(self, group):
        return 5 if len(group) == 2 else 3

    def index(self, state, group):
        return int(_context(int(state[0]), int(group[0]), len(group)))


class ShapeEnv(ExactTableEnv):
    def __init__(self, shape, max_steps=25):
        self.n_actions_of, self.pairs = SHAPES[shape]
        super().__init__(N_STATES, list(self.n_actions_of), self._transition, n_exact=N_STATES - 1,
                         max_steps=max_steps)
        self.np_random = np.random.default_rng()

    def coordination(self, state):
        out = np.empty(len(self.pairs), dtype=np.int64)
        return [self.pairs[p] for p in out[: _active(int(state[0]), len(self.pairs), out)]]

    def _transition(self, s, actions):
        rewards = np.empty(len(actions))
        s_next, terminated = _rule(s, np.array(actions, dtype=np.int64), self.np_random.random(), rewards)
        return int(s_next), tuple(rewards), bool(terminated)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        if not options:
            options = {"state": int(self.np_random.random() * (N_STATES - 1))}
        return super().reset(seed, options)

    def compiled_model(self):
        data = (len(self.pairs),)

        def coordination_graph(coordination, context):
            twin = getattr(coordination, "__func__", None) is ShapeEnv.coordination and coordination.__self__.pairs \
                == self.pairs
            if not twin or not isinstance(context, Contexts):
                return None
            return types.SimpleNamespace(pairs=np.array(self.pairs, dtype=np.int64), data=data,
                                         active_pairs=_active_pairs, context_index=_context_index)

        return types.SimpleNamespace(
            n_agents=len(self.n_actions_of), n_actions=np.array(self.n_actions_of, dtype=np.int64),
            n_states=N_STATES - 1, state_size=1, max_steps=self._max_steps, data=data, reset=_reset, step=_step,
            index=_index, start_state=lambda options: np.array([options["state"]], dtype=np.int64),
            coordination_graph=coordination_graph)


def make(shape, **kwargs):
    env = ShapeEnv(shape)
    return CoordinationGraphLearners(env, coordination=env.coordination, context=Contexts(env.pairs), seed=6,
                                     **kwargs), env


def run_both(shape, episodes=120, **kwargs):
    results = []
    for backend in ("python", "compiled"):
        learner, env = make(shape, **kwargs)
        stats = learner.learn(env, episodes, backend=backend)
        evaluation = learner.evaluate(ShapeEnv(shape), episodes=6, seed=5, backend=backend)
        results.append((learner, stats, evaluation))
    return results


@pytest.mark.parametrize("shape", list(SHAPES))
@pytest.mark.parametrize("params", [{}, {"exploration": "epsilon_greedy", "epsilon": 0.2},
                                    {"enumeration_limit": 2}])
def test_engine_equals_generic_on_ragged_components(shape, params):
    (python, stats_p, eval_p), (compiled, stats_c, eval_c) = run_both(shape, **params)
    assert [t.tobytes() for t in python._tables] == [t.tobytes() for t in compiled._tables]
    for a, b in ((stats_p, stats_c), (eval_p, eval_c)):
        assert all(np.array_equal(a[k], b[k]) for k in a)
    assert any((t != 0.0).any() for t, g in zip(compiled._tables, compiled.groups) if len(g) == 2)


@pytest.mark.slow
def test_one_action_chain_stays_inside_its_buffers(tmp_path):
    """The engine with numba's bounds checks on (a fresh process with empty caches, so that
    everything is compiled anew with the checks: 80-225 s, so `make test-slow`): an index
    past a work array's end raises there instead of writing beyond it, as it did before the
    levels' buffer was split in two halves."""
    code = ("import sys; sys.path[:0] = sys.argv[1:]; "
            "from test_graph_engine_shapes import run_both; run_both('one-action chain', episodes=40)")
    environment = {**os.environ, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
                   "SPARSE_LEARNERS_CACHE_DIR": str(tmp_path / "loops")}
    done = subprocess.run([sys.executable, "-c", code, os.path.dirname(__file__)], capture_output=True, text=True,
                          timeout=900, env=environment)
    assert done.returncode == 0, done.stderr[-2000:]


def test_a_copy_keeps_the_tables_once_and_learns_the_same():
    learner, env = make("empty level")
    learner.learn(env, 30, backend="compiled")
    assert not {"_flat", "_flat_weights", "_weights"} & set(learner.__getstate__())  # derived: rebuilt
    copy = deepcopy(learner)  # through __getstate__ / __setstate__, as pickle goes
    assert [w.tobytes() for w in copy._weights] == [w.tobytes() for w in learner._weights]
    env_a, env_b = ShapeEnv("empty level"), ShapeEnv("empty level")
    env_a.reset(seed=1)
    env_b.reset(seed=1)
    learner.learn(env_a, 30, backend="compiled")
    copy.learn(env_b, 30, backend="compiled")
    assert [t.tobytes() for t in copy._tables] == [t.tobytes() for t in learner._tables]
