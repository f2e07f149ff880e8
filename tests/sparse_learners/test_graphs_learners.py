"""CoordinationGraphLearners: the presets are the existing learners bit for bit, the
update by hand with overlapping rules, contexts, bad input, persistence, and a game where
only some pairs must coordinate (values linear in the number of pairs, MDP's exponential)."""

import copy
import itertools

import numpy as np
import pytest
from sparse_helpers import S, ExactTableEnv, TableEnv, joint_dict, obs, tiny_env

from pursuit_env import PredatorPreyEnv, close_to_coordinate, coordinating_pairs
from pursuit_env.coordination import group_context, n_group_states
from sparse_learners import IndependentLearners, MDPLearners, SparseTabularLearners, graphs
from sparse_learners.coordination_graph import CoordinationGraphLearners

# -- a two-agent env that visits every kind of transition --

N_STATES = 7  # state 6 is terminal (not a state of the exact env)
COORDINATED = {1, 3, 4}


def walk(s, actions):
    """Deterministic given the actions; non-dyadic rewards (rounding shows)."""
    a0, a1 = actions
    s_next = (3 * s + a0 + 2 * a1 + 1) % N_STATES
    rewards = (0.37 * (s - a0) - 0.11 * a1, -0.23 * a1 + 0.05 * s - 0.3 * (a0 == a1))
    return s_next, rewards, s_next == N_STATES - 1


def walk_env(exact):
    if exact:
        return ExactTableEnv(N_STATES, [2, 3], walk, n_exact=N_STATES - 1, max_steps=12)
    return TableEnv(N_STATES, [2, 3], walk, max_steps=12)


def coordinated(state):
    return bool(int(state[0]) in COORDINATED)


def pair_where_coordinated(state):
    return [("agent_0", "agent_1")] if coordinated(state) else []


def assert_same_values(cg, other, situations):
    """The values of every ``(observations, state)``, byte for byte: a rule over all agents
    is the joint table, single rules the individual tables."""
    for observations, state in situations:
        mine, theirs = cg.values(observations, state), other.values(observations, state)
        if "joint" in theirs:
            assert list(mine) == [tuple(cg.agents)]
            assert mine[tuple(cg.agents)].tobytes() == theirs["joint"].tobytes(), state
        else:
            assert sorted(mine) == sorted((a,) for a in cg.agents)
            for agent in cg.agents:
                assert mine[(agent,)].tobytes() == theirs[agent].tobytes(), (state, agent)


def assert_same_tables(cg, other, states):
    """:func:`assert_same_values` in the walk env's states ``states``."""
    assert_same_values(cg, other, [(obs(cg, k), S(k)) for k in states])


PARAMS = {
    "boltzmann": {"temperature": 0.5},
    "epsilon": {"exploration": "epsilon_greedy", "epsilon": 0.3},
    "epsilon_first_ties": {"exploration": "epsilon_greedy", "epsilon": 0.3, "greedy_ties": "first"},
    "reward_shares": {"shares": "reward", "temperature": 0.7},
    "q_shares": {"shares": "q", "temperature": 0.7, "initial_q": 0.3},
}


@pytest.mark.parametrize("params", list(PARAMS))
def test_one_pair_rule_is_the_sparse_learner(params, exact):
    """Two agents, the pair where the predicate holds, single rules elsewhere: the same
    tables (every byte), statistics and greedy evaluation as SparseTabularLearners."""
    kwargs = dict(alpha=0.3, gamma=0.9, seed=5, **PARAMS[params])
    env_cg, env_sp = walk_env(exact), walk_env(exact)
    cg = CoordinationGraphLearners(env_cg, coordination=pair_where_coordinated, **kwargs)
    sp = SparseTabularLearners(env_sp, coordinated=coordinated, **kwargs)
    stats_cg, stats_sp = cg.learn(env_cg, 300), sp.learn(env_sp, 300)
    for key in stats_cg:
        assert np.array_equal(stats_cg[key], stats_sp[key])
    assert stats_cg["terminated"].any() and not stats_cg["terminated"].all()  # both endings
    assert cg.n_values == sp.n_values
    assert_same_tables(cg, sp, range(N_STATES - 1))
    assert np.array_equal(cg.evaluate(env_cg, episodes=20)["returns"], sp.evaluate(env_sp, episodes=20)["returns"])
    for k in range(N_STATES - 1):
        assert cg.act(obs(cg, k), S(k), explore=True) == sp.act(obs(sp, k), S(k), explore=True)


