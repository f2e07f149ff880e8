"""The engine's episode loop for coordination-graph learners, a template like
:mod:`sparse_learners.episode_loop` (read its docstring: the engine generates a module per
model from this file, importing the model's ``reset``, ``step``, ``index`` and its compiled
graph's ``active_pairs`` and ``context_index``; no reference counting, no allocation).

It runs :class:`~sparse_learners.CoordinationGraphLearners` with pair and single-agent
rules and exact contexts, and performs the generic learner's operations in the generic
learner's order (``CoordinationGraphLearners._select``, ``_greedy_next``, ``_learn``,
``_bootstrap``, ``_share``; ``graphs.components``, ``graphs.joint_values``), so that the
tables come out bit for bit equal (tests/sparse_learners/test_graph_engine.py proves it):

- a situation is the active rules, ``rule_groups[k]`` (the learner's group index: agent
  ``i``'s single rule is group ``i``) and ``rule_rows[k]`` (its context), the coordinating
  pairs in ``active_pairs``' order, then the single agents in no pair;
- a component is identified by its lowest agent (``roots[i]``); up to ``enumeration_limit``
  joint actions its joint values are enumerated row-major over its agents, each entry the
  left-to-right sum (Boltzmann: product of the weights twins) of its rules' values in the
  canonical order (highest agent, then lowest), and a decision is the kernels' rule on that
  row (``choose``; Boltzmann by ``boltzmann_index`` on the running sums, the greedy ``a*``
  by the first maximum, with pruning); a component of one rule is decided on that rule's
  row, which is its enumeration (:func:`row_decision`); beyond the limit the component runs
  ``graphs.max_plus_kernel`` (:func:`decide_max_plus`).

Every rule's table lives in one flat float64 array, its weights twin (``exp(rho / T)``) in
another: group ``g``'s row ``r`` and joint action column ``c`` at ``offsets[g] + r * widths[g] + c``.

In the hot loops an index known to be non-negative is cast to ``uint64``: numba then leaves
out its check for a negative (wrapping) index, three or four instructions an access
(docs/performance.md, session 13).
"""

import math

from numba import njit, uint64

from sparse_learners import graphs, kernels

reset = step = index = active_pairs = context_index = RUN_ACTIONS = CACHE = None  # sparse_learners.engine replaces this line


@njit(nogil=True, cache=CACHE)
def run_episodes(*args):
    """:func:`loop`, called with reference counting (see sparse_learners.episode_loop)."""
    return loop(*args)


@njit(inline="always", _nrt=False, cache=CACHE)
def situation(state, graph_data, pair_groups, group_agents, group_sizes, n_agents, work, rule_groups, rule_rows,
              row_counts, fault):
    """The active rules of ``state`` into ``rule_groups`` / ``rule_rows``; returns their count,
    or -1 if the graph's functions returned a pair or a context index that is none (written
    into ``fault``, as :func:`sparse_learners.kernels.flag_fault`, before it is used)."""
    pair_ids, members, covered = work[5], work[11], work[12]
    n_pairs = len(pair_groups)
    count = active_pairs(state, graph_data, pair_ids)
    if not 0 <= count <= n_pairs:
        kernels.flag_fault(fault, kernels.FAULT_PAIR_COUNT, 0, 0, count, 0)
        return -1
    for i in range(n_agents):
        covered[i] = 0
    for k in range(count):
        if not 0 <= pair_ids[k] < n_pairs:
            kernels.flag_fault(fault, kernels.FAULT_PAIR, 0, 0, pair_ids[k], 0)
            return -1
        g = pair_groups[pair_ids[k]]
        for m in range(group_sizes[g]):
            members[m] = group_agents[g, m]
            covered[group_agents[g, m]] = 1
        rule_groups[k] = g
        rule_rows[k] = context_index(state, graph_data, members, group_sizes[g])
        if not 0 <= rule_rows[k] < row_counts[g]:
            kernels.flag_fault(fault, kernels.FAULT_CONTEXT, 0, 0, rule_rows[k], g)
            return -1
    for i in range(n_agents):
        if covered[i] == 0:
            members[0] = i
            rule_groups[count] = i
            rule_rows[count] = context_index(state, graph_data, members, 1)
            if not 0 <= rule_rows[count] < row_counts[i]:
                kernels.flag_fault(fault, kernels.FAULT_CONTEXT, 0, 0, rule_rows[count], i)
                return -1
            count += 1
    return count


