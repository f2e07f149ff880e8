"""Coordination graphs: which agents decide together, and how a sum of group tables is maximised.

This module knows nothing about learning. Its objects:

- a *group* is a tuple of distinct agent indices in ascending order (``(2,)``, ``(0, 3)``,
  ``(1, 2, 4)``);
- a *factor* is a pair ``(group, table)``: ``table`` is float64 of shape
  ``tuple(n_actions[i] for i in group)``, axis ``k`` the action of agent ``group[k]``;
- the value of a joint action ``a`` under a list of factors is the sum of
  ``table[a[group]]`` over the factors (Kok & Vlassis' global Q as a sum of local terms).

Three interchangeable maximisers find a joint action of maximal value:

- :func:`maximise_enumerated`: the whole joint table of a component (exact; memory and
  time ``prod_i |A_i|``, used up to :data:`ENUMERATION_LIMIT` joint actions);
- :func:`variable_elimination`: exact for any graph; time and memory grow with the largest
  table built while eliminating (:func:`elimination_order` predicts it);
- :func:`max_plus`: payoff propagation (Kok & Vlassis, JMLR 2006), approximate on graphs
  with cycles, exact on trees (given a unique maximum and enough iterations); a wrapper of
  :func:`max_plus_kernel`, compiled and allocation-free, which the compiled engine calls.

:func:`boltzmann` samples a component's joint action from ``P(a) ~ exp(Q(a) / T)`` by
enumeration; :func:`boltzmann_max_plus` approximates it beyond enumeration from max-plus's
beliefs. Decisions use the kernels' rules (:func:`sparse_learners.kernels.choose`):
one uniform ``u`` in ``[0, 1)`` per agent and decision; an enumerated decision uses the
uniform of the component's lowest agent (the paper's shared random number); ties between
maximal entries are broken as the kernels break them: the ``int(u * k)``-th of the ``k``
maximal entries (row-major), or with ``first_ties`` the first.

Every maximiser checks its factors (:func:`_check_factors`: a ValueError naming a group out
of order, an agent outside the component, a table of another shape or holding NaN or +inf)
unless called with ``check=False``, as :class:`~sparse_learners.CoordinationGraphLearners`
calls them on the factors it builds itself (the check would cost a fifth of a generic step).
"""

import math

import numpy as np
from numba import njit

from sparse_learners import kernels

ENUMERATION_LIMIT = 15_625
"""Joint actions of the largest component decided by enumeration (5 ** 6: six agents of
five actions); larger components use max-plus (variable elimination with ``maximiser="exact"``)."""

MAX_PLUS_ITERATIONS = 10
"""Max-plus's default number of message rounds: information travels one agent per round,
so trees of diameter <= 10 are solved exactly (8-10 is the literature's usual choice)."""


def components(n_agents, groups):
    """The connected components of the graph on agents ``0 .. n_agents - 1`` whose
    (hyper)edges are ``groups``: a list of groups, every agent in exactly one, in order of
    their lowest agent. An agent in no group is a component of its own."""
    for group in groups:
        if not len(group) or not all(isinstance(i, (int, np.integer)) and 0 <= i < n_agents for i in group):
            raise ValueError(f"a group must hold agents in 0 .. {n_agents - 1}, got {tuple(group)!r}")
    parent = list(range(n_agents))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for group in groups:
        first = root(group[0])
        for i in group[1:]:
            other = root(i)
            if other != first:
                parent[max(first, other)] = min(first, other)
                first = min(first, other)
    members = {}
    for i in range(n_agents):
        members.setdefault(root(i), []).append(i)
    return [tuple(m) for _, m in sorted(members.items())]


