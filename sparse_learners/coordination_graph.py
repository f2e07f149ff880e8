"""Coordination-graph learners: Kok & Vlassis' sparse cooperative Q-learning (ICML 2004)
with the payoff-propagation maximiser of JMLR 2006, for any PettingZoo ParallelEnv.

In each state ``s`` a *coordination graph* says which groups of agents act jointly:
``coordination(s)`` returns the groups, and every agent in none of them acts on a rule of
its own. Each active group ``k`` (a *rule*) holds values ``rho_k(c, a_k)`` over its own
actions in a table keyed by its *context* ``c = context(s, k)`` (default: the global
state). The global value is the sum of the active rules, each agent's value its share of
the rules it belongs to, and each rule learns from the temporal differences of its agents
(the update, in formulas: ``docs/learners.md``, "The update, as implemented").

Three pieces are kept apart: the representation (the rule tables, here), the maximiser
(:mod:`sparse_learners.graphs`: enumeration, variable elimination, max-plus), and the
exploration (Boltzmann or epsilon-greedy over a connected component's joint action).

With two agents, one pair rule where a predicate holds and single rules elsewhere, this
is :class:`~sparse_learners.SparseTabularLearners` (Eq. 3-6) bit for bit; the empty graph
is :class:`~sparse_learners.IndependentLearners`, the complete one
:class:`~sparse_learners.MDPLearners` (tests/sparse_learners/test_graphs_learners.py).
"""

import contextlib
import json
import math
from numbers import Integral

import numpy as np
from numba.core.errors import NumbaError

from sparse_learners import engine, graphs, kernels
from sparse_learners.learners import (_EXPLORATION, Setting, TabularLearners, _checked_flag, _checked_key, _json_tuples,
                                      _restored_encoder, encoded, one_of, positive_integer, shared_key_spec, step_env)
from sparse_learners.spaces import encoder_of, warn_generic_loop, wrapped_refusal

MAXIMISERS = ("auto", "exact", "max_plus")