@pytest.mark.parametrize("kind", ["il", "mdp"])
def test_empty_and_complete_graphs_are_il_and_mdp(kind, exact):
    kwargs = dict(alpha=0.4, gamma=0.8, temperature=0.6, seed=9)
    env_cg, env_other = walk_env(exact), walk_env(exact)
    graph = (lambda s: []) if kind == "il" else (lambda s: [(0, 1)])
    cg = CoordinationGraphLearners(env_cg, coordination=graph, **kwargs)
    other = (IndependentLearners if kind == "il" else MDPLearners)(env_other, **kwargs)
    cg.learn(env_cg, 200)
    other.learn(env_other, 200)
    assert cg.n_values == other.n_values
    assert_same_tables(cg, other, range(N_STATES - 1))


def test_complete_graph_of_three_agents_is_mdp():
    """Three agents: one rule over all of them is MDPLearners' joint table."""
    def step3(s, actions):
        s_next = (s + sum(actions) + 1) % 5
        return s_next, (0.1 * actions[0] - 0.2 * s, 0.3 * actions[1], -0.05 * actions[2] * s), s_next == 4

    kwargs = dict(alpha=0.5, gamma=0.7, temperature=0.8, seed=2)
    env_cg, env_mdp = TableEnv(5, [2, 3, 2], step3, max_steps=8), TableEnv(5, [2, 3, 2], step3, max_steps=8)
    cg = CoordinationGraphLearners(env_cg, coordination=lambda s: [(0, 1, 2)], **kwargs)
    mdp = MDPLearners(env_mdp, **kwargs)
    cg.learn(env_cg, 150)
    mdp.learn(env_mdp, 150)
    assert_same_tables(cg, mdp, range(4))


def test_the_sparse_learner_on_the_pursuit_game_in_both_backends():
    """The paper's game (exact state protocol: 9,702 states enumerated): CG in the generic
    loop equals SparseTabularLearners in the generic loop and in the compiled engine."""
    kwargs = dict(seed=3)
    pair = [("predator_0", "predator_1")]
    env = PredatorPreyEnv(max_cycles=300)
    cg = CoordinationGraphLearners(env, coordination=lambda s: pair if close_to_coordinate(s) else [], **kwargs)
    assert cg.n_values == 115_740
    cg.learn(env, 10)
    for backend in ("python", "compiled"):
        env_sp = PredatorPreyEnv(max_cycles=300)
        sp = SparseTabularLearners(env_sp, coordinated=close_to_coordinate, **kwargs)
        sp.learn(env_sp, 10, backend=backend)
        nobody = dict.fromkeys(cg.agents)  # observations are not used with state keys
        assert_same_values(cg, sp, [(nobody, env.state_from_index(i)) for i in range(env.n_states)])


# -- the update by hand, with overlapping rules --