@njit(inline="always", _nrt=False, cache=CACHE)
def _root(roots, i):
    while roots[i] != i:
        roots[i] = roots[roots[i]]
        i = roots[i]
    return i


@njit(inline="always", _nrt=False, cache=CACHE)
def find_components(n_rules, rule_groups, group_agents, group_sizes, n_agents, roots, rule_counts):
    """``roots[i]``: the lowest agent of agent ``i``'s component (``graphs.components``);
    ``rule_counts[root]``: the number of rules of the component of ``root``."""
    for i in range(n_agents):
        roots[i] = i
        rule_counts[i] = 0
    for k in range(n_rules):
        g = rule_groups[k]
        first = _root(roots, group_agents[g, 0])
        for m in range(1, group_sizes[g]):
            other = _root(roots, group_agents[g, m])
            if other != first:
                low = min(first, other)
                roots[max(first, other)] = low
                first = low
    for i in range(n_agents):
        roots[i] = _root(roots, i)
    for k in range(n_rules):
        rule_counts[roots[group_agents[uint64(rule_groups[k]), 0]]] += 1


@njit(inline="always", _nrt=False, cache=CACHE)
def only_rule(root, n_rules, rule_groups, roots, group_agents):
    """The group of the one rule of ``root``'s component, and its index in the situation."""
    for k in range(n_rules):
        if roots[group_agents[uint64(rule_groups[k]), 0]] == root:
            return uint64(rule_groups[k]), k
    return uint64(0), -1  # unreachable: the component has a rule


@njit(inline="always", _nrt=False, cache=CACHE)
def row_decision(values, weights, row, width, u, boltzmann):
    """The decision of a component of one rule straight from its table row ``row .. row +
    width - 1`` (its joint values are the row itself, in the same order): Boltzmann, the
    first entry whose running sum of ``weights`` exceeds ``u`` times their total (as
    ``kernels.boltzmann_index`` on the enumerated running sums), or -1 when the total is not
    positive and finite (the enumeration then decides, with ``kernels.choose``'s fallback);
    else the first maximum of ``values``."""
    if boltzmann:
        total = 0.0
        for c in range(width):
            total += weights[uint64(row + c)]
        if not 0.0 < total < math.inf:
            return -1
        threshold = u * total
        running = 0.0
        for c in range(width - 1):
            running += weights[uint64(row + c)]
            if running > threshold:
                return c
        return width - 1
    best, best_value = 0, values[uint64(row)]
    for c in range(1, width):
        if values[uint64(row + c)] > best_value:
            best, best_value = c, values[uint64(row + c)]
    return best


@njit(inline="always", _nrt=False, cache=CACHE)
def split_column(c, g, group_agents, group_sizes, n_actions, actions_out):
    """Group ``g``'s joint action ``c`` (row-major, :func:`column`) into its agents' ``actions_out``:
    :func:`split_joint_action` reading the agents from the group itself (copying them into
    ``members`` for it cost 5% more instructions a step at n = 2, 2% at n = 4)."""
    for m in range(group_sizes[g] - 1, -1, -1):
        i = group_agents[g, m]
        d = RUN_ACTIONS if RUN_ACTIONS > 0 else n_actions[i]
        actions_out[i] = c % d
        c //= d


@njit(inline="always", _nrt=False, cache=CACHE)
def column(g, actions, group_agents, group_sizes, n_actions):
    """Row-major index of the group's joint action in ``actions``."""
    c = 0
    for m in range(group_sizes[uint64(g)]):
        i = uint64(group_agents[uint64(g), m])
        c = c * n_actions[i] + actions[i]
    return c


