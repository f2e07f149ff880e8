"""The update equations and the action selection, each written once, compiled with numba.

Both the generic loop (which calls these kernels from Python, one call per step) and the
compiled engine (which calls them inline) run this code, so the two paths produce
bitwise-identical tables from the same random numbers.

Table layout, shared by all three learners:

- ``joint_q``: float64 ``(n_joint_rows, n_joint_actions)``, one row per coordinated
  state, columns the joint actions in row-major order (``a_0`` slowest).
- ``ind_q``: float64 ``(n_ind_rows, n_agents, max_actions)``, one row per uncoordinated
  state (or per observation, for observation-keyed independent learners); agent ``i``
  uses ``ind_q[row_i, i, :n_actions[i]]``. The kernels take it flattened to 2-D,
  ``ind_flat = ind_q.reshape(n_ind_rows * n_agents, max_actions)`` (a view), so agent
  ``i``'s values are ``ind_flat[row_i * n_agents + i]``; they index tables element by
  element and create no array views (views cost reference counting in the hot loop).

Each values table has a *weights* twin of the same shape, ``w = exp(Q / T)`` entry by
entry (:func:`boltzmann_weight`), kept up to date by :func:`update` and rebuilt by
:func:`refresh_weights`; Boltzmann selection then needs no exponential, one per updated
value instead of one per action and decision.

A *situation* is ``(coordinated, joint_row, ind_rows)``: whether joint values are used,
the row in ``joint_q`` if so, else each agent's row in ``ind_q`` (int64 ``(n_agents,)``).

Action selection consumes exactly one uniform number per agent, whatever the mode:
callers draw ``n_agents`` uniforms in ``[0, 1)`` per decision (the compiled engine and the
generic loop draw them from the same stream in the same order).
"""

import math

import numpy as np
from numba import njit

GREEDY, BOLTZMANN, EPSILON_GREEDY = 0, 1, 2
SHARE_EQUAL, SHARE_REWARD, SHARE_Q = 0, 1, 2
SHARE_SCHEMES = {"equal": SHARE_EQUAL, "reward": SHARE_REWARD, "q": SHARE_Q}


@njit(cache=True, inline="always")
def _row_max(table, r, n):
    """``max(table[r, :n])``."""
    best = table[r, 0]
    for a in range(1, n):
        if table[r, a] > best:
            best = table[r, a]
    return best


@njit(cache=True, inline="always")
def _greedy(table, r, n, u, first_ties):
    """The ``int(u * k)``-th of the ``k`` maximal entries of ``table[r, :n]`` (uniform tie-breaking),
    or with ``first_ties`` the first of them (lowest index; ``u`` unused)."""
    if first_ties:
        best = 0
        for a in range(1, n):
            if table[r, a] > table[r, best]:
                best = a
        return best
    best = _row_max(table, r, n)
    n_best = 0
    for a in range(n):
        if table[r, a] == best:
            n_best += 1
    pick = int(u * n_best)
    for a in range(n):
        if table[r, a] == best:
            if pick == 0:
                return a
            pick -= 1
    return n - 1  # unreachable


@njit(cache=True, inline="always")
def boltzmann_weight(value, temperature):
    """``exp(value / T)``, the Boltzmann weight of a value (Eq. 7's numerator)."""
    return math.exp(value / temperature)


@njit(cache=True)
def refresh_weights(values, weights, temperature):
    """``weights[...] = exp(values / T)`` entry by entry (2-D tables)."""
    for r in range(values.shape[0]):
        for a in range(values.shape[1]):
            weights[r, a] = boltzmann_weight(values[r, a], temperature)


@njit(cache=True, inline="always")
def choose(table, weights, r, n, u, mode, temperature, epsilon, scratch, first_ties=False):
    """One action in ``0 .. n - 1`` from values ``table[r, :n]`` with one uniform ``u``.

    Boltzmann (Eq. 7): ``P(a) = exp(Q_a / T) / sum_b exp(Q_b / T)``, inverting the
    cumulative weights ``weights[r, :n]`` at ``u`` times their total. Should the weights
    overflow or all underflow (``|Q / T|`` beyond ~700), the same distribution is computed
    afresh as ``exp((Q_a - max Q) / T)``. Greedy: a maximal entry, ties broken uniformly
    (or, with ``first_ties``, the lowest-index maximal entry). Epsilon-greedy: with
    probability ``epsilon`` a uniform action (``u < epsilon``), else greedy with
    ``(u - epsilon) / (1 - epsilon)``. ``scratch``: float64, length >= ``n``.
    """
    if mode == BOLTZMANN:
        total = 0.0
        for a in range(n):
            scratch[a] = weights[r, a]
            total += scratch[a]
        if not (0.0 < total < math.inf):
            best = _row_max(table, r, n)
            total = 0.0
            for a in range(n):
                scratch[a] = math.exp((table[r, a] - best) / temperature)
                total += scratch[a]
        threshold = u * total
        acc = 0.0
        for a in range(n):
            acc += scratch[a]
            if acc > threshold:
                return a
        return n - 1  # u * total rounded up to total
    if mode == EPSILON_GREEDY:
        if u < epsilon:
            return int(u / epsilon * n)
        return _greedy(table, r, n, (u - epsilon) / (1.0 - epsilon), first_ties)
    return _greedy(table, r, n, u, first_ties)