def test_update_with_overlapping_rules_by_hand():
    """Three agents of two actions; in state 0 the groups (0, 1) and (1, 2), in state 1 the
    group (0, 2) with agent 1 on its own. alpha = gamma = 1/2 and every value dyadic, so the
    expected values are exact. The rules' values are set in their tables directly (the
    update's arithmetic is what is tested).

    Rules in s = 0 at a = (1, 0, 1): rho_01(1, 0) = 4, rho_12(0, 1) = 2.
    In s' = 1: rho_02 = [[0, 6], [2, 0]] (max 6 at (0, 1)), rho_1 = [1, 3] (max 3 at 1),
    so a* = (0, 1, 1). Rewards r = (1, 2, -1).

    rule (0, 1): R = 3; inside s': rho_1 (agent 1 only, a subset) -> 3; rho_02 reaches
    outside -> gamma * (1/2) * 6 = 1.5; others in s: rho_12 shares agent 1 -> (1/2) * 2 = 1;
    target = 3 + 1/2 * 3 + 1.5 - 1 = 5; rho_01 := 1/2 * 4 + 1/2 * 5 = 4.5.
    The issue's form: sum over agents 0, 1 of r_i + gamma Q_i(s', a*) - Q_i(s, a) with
    Q_0(s') = 3, Q_1(s') = 3, Q_2(s') = 3; Q_0(s) = 2, Q_1(s) = 2 + 1 = 3, Q_2(s) = 1:
    (1 + 1.5 - 2) + (2 + 1.5 - 3) = 1 = target - rho_01 = 5 - 4.

    rule (1, 2): R = 1; inside: rho_1 -> 3; outside: rho_02 shares agent 2 -> 1.5;
    others: rho_01 shares agent 1 -> 2; target = 1 + 1.5 + 1.5 - 2 = 2; rho_12 := 2.

    Then the same transition, terminated: no bootstrap, targets 3 - 2 / 2 = 2 for (0, 1)
    and 1 - 4.5 / 2 for (1, 2) (the others' values before this update).
    """
    env = TableEnv(2, [2, 2, 2], None)
    graph = {0: [(0, 1), (1, 2)], 1: [(0, 2)]}
    cg = CoordinationGraphLearners(env, coordination=lambda s: graph[int(s[0])], alpha=0.5, gamma=0.5,
                                   initial_q=0.0)
    a = dict(zip(cg.agents, (1, 0, 1)))
    cg.values(obs(cg, 1), S(1)), cg.values(obs(cg, 0), S(0))  # rows for both states
    table = {g: cg._tables[cg._group_index[g]] for g in cg.groups}
    table[(0, 2)][0] = [0.0, 6.0, 2.0, 0.0]
    table[(1,)][0] = [1.0, 3.0]
    table[(0, 1)][0] = [0.0, 0.0, 4.0, 0.0]  # (a0, a1) = (1, 0) -> column 2
    table[(1, 2)][0] = [0.0, 2.0, 0.0, 0.0]  # (a1, a2) = (0, 1) -> column 1
    cg.update(obs(cg, 0), S(0), a, dict(zip(cg.agents, (1.0, 2.0, -1.0))), obs(cg, 1), S(1), terminated=False)
    got = cg.values(obs(cg, 0), S(0))
    assert got[("agent_0", "agent_1")].tolist() == [[0.0, 0.0], [4.5, 0.0]]
    assert got[("agent_1", "agent_2")].tolist() == [[0.0, 2.0], [0.0, 0.0]]
    cg.update(obs(cg, 0), S(0), a, dict(zip(cg.agents, (1.0, 2.0, -1.0))), obs(cg, 1), S(1), terminated=True)
    got = cg.values(obs(cg, 0), S(0))
    assert got[("agent_0", "agent_1")][1, 0] == 0.5 * 4.5 + 0.5 * (3.0 - 1.0)
    assert got[("agent_1", "agent_2")][0, 1] == 0.5 * 2.0 + 0.5 * (1.0 - 4.5 / 2)


# -- contexts --

class PairOnlyContexts:
    """Exact contexts for the walk env: the pair keyed by whether the state is odd (2
    contexts), each single agent by the state (6)."""

    groups = [(0, 1)]

    def count(self, group):
        return 2 if len(group) == 2 else N_STATES - 1

    def index(self, state, group):
        return int(state[0]) % 2 if len(group) == 2 else int(state[0])