@njit(inline="always", _nrt=False, cache=CACHE)
def gather(root, n_rules, rule_groups, rule_rows, roots, offsets, widths, group_agents, group_sizes, n_actions,
           n_agents, work):
    """The component of ``root``: its agents into ``members[:n]`` (ascending; an agent's
    *position* is its place there) and its rules in the canonical order
    (``CoordinationGraphLearners._situation_of``: by highest agent, then lowest), each as
    its row's start in the tables (``bases``) and its lower agent's position (``lowers``;
    -1 for a single-agent rule); ``level_starts[k] .. level_starts[k + 1] - 1`` are the
    rules whose highest agent is at position ``k``. Returns ``(n, size)``, ``size`` the
    component's joint actions."""
    members, position = work[11], work[19]
    bases, lowers, level_starts = work[21], work[22], work[23]
    n = 0
    size = 1
    for i in range(n_agents):
        if roots[i] == root:
            position[i] = n
            members[n] = i
            n += 1
            size *= n_actions[i]
    n_factors = 0
    for level in range(n):
        level_starts[level] = n_factors
        for k in range(n_rules):
            g = uint64(rule_groups[k])
            size_g = group_sizes[g]
            if group_agents[g, uint64(size_g - 1)] != members[level]:
                continue
            base = offsets[g] + rule_rows[k] * widths[g]
            lower = position[uint64(group_agents[g, 0])] if size_g == 2 else -1
            f = n_factors
            while f > level_starts[level] and lowers[f - 1] > lower:  # insertion: ascending lower agent
                bases[f], lowers[f] = bases[f - 1], lowers[f - 1]
                f -= 1
            bases[f], lowers[f] = base, lower
            n_factors += 1
    level_starts[n] = n_factors
    return n, size


VALUES, RUNNING_SUMS, FIRST_MAXIMUM = 0, 1, 2  # what enumerate_joint makes of the joint entries


@njit(inline="always", _nrt=False, cache=CACHE)
def enumerate_joint(source, multiply, emit, n, n_actions, work, out):
    """Over the component :func:`gather` described, row-major over its agents (lowest
    slowest), each joint action's rules' entries of ``source`` combined in the canonical
    rule order starting from the first: summed (``source`` the tables:
    ``graphs.joint_values``) or, with ``multiply``, multiplied (the weights twins: a joint
    action's Boltzmann weight). ``emit``: :data:`VALUES` writes them to ``out[0, :size]``,
    :data:`RUNNING_SUMS` their left-to-right running sums (``kernels.boltzmann_index``'s
    input); both return ``(their sum in index order, -1)``. :data:`FIRST_MAXIMUM` (sums only)
    writes nothing and returns ``(0.0, index of the first maximal entry)``
    (``kernels.choose``'s greedy first ties).

    Built level by level: the combination over the agents at positions ``0 .. k`` extends
    that over ``0 .. k - 1`` by the rules whose highest agent is at ``k``, so a rule is
    looked up once per prefix of the agents it spans rather than once per joint action.
    For the first maximum, a prefix of the last level is skipped when an upper bound of its
    entries (the same sums with each last-level rule's row maximum, made for every prefix
    first by :func:`last_level_bounds`) is below the best entry so far: rounding is
    monotone, so no skipped entry could have exceeded it. A prefix not skipped has its
    digits divided out of its index."""
    members, digits = work[11], work[20]
    bases, lowers, level_starts = work[21], work[22], work[23]
    levels, run, bounds = work[24], work[18], work[26]
    total_out = 0.0
    best, best_value = -1, 0.0
    started = False  # whether a rule has been combined yet (an earlier level holds values)
    # The previous level's values and this level's take turns between the two halves of ``levels``.
    previous, current = 0, levels.shape[0] // 2
    prefixes = 1  # joint actions of the agents before this level
    for level in range(n):
        d = RUN_ACTIONS if RUN_ACTIONS > 0 else n_actions[members[level]]  # a constant: the runs unroll
        first, end = level_starts[level], level_starts[level + 1]
        last = level == n - 1
        if first == end and not started:
            prefixes *= d
            continue
        pruning = last and emit == FIRST_MAXIMUM and prefixes > 1  # the first prefix is never skipped
        if pruning:
            last_level_bounds(source, level, first, end, prefixes, d, started, previous, current, members, bases,
                              lowers, n_actions, levels, bounds)
        for j in range(1, level + 1):
            digits[j] = 0
        for p in range(prefixes):
            if pruning:
                if best >= 0 and levels[uint64(current + p)] < best_value:
                    continue
                q = uint64(p)  # the prefix's digits, the later agents faster (no odometer here)
                for m in range(level, 0, -1):
                    dm = uint64(RUN_ACTIONS if RUN_ACTIONS > 0 else n_actions[members[m - 1]])
                    digits[m] = q % dm
                    q //= dm
            # run[:d]: this prefix followed by each action of the level's agent
            r = first
            if started:
                value = levels[uint64(previous + p)]
                for a in range(d):
                    run[a] = value
            else:
                row = bases[uint64(r)] + digits[uint64(lowers[uint64(r)] + 1)] * d
                for a in range(d):
                    run[a] = source[uint64(row + a)]
                r += 1
            while r < end:
                row = bases[uint64(r)] + digits[uint64(lowers[uint64(r)] + 1)] * d
                if multiply:
                    for a in range(d):
                        run[a] = run[a] * source[uint64(row + a)]
                else:
                    for a in range(d):
                        run[a] = run[a] + source[uint64(row + a)]
                r += 1
            start = p * d
            if not last:
                for a in range(d):
                    levels[uint64(current + start + a)] = run[a]
            elif emit == FIRST_MAXIMUM:
                for a in range(d):
                    if best < 0 or run[a] > best_value:
                        best, best_value = start + a, run[a]
            elif emit == RUNNING_SUMS:
                for a in range(d):
                    total_out += run[a]
                    out[0, uint64(start + a)] = total_out
            else:
                for a in range(d):
                    out[0, uint64(start + a)] = run[a]
                    total_out += run[a]
            m = 0 if pruning else level
            while m >= 1:  # the next prefix: the later agents faster
                digits[m] += 1
                if digits[m] < (RUN_ACTIONS if RUN_ACTIONS > 0 else n_actions[members[m - 1]]):
                    break
                digits[m] = 0
                m -= 1
        started = True
        previous, current = current, previous
        prefixes *= d
    return total_out, best