@njit(cache=True, inline="always", _nrt=False)
def given_start(state, starts, episode):
    """Copy episode ``episode``'s start, ``starts[episode % len(starts)]`` (int64
    ``(n_starts, state_size)``), into ``state`` and return True; with no rows in ``starts``
    return False (the loop then resets the game). The compiled loops' episode start."""
    if starts.shape[0] == 0:
        return False
    for j in range(state.shape[0]):
        state[j] = starts[episode % starts.shape[0], j]
    return True


@njit(cache=True, inline="always", _nrt=False)
def draw_uniforms(rng, uniforms):
    """One uniform in ``[0, 1)`` per agent from ``rng``, in agent order (a decision's numbers)."""
    for i in range(uniforms.shape[0]):
        uniforms[i] = rng.random()


@njit(cache=True, inline="always", _nrt=False)
def reward_sum(rewards):
    """The global reward of a step: the agents' rewards added left to right, from 0.0 (numpy's
    ``sum`` adds 8 or more values pairwise, which rounds differently)."""
    total = 0.0
    for i in range(rewards.shape[0]):
        total += rewards[i]
    return total


# What a compiled loop found wrong in what a compiled model returned (``fault[0]``; 0: nothing):
# the loop stops before it uses the value, and the engine raises naming it (engine.check_fault).
FAULT_STATE_INDEX, FAULT_REWARD, FAULT_PAIR, FAULT_PAIR_COUNT, FAULT_CONTEXT = 1, 2, 3, 4, 5


@njit(cache=True, inline="always", _nrt=False)
def flag_fault(fault, code, episode, steps, value, group):
    """Record a fault: int64 ``fault`` = ``(code, episode, steps, value, group)``."""
    fault[0] = code
    fault[1] = episode
    fault[2] = steps
    fault[3] = value
    fault[4] = group


@njit(cache=True, inline="always", _nrt=False)
def boltzmann_index(cumulative, r, n, u):
    """:func:`choose`'s Boltzmann draw from running sums of weights: ``cumulative[r, a]`` the
    left-to-right sum of the weights ``0 .. a`` (as :func:`choose` accumulates them), with a
    positive finite total ``cumulative[r, n - 1]``. Returns the first ``a`` whose running sum
    exceeds ``u`` times the total (``n - 1`` if none does), found by bisection: the sums of
    non-negative weights never decrease. The same action as :func:`choose` from those weights
    (tests/sparse_learners/test_selection.py), in ``log2(n)`` steps instead of two passes."""
    threshold = u * cumulative[r, n - 1]
    low, high = 0, n - 1
    while low < high:  # the first a in [low, high] with cumulative > threshold, high if none
        middle = (low + high) // 2
        if cumulative[r, middle] > threshold:
            high = middle
        else:
            low = middle + 1
    return low


@njit(cache=True, inline="always")
def joint_index(actions, n_actions):
    """Row-major index of the joint action ``actions`` (``a_0`` slowest)."""
    index = 0
    for i in range(len(n_actions)):
        index = index * n_actions[i] + actions[i]
    return index


@njit(cache=True, inline="always", _nrt=False)
def select(joint_q, ind_flat, joint_w, ind_w, n_actions, coordinated, joint_row, ind_rows, uniforms, mode,
           temperature, epsilon, actions_out, scratch, first_ties=False):
    """Write each agent's action for a situation into ``actions_out`` (int64 ``(n_agents,)``).

    Coordinated: one joint action from ``joint_q[joint_row]`` with ``uniforms[0]`` (the
    paper's shared random number: all agents take the same decision). Otherwise agent
    ``i`` chooses from its own values with ``uniforms[i]``.
    """
    n_agents = len(n_actions)
    if coordinated:
        a = choose(joint_q, joint_w, joint_row, joint_q.shape[1], uniforms[0], mode, temperature, epsilon, scratch,
                   first_ties)
        for i in range(n_agents - 1, -1, -1):
            actions_out[i] = a % n_actions[i]
            a //= n_actions[i]
    else:
        for i in range(n_agents):
            actions_out[i] = choose(ind_flat, ind_w, ind_rows[i] * n_agents + i, n_actions[i], uniforms[i], mode,
                                    temperature, epsilon, scratch, first_ties)


@njit(cache=True, inline="always", _nrt=False)
def shares(scheme, rewards, buffer, n):
    """Each agent's share of the joint value backed up by Eq. 6, into ``buffer[n : 2 n]``.

    ``equal``: ``1 / n``. ``reward``: ``|r_i| / sum_j |r_j|``. ``q``:
    ``|Q_i(s, a_i)| / sum_j |Q_j(s, a_j)|``, with the values of the actions taken in
    ``buffer[2 n : 3 n]``. Magnitudes keep every share in ``[0, 1]`` with a sum of 1
    whatever the signs; when the denominator is 0 the shares are equal.
    """
    total = 0.0
    for i in range(n):
        if scheme == SHARE_REWARD:
            buffer[n + i] = abs(rewards[i])
        elif scheme == SHARE_Q:
            buffer[n + i] = abs(buffer[2 * n + i])
        else:
            buffer[n + i] = 0.0
        total += buffer[n + i]
    for i in range(n):
        buffer[n + i] = 1.0 / n if total == 0.0 else buffer[n + i] / total