def test_exact_contexts_allocate_at_construction_and_share_rows():
    env = walk_env(exact=False)
    cg = CoordinationGraphLearners(env, coordination=pair_where_coordinated, context=PairOnlyContexts(), seed=1)
    assert cg.n_values == 2 * 6 + (N_STATES - 1) * (2 + 3)
    cg.learn(env, 50)
    assert cg.n_values == 2 * 6 + (N_STATES - 1) * (2 + 3)
    # states 1 and 3 share the pair's context (both odd), 4 has its own
    assert np.array_equal(cg.values(obs(cg, 1), S(1))[tuple(cg.agents)], cg.values(obs(cg, 3), S(3))[tuple(cg.agents)])


def test_callable_contexts_grow():
    env = walk_env(exact=False)
    cg = CoordinationGraphLearners(env, coordination=pair_where_coordinated,
                                   context=lambda s, g: int(s[0]) % 2 if len(g) == 2 else int(s[0]), seed=1)
    cg.learn(env, 50)
    assert cg.n_values <= 2 * 6 + (N_STATES - 1) * (2 + 3)
    assert len(cg._keys[cg._group_index[(0, 1)]]) == 2


def test_exact_context_mistakes_are_named():
    env = walk_env(exact=False)
    bad_index = PairOnlyContexts()
    bad_index.index = lambda state, group: 7
    cg = CoordinationGraphLearners(env, coordination=pair_where_coordinated, context=bad_index)
    with pytest.raises(ValueError, match="context index of group"):
        cg.act(obs(cg, 1), S(1))
    undeclared = CoordinationGraphLearners(TableEnv(2, [2, 2, 2], None), coordination=lambda s: [(1, 2)],
                                           context=PairOnlyContexts())
    with pytest.raises(ValueError, match="not one of the context's groups"):
        undeclared.act(obs(undeclared, 0), S(0))


# -- bad input --

@pytest.mark.parametrize("coordination,message", [
    (lambda s: [("agent_0",)], "at least 2 distinct agents"),
    (lambda s: [("agent_0", "agent_0")], "names an agent twice"),
    (lambda s: [("agent_0", "nobody")], "unknown agent 'nobody'"),
    (lambda s: [(0, 1), (1, 0)], "returned a group twice"),
])
def test_bad_groups_are_named(coordination, message):
    cg = CoordinationGraphLearners(tiny_env(), coordination=coordination)
    with pytest.raises(ValueError, match=message):
        cg.values(obs(cg, 0), S(0))


def test_bad_arguments():
    with pytest.raises(TypeError, match="coordination must be a callable"):
        CoordinationGraphLearners(tiny_env(), coordination=[(0, 1)])
    with pytest.raises(ValueError, match="maximiser must be one of"):
        CoordinationGraphLearners(tiny_env(), coordination=lambda s: [], maximiser="best")
    with pytest.raises(ValueError, match="enumeration_limit must be a positive integer"):
        CoordinationGraphLearners(tiny_env(), coordination=lambda s: [], enumeration_limit=0)
    with pytest.raises(TypeError, match="exact context object"):
        CoordinationGraphLearners(tiny_env(), coordination=lambda s: [], context=object())
    with pytest.raises(ValueError, match="alpha must be in"):
        CoordinationGraphLearners(tiny_env(), coordination=lambda s: [], alpha=2.0)
    with pytest.raises(ValueError, match="compiled"):
        CoordinationGraphLearners(tiny_env(), coordination=lambda s: []).learn(tiny_env(), 1, backend="compiled")


