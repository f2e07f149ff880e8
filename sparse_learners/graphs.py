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
  with cycles, exact on trees (given a unique maximum and enough iterations).

:func:`boltzmann` samples a component's joint action from ``P(a) ~ exp(Q(a) / T)`` by
enumeration. Decisions use the kernels' rules (:func:`sparse_learners.kernels.choose`):
one uniform ``u`` in ``[0, 1)`` per agent and decision; an enumerated decision uses the
uniform of the component's lowest agent (the paper's shared random number); ties between
maximal entries are broken as the kernels break them: the ``int(u * k)``-th of the ``k``
maximal entries (row-major), or with ``first_ties`` the first.
"""

import math

import numpy as np

from sparse_learners import kernels

ENUMERATION_LIMIT = 15_625
"""Joint actions of the largest component decided by enumeration (5 ** 6: six agents of
five actions); larger components use variable elimination or max-plus."""

MAX_PLUS_ITERATIONS = 10
"""Max-plus's default number of message rounds: information travels one agent per round,
so trees of diameter <= 10 are solved exactly (8-10 is the literature's usual choice)."""


def components(n_agents, groups):
    """The connected components of the graph on agents ``0 .. n_agents - 1`` whose
    (hyper)edges are ``groups``: a list of groups, every agent in exactly one, in order of
    their lowest agent. An agent in no group is a component of its own."""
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


def _broadcast_shape(group, scope, n_actions):
    """Shape that lays a ``group``'s table along the axes of ``scope`` (both ascending)."""
    return tuple(int(n_actions[i]) if i in group else 1 for i in scope)


def joint_values(factors, agents, n_actions, combine=np.add):
    """The sum of ``factors`` over the joint actions of ``agents`` (a group holding every
    factor's group): float64 of shape ``tuple(n_actions[i] for i in agents)``.

    Summed in the order of ``factors``, starting from the first table itself (a single
    factor's joint values are its table, bit for bit; a single factor over ``agents`` is
    returned as it is, not copied). ``combine=np.multiply`` gives the product instead (of
    weights tables: a joint action's Boltzmann weight)."""
    if len(factors) == 1 and tuple(factors[0][0]) == tuple(agents):
        return factors[0][1]
    shape = tuple(int(n_actions[i]) for i in agents)
    total = None
    for group, table in factors:
        laid = np.reshape(table, _broadcast_shape(group, agents, n_actions))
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


def maximise_enumerated(factors, agents, n_actions, uniforms, first_ties=False):
    """Exact maximum by enumerating the joint table of ``agents`` (row-major, lowest agent
    slowest), the tie broken with ``uniforms[agents[0]]``. Returns ``(actions, value)``:
    ``actions`` a dict agent -> action, ``value`` the maximum."""
    table = joint_values(factors, agents, n_actions)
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


def variable_elimination(factors, agents, n_actions, uniforms, first_ties=False, order=None):
    """Exact maximum by variable elimination (Guestrin et al.; Kok & Vlassis 2006, sec. 3).

    Eliminating agent ``x`` replaces the factors that hold it by one table over their other
    agents: the maximum over ``x`` of their sum. A backward pass then fixes each agent's
    action, in the reverse order, as its best response to the actions already fixed, ties
    broken with ``uniforms[x]`` (each agent's own tie among its best responses, so not every
    maximiser is equally likely when several exist). ``order`` defaults to
    :func:`elimination_order`'s. Returns ``(actions, value)`` like
    :func:`maximise_enumerated`; ``value`` is the chosen joint action's value."""
    if order is None:
        order, _ = elimination_order([g for g, _ in factors], agents, n_actions)
    pool = list(factors)
    eliminated = []
    for x in order:
        touching = [f for f in pool if x in f[0]]
        pool = [f for f in pool if x not in f[0]]
        scope = tuple(sorted(set().union(*[g for g, _ in touching], {x})))
        combined = joint_values(touching, scope, n_actions)
        axis = scope.index(x)
        pool.append((scope[:axis] + scope[axis + 1 :], combined.max(axis=axis)))
        eliminated.append((x, scope, combined))
    actions = {}
    for x, scope, combined in reversed(eliminated):
        responses = combined[tuple(slice(None) if i == x else actions[i] for i in scope)]
        actions[x] = pick_greedy(responses, uniforms[x], first_ties)
    return actions, value_of(factors, actions)


def max_plus(factors, agents, n_actions, uniforms, first_ties=False, iterations=MAX_PLUS_ITERATIONS):
    """Approximate maximum by max-plus (payoff propagation; Kok & Vlassis, JMLR 2006).

    Messages run on the factor graph, so groups of any size work (for pairs this is the
    paper's agent-to-agent max-plus). Each round, synchronously, every factor ``f`` sends
    each of its agents ``i``

        ``m_fi(a_i) = max over a_f\\i of [ table_f(a_f) + sum_{j in f, j != i} q_jf(a_j) ]``,

    where ``q_jf = sum_{g holds j, g != f} m_gj`` (the previous round's messages), and
    every message is normalised by subtracting its mean (keeps them bounded on cycles).
    After each round each agent takes a maximal entry of ``b_i = sum_f m_fi`` (ties broken
    with ``uniforms[i]``); the best joint action found so far is kept (*anytime*) and
    returned with its value. Stops after ``iterations`` rounds, or earlier when a round
    changes no message (a fixed point: always reached on trees). Returns
    ``(actions, value)`` like :func:`maximise_enumerated`."""
    if iterations < 1:
        raise ValueError(f"max-plus needs at least one iteration, got {iterations!r}")
    holding = {i: [] for i in agents}  # agent -> [(factor, position of the agent in its group)]
    for f, (group, _) in enumerate(factors):
        for k, i in enumerate(group):
            holding[i].append((f, k))
    messages = [[np.zeros(int(n_actions[i])) for i in group] for group, _ in factors]
    best_actions, best_value = None, -math.inf
    for _ in range(iterations):
        new = []
        for f, (group, table) in enumerate(factors):
            towards = [sum((messages[g][k] for g, k in holding[j] if g != f), np.zeros(int(n_actions[j])))
                       for j in group]
            sent = []
            for k in range(len(group)):
                augmented = np.array(table, dtype=np.float64)
                for other, q in enumerate(towards):
                    if other != k:
                        augmented = augmented + np.reshape(q, _broadcast_shape((group[other],), group, n_actions))
                m = augmented.max(axis=tuple(a for a in range(len(group)) if a != k)) if len(group) > 1 else augmented
                sent.append(m - m.mean())
            new.append(sent)
        converged = all(np.array_equal(a, b) for old, now in zip(messages, new) for a, b in zip(old, now))
        messages = new
        actions = {}
        for i in agents:
            belief = sum((messages[f][k] for f, k in holding[i]), np.zeros(int(n_actions[i])))
            actions[i] = pick_greedy(belief, uniforms[i], first_ties)
        value = value_of(factors, actions)
        if value > best_value:
            best_actions, best_value = actions, value
        if converged:
            break
    return best_actions, best_value


def boltzmann(factors, weight_factors, agents, n_actions, u, temperature):
    """A joint action of ``agents`` drawn with ``P(a) = exp(Q(a) / T) / sum_b exp(Q(b) / T)``
    over the enumerated joint table (Eq. 7 over the component), with one uniform ``u``
    (:func:`sparse_learners.kernels.choose`). ``weight_factors``: the same factors' weights
    tables (``exp(table / T)`` entry by entry); a joint action's weight is their product in
    factor order (no exponential per joint action), and should those weights overflow or
    all underflow, :func:`~sparse_learners.kernels.choose` recomputes them from the joint
    values. Returns a dict agent -> action."""
    flat = joint_values(factors, agents, n_actions).reshape(1, -1)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):  # inf or nan: choose's fallback
        weights = joint_values(weight_factors, agents, n_actions, np.multiply).reshape(1, -1)
    index = kernels.choose(flat, weights, 0, flat.shape[1], u, kernels.BOLTZMANN, temperature, 0.0,
                           np.empty(flat.shape[1]))
    return unravel(int(index), agents, n_actions)
