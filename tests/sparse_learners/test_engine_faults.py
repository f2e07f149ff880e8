"""The compiled engine refuses what a compiled model (or its graph) returns against the
protocol: a state index outside ``0 .. n_states - 1``, rewards summing to no finite number,
an active pair that is none, a context index beyond its group's count. numba checks no
bounds: before these checks such a value read and wrote outside the tables, silently (or
crashed the process). Each refusal is a ``ValueError`` naming the value, raised before the
value is used; the episodes before it were learned and are counted, as in the generic loop.

One model per loop, its fault chosen by its data, so that one compile serves every case.
"""

import types

import numpy as np
import pytest
from numba import njit
from sparse_helpers import ExactTableEnv
from test_engine import _walk_reset, _walk_step, walk_rule
from test_graph_engine import (RING_PAIRS, RingContexts, RingEnv, _ring_index, _ring_reset, _ring_step, ring_context,
                               ring_coordination, ring_pairs)

from sparse_learners import CoordinationGraphLearners, MDPLearners, SparseTabularLearners, UtileCoordinationLearners
from sparse_learners.engine import ModelFault

OK, INDEX_PAST_END, INDEX_NEGATIVE, NAN_REWARD, INF_REWARD = range(5)


@njit
def _faulty_walk_step(state, actions, rng, data, rewards_out):
    from_2 = state[0] == 2
    terminated = _walk_step(state, actions, rng, data, rewards_out)
    s = state[0]
    if (from_2 or s == 2) and data[1] == NAN_REWARD:
        rewards_out[0] = np.nan
    if (from_2 or s == 2) and data[1] == INF_REWARD:
        rewards_out[1] = np.inf
    return terminated


@njit
def _faulty_walk_index(state, data):
    if state[0] == 2 and data[1] == INDEX_PAST_END:
        return data[0]
    if state[0] == 2 and data[1] == INDEX_NEGATIVE:
        return -1  # numba would wrap it onto the last row
    return state[0]


class FaultyWalkEnv(ExactTableEnv):
    """test_engine's walk, whose compiled model breaks the protocol in state 2 (its index, or
    the rewards of a step from or into it) as ``fault`` says."""

    def __init__(self, fault, n=8):
        super().__init__(n, [2, 3], self._walk, max_steps=20)
        self.np_random = np.random.default_rng()
        self.fault = fault

    def _walk(self, s, actions):
        s_next, r0, r1, terminated = walk_rule(s, actions[0], actions[1], self.np_random.random(), self._n)
        return s_next, (r0, r1), terminated

    def compiled_model(self):
        return types.SimpleNamespace(
            n_agents=2, n_actions=np.array([2, 3], dtype=np.int64), n_states=self._n, state_size=1,
            max_steps=self._max_steps, data=(np.int64(self._n), np.int64(self.fault)), reset=_walk_reset,
            step=_faulty_walk_step, index=_faulty_walk_index,
            start_state=lambda options: np.array([options["state"]], dtype=np.int64))


WALK_FAULTS = {
    INDEX_PAST_END: r"the compiled model's index returned 8, outside 0 \.\. 8 - 1 \(n_states\)",
    INDEX_NEGATIVE: r"the compiled model's index returned -1, outside 0 \.\. 8 - 1 \(n_states\)",
    NAN_REWARD: "the compiled model's step returned rewards whose sum is not a finite number",
    INF_REWARD: "the compiled model's step returned rewards whose sum is not a finite number",
}


def walk_learner(make, fault):
    env = FaultyWalkEnv(fault)
    if make is SparseTabularLearners:
        return SparseTabularLearners(env, coordinated=lambda s: bool(s[0] % 2), seed=3), env
    return make(env, seed=3), env


@pytest.mark.parametrize("make", [MDPLearners, SparseTabularLearners, UtileCoordinationLearners])
@pytest.mark.parametrize("fault", list(WALK_FAULTS))
def test_the_flat_loop_refuses_a_model_breaking_the_protocol(make, fault):
    learner, env = walk_learner(make, fault)
    with pytest.raises(ModelFault, match=WALK_FAULTS[fault]) as raised:
        learner.learn(env, 200, backend="compiled")
    assert isinstance(raised.value, ValueError) and "the engine stopped before using it" in str(raised.value)
    assert learner.episodes_trained == raised.value.episodes < 200
    assert np.isfinite(learner._joint_q).all() and np.isfinite(learner._ind_q).all()
    with pytest.raises(ModelFault, match=WALK_FAULTS[fault]):
        learner.evaluate(env, starts=[{"state": 2}, {"state": 0}], backend="compiled")