def test_boltzmann_beyond_the_enumeration_limit():
    """Beyond the limit "auto" explores from max-plus beliefs (graphs.boltzmann_max_plus,
    each agent with its own uniform) and acts greedily by max-plus; "exact" refuses to explore."""
    env = TableEnv(2, [3, 3, 3], lambda s, a: (0, (0.0, 0.0, 0.0), True))
    chain = lambda s: [(0, 1), (1, 2)]  # noqa: E731
    cg = CoordinationGraphLearners(env, coordination=chain, enumeration_limit=20, seed=3)
    cg.values(obs(cg, 0), S(0))  # the rows of state 0
    for g, seed in ((0, 1), (1, 2)):
        cg._tables[cg._group_index[(g, g + 1)]][0] = np.random.default_rng(seed).standard_normal(9)
    rules, components = cg._situation_of(S(0))
    factors = cg._factors(rules, components[0][1])
    for _ in range(20):
        uniforms = copy.deepcopy(cg._rng).random(3)
        expected = graphs.boltzmann_max_plus(factors, (0, 1, 2), cg.n_actions, uniforms, cg.temperature)
        assert cg.act(obs(cg, 0), S(0), explore=True) == {cg.agents[i]: a for i, a in expected.items()}
    uniforms = copy.deepcopy(cg._rng).random(3)
    expected, _ = graphs.max_plus(factors, (0, 1, 2), cg.n_actions, uniforms)
    assert cg.act(obs(cg, 0), S(0)) == {cg.agents[i]: a for i, a in expected.items()}
    exact = CoordinationGraphLearners(env, coordination=chain, enumeration_limit=20, maximiser="exact")
    with pytest.raises(ValueError, match="27 joint actions, more than enumeration_limit=20"):
        exact.act(obs(exact, 0), S(0), explore=True)
    assert set(exact.act(obs(exact, 0), S(0))) == set(exact.agents)  # greedy: variable elimination


# -- persistence --

@pytest.mark.parametrize("context", [None, "exact"])
def test_save_load_continue_equals_uninterrupted(tmp_path, exact, context):
    ctx = PairOnlyContexts() if context else None
    env_a, env_b = walk_env(exact), walk_env(exact)
    a = CoordinationGraphLearners(env_a, coordination=pair_where_coordinated, context=ctx, seed=4)
    b = CoordinationGraphLearners(env_b, coordination=pair_where_coordinated, context=ctx, seed=4)
    a.learn(env_a, 40)
    b.learn(env_b, 40)
    b.save(tmp_path / "cg.npz")
    b = CoordinationGraphLearners.load(tmp_path / "cg.npz", coordination=pair_where_coordinated, context=ctx)
    a.learn(env_a, 40)
    b.learn(env_b, 40)
    assert a.n_values == b.n_values
    for k in range(N_STATES - 1):
        va, vb = a.values(obs(a, k), S(k)), b.values(obs(b, k), S(k))
        assert va.keys() == vb.keys() and all(va[g].tobytes() == vb[g].tobytes() for g in va)


def test_load_refuses_other_files(tmp_path):
    sp = SparseTabularLearners(tiny_env(), coordinated=coordinated)
    sp.save(tmp_path / "sparse.npz")
    with pytest.raises(ValueError, match="holds a SparseTabularLearners"):
        CoordinationGraphLearners.load(tmp_path / "sparse.npz", coordination=pair_where_coordinated)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable learner archive"):
        CoordinationGraphLearners.load(tmp_path / "junk.npz", coordination=pair_where_coordinated)


# -- maximisers in the learner --

def test_maximisers_agree_on_a_cycle():
    """A triangle of pairs (a cycle): enumeration, forced variable elimination and max-plus
    choose the same greedy joint action here (the maximum is unique)."""
    env = TableEnv(1, [3, 3, 3], None)
    triangle = lambda s: [(0, 1), (1, 2), (0, 2)]  # noqa: E731
    chosen = {}
    for maximiser, limit in [("auto", 10_000), ("exact", 1), ("max_plus", 10_000)]:
        cg = CoordinationGraphLearners(env, coordination=triangle, maximiser=maximiser, enumeration_limit=limit)
        for g in [(0, 1), (1, 2), (0, 2)]:
            cg.values(obs(cg, 0), S(0))  # the rows of state 0
            cg._tables[cg._group_index[g]][0] = np.random.default_rng(sum(g)).standard_normal(9)
        chosen[maximiser] = cg.act(obs(cg, 0), S(0))
    assert chosen["auto"] == chosen["exact"] == chosen["max_plus"]