def _check_factors(factors, agents, n_actions, *, weights=False):
    """A ValueError unless ``agents`` and every factor's group are groups (distinct agents,
    ascending; the groups within ``agents``) and every table has its group's shape and
    numbers without NaN or, unless they are ``weights`` (``exp(Q / T)``, which may overflow),
    +inf: the maximisers lay tables along the agents' axes by that order, and would read a
    table of another order or shape silently wrong, and disagree on the maximum of one
    holding NaN or +inf (max-plus's messages subtract their means)."""
    agents = tuple(agents)
    if sorted(set(agents)) != list(agents):
        raise ValueError(f"agents must be distinct and ascending, got {agents!r}")
    counts = {i: int(n_actions[i]) for i in agents}
    for f, (group, table) in enumerate(factors):
        needs = tuple(map(counts.get, group))  # None for an agent outside the component
        if group and np.shape(table) == needs and sorted(set(group)) == list(group):
            try:
                values = np.asarray(table, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"factor {f}'s table {tuple(group)} is not numbers") from None
            if not (~np.isnan(values) if weights else values < np.inf).all():  # NaN < inf is False too
                raise ValueError(f"factor {f}'s table {tuple(group)} holds NaN" + ("" if weights else " or +inf"))
            continue
        outside = sorted({int(i) for i in group} - set(counts))
        if outside:
            raise ValueError(f"factor {f}'s group {tuple(group)} holds agents {outside}, outside the component {agents}")
        if not group or sorted(set(group)) != list(group):
            raise ValueError(f"factor {f}'s group must be distinct agents in ascending order, got {tuple(group)!r}")
        raise ValueError(f"factor {f}'s table has shape {np.shape(table)}; its group {tuple(group)} needs {needs}")


def _broadcast_shape(group, scope, n_actions):
    """Shape that lays a ``group``'s table along the axes of ``scope`` (both ascending)."""
    return tuple(int(n_actions[i]) if i in group else 1 for i in scope)


def joint_values(factors, agents, n_actions, combine=np.add, *, check=True):
    """The sum of ``factors`` over the joint actions of ``agents`` (a group holding every
    factor's group): float64 of shape ``tuple(n_actions[i] for i in agents)``.

    Summed in the order of ``factors``, starting from the first table itself (a single
    factor's joint values are its table, bit for bit; a single factor over ``agents`` is
    returned as it is, not copied). ``combine=np.multiply`` gives the product instead (of
    weights tables: a joint action's Boltzmann weight)."""
    if check:
        _check_factors(factors, agents, n_actions, weights=combine is np.multiply)
    if len(factors) == 1 and tuple(factors[0][0]) == tuple(agents):
        return factors[0][1]
    shape = tuple(int(n_actions[i]) for i in agents)
    total = None
    for group, table in factors:
        laid = np.reshape(np.asarray(table, dtype=np.float64), _broadcast_shape(group, agents, n_actions))
        total = np.broadcast_to(laid, shape).astype(np.float64) if total is None else combine(total, laid)
    return np.zeros(shape) if total is None else total


def value_of(factors, actions):
    """The value of the joint action ``actions`` (indexable by agent) under ``factors``."""
    total = 0.0
    for group, table in factors:
        total += table[tuple(int(actions[i]) for i in group)]
    return total


def pick_greedy(values, u, first_ties=False):
    """Index of a maximal entry of the 1-D ``values``, ties broken with ``u`` (or the first
    with ``first_ties``): :func:`sparse_learners.kernels.choose`'s greedy rule."""
    values = np.ascontiguousarray(values, dtype=np.float64).reshape(1, -1)
    return int(kernels.choose(values, values, 0, values.shape[1], u, kernels.GREEDY, 1.0, 0.0, np.empty(0),
                              first_ties))


def maximise_enumerated(factors, agents, n_actions, uniforms, first_ties=False, *, check=True):
    """Exact maximum by enumerating the joint table of ``agents`` (row-major, lowest agent
    slowest), the tie broken with ``uniforms[agents[0]]``. Returns ``(actions, value)``:
    ``actions`` a dict agent -> action, ``value`` the maximum."""
    table = joint_values(factors, agents, n_actions, check=check)
    flat = table.reshape(-1)
    index = pick_greedy(flat, uniforms[agents[0]], first_ties)
    return unravel(index, agents, n_actions), float(flat[index])


def unravel(index, agents, n_actions):
    """The joint action of row-major ``index`` over ``agents`` (lowest agent slowest), as a dict."""
    actions = {}
    for i in reversed(agents):
        index, actions[i] = divmod(int(index), int(n_actions[i]))
    return actions


def elimination_order(groups, agents, n_actions):
    """A greedy elimination order for :func:`variable_elimination` and its cost.

    At each step eliminates the agent whose combined table (its neighbours' and its own
    actions) is smallest, the lowest agent among equals. Returns ``(order, largest)``:
    the order (a list of the agents) and the entries of the largest table it builds."""
    scopes = [set(g) for g in groups]
    remaining = list(agents)
    order, largest = [], 1
    while remaining:
        best = None
        for x in remaining:
            scope = set().union(*[s for s in scopes if x in s], {x})
            size = math.prod(int(n_actions[i]) for i in scope)
            if best is None or size < best[0]:
                best = (size, x, scope)
        size, x, scope = best
        largest = max(largest, size)
        scopes = [s for s in scopes if x not in s] + [scope - {x}]
        remaining.remove(x)
        order.append(x)
    return order, largest