class CoordinationGraphLearners(TabularLearners):
    """Sparse cooperative Q-learning on a state-dependent coordination graph.

    Args:
        env: a PettingZoo ParallelEnv with Discrete action spaces and a global ``state()``.
        coordination: callable ``coordination(state) -> iterable of groups``; a group is an
            iterable of at least two agents (names, else indices). Agents in no group act on
            their own rule. Evaluated once per state.
        context: where a rule's values are kept. ``None`` (default): the global state, one
            row per state a rule is active in (with the env's exact state protocol every
            state is enumerated at construction, as for the other learners). A callable
            ``context(state, group) -> key`` (``group`` a tuple of agent indices; a key an
            int, float, string or tuple of them, numpy scalars taken as Python's, so that
            :meth:`save` can write it): rows added as keys are met. Or an *exact context*
            object with ``groups`` (every group ``coordination`` may return), ``count(group)``
            (its number of contexts) and ``index(state, group)`` (in ``0 .. count - 1``):
            tables allocated at construction for those groups and every single agent.
        key: what ``coordination`` and ``context`` are given as "the state", and what the
            default context is: ``"state"`` (``env.state()``; the default when the env has a
            state space) or ``"observations"`` (the tuple of the agents' observations).
        maximiser: how a greedy joint action of a connected component is found:
            ``"auto"`` (enumeration up to ``enumeration_limit`` joint actions, else max-plus
            with ``max_plus_iterations`` rounds), ``"exact"`` (enumeration up to the limit,
            else variable elimination, whatever the cost) or ``"max_plus"`` (always).
        enumeration_limit: the most joint actions a component may have to be enumerated.
            Boltzmann exploration is exact (Eq. 7 over the enumerated component) up to it;
            beyond it each agent draws from its max-plus belief
            (:func:`~sparse_learners.graphs.boltzmann_max_plus`, an approximation), except
            with ``maximiser="exact"``, which refuses.
        alpha, gamma, temperature, initial_q, exploration, epsilon, shares, greedy_ties,
        seed, state_encoder: as for :class:`~sparse_learners.TabularLearners`; ``shares``
            splits a next-state rule's value among its agents (see docs/learners.md).
    """

    maximiser = Setting(one_of(MAXIMISERS))
    enumeration_limit = Setting(positive_integer)
    max_plus_iterations = Setting(positive_integer)

    def __init__(self, env, *, coordination, context=None, key=None, maximiser="auto",
                 enumeration_limit=graphs.ENUMERATION_LIMIT, max_plus_iterations=graphs.MAX_PLUS_ITERATIONS,
                 alpha=0.3, gamma=0.9, temperature=0.4, initial_q=0.0, exploration="boltzmann", epsilon=0.1,
                 shares="equal", greedy_ties="random", seed=None, state_encoder=None):
        self._configure(env, alpha, gamma, temperature, initial_q, exploration, epsilon, shares, greedy_ties, seed)
        if not callable(coordination):
            raise TypeError(f"coordination must be a callable returning the groups of a state, got {coordination!r}")
        self.maximiser, self.enumeration_limit, self.max_plus_iterations = (maximiser, enumeration_limit,
                                                                             max_plus_iterations)
        self._coordination, self._context = coordination, context
        self._context_kind = _context_kind(context)
        if self._exact_contexts and not all(hasattr(context, a) for a in ("groups", "count", "index")):
            raise TypeError("context must be None, a callable context(state, group) or an exact context object"
                            f" with groups, count(group) and index(state, group); got {context!r}")
        self.key = _checked_key(key, env, True)
        self._custom_keys = state_encoder is not None
        self._key_specs = None if self._custom_keys else shared_key_spec(env, self.key, self.agents)
        self._encode_state = state_encoder or encoder_of(self._key_specs)
        self._observation_keys = False
        self._situations = {}  # state key -> situation (see _situation_of)
        self._groups, self._group_index, self._shapes = [], {}, []
        self._tables, self._weights, self._n_rows, self._keys = [], [], [], []
        for group in self._exact_groups() if self._exact_contexts else [(i,) for i in range(len(self.agents))]:
            self._add_group(group)
        self._exact, self._known_states = False, None
        base = env.unwrapped
        if context is None and self.key == "state" and hasattr(base, "n_states") and hasattr(base, "state_from_index"):
            for index in range(int(base.n_states)):
                self._situation_of(base.state_from_index(index))
            self._exact = True
        self._known_states = set(self._situations) if self._exact else None

    # -- representation --
    @property
    def coordination(self):
        """The coordination predicate the learner was built with (read-only: its tables and
        cached situations follow it)."""
        return self._coordination

    @property
    def context(self):
        """The context the learner was built with (read-only, as :attr:`coordination`)."""
        return self._context

    @property
    def _exact_contexts(self):
        """Whether the context is an exact context object (tables allocated at construction)."""
        return self._context_kind == "exact"

    def _exact_groups(self):
        """The groups an exact context has tables for: every single agent, then its
        ``groups`` normalised, each once, in order."""
        groups = [(i,) for i in range(len(self.agents))]
        for group in self.context.groups:
            group = self._normalised(group, "the context's groups", smallest=1)
            if group not in groups:
                groups.append(group)
        return groups

    def _context_mismatch(self):
        """Why the tables are not those of the exact context ``self.context`` (its groups,
        each group's ``count`` rows), or None. A learner loaded or given another context
        would index rows its tables do not have."""
        groups, n = self._exact_groups(), len(self.agents)
        if groups != self._groups:
            return f"the context's groups are {groups[n:]}, the tables' {self._groups[n:]}"
        for g, group in enumerate(groups):
            count = self._context_count(group)
            if count != self._n_rows[g]:
                return f"group {group} has a table of {self._n_rows[g]} rows, the context counts {count} for it"
        return None

    def _add_group(self, group):
        """A table for ``group`` (rows: its contexts; columns: its joint actions, row-major)
        and its weights twin."""
        self._group_index[group] = len(self._groups)
        self._groups.append(group)
        self._shapes.append(tuple(int(self.n_actions[i]) for i in group))
        width = math.prod(int(self.n_actions[i]) for i in group)
        rows = self._context_count(group) if self._exact_contexts else 0
        self._tables.append(np.full((rows, width), self.initial_q))
        self._weights.append(self._weights_of(self._tables[-1]))
        self._n_rows.append(rows)
        self._keys.append({})

    def _context_count(self, group):
        """The exact context's ``count(group)``, checked: a positive integer."""
        return positive_integer(f"the context's count({group})", self.context.count(group))

    def _weights_of(self, table):
        """The weights twin of a rule table: ``exp(rho / T)`` entry by entry (the kernels'
        :func:`~sparse_learners.kernels.boltzmann_weight`). A component's Boltzmann weight of a
        joint action is the product of its rules' weights (docs/learners.md)."""
        weights = np.empty_like(table)
        kernels.refresh_weights(table, weights, self.temperature)
        return weights

    @property
    def groups(self):
        """Every group that has a table: the single agents first, then in order of appearance."""
        return list(self._groups)

    @property
    def n_values(self):
        """Number of values held: the rows of every rule's table times its joint actions."""
        return sum(n * table.shape[1] for n, table in zip(self._n_rows, self._tables))

    def _normalised(self, group, where, smallest=2):
        """``group`` (agent names or indices) as a group: distinct indices, ascending. A member
        that is an agent's name is that agent (names may be integers too), else an integer
        is an index into :attr:`agents`."""
        indices = []
        for agent in group:
            if not isinstance(agent, bool) and agent in self.agents:
                indices.append(self.agents.index(agent))
            elif isinstance(agent, Integral) and not isinstance(agent, bool) and 0 <= agent < len(self.agents):
                indices.append(int(agent))
            else:
                raise ValueError(f"{where}: unknown agent {agent!r} in group {group!r}")
        normal = tuple(sorted(set(indices)))
        if len(normal) != len(indices):
            raise ValueError(f"{where}: group {group!r} names an agent twice")
        if len(normal) < smallest:
            raise ValueError(f"{where}: a group needs at least {smallest} distinct agents, got {group!r}")
        return normal

    def _context_of(self, state, key, group):
        """``group``'s context in ``state`` (whose key is ``key``): its row with an exact
        context, else the key of its row (checked; nothing is added)."""
        if self.context is None:
            return key
        try:
            context = self.context.index(state, group) if self._exact_contexts else self.context(state, group)
        except Exception as error:
            raise RuntimeError(f"the context raised on state {state!r}, group {group}: {error!r}") from error
        if self._exact_contexts:
            rows = self._n_rows[self._group_index[group]]
            if isinstance(context, bool) or not isinstance(context, Integral) or not 0 <= context < rows:
                raise ValueError(f"context index of group {group} in state {state!r} is {context!r}, not in"
                                 f" 0 .. {rows - 1}")
            return int(context)
        normal = _normal_key(context)
        if normal is None:
            raise TypeError(f"the context returned {context!r} on state {state!r}, group {group}: a key must be an"
                            " int, float (not NaN), string, None or tuple of them (save writes the keys)")
        return normal[0]

    def _row(self, g, context):
        """Rule ``g``'s row for ``context`` (from :meth:`_context_of`), added if new."""
        if self._exact_contexts:
            return context
        row = self._keys[g].get(context)
        if row is None:
            row = self._keys[g][context] = self._n_rows[g]
            self._n_rows[g] += 1
            table = self._tables[g]
            if row >= len(table):  # grow by doubling
                extra = np.full((max(1, len(table)), table.shape[1]), self.initial_q)
                self._tables[g] = np.concatenate([table, extra])
                self._weights[g] = np.concatenate([self._weights[g], self._weights_of(extra)])
        return row

    @contextlib.contextmanager
    def _rows_removed_on_error(self):
        """Groups, rows and situations added inside the block are removed again if it raises,
        so a refused call changes nothing (the tables' spare capacity stays, holding
        ``initial_q``)."""
        n_groups, n_rows, n_situations = len(self._groups), list(self._n_rows), len(self._situations)
        n_keys = [len(keys) for keys in self._keys]
        try:
            yield
        except BaseException:
            for group in self._groups[n_groups:]:
                del self._group_index[group]
            for held in (self._groups, self._shapes, self._tables, self._weights, self._n_rows, self._keys):
                del held[n_groups:]
            self._n_rows[:] = n_rows
            for keys, n in zip(self._keys, n_keys):
                for key in list(keys)[n:]:
                    del keys[key]
            for key in list(self._situations)[n_situations:]:
                del self._situations[key]
            raise

    def _situation_of(self, state):
        """The situation of ``state`` (see :meth:`_situations_of`)."""
        return self._situations_of([state])[0]

    def _situations_of(self, states):
        """The active rules of each of ``states`` and their components (computed once per
        state). Every state's groups and contexts are found before any table or row is
        added, so a call that raises on one of them changes nothing.

        A situation is ``(rules, components)``: ``rules`` a tuple of ``(g, row)`` (the
        coordination groups in the order returned, then the single agents in no group),
        ``components`` a tuple of ``(agents, rule positions)``, the positions in the canonical
        order (by highest agent, then lowest)."""
        plans = [self._plan(state) for state in states]
        return [self._settled(*plan) for plan in plans]

    def _plan(self, state):
        """``(key, groups, contexts)`` of ``state``: its key, its groups (see
        :meth:`_situations_of`) and their contexts (:meth:`_context_of`); groups and contexts
        None if its situation is known. Adds nothing."""
        key = encoded(self._encode_state, state, self._key_label)
        if key in self._situations:
            return key, None, None
        if self._known_states is not None and key not in self._known_states:
            raise ValueError(f"state {state!r} is not one of the env's n_states enumerated states")
        try:
            answer = list(self.coordination(state))
        except Exception as error:
            raise RuntimeError(f"coordination raised on state {state!r}: {error!r}") from error
        where = f"coordination({state!r})"
        groups = [self._normalised(group, where) for group in answer]
        if len(set(groups)) != len(groups):
            raise ValueError(f"{where} returned a group twice: {answer!r}")
        covered = {i for group in groups for i in group}
        groups += [(i,) for i in range(len(self.agents)) if i not in covered]
        if self._exact_contexts:
            for group in groups:
                if group not in self._group_index:
                    raise ValueError(f"{where} returned {group}, which is not one of the context's groups")
        return key, groups, [self._context_of(state, key, group) for group in groups]

    def _settled(self, key, groups, contexts):
        """The situation of a :meth:`_plan`, its tables and rows added if new."""
        found = self._situations.get(key)
        if found is not None:  # known, or planned twice in one call
            return found
        for group in groups:
            if group not in self._group_index:
                self._add_group(group)
        rules = tuple((self._group_index[group], self._row(self._group_index[group], context))
                      for group, context in zip(groups, contexts))
        # A component's rules in the canonical order, by highest agent then lowest (the order
        # a joint value sums them in; the compiled engine builds joint values level by level in it).
        components = tuple(
            (agents, tuple(sorted((p for p, group in enumerate(groups) if group[0] in agents),
                                  key=lambda p: groups[p][::-1])))
            for agents in graphs.components(len(self.agents), groups)
        )
        self._situations[key] = found = (rules, components)
        return found

    def _factors(self, rules, positions, tables=None):
        """The factors ``(group, table view)`` of the rules at ``positions`` of a situation
        (``tables``: the rule tables, default; or their weights twins)."""
        tables = self._tables if tables is None else tables
        factors = []
        for p in positions:
            g, row = rules[p]
            group = self._groups[g]
            factors.append((group, tables[g][row].reshape(self._shapes[g])))
        return factors

    # -- acting --
    def _maximise(self, factors, agents, uniforms, first_ties):
        size = math.prod(int(self.n_actions[i]) for i in agents)
        if self.maximiser != "max_plus" and size <= self.enumeration_limit:
            return graphs.maximise_enumerated(factors, agents, self.n_actions, uniforms, first_ties, check=False)
        if self.maximiser == "exact":
            return graphs.variable_elimination(factors, agents, self.n_actions, uniforms, first_ties, check=False)
        return graphs.max_plus(factors, agents, self.n_actions, uniforms, first_ties, self.max_plus_iterations,
                               check=False)

    def _check_selectable(self, situation, mode):
        """Refuse, before anything is drawn, a ``mode`` that :meth:`_select` cannot follow in
        ``situation``: exact Boltzmann exploration of a component beyond ``enumeration_limit``."""
        if mode != kernels.BOLTZMANN or self.maximiser != "exact":
            return
        for agents, _ in situation[1]:
            size = math.prod(int(self.n_actions[i]) for i in agents)
            if size > self.enumeration_limit:
                raise ValueError(f"exact Boltzmann exploration enumerates a component's {size} joint actions,"
                                 f" more than enumeration_limit={self.enumeration_limit}: raise the limit, use"
                                 " maximiser='auto' (max-plus beliefs beyond it) or exploration='epsilon_greedy'")

    def _select(self, situation, uniforms, mode, actions_out):
        """Each component's joint action into ``actions_out``, with one uniform per agent
        (a component's exploration draws with its lowest agent's, as the kernels do)."""
        rules, components = situation
        for agents, positions in components:
            factors = self._factors(rules, positions)
            u = uniforms[agents[0]]
            size = math.prod(int(self.n_actions[i]) for i in agents)
            if mode == kernels.BOLTZMANN and size > self.enumeration_limit:  # not exact: _check_selectable
                chosen = graphs.boltzmann_max_plus(factors, agents, self.n_actions, uniforms, self.temperature,
                                                   self.max_plus_iterations, check=False)
            elif mode == kernels.BOLTZMANN:
                chosen = graphs.boltzmann(factors, self._factors(rules, positions, self._weights), agents,
                                          self.n_actions, u, self.temperature, check=False)
            elif mode == kernels.EPSILON_GREEDY and u < self.epsilon:
                chosen = graphs.unravel(int(u / self.epsilon * size), agents, self.n_actions)
            else:
                if mode == kernels.EPSILON_GREEDY:
                    uniforms = uniforms.copy()
                    uniforms[agents[0]] = (u - self.epsilon) / (1.0 - self.epsilon)
                chosen, _ = self._maximise(factors, agents, uniforms, self._first_ties)
            for i in agents:
                actions_out[i] = chosen[i]

    def act(self, observations, state=None, *, explore=False):
        """Actions ``{agent: action}`` in ``state``: each connected component of its graph
        greedy (``maximiser``; ties as ``greedy_ties``) or, with ``explore``, exploring.
        ``state``: the env's ``state()``, needed only with ``key="state"`` (with
        ``"observations"`` coordination and context get the observations)."""
        self._check_agents(observations)
        mode = _EXPLORATION[self.exploration] if _checked_flag("explore", explore) else kernels.GREEDY
        with self._rows_removed_on_error():
            situation = self._situation_of(self._subject(observations, state))
            self._check_selectable(situation, mode)
        actions = np.empty(len(self.agents), dtype=np.int64)
        self._select(situation, self._rng.random(len(self.agents)), mode, actions)
        return self._action_dict(actions)

    def values(self, observations, state=None):
        """The active rules' values in ``state`` (copies; ``state`` as in :meth:`act`):
        ``{group: array}``, a group a tuple of agent names, its array of shape
        ``(|A_i| for i in group)``."""
        self._check_agents(observations)
        rules, _ = self._situation_of(self._subject(observations, state))
        return {tuple(self.agents[i] for i in group): table.copy()
                for group, table in self._factors(rules, range(len(rules)))}

    # -- learning --
    def update(self, observations, state, actions, rewards, next_observations, next_state, *, terminated,
               global_reward=None):
        """One update from a transition (formulas in docs/learners.md). ``actions`` and
        ``rewards`` are dicts over the agents; ``global_reward`` (default: the sum of the
        local rewards) is the reward of a rule holding every agent; a ``terminated``
        transition does not bootstrap (and ``next_state`` is not looked up)."""
        action_array, reward_array, global_reward = self._checked_transition(observations, actions, rewards,
                                                                             next_observations, global_reward)
        terminated = _checked_flag("terminated", terminated)
        subjects = [self._subject(observations, state)]
        if not terminated:
            subjects.append(self._subject(next_observations, next_state))
        # Both looked up together, so a transition that raises adds no row; None: terminal.
        situations = self._situations_of(subjects) + [None]
        self._learn(situations[0], action_array, reward_array, global_reward, situations[1])

    def _greedy_next(self, situation):
        """``a*`` of a next state: every component greedy, ties to the first maximiser (so
        an update draws no random number), as int64 ``(n_agents,)``."""
        rules, components = situation
        actions = np.zeros(len(self.agents), dtype=np.int64)
        zeros = np.zeros(len(self.agents))
        for agents, positions in components:
            chosen, _ = self._maximise(self._factors(rules, positions), agents, zeros, True)
            for i in agents:
                actions[i] = chosen[i]
        return actions

    def _learn(self, situation, actions, rewards, global_reward, next_situation):
        """The update of every rule active in ``situation`` (``next_situation`` None: terminal).

        Rule ``k`` (agents ``G_k``, ``n_k`` of them) with ``target_k`` computed before any
        value changes: ``rho_k := (1 - alpha) rho_k + alpha target_k``, where

            ``target_k = R_k + gamma * sum_{l in s', G_l in G_k} rho_l(s', a*)
                         + sum_{l in s', G_l meets but leaves G_k} (gamma c_kl) rho_l(s', a*)
                         - sum_{l in s, l != k, G_l meets G_k} (|G_k & G_l| / n_l) rho_l(s, a)``,

        ``R_k = sum_{i in G_k} r_i`` (the global reward if ``G_k`` holds every agent) and
        ``c_kl = sum_{i in G_k & G_l} share_il``. This is the issue's
        ``rho_k += alpha sum_{i in G_k} [r_i + gamma Q_i(s', a*) - Q_i(s, a)]`` rearranged
        so that two agents reduce to the kernels' operations (docs/learners.md)."""
        rules, _ = situation
        n_agents = len(self.agents)
        best = None if next_situation is None else self._greedy_next(next_situation)
        now = [self._tables[g][row, self._column(g, actions)] for g, row in rules]
        own_value = self._agent_values(rules, now) if self.shares == "q" else None  # Q_i(s, a), equal split
        targets = []
        for k, (g, _) in enumerate(rules):
            group = self._groups[g]
            if len(group) == n_agents:
                target = global_reward
            else:
                target = rewards[group[0]]
                for i in group[1:]:
                    target += rewards[i]
            if next_situation is not None:
                target = self._bootstrap(target, group, next_situation, best, rewards, own_value)
            others = None
            for p, (h, _) in enumerate(rules):
                shared = len(set(group) & set(self._groups[h]))
                if p != k and shared:
                    term = shared / len(self._groups[h]) * now[p]
                    others = term if others is None else others + term
            targets.append(target if others is None else target - others)
        for (g, row), target in zip(rules, targets):
            column = self._column(g, actions)
            table = self._tables[g]
            table[row, column] = (1.0 - self.alpha) * table[row, column] + self.alpha * target
            self._weights[g][row, column] = kernels.boltzmann_weight(table[row, column], self.temperature)

    def _bootstrap(self, target, group, next_situation, best, rewards, own_value):
        """``target + gamma * (value at a* = best of the rules of s' inside group) + the
        shares of those reaching outside it`` (see :meth:`_learn`)."""
        next_rules, _ = next_situation
        inside, outside = None, None
        members = set(group)
        for h, row in next_rules:
            other = self._groups[h]
            shared = [i for i in other if i in members]
            if not shared:
                continue
            value = self._tables[h][row, self._column(h, best)]
            if len(shared) == len(other):
                inside = value if inside is None else inside + value
            else:
                term = self.gamma * self._share(shared, other, rewards, own_value) * value
                outside = term if outside is None else outside + term
        if inside is not None:
            target = target + self.gamma * inside
        return target if outside is None else target + outside

    def _share(self, shared, group, rewards, own_value):
        """``sum_{i in shared} share_i`` of a rule over ``group`` (kernels.shares' schemes
        within the group: equal ``1 / n``, or proportional to ``|r_i|`` or ``|Q_i(s, a)|``)."""
        if self.shares == "equal":
            return len(shared) / len(group)
        weights = np.abs(rewards if self.shares == "reward" else own_value)
        total = 0.0
        for i in group:
            total += weights[i]
        if total == 0.0:
            return len(shared) / len(group)
        share = weights[shared[0]] / total
        for i in shared[1:]:
            share += weights[i] / total
        return share

    def _agent_values(self, rules, values):
        """``Q_i(s, a) = sum_{k holds i} rho_k(s, a) / n_k`` of every agent (float64 ``(n,)``)."""
        q = np.zeros(len(self.agents))
        for (g, _), value in zip(rules, values):
            group = self._groups[g]
            for i in group:
                q[i] += value / len(group)
        return q

    def _column(self, g, actions):
        index = 0
        for i in self._groups[g]:
            index = index * int(self.n_actions[i]) + int(actions[i])
        return index

    # -- loops --
    def _model(self, env, backend):
        """The env's compiled model if the engine can run this learner on it (``backend``
        ``"compiled"``: else ``ValueError`` saying why; ``"auto"``: else ``None``)."""
        if backend not in ("auto", "compiled", "python"):
            raise ValueError(f'backend must be "auto", "compiled" or "python", got {backend!r}')
        if backend == "python":
            return None
        wrapped = wrapped_refusal(env) if hasattr(env.unwrapped, "compiled_model") else None
        model, why = (None, wrapped) if wrapped else self._engine_model(env.unwrapped)
        if wrapped and backend == "auto":
            warn_generic_loop(wrapped)
        if model is None and backend == "compiled":
            raise ValueError(f"the compiled backend cannot run this learner: {why} (docs/learners.md, \"Coordination"
                             " graphs in the compiled engine\"); use backend='python'")
        return model

    def _engine_model(self, base):
        """``(model, None)`` if the engine can run this learner on the unwrapped env ``base``'s
        compiled model, else ``(None, the reason)`` (a wrapper is refused before, in :meth:`_model`)."""
        if not hasattr(base, "compiled_model"):
            return None, "the env offers no compiled_model()"
        if not self._exact_contexts:
            return None, "the engine needs an exact context object (groups, count, index)"
        if self.key != "state" or self._custom_keys:
            return None, 'the engine needs key="state" and no state_encoder'
        model = base.compiled_model()
        graph = getattr(model, "coordination_graph", None)
        graph = None if graph is None else graph(self.coordination, self.context)
        if graph is None:
            return None, "the env's compiled model has no compiled twin of this coordination and context"
        if list(model.n_actions) != list(self.n_actions):
            return None, "the env's compiled model does not match this learner's agents"
        mismatch = self._context_mismatch()  # the engine would index rows the tables do not have
        if mismatch is not None:
            return None, mismatch
        pairs = [tuple(int(i) for i in pair) for pair in graph.pairs]
        missing = [pair for pair in pairs if pair not in self._group_index]
        if missing:
            return None, f"the compiled graph's pair {missing[0]} is not one of the context's groups"
        largest = self._largest_component(pairs)
        if largest > 2**62:
            return None, (f"a component may have {largest} joint actions, more than the engine's int64 indices"
                          " can count")
        if self.maximiser == "exact" and largest > self.enumeration_limit:
            return None, (f"a component may have {largest} joint actions, more than enumeration_limit="
                          f"{self.enumeration_limit}, and the engine has no variable elimination (raise the limit,"
                          " or use maximiser='auto': max-plus beyond it)")
        return model, None

    def _largest_component(self, pairs):
        """The most joint actions of a connected component of a graph of some of ``pairs``."""
        return max(math.prod(int(self.n_actions[i]) for i in agents)
                   for agents in graphs.components(len(self.agents), pairs))

    def _packed_tables(self):
        """The rule tables and their weights twins as views of two flat float64 arrays (copied
        there once): returns ``(flat, flat_weights, offsets, widths)``, group ``g``'s entry
        ``(r, c)`` at ``offsets[g] + r * widths[g] + c`` of either."""
        flat, flat_weights = getattr(self, "_flat", None), getattr(self, "_flat_weights", None)
        if flat is None or not all(t.base is flat for t in self._tables) or not all(
                w.base is flat_weights for w in self._weights):
            flat = np.empty(sum(t.size for t in self._tables))
            flat_weights = np.empty_like(flat)
            start = 0
            for g, (table, weights) in enumerate(zip(self._tables, self._weights)):
                self._tables[g] = flat[start : start + table.size].reshape(table.shape)
                self._tables[g][...] = table
                self._weights[g] = flat_weights[start : start + table.size].reshape(table.shape)
                self._weights[g][...] = weights
                start += table.size
            self._flat, self._flat_weights = flat, flat_weights
        sizes = np.array([t.size for t in self._tables], dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        widths = np.array([t.shape[1] for t in self._tables], dtype=np.int64)
        return flat, self._flat_weights, offsets, widths

    def _run_engine(self, model, n_episodes, stats, *, learn, env_rng, rng, starts, max_steps):
        """Episodes in the compiled graph loop (:mod:`sparse_learners.graph_loop`); fills ``stats``."""
        graph = model.coordination_graph(self.coordination, self.context)
        mode = _EXPLORATION[self.exploration] if learn else kernels.GREEDY
        if starts is None:
            starts = np.empty((0, model.state_size), dtype=np.int64)
        flat, flat_weights, offsets, widths = self._packed_tables()
        n = len(self.agents)
        group_agents = np.zeros((len(self._groups), max(len(g) for g in self._groups)), dtype=np.int64)
        for g, group in enumerate(self._groups):
            group_agents[g, : len(group)] = group
        group_sizes = np.array([len(g) for g in self._groups], dtype=np.int64)
        overlaps = np.array([[len(set(g) & set(h)) for h in self._groups] for g in self._groups], dtype=np.int64)
        pair_groups = np.array([self._group_index[tuple(int(i) for i in p)] for p in graph.pairs], dtype=np.int64)
        uniform = len(set(int(a) for a in self.n_actions)) == 1
        run_episodes = engine.graph_episode_runner(model.reset, model.step, model.index, graph.active_pairs,
                                                   graph.context_index, int(self.n_actions[0]) if uniform else 0)
        pairs = [tuple(int(i) for i in pair) for pair in graph.pairs]
        largest = self._largest_component(pairs)
        enumerated = largest if self.maximiser == "exact" else min(largest, self.enumeration_limit)
        work = engine.graph_workspace(model.state_size, n, len(pairs), enumerated, int(max(self.n_actions)))
        row_counts, fault = np.array(self._n_rows, dtype=np.int64), engine.fault_array()
        try:
            run_episodes(model.data, graph.data, starts, n_episodes, max_steps, env_rng, rng, flat, flat_weights,
                         offsets, widths, group_agents, group_sizes, overlaps, pair_groups, self.n_actions, mode,
                         self.temperature, self.epsilon, self._first_ties, self.enumeration_limit,
                         self.maximiser == "max_plus", self.max_plus_iterations, learn, self.alpha, self.gamma,
                         kernels.SHARE_SCHEMES[self.shares], work, stats["steps"], stats["returns"],
                         stats["terminated"], row_counts, fault)
        except NumbaError as error:  # raised while compiling, before anything ran
            raise TypeError("the compiled model's functions do not compile into the engine's graph loop (no"
                            " reference counting: they may not allocate arrays or take array views; the"
                            " protocol is in docs/learners.md); numba's error follows") from error
        engine.check_fault(fault, row_counts=row_counts, n_pairs=len(pairs),
                           groups=[tuple(self.agents[i] for i in group) for group in self._groups])

    def _run_python_episode(self, env, seed, options, mode, rng, learn, max_steps, stats, episode):
        """One episode through the ParallelEnv API; fills ``stats[episode]``."""
        n = len(self.agents)
        observations, _ = env.reset(seed=seed, options=options)
        self._check_live_agents(env, 0)
        state_keys = self.key == "state"
        with self._rows_removed_on_error():  # a first step refused keeps no row
            situation = self._situation_of(self._subject(observations, env.state() if state_keys else None))
            self._check_selectable(situation, mode)
        actions, uniforms, reward_array = np.empty(n, dtype=np.int64), np.empty(n), np.empty(n)
        steps, episode_return, terminated = 0, 0.0, False
        while True:
            rng.random(out=uniforms)
            self._select(situation, uniforms, mode, actions)
            observations, global_reward, terminated, ended = step_env(env, self.agents, self._action_dict(actions),
                                                                      reward_array)
            steps += 1
            episode_return += global_reward
            if not ended:
                self._check_live_agents(env, steps)
            # A terminal step looks nothing up: a terminal configuration need not be a state.
            next_situation = None if terminated else self._situation_of(
                self._subject(observations, env.state() if state_keys else None))
            if learn:
                self._learn(situation, actions, reward_array, global_reward, next_situation)
            if ended or (max_steps is not None and steps >= max_steps):
                break
            situation = next_situation
            self._check_selectable(situation, mode)
        stats["steps"][episode] = steps
        stats["returns"][episode] = episode_return
        stats["terminated"][episode] = terminated

    # -- persistence --
    def __getstate__(self):
        # The flat arrays and the weights twins are derived: a copy or pickle carries the
        # tables once, and the twins are rebuilt from them (the same bits: exp(rho / T)).
        state = self.__dict__.copy()
        for derived in ("_flat", "_flat_weights", "_weights"):
            state.pop(derived, None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._weights = [self._weights_of(table) for table in self._tables]

    def save(self, path):
        """Write the learner to a numpy ``.npz`` archive (tables, keys, streams; not the
        ``coordination`` and ``context`` callables, which :meth:`load` takes again)."""
        meta = self._common_meta()
        meta.update({
            "maximiser": self.maximiser, "enumeration_limit": self.enumeration_limit,
            "max_plus_iterations": self.max_plus_iterations, "context": self._context_kind, "key": self.key,
            "groups": [list(g) for g in self._groups],
            "keys": [[[_json_key(k), r] for k, r in keys.items()] for keys in self._keys],
            "n_rows": self._n_rows,
            "state_keys": [_json_key(k) for k in self._known_states] if self._exact else [],
        })
        arrays = {"meta": np.array(json.dumps(meta))}
        for g, table in enumerate(self._tables):
            arrays[f"rule_{g}"] = table[: self._n_rows[g]]
        with open(path, "wb") as f:
            np.savez(f, **arrays)

    @classmethod
    def load(cls, path, *, coordination, context=None, state_encoder=None):
        """Read a learner written by :meth:`save`, with the same ``coordination`` and
        ``context`` (and ``state_encoder``, if one was used) as it was built with; raises
        ``ValueError`` on a corrupt, foreign or mismatched file (also a context of another
        kind, or an exact context whose groups or counts are not the tables')."""
        if not callable(coordination):
            raise TypeError(f"coordination must be a callable returning the groups of a state, got {coordination!r}")
        meta, arrays = cls._read_archive(path)
        if meta.get("custom_keys") and state_encoder is None:
            raise ValueError(f"{path}: saved with a custom state_encoder; pass the same to load()")
        learner = cls.__new__(cls)
        given = _context_kind(context)
        try:
            learner._restore_common(meta)
            learner._coordination, learner._context = coordination, context
            learner.maximiser, learner.enumeration_limit = meta["maximiser"], meta["enumeration_limit"]
            learner.max_plus_iterations = meta["max_plus_iterations"]
            # Archives from before the kind was saved tell only whether it was exact.
            kinds = [meta["context"]] if "context" in meta else (["exact"] if meta["exact_contexts"] else
                                                                ["key", "callable"])
            saved = " or ".join(_CONTEXT_KINDS[kind] for kind in kinds)
            learner._context_kind = given
            learner.key = meta["key"]
            learner._encode_state = state_encoder or _restored_encoder(meta)
            learner._observation_keys = False
            learner._situations = {}
            learner._known_states = {_json_tuples(k) for k in meta["state_keys"]} if learner._exact else None
            learner._groups = [tuple(int(i) for i in g) for g in meta["groups"]]
            n = len(learner.agents)
            if learner._groups[:n] != [(i,) for i in range(n)] or len(set(learner._groups)) != len(learner._groups) or any(
                    list(g) != sorted(set(g)) or not 0 <= g[0] <= g[-1] < n for g in learner._groups):
                raise ValueError("the stored groups are not every single agent, then distinct sorted groups of "
                                 f"agents in 0 .. {n - 1}")
            learner._group_index = {g: k for k, g in enumerate(learner._groups)}
            learner._shapes = [tuple(int(learner.n_actions[i]) for i in g) for g in learner._groups]
            learner._n_rows = [int(n) for n in meta["n_rows"]]
            learner._keys = [{_json_tuples(k): int(r) for k, r in keys} for keys in meta["keys"]]
            learner._tables = [np.array(arrays[f"rule_{g}"], dtype=np.float64) for g in range(len(learner._groups))]
            for g, table in enumerate(learner._tables):
                width = math.prod(int(learner.n_actions[i]) for i in learner._groups[g])
                if table.shape != (learner._n_rows[g], width):
                    raise ValueError(f"table of group {learner._groups[g]} has shape {table.shape}")
            learner._weights = [learner._weights_of(table) for table in learner._tables]
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise ValueError(f"{path}: inconsistent learner archive ({error!r})") from error
        if given not in kinds:
            raise ValueError(f"{path}: saved with {saved}, but load() was given {_CONTEXT_KINDS[given]}; pass the"
                             " context the learner was built with")
        mismatch = learner._context_mismatch() if learner._exact_contexts else None
        if mismatch is not None:
            raise ValueError(f"{path}: {mismatch}; pass the context the learner was built with")
        return learner


_CONTEXT_KINDS = {"key": "context=None (rows keyed by the learner's key)", "callable": "a callable context",
                  "exact": "an exact context object"}


def _context_kind(context):
    """What kind of context ``context`` is: a key of :data:`_CONTEXT_KINDS`."""
    if context is None:
        return "key"
    return "callable" if callable(context) else "exact"


def _normal_key(key):
    """``(key,)``, a callable context's key as :meth:`CoordinationGraphLearners.save` writes
    and ``load`` reads it back (numpy scalars as Python's), or None if it is not an int,
    float, string, None or tuple of them (a NaN is not: it equals no key, itself included)."""
    if isinstance(key, np.generic):
        key = key.item()
    if key is None or isinstance(key, (int, str)) or (isinstance(key, float) and not math.isnan(key)):
        return (key,)
    if isinstance(key, tuple):
        parts = [_normal_key(k) for k in key]
        return None if None in parts else (tuple(part[0] for part in parts),)
    return None


def _json_key(key):
    """A context key as JSON: tuples (of tuples) become lists, numpy scalars (a custom
    state encoder's, keying the default context) Python's."""
    if isinstance(key, np.generic):
        return key.item()
    return [_json_key(k) for k in key] if isinstance(key, tuple) else key