def scratch_size(n_joint_actions, n_actions):
    """Length of the float64 ``scratch`` buffer that :func:`select` and :func:`update` need."""
    return max(int(n_joint_actions), int(np.max(n_actions)), 3 * len(n_actions))


@njit(cache=True, inline="always", _nrt=False)
def update(joint_q, ind_flat, joint_w, ind_w, n_actions, coordinated, joint_row, ind_rows, actions, rewards,
           global_reward, next_coordinated, next_joint_row, next_ind_rows, terminated, alpha, gamma, share_scheme,
           temperature, scratch):
    """One Q-learning update of the values held for ``(situation, actions)``; section 3's four cases.

    With ``Q := (1 - alpha) Q + alpha [target]``:

    - coordinated -> coordinated (Eq. 4): ``target = R + gamma max_a' Q(s', a')``
    - coordinated -> uncoordinated (Eq. 5): ``target = R + gamma sum_i max_a' Q_i(s', a')``
    - uncoordinated -> uncoordinated (Eq. 3), per agent: ``target = r_i + gamma max_a' Q_i(s', a')``
    - uncoordinated -> coordinated (Eq. 6), per agent:
      ``target = r_i + gamma share_i max_a' Q(s', a')``

    ``R`` is ``global_reward``, ``r_i`` = ``rewards[i]`` (float64 ``(n_agents,)``). A
    terminated transition backs up no future value (``target = R`` or ``r_i``).
    The weights twins of the changed values are updated (``temperature``).
    ``scratch`` is a float64 buffer of length >= ``3 * n_agents``.
    """
    n_agents = len(n_actions)
    if coordinated:
        target = global_reward
        if not terminated:
            if next_coordinated:
                target += gamma * _row_max(joint_q, next_joint_row, joint_q.shape[1])
            else:
                future = 0.0
                for i in range(n_agents):
                    future += _row_max(ind_flat, next_ind_rows[i] * n_agents + i, n_actions[i])
                target += gamma * future
        a = joint_index(actions, n_actions)
        joint_q[joint_row, a] = (1.0 - alpha) * joint_q[joint_row, a] + alpha * target
        joint_w[joint_row, a] = boltzmann_weight(joint_q[joint_row, a], temperature)
        return
    # Every agent's target is computed before any value changes (Eq. 6's Q-proportional
    # shares read the values of the actions just taken). scratch holds
    # [targets (n) | shares (n) | values of the actions taken (n)].
    if not terminated and next_coordinated:
        for i in range(n_agents):
            scratch[2 * n_agents + i] = ind_flat[ind_rows[i] * n_agents + i, actions[i]]
        shares(share_scheme, rewards, scratch, n_agents)
        joint_max = _row_max(joint_q, next_joint_row, joint_q.shape[1])
        for i in range(n_agents):
            scratch[i] = rewards[i] + gamma * scratch[n_agents + i] * joint_max
    else:
        for i in range(n_agents):
            scratch[i] = rewards[i]
            if not terminated:
                scratch[i] += gamma * _row_max(ind_flat, next_ind_rows[i] * n_agents + i, n_actions[i])
    for i in range(n_agents):
        r = ind_rows[i] * n_agents + i
        ind_flat[r, actions[i]] = (1.0 - alpha) * ind_flat[r, actions[i]] + alpha * scratch[i]
        ind_w[r, actions[i]] = boltzmann_weight(ind_flat[r, actions[i]], temperature)


@njit(cache=True, inline="always", _nrt=False)
def record(count, mean, spread, row, actions, n_actions, targets, ind_flat, window):
    """Add one sample to the statistics of ``(row, joint action of actions)``: float64
    ``count``, ``mean``, ``spread`` of shape ``(rows, n_joint_actions)``. The sample is
    ``sum_i targets[i] - sum_i max_b Q_i(s, b)``, the global TD target relative to the
    state's independent value (``ind_flat`` in the kernels' layout, row ``row``).
    ``window`` > 0 caps the count (exponential forgetting, weighted Welford); ``window`` =
    0 keeps every sample at equal weight."""
    n_agents = len(n_actions)
    y = 0.0
    for i in range(n_agents):
        y += targets[i] - _row_max(ind_flat, row * n_agents + i, n_actions[i])
    a = joint_index(actions, n_actions)
    n = count[row, a]
    if window > 0 and n >= window:
        spread[row, a] *= (window - 1.0) / window
        n = window - 1.0
    n += 1.0
    delta = y - mean[row, a]
    mean[row, a] += delta / n
    spread[row, a] += delta * (y - mean[row, a])
    count[row, a] = n