@njit(_nrt=False, cache=CACHE)  # a call, not inlined: in all four enumerations it would lengthen the compile
def last_level_bounds(source, level, first, end, prefixes, d, started, previous, current, members, bases, lowers,
                      n_actions, levels, bounds):
    """For :func:`enumerate_joint`'s first maximum, an upper bound of each last-level
    prefix's entries into ``levels[current + p]``: the prefix's value (``levels[previous + p]``
    if ``started``) plus each of the level's rules ``first .. end - 1``'s row maximum, added in
    the rules' order, as the entries add the rules' entries. ``bounds[r, j]``: rule ``r``'s row
    maximum with its lower agent's action ``j``."""
    for r in range(first, end):
        rows = 1
        if lowers[r] >= 0:
            rows = RUN_ACTIONS if RUN_ACTIONS > 0 else n_actions[members[lowers[r]]]
        for j in range(rows):
            row = bases[r] + j * d
            top = source[uint64(row)]
            for a in range(1, d):
                if source[uint64(row + a)] > top:
                    top = source[uint64(row + a)]
            bounds[r, j] = top
    # One pass a rule over the prefixes: prefix p is (x, the lower agent's action j, y), row-major.
    for r in range(first, end):
        lower = lowers[r]
        outer, lower_actions, inner = 1, 1, prefixes  # a single-agent rule: one bound for all
        if lower >= 0:
            lower_actions = RUN_ACTIONS if RUN_ACTIONS > 0 else n_actions[members[lower]]
            for k in range(lower):
                outer *= RUN_ACTIONS if RUN_ACTIONS > 0 else n_actions[members[k]]
            inner = 1
            for k in range(lower + 1, level):
                inner *= RUN_ACTIONS if RUN_ACTIONS > 0 else n_actions[members[k]]
        p = 0
        for _x in range(outer):
            for j in range(lower_actions):
                top = bounds[uint64(r), uint64(j)]
                for _y in range(inner):
                    if r != first:
                        levels[uint64(current + p)] = levels[uint64(current + p)] + top
                    elif started:
                        levels[uint64(current + p)] = levels[uint64(previous + p)] + top
                    else:
                        levels[uint64(current + p)] = top
                    p += 1