# -- only some pairs must coordinate --

PAYOFF = np.array([[10.0, 0.0, -30.0], [0.0, 2.0, 0.0], [-30.0, 0.0, 10.0]])  # Claus & Boutilier's penalty game


def copies_env(k):
    """Agents 0 .. 2k - 1: k independent copies of the penalty game (agents 2j, 2j + 1),
    each agent's local reward half its copy's payoff; one step, terminated. Agent 2k plays
    alone: action 2 of 3 pays 1."""
    def play(s, actions):
        rewards = []
        for j in range(k):
            r = PAYOFF[actions[2 * j], actions[2 * j + 1]] / 2
            rewards += [r, r]
        rewards.append(1.0 if actions[2 * k] == 2 else 0.0)
        return 0, tuple(rewards), True

    return TableEnv(1, [3] * (2 * k + 1), play)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_cg_coordinates_only_the_pairs_that_must(k):
    """CG (the k pairs) learns every copy's optimum and the lone agent's best action with
    9 k + 3 values; MDP learners need 9 ** k * 3 (the joint table of the one state)."""
    env = copies_env(k)
    pairs = [(2 * j, 2 * j + 1) for j in range(k)]
    for seed in range(3):
        cg = CoordinationGraphLearners(env, coordination=lambda s: pairs, alpha=0.03, temperature=10.0, seed=seed)
        cg.learn(env, 1000)
        actions = cg.act(obs(cg, 0), S(0))
        a = [actions[agent] for agent in cg.agents]
        assert all(PAYOFF[a[2 * j], a[2 * j + 1]] == 10.0 for j in range(k)), (seed, a)
        assert a[2 * k] == 2
        assert cg.evaluate(env, episodes=3)["mean_return"] == 10.0 * k + 1.0
        assert cg.n_values == 9 * k + 3
    mdp = MDPLearners(env)
    mdp.values(obs(mdp, 0), S(0))
    assert mdp.n_values == 9 ** k * 3


@pytest.mark.parametrize("shares", ["equal", "reward", "q"])
def test_update_is_the_agent_based_formula_on_random_graphs(shares):
    """The issue's form, computed naively here, on random overlapping graphs of 5 agents:
    rho_k += alpha * sum_{i in G_k} [r_i + gamma * Q_i(s', a*) - Q_i(s, a)], with
    Q_i(s, a) = sum_{k holds i} rho_k / n_k and Q_i(s', a*) = sum_{l holds i} share_il rho_l
    (a* the brute-force maximum of s''s rules). Equal to the implementation's rearranged
    evaluation up to rounding."""
    rng = np.random.default_rng(12)
    n_actions = [2, 3, 2, 2, 3]
    agents = range(5)
    pairs_and_triples = [g for k in (2, 3) for g in itertools.combinations(agents, k)]
    for trial in range(40):
        graph = {s: [pairs_and_triples[i] for i in rng.choice(len(pairs_and_triples), size=int(rng.integers(0, 4)),
                                                                   replace=False)] for s in (0, 1)}
        env = TableEnv(2, n_actions, None)
        cg = CoordinationGraphLearners(env, coordination=lambda s: graph[int(s[0])], alpha=0.3, gamma=0.8,
                                       shares=shares)
        for k in (0, 1):
            cg.values(obs(cg, k), S(k))  # rows
        for table in cg._tables:
            table[:] = rng.standard_normal(table.shape)
        rules = {k: [(cg._groups[g], cg._tables[g][row].reshape([n_actions[i] for i in cg._groups[g]]))
                     for g, row in cg._situation_of(S(k))[0]] for k in (0, 1)}
        a = tuple(int(rng.integers(0, n)) for n in n_actions)
        r = rng.standard_normal(5)
        best = max(itertools.product(*map(range, n_actions)),
                   key=lambda joint: sum(t[tuple(joint[i] for i in g)] for g, t in rules[1]))
        q_now = np.zeros(5)
        for g, t in rules[0]:
            for i in g:
                q_now[i] += t[tuple(a[i] for i in g)] / len(g)
        weights = np.abs(r) if shares == "reward" else np.abs(q_now)
        q_next = np.zeros(5)
        for g, t in rules[1]:
            total = sum(weights[j] for j in g)
            for i in g:
                share = 1 / len(g) if shares == "equal" or total == 0 else weights[i] / total
                q_next[i] += share * t[tuple(best[j] for j in g)]
        expected = {g: t[tuple(a[i] for i in g)] + 0.3 * sum(r[i] + 0.8 * q_next[i] - q_now[i] for i in g)
                    for g, t in rules[0]}
        cg.update(obs(cg, 0), S(0), joint_dict(cg, a), joint_dict(cg, r), obs(cg, 1), S(1), terminated=False)
        got = cg.values(obs(cg, 0), S(0))
        for g, value in expected.items():
            names = tuple(cg.agents[i] for i in g)
            assert got[names][tuple(a[i] for i in g)] == pytest.approx(value, rel=1e-12, abs=1e-12), (trial, g)