def variable_elimination(factors, agents, n_actions, uniforms, first_ties=False, order=None, *, check=True):
    """Exact maximum by variable elimination (Guestrin et al.; Kok & Vlassis 2006, sec. 3).

    Eliminating agent ``x`` replaces the factors that hold it by one table over their other
    agents: the maximum over ``x`` of their sum. A backward pass then fixes each agent's
    action, in the reverse order, as its best response to the actions already fixed, ties
    broken with ``uniforms[x]`` (each agent's own tie among its best responses, so not every
    maximiser is equally likely when several exist). ``order`` defaults to
    :func:`elimination_order`'s. Returns ``(actions, value)`` like
    :func:`maximise_enumerated`; ``value`` is the chosen joint action's value."""
    if check:
        _check_factors(factors, agents, n_actions)
    if order is None:
        order, _ = elimination_order([g for g, _ in factors], agents, n_actions)
    pool = list(factors)
    eliminated = []
    for x in order:
        touching = [f for f in pool if x in f[0]]
        pool = [f for f in pool if x not in f[0]]
        scope = tuple(sorted(set().union(*[g for g, _ in touching], {x})))
        combined = joint_values(touching, scope, n_actions, check=False)  # tables of this function's making
        axis = scope.index(x)
        pool.append((scope[:axis] + scope[axis + 1 :], combined.max(axis=axis)))
        eliminated.append((x, scope, combined))
    actions = {}
    for x, scope, combined in reversed(eliminated):
        responses = combined[tuple(slice(None) if i == x else actions[i] for i in scope)]
        actions[x] = pick_greedy(responses, uniforms[x], first_ties)
    return actions, value_of(factors, actions)


def pack_factors(factors, agents, n_actions, *, check=True):
    """The factor arrays of :func:`max_plus_kernel` for ``factors`` over the component
    ``agents`` (ascending; position ``m`` is agent ``agents[m]``).

    Returns ``(action_counts, factor_sizes, factor_positions, factor_bases, flat)``: int64
    ``(n,)``, ``(F,)``, ``(F, G)`` (``G`` the largest group, at least 1; unused slots 0) and
    ``(F,)``, and float64 ``flat``, the tables row-major one after another (factor ``f``'s
    from ``factor_bases[f]``). Raises ``ValueError`` for a group reaching outside
    ``agents``, a group not of distinct ascending agents, or a table whose shape is not its
    group's actions (:func:`_check_factors`)."""
    if check:
        _check_factors(factors, agents, n_actions)
    position = {int(i): m for m, i in enumerate(agents)}
    action_counts = np.array([int(n_actions[i]) for i in agents], dtype=np.int64)
    width = max([len(group) for group, _ in factors], default=1)
    factor_sizes = np.zeros(len(factors), dtype=np.int64)
    factor_positions = np.zeros((len(factors), width), dtype=np.int64)
    factor_bases = np.zeros(len(factors), dtype=np.int64)
    tables, base = [], 0
    for f, (group, table) in enumerate(factors):
        table = np.asarray(table, dtype=np.float64)
        factor_sizes[f] = len(group)
        factor_positions[f, : len(group)] = [position[int(i)] for i in group]
        factor_bases[f] = base
        tables.append(table.reshape(-1))
        base += table.size
    flat = np.concatenate(tables) if tables else np.zeros(0)
    return action_counts, factor_sizes, factor_positions, factor_bases, flat


def max_plus_workspace(n, n_factors, max_group_size, max_actions):
    """Work arrays for :func:`max_plus_kernel` on components of up to ``n`` agents,
    ``n_factors`` factors of up to ``max_group_size`` agents and ``max_actions`` actions an
    agent: ``(messages, beliefs, towards, scratch, holders, acts)`` with the shapes the
    kernel's docstring states (:func:`sample_beliefs` can take ``towards`` as its
    ``weights``: it has ``n`` rows)."""
    n_factors, max_group_size = max(int(n_factors), 1), max(int(max_group_size), 1)
    return (np.zeros((2, n_factors, max_group_size, max_actions)), np.zeros((n, max_actions)),
            np.zeros((n, max_actions)), np.zeros(max(max_actions, max_group_size)),
            np.zeros((n, n_factors, 2), dtype=np.int64), np.zeros(max_group_size + 2 * n, dtype=np.int64))