@njit(inline="always", _nrt=False, cache=CACHE)
def decide(n_rules, rule_groups, rule_rows, flat, flat_weights, offsets, widths, group_agents, group_sizes,
           n_actions, n_agents, uniforms, mode, temperature, epsilon, first_ties, enumeration_limit, max_plus_all,
           iterations, work, actions_out, components_known):
    """Each component's joint action into ``actions_out`` (``CoordinationGraphLearners._select``).
    A component of up to ``enumeration_limit`` joint actions is enumerated and decided with
    its lowest agent's uniform: Boltzmann weighs a joint action by the product of its rules'
    weights (``graphs.boltzmann``; only should they overflow or all underflow are the joint
    values enumerated too, for ``kernels.choose``'s fallback). A component of one rule (a
    single agent, or a pair in no other pair) is decided on its row itself
    (:func:`row_decision`), which is its enumeration, for Boltzmann and greedy first ties.
    A larger one runs max-plus (:func:`decide_max_plus`), as does every greedy decision with
    ``max_plus_all``. ``components_known``: ``roots`` and ``rule_counts`` already hold these
    rules' components (:func:`greedy_next` found them for this situation a step before)."""
    roots, members, rule_counts = work[10], work[11], work[29]
    joint, weights, scratch = work[16], work[17], work[18]
    if not components_known:
        find_components(n_rules, rule_groups, group_agents, group_sizes, n_agents, roots, rule_counts)
    # the decisions row_decision makes as the enumeration would (greedy with max_plus_all: max-plus)
    one_row = mode == kernels.BOLTZMANN or (mode == kernels.GREEDY and first_ties and not max_plus_all)
    for root in range(n_agents):
        if roots[root] != root:
            continue
        if rule_counts[root] == 1 and one_row:
            g, k = only_rule(root, n_rules, rule_groups, roots, group_agents)
            if widths[g] <= enumeration_limit:
                c = row_decision(flat, flat_weights, offsets[g] + rule_rows[k] * widths[g], widths[g], uniforms[root],
                                 mode == kernels.BOLTZMANN)
                if c >= 0:
                    split_column(c, g, group_agents, group_sizes, n_actions, actions_out)
                    continue
        n, size = gather(root, n_rules, rule_groups, rule_rows, roots, offsets, widths, group_agents, group_sizes,
                         n_actions, n_agents, work)
        if size > enumeration_limit or (max_plus_all and mode != kernels.BOLTZMANN):
            decide_max_plus(n, size, flat, n_actions, uniforms, mode, temperature, epsilon, first_ties, iterations,
                            work, actions_out)
            continue
        if mode == kernels.GREEDY and first_ties:
            a = enumerate_joint(flat, False, FIRST_MAXIMUM, n, n_actions, work, joint)[1]
        else:
            total = 0.0
            if mode == kernels.BOLTZMANN:
                total = enumerate_joint(flat_weights, True, RUNNING_SUMS, n, n_actions, work, weights)[0]
            if mode == kernels.BOLTZMANN and 0.0 < total < math.inf:
                a = kernels.boltzmann_index(weights, 0, size, uniforms[root])
            else:  # choose on the joint values (Boltzmann: its fallback, the running sums not finite or all 0)
                enumerate_joint(flat, False, VALUES, n, n_actions, work, joint)
                a = kernels.choose(joint, weights, 0, size, uniforms[root], mode, temperature, epsilon, scratch,
                                   first_ties)
        split_joint_action(a, n, members, n_actions, actions_out)