def test_an_evaluation_start_outside_the_states_is_refused():
    """A start option of no state crashed the process (its index read past the tables)."""
    learner, env = walk_learner(MDPLearners, OK)
    with pytest.raises(ModelFault, match=r"index returned 100000, outside 0 \.\. 8 - 1 \(n_states\), in episode 0"):
        learner.evaluate(env, starts=[{"state": 100_000}], backend="compiled")


@njit
def _faulty_ring_step(state, actions, rng, data, rewards_out):
    terminated = _ring_step(state, actions, rng, data, rewards_out)
    if state[0] == 3 and data[0] == NAN_REWARD:
        rewards_out[1] = np.nan
    return terminated


CONTEXT_PAST_COUNT, CONTEXT_NEGATIVE, PAIR_PAST_END, PAIR_COUNT_PAST_END = 10, 11, 12, 13


@njit
def _faulty_ring_active_pairs(state, data, out):
    count = ring_pairs(state[0], out)
    if count > 0 and data[0] == PAIR_PAST_END:
        out[0] = 3  # the graph has pairs 0 .. 2
    if count == 3 and data[0] == PAIR_COUNT_PAST_END:
        return 4  # (without writing past `out`, which holds 3)
    return count


@njit
def _faulty_ring_context_index(state, data, group, size):
    if size == 1 and group[0] == 0 and data[0] == CONTEXT_PAST_COUNT:
        return 3  # agent 0 has rows 0 .. 2: this is agent 1's row 0 in the flat tables
    if size == 2 and data[0] == CONTEXT_NEGATIVE:
        return -1
    return ring_context(state[0], group[0], size)


class FaultyRingEnv(RingEnv):
    """test_graph_engine's ring game, whose compiled model or graph breaks the protocol as ``fault`` says."""

    def __init__(self, fault):
        super().__init__()
        self.fault = fault

    def compiled_model(self):
        fault = np.int64(self.fault)

        def coordination_graph(coordination, context):
            return types.SimpleNamespace(pairs=np.array(RING_PAIRS, dtype=np.int64), data=(fault,),
                                         active_pairs=_faulty_ring_active_pairs,
                                         context_index=_faulty_ring_context_index)

        return types.SimpleNamespace(**{**vars(super().compiled_model()), "data": (fault,),
                                        "reset": _ring_reset, "step": _faulty_ring_step,
                                        "index": _ring_index, "coordination_graph": coordination_graph})


RING_FAULTS = {
    CONTEXT_PAST_COUNT: r"context_index returned 3 for group \('agent_0',\), outside 0 \.\. 2",
    CONTEXT_NEGATIVE: r"context_index returned -1 for group \('agent_\d', 'agent_\d'\), outside 0 \.\. 4",
    PAIR_PAST_END: r"the compiled graph's active_pairs returned pair 3, outside 0 \.\. 3 - 1",
    PAIR_COUNT_PAST_END: r"the compiled graph's active_pairs returned a count of 4, outside 0 \.\. 3 \(its pairs\)",
    NAN_REWARD: "the compiled model's step returned rewards whose sum is not a finite number",
}


@pytest.mark.parametrize("fault", list(RING_FAULTS))
def test_the_graph_loop_refuses_a_graph_breaking_the_protocol(fault):
    """Before the checks a context past agent 0's count trained agent 1's row 0 instead,
    silently (all rule tables share one flat array); a negative one crashed the process."""
    env = FaultyRingEnv(fault)
    learner = CoordinationGraphLearners(env, coordination=ring_coordination, context=RingContexts(), seed=6)
    with pytest.raises(ModelFault, match=RING_FAULTS[fault]) as raised:
        learner.learn(env, 300, backend="compiled")
    assert learner.episodes_trained == raised.value.episodes < 300
    assert all(np.isfinite(table).all() for table in learner._tables)
    healthy = FaultyRingEnv(OK)
    twin = CoordinationGraphLearners(healthy, coordination=ring_coordination, context=RingContexts(), seed=6)
    twin.learn(healthy, 300, backend="compiled")  # the same compiled loop, keeping to the protocol
    assert twin.episodes_trained == 300