@njit(cache=True, inline="always", _nrt=False)
def _send(f, size, action_counts, factor_positions, c, flat, new, messages, towards, scratch, acts):
    """Factor ``f``'s messages before normalisation, into ``messages[new, f, k, :]`` (which
    hold -inf): for each slot ``k`` the maximum over the table's entries (``flat`` from
    ``c``, row-major) of ``entry + (sum_{o != k} towards[o, a_o], in slot order)``."""
    last = size - 1
    n_last = action_counts[factor_positions[f, last]]
    if size == 2:  # the common case, slot 0's running maximum kept in a register (2-3x faster)
        for a in range(action_counts[factor_positions[f, 0]]):
            q = towards[0, a]
            top = -math.inf
            for b in range(n_last):
                t = flat[c]
                c += 1
                if t + towards[1, b] > top:
                    top = t + towards[1, b]
                if t + q > messages[new, f, 1, b]:
                    messages[new, f, 1, b] = t + q
            messages[new, f, 0, a] = top
        return
    # Any size: an odometer over the slots before the last (acts[:last]), and along the last
    # agent's actions; what the slots before the last add to slot k's sum (scratch[k], and
    # r_last for the last slot) is summed once per run along the last agent.
    runs = 1
    for k in range(last):
        runs *= action_counts[factor_positions[f, k]]
        acts[k] = 0
    for _ in range(runs):
        r_last = 0.0
        for o in range(last):
            r_last += towards[o, acts[o]]
        for k in range(last):
            r = 0.0
            for o in range(last):
                if o != k:
                    r += towards[o, acts[o]]
            scratch[k] = r
        for b in range(n_last):
            t = flat[c]
            c += 1
            if t + r_last > messages[new, f, last, b]:
                messages[new, f, last, b] = t + r_last
            for k in range(last):
                v = t + (scratch[k] + towards[last, b])
                if v > messages[new, f, k, acts[k]]:
                    messages[new, f, k, acts[k]] = v
        k = last - 1
        while k >= 0:
            acts[k] += 1
            if acts[k] < action_counts[factor_positions[f, k]]:
                break
            acts[k] = 0
            k -= 1