@njit(inline="always", _nrt=False, cache=CACHE)
def greedy_next(n_rules, rule_groups, rule_rows, flat, offsets, widths, group_agents, group_sizes, n_actions,
                n_agents, uniforms, temperature, epsilon, enumeration_limit, max_plus_all, iterations, work,
                actions_out):
    """The next state's ``a*`` into ``actions_out`` (``CoordinationGraphLearners._greedy_next``):
    :func:`decide`'s greedy decision with first ties (no uniform is used). A copy of
    ``decide``'s loop over the components for this one mode, because numba copies and types
    every branch of an inlined function wherever it is inlined: with ``decide`` inlined here
    too, the loop took about three times as long to compile (docs/performance.md)."""
    roots, members, joint, rule_counts = work[10], work[11], work[16], work[29]
    find_components(n_rules, rule_groups, group_agents, group_sizes, n_agents, roots, rule_counts)
    for root in range(n_agents):
        if roots[root] != root:
            continue
        if rule_counts[root] == 1 and not max_plus_all:
            g, k = only_rule(root, n_rules, rule_groups, roots, group_agents)
            if widths[g] <= enumeration_limit:
                c = row_decision(flat, flat, offsets[g] + rule_rows[k] * widths[g], widths[g], 0.0, False)
                split_column(c, g, group_agents, group_sizes, n_actions, actions_out)
                continue
        n, size = gather(root, n_rules, rule_groups, rule_rows, roots, offsets, widths, group_agents, group_sizes,
                         n_actions, n_agents, work)
        if size > enumeration_limit or max_plus_all:
            decide_max_plus(n, size, flat, n_actions, uniforms, kernels.GREEDY, temperature, epsilon, True,
                            iterations, work, actions_out)
            continue
        a = enumerate_joint(flat, False, FIRST_MAXIMUM, n, n_actions, work, joint)[1]
        split_joint_action(a, n, members, n_actions, actions_out)


@njit(inline="always", _nrt=False, cache=CACHE)
def split_joint_action(a, n, members, n_actions, actions_out):
    """The component's row-major joint action ``a`` into its agents' ``actions_out``."""
    for m in range(n - 1, -1, -1):
        d = RUN_ACTIONS if RUN_ACTIONS > 0 else n_actions[members[m]]  # a constant: no division instruction
        actions_out[members[m]] = a % d
        a //= d


@njit(_nrt=False, cache=CACHE)  # a call, not inlined: rarely taken, and inlined it lengthens the loop's compile
def decide_max_plus(n, size, flat, n_actions, uniforms, mode, temperature, epsilon, first_ties, iterations, work,
                    actions_out):
    """The joint action of the component :func:`gather` described, by max-plus
    (``CoordinationGraphLearners._select`` beyond the enumeration limit): greedy,
    ``graphs.max_plus`` (each agent's ties with its own uniform); Boltzmann,
    ``graphs.boltzmann_max_plus``; epsilon-greedy, a uniform joint action with the lowest
    agent's uniform ``u < epsilon``, else greedy with that uniform rescaled."""
    members = work[11]
    bases, lowers, level_starts = work[21], work[22], work[23]
    messages, beliefs, towards, scratch, holders, acts, action_counts, factor_sizes, factor_positions, \
        by_position, chosen = work[25]
    for m in range(n):
        action_counts[m] = n_actions[members[m]]
        by_position[m] = uniforms[members[m]]
    for level in range(n):
        for f in range(level_starts[level], level_starts[level + 1]):
            if lowers[f] >= 0:
                factor_sizes[f] = 2
                factor_positions[f, 0] = lowers[f]
                factor_positions[f, 1] = level
            else:
                factor_sizes[f] = 1
                factor_positions[f, 0] = level
    u = by_position[0]
    if mode == kernels.EPSILON_GREEDY and u < epsilon:
        a = int(u / epsilon * size)
        for m in range(n - 1, -1, -1):
            chosen[m] = a % action_counts[m]
            a //= action_counts[m]
    else:
        if mode == kernels.EPSILON_GREEDY:
            by_position[0] = (u - epsilon) / (1.0 - epsilon)
        boltzmann = mode == kernels.BOLTZMANN
        graphs.max_plus_kernel(n, action_counts, level_starts[n], factor_sizes, factor_positions, bases, flat,
                               by_position, first_ties or boltzmann, iterations, messages, beliefs, towards, scratch,
                               holders, acts, chosen)
        if boltzmann:
            graphs.sample_beliefs(n, action_counts, beliefs, towards, by_position, temperature, scratch, chosen)
    for m in range(n):
        actions_out[members[m]] = chosen[m]