def test_observation_keys_are_the_sparse_learner_too():
    """key="observations": coordination and the default context get the tuple of the
    agents' observations; still SparseTabularLearners' tables bit for bit."""
    env_cg, env_sp = walk_env(False), walk_env(False)
    seen = []

    def pair_on_observations(observations):
        seen.append(observations)
        return [(0, 1)] if coordinated(observations[0]) else []

    cg = CoordinationGraphLearners(env_cg, coordination=pair_on_observations, key="observations", seed=6)
    sp = SparseTabularLearners(env_sp, coordinated=lambda o: coordinated(o[0]), key="observations", seed=6)
    cg.learn(env_cg, 100)
    sp.learn(env_sp, 100)
    assert isinstance(seen[0], tuple) and len(seen[0]) == 2
    assert_same_values(cg, sp, [(obs(cg, k), None) for k in range(N_STATES - 1)])


class PursuitGroupContexts:
    """The n-predator game's exact contexts (what the scaling study will use): each group
    keyed by its own predators' positions relative to the prey
    (``pursuit_env.coordination.group_context``), so a pair has 9,702 contexts and a single
    predator 99, whatever ``n`` is."""

    def __init__(self, n):
        self.groups = list(itertools.combinations(range(n), 2))

    def count(self, group):
        return n_group_states(len(group))

    def index(self, state, group):
        return group_context(state, group)[1]


def test_four_predators_with_pair_contexts():
    """n = 4: tables for the 6 pairs and 4 predators allocated at construction (no state
    enumerated), learning in the generic loop keeps to them, and the pairs that coordinated
    learned something."""
    env = PredatorPreyEnv(n_predators=4, max_cycles=100)
    cg = CoordinationGraphLearners(env, coordination=coordinating_pairs, context=PursuitGroupContexts(4), seed=0)
    expected = 4 * 99 * 5 + 6 * 9_702 * 25
    assert cg.n_values == expected
    stats = cg.learn(env, 5)
    assert cg.n_values == expected and stats["steps"].sum() > 0
    changed = [g for g in cg.groups if len(g) == 2 and (cg._tables[cg._group_index[g]] != 0.0).any()]
    assert changed  # some pair coordinated (and was updated) in 5 episodes
    il = CoordinationGraphLearners(env, coordination=lambda s: [], context=PursuitGroupContexts(4), seed=0)
    il.learn(env, 2)
    assert all((il._tables[il._group_index[g]] == 0.0).all() for g in il.groups if len(g) == 2)