@njit(cache=True, _nrt=False)
def max_plus_kernel(n, action_counts, n_factors, factor_sizes, factor_positions, factor_bases, flat, uniforms,
                    first_ties, iterations, messages, beliefs, towards, scratch, holders, acts, actions_out):
    """Max-plus on one component (the semantics: :func:`max_plus`); returns the value of the
    joint action written to ``actions_out[:n]`` (int64, by position).

    Allocates nothing and creates no array views, so the compiled engine's loop (compiled
    without reference counting) can call it. Inputs:

    - the component's ``n`` agents are positions ``0 .. n - 1``; ``action_counts[m]`` (int64)
      the actions of position ``m``, ``uniforms[m]`` its tie-breaking uniform (or the first
      maximal action with ``first_ties``); ``iterations >= 1`` rounds at most;
    - factor ``f < n_factors`` holds ``factor_sizes[f]`` positions ``factor_positions[f, k]``
      (its table's axes, in order; int64 ``(>= n_factors, G)``) and its table is
      ``flat[factor_bases[f] + c]``, ``c`` the row-major index of its agents' actions
      (first slowest), as :func:`pack_factors` and the engine lay rule tables out.

    Work arrays (caller-allocated, :func:`max_plus_workspace`; ``A`` the most actions of a
    position, ``G = factor_positions.shape[1]``, at least the largest factor's size):

    - ``messages`` float64 ``(2, >= n_factors, >= G, >= A)``: ``messages[r % 2, f, k, a]``
      the message of factor ``f`` to its ``k``-th agent before round ``r``, the other half
      the round's new messages;
    - ``beliefs`` float64 ``(>= n, >= A)``: on return ``beliefs[m, :action_counts[m]]`` is
      position ``m``'s belief after the last round;
    - ``towards`` float64 ``(>= G, >= A)``: ``q_jf`` for the agents of the factor at hand;
    - ``scratch`` float64 ``(>= max(A, G),)``; ``holders`` int64 ``(>= n, >= n_factors, 2)``:
      ``holders[m, t]`` = (factor, slot) of the ``t``-th factor holding position ``m``;
    - ``acts`` int64 ``(>= G + 2 n,)``: an odometer over a factor's entries (``[:G]``), the
      round's joint action (``[G : G + n]``) and how many factors hold each position
      (``[G + n : G + 2 n]``).
    """
    width = factor_positions.shape[1]
    joint = width
    held = width + n
    for m in range(n):
        acts[held + m] = 0
    for f in range(n_factors):
        for k in range(factor_sizes[f]):
            m = factor_positions[f, k]
            holders[m, acts[held + m], 0] = f
            holders[m, acts[held + m], 1] = k
            acts[held + m] += 1
            for a in range(action_counts[m]):
                messages[0, f, k, a] = 0.0
    best = -math.inf
    old = 0
    for r in range(iterations):
        new = 1 - old
        converged = True
        for f in range(n_factors):
            size = factor_sizes[f]
            for k in range(size):
                m = factor_positions[f, k]
                for a in range(action_counts[m]):
                    messages[new, f, k, a] = -math.inf
                    towards[k, a] = 0.0
                if size > 1:  # q_jf, once per agent and round: what m's other factors told it
                    for t in range(acts[held + m]):
                        g = holders[m, t, 0]
                        if g != f:
                            slot = holders[m, t, 1]
                            for a in range(action_counts[m]):
                                towards[k, a] += messages[old, g, slot, a]
            _send(f, size, action_counts, factor_positions, factor_bases[f], flat, new, messages, towards, scratch,
                  acts)
            for k in range(size):
                count = action_counts[factor_positions[f, k]]
                total = 0.0
                for a in range(count):
                    total += messages[new, f, k, a]
                mean = total / count
                for a in range(count):
                    messages[new, f, k, a] -= mean
                    if messages[new, f, k, a] != messages[old, f, k, a]:
                        converged = False
        for m in range(n):
            for a in range(action_counts[m]):
                beliefs[m, a] = 0.0
            for t in range(acts[held + m]):
                g, slot = holders[m, t, 0], holders[m, t, 1]
                for a in range(action_counts[m]):
                    beliefs[m, a] += messages[new, g, slot, a]
            acts[joint + m] = kernels.choose(beliefs, beliefs, m, action_counts[m], uniforms[m], kernels.GREEDY, 1.0,
                                             0.0, scratch, first_ties)
        value = 0.0
        for f in range(n_factors):
            c = 0
            for k in range(factor_sizes[f]):
                m = factor_positions[f, k]
                c = c * action_counts[m] + acts[joint + m]
            value += flat[factor_bases[f] + c]
        if r == 0 or value > best:  # anytime: only a strictly better joint action replaces the best
            best = value
            for m in range(n):
                actions_out[m] = acts[joint + m]
        old = new
        if converged:
            break
    return best


@njit(cache=True, _nrt=False)
def sample_beliefs(n, action_counts, beliefs, weights, uniforms, temperature, scratch, actions_out):
    """Each position ``m < n`` draws ``actions_out[m]`` from ``P(a) ~ exp(beliefs[m, a] / T)``
    over its ``action_counts[m]`` actions with its own uniform ``uniforms[m]`` (the kernels'
    Boltzmann ``choose``; ``weights`` float64 ``(>= n, >= A)`` receives ``exp(b / T)``,
    ``scratch`` float64 ``(>= A,)``). Allocates nothing, creates no array views."""
    for m in range(n):
        for a in range(action_counts[m]):
            weights[m, a] = kernels.boltzmann_weight(beliefs[m, a], temperature)
        actions_out[m] = kernels.choose(beliefs, weights, m, action_counts[m], uniforms[m], kernels.BOLTZMANN,
                                        temperature, 0.0, scratch)


def _run_max_plus(factors, agents, n_actions, uniforms, first_ties, iterations, check):
    """:func:`max_plus_kernel` on a factor list: ``(packed factors, work arrays, actions by
    position, value)``."""
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise ValueError(f"max-plus needs at least one iteration (an integer), got {iterations!r}")
    packed = pack_factors(factors, agents, n_actions, check=check)
    action_counts, factor_sizes, factor_positions = packed[:3]
    work = max_plus_workspace(len(agents), len(factors), factor_positions.shape[1], int(np.max(action_counts)))
    by_position = np.array([uniforms[i] for i in agents], dtype=np.float64)
    actions = np.zeros(len(agents), dtype=np.int64)
    value = max_plus_kernel(len(agents), action_counts, len(factors), factor_sizes, factor_positions, packed[3],
                            packed[4], by_position, bool(first_ties), int(iterations), *work, actions)
    return packed, work, actions, float(value)