@njit(nogil=True, _nrt=False, cache=CACHE)
def loop(data, graph_data, starts, n_episodes, max_steps, env_rng, rng, flat, flat_weights, offsets, widths,
         group_agents, group_sizes, overlaps, pair_groups, n_actions, mode, temperature, epsilon, first_ties,
         enumeration_limit, max_plus_all, iterations, learn, alpha, gamma, share_scheme, work, out_steps, out_returns,
         out_terminated, row_counts, fault):
    """Run ``n_episodes`` episodes; learn from them if ``learn``. As
    :func:`sparse_learners.episode_loop.loop`, for the rule tables in ``flat`` and their
    weights twins in ``flat_weights`` (``exp(rho / T)``, kept up to date) (group ``g``'s
    table at ``offsets[g]``, ``widths[g]`` joint actions a row; its agents
    ``group_agents[g, :group_sizes[g]]``; ``overlaps[g, h]`` the number of agents groups ``g``
    and ``h`` share, ``|G_g & G_h|``; ``pair_groups[p]`` the group of the compiled graph's pair
    ``p``). Components beyond ``enumeration_limit`` joint actions, or every one with
    ``max_plus_all``, run max-plus for ``iterations`` rounds. ``work`` is a
    :func:`sparse_learners.engine.graph_workspace`. ``row_counts[g]`` is group ``g``'s number
    of rows: a context index beyond it, an active pair that is none, or a step's rewards
    summing to no finite number stop the loop before they are used, recorded in ``fault`` as
    :func:`sparse_learners.episode_loop.loop` records its faults. Returns 0."""
    n_agents = len(n_actions)
    state, actions, rewards, uniforms, best = work[0], work[1], work[2], work[3], work[4]
    rule_groups, rule_rows, next_groups, next_rows = work[6], work[7], work[8], work[9]
    values, targets, agent_values = work[13], work[14], work[15]
    for episode in range(n_episodes):
        if not kernels.given_start(state, starts, episode):
            reset(state, env_rng, data)
        n_rules = situation(state, graph_data, pair_groups, group_agents, group_sizes, n_agents, work, rule_groups,
                            rule_rows, row_counts, fault)
        if n_rules < 0:
            fault[1] = episode
            return 0
        steps = 0
        episode_return = 0.0
        terminated = False
        while True:
            kernels.draw_uniforms(rng, uniforms)
            # learning, every step that did not end the episode ran greedy_next on this situation,
            # which left its components in roots and rule_counts (nothing after it writes them)
            decide(n_rules, rule_groups, rule_rows, flat, flat_weights, offsets, widths, group_agents, group_sizes,
                   n_actions, n_agents, uniforms, mode, temperature, epsilon, first_ties, enumeration_limit,
                   max_plus_all, iterations, work, actions, learn and steps > 0)
            terminated = step(state, actions, env_rng, data, rewards)
            steps += 1
            global_reward = kernels.reward_sum(rewards)
            if not math.isfinite(global_reward):
                out_returns[episode] = episode_return
                kernels.flag_fault(fault, kernels.FAULT_REWARD, episode, steps, 0, 0)
                return 0
            episode_return += global_reward
            n_next = 0
            if not terminated:  # a terminal configuration is not looked up (it need not be a state)
                n_next = situation(state, graph_data, pair_groups, group_agents, group_sizes, n_agents, work,
                                   next_groups, next_rows, row_counts, fault)
                if n_next < 0:
                    fault[1], fault[2] = episode, steps
                    return 0
            if learn:
                if not terminated:  # a*: greedy, first ties (the uniforms are not used)
                    greedy_next(n_next, next_groups, next_rows, flat, offsets, widths, group_agents, group_sizes,
                                n_actions, n_agents, uniforms, temperature, epsilon, enumeration_limit,
                                max_plus_all, iterations, work, best)
                update(n_rules, rule_groups, rule_rows, n_next, next_groups, next_rows, terminated, flat,
                       flat_weights, offsets, widths, group_agents, group_sizes, overlaps, n_actions, n_agents, actions,
                       best, rewards, global_reward, alpha, gamma, share_scheme, temperature, values, targets,
                       agent_values, work[27], work[28])
            if terminated or steps >= max_steps:
                break
            n_rules = n_next
            for k in range(n_next):
                rule_groups[k] = next_groups[k]
                rule_rows[k] = next_rows[k]
        out_steps[episode] = steps
        out_returns[episode] = episode_return
        out_terminated[episode] = terminated
    return 0