def max_plus(factors, agents, n_actions, uniforms, first_ties=False, iterations=MAX_PLUS_ITERATIONS, *, check=True):
    """Approximate maximum by max-plus (payoff propagation; Kok & Vlassis, JMLR 2006).

    Messages run on the factor graph, so groups of any size work (for pairs this is the
    paper's agent-to-agent max-plus). Each round, synchronously, every factor ``f`` sends
    each of its agents ``i``

        ``m_fi(a_i) = max over a_f\\i of [ table_f(a_f) + sum_{j in f, j != i} q_jf(a_j) ]``,

    where ``q_jf = sum_{g holds j, g != f} m_gj`` (the previous round's messages, in factor
    order), and every message is normalised by subtracting its mean (keeps them bounded on
    cycles). After each round each agent takes a maximal entry of its belief
    ``b_i = sum_f m_fi`` (ties broken with ``uniforms[i]``, as the kernels' greedy rule);
    the best joint action found so far is kept (*anytime*: only a strictly better one
    replaces it) and returned with its value. Stops after ``iterations`` rounds, or earlier
    when a round changes no message (a fixed point: always reached on trees). Returns
    ``(actions, value)`` like :func:`maximise_enumerated`.

    One implementation: this packs the factors (:func:`pack_factors`) and runs
    :func:`max_plus_kernel`, which the compiled engine calls too."""
    _, _, actions, value = _run_max_plus(factors, agents, n_actions, uniforms, first_ties, iterations, check)
    return {int(i): int(a) for i, a in zip(agents, actions)}, value


def boltzmann_max_plus(factors, agents, n_actions, uniforms, temperature, iterations=MAX_PLUS_ITERATIONS, *,
                       check=True):
    """Boltzmann exploration on a component too large to enumerate (beyond
    :data:`ENUMERATION_LIMIT`): a dict agent -> action.

    Runs :func:`max_plus`, then each agent ``i`` independently draws its action from
    ``P(a_i) ~ exp(b_i(a_i) / T)`` over its final belief with its own uniform
    ``uniforms[i]`` (:func:`sample_beliefs`). **An approximation** of Eq. 7's joint
    ``P(a) ~ exp(Q(a) / T)``: on a tree, at convergence, ``b_i`` is agent ``i``'s
    max-marginal ``max_{a_-i} Q(a_i, a_-i)`` up to a constant (on graphs with cycles only
    approximately), and the joint Boltzmann distribution is the product of the agents'
    distributions only when the component's value separates into one term per agent
    (then this is exactly Eq. 7)."""
    if not temperature > 0:
        raise ValueError(f"Boltzmann exploration needs a temperature > 0, got {temperature!r}")
    packed, work, _, _ = _run_max_plus(factors, agents, n_actions, uniforms, True, iterations, check)
    _, beliefs, weights, scratch, _, _ = work
    by_position = np.array([uniforms[i] for i in agents], dtype=np.float64)
    actions = np.zeros(len(agents), dtype=np.int64)
    sample_beliefs(len(agents), packed[0], beliefs, weights, by_position, float(temperature), scratch, actions)
    return {int(i): int(a) for i, a in zip(agents, actions)}


def boltzmann(factors, weight_factors, agents, n_actions, u, temperature, *, check=True):
    """A joint action of ``agents`` drawn with ``P(a) = exp(Q(a) / T) / sum_b exp(Q(b) / T)``
    over the enumerated joint table (Eq. 7 over the component), with one uniform ``u``
    (:func:`sparse_learners.kernels.choose`). ``weight_factors``: the same factors' weights
    tables (``exp(table / T)`` entry by entry); a joint action's weight is their product in
    factor order (no exponential per joint action), and should those weights overflow or
    all underflow, :func:`~sparse_learners.kernels.choose` recomputes them from the joint
    values. Returns a dict agent -> action."""
    if not temperature > 0:
        raise ValueError(f"Boltzmann exploration needs a temperature > 0, got {temperature!r}")
    flat = joint_values(factors, agents, n_actions, check=check).reshape(1, -1)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):  # inf or nan: choose's fallback
        weights = joint_values(weight_factors, agents, n_actions, np.multiply, check=check).reshape(1, -1)
    index = kernels.choose(flat, weights, 0, flat.shape[1], u, kernels.BOLTZMANN, temperature, 0.0,
                           np.empty(flat.shape[1]))
    return unravel(int(index), agents, n_actions)