@njit(inline="always", _nrt=False, cache=CACHE)
def _in_group(i, g, group_agents, group_sizes):
    for q in range(group_sizes[g]):
        if group_agents[g, q] == i:
            return True
    return False


@njit(inline="always", _nrt=False, cache=CACHE)
def share(share_scheme, g, h, shared, group_agents, group_sizes, rewards, agent_values):
    """The part of next-state rule ``h`` that belongs to ``g``'s ``shared`` agents
    (``CoordinationGraphLearners._share``)."""
    n_h = group_sizes[h]
    if share_scheme == kernels.SHARE_EQUAL:
        return shared / n_h
    total = 0.0
    for m in range(n_h):
        i = group_agents[h, m]
        total += abs(rewards[i]) if share_scheme == kernels.SHARE_REWARD else abs(agent_values[i])
    if total == 0.0:
        return shared / n_h
    result = 0.0
    first = True
    for m in range(n_h):
        i = group_agents[h, m]
        if not _in_group(i, g, group_agents, group_sizes):
            continue
        term = (abs(rewards[i]) if share_scheme == kernels.SHARE_REWARD else abs(agent_values[i])) / total
        if first:
            result = term
            first = False
        else:
            result += term
    return result


@njit(inline="always", _nrt=False, cache=CACHE)
def update(n_rules, rule_groups, rule_rows, n_next, next_groups, next_rows, terminated, flat, flat_weights, offsets,
           widths, group_agents, group_sizes, overlaps, n_actions, n_agents, actions, best, rewards, global_reward, alpha,
           gamma, share_scheme, temperature, values, targets, agent_values, cells, next_values):
    """Every active rule's update (``CoordinationGraphLearners._learn``, formulas in
    docs/learners.md), ``best`` the greedy joint action of the next state (unused if
    ``terminated``). Every target is computed before any value changes: each rule's entry
    and each next-state rule's value at ``a*`` is looked up once (``cells``, ``next_values``)."""
    for k in range(n_rules):
        g = uint64(rule_groups[k])
        cells[k] = offsets[g] + rule_rows[k] * widths[g] + column(g, actions, group_agents, group_sizes, n_actions)
        values[k] = flat[uint64(cells[k])]
    if not terminated:
        for q in range(n_next):
            h = uint64(next_groups[q])
            next_values[q] = flat[uint64(offsets[h] + next_rows[q] * widths[h] + column(h, best, group_agents,
                                                                                       group_sizes, n_actions))]
    if share_scheme == kernels.SHARE_Q:
        for i in range(n_agents):
            agent_values[i] = 0.0
        for k in range(n_rules):
            g = uint64(rule_groups[k])
            for m in range(group_sizes[g]):
                agent_values[group_agents[g, m]] += values[k] / group_sizes[g]
    for k in range(n_rules):
        g = uint64(rule_groups[k])
        if group_sizes[g] == n_agents:
            target = global_reward
        else:
            target = rewards[group_agents[g, 0]]
            for m in range(1, group_sizes[g]):
                target += rewards[group_agents[g, m]]
        if not terminated:
            inside, outside = 0.0, 0.0
            has_inside, has_outside = False, False
            for q in range(n_next):
                h = uint64(next_groups[q])
                shared = overlaps[g, h]
                if shared == 0:
                    continue
                value = next_values[q]
                if shared == group_sizes[h]:
                    inside = value if not has_inside else inside + value
                    has_inside = True
                else:
                    term = gamma * share(share_scheme, g, h, shared, group_agents, group_sizes, rewards,
                                         agent_values) * value
                    outside = term if not has_outside else outside + term
                    has_outside = True
            if has_inside:
                target = target + gamma * inside
            if has_outside:
                target = target + outside
        others = 0.0
        has_others = False
        for p in range(n_rules):
            h = uint64(rule_groups[p])
            shared = overlaps[g, h]
            if p != k and shared:
                term = shared / group_sizes[h] * values[p]
                others = term if not has_others else others + term
                has_others = True
        targets[k] = target - others if has_others else target
    for k in range(n_rules):
        c = uint64(cells[k])
        flat[c] = (1.0 - alpha) * flat[c] + alpha * targets[k]
        flat_weights[c] = kernels.boltzmann_weight(flat[c], temperature)
