"""sparse_learners.planning on small hand-made models: a hand-solved chain, brute force over
every deterministic policy of random models, and malformed models."""

import itertools

import numpy as np
import pytest
import scipy.sparse as sp

from sparse_learners import planning
from sparse_learners.planning import MixtureModel

ADVANCE, GAMBLE, WAIT = 0, 1, 2


def chain(reward=None):
    """Three states, three actions.

    ADVANCE: from s, to s + 1 w.p. 1/2 (from state 2: terminate), else stay.
    GAMBLE: terminate w.p. 1/4, else a uniformly random state (mixture 0).
    WAIT: stay put.

    Fewest expected steps, by hand: with GAMBLE in states 0 and 1 and ADVANCE in 2,
    V2 = 2 (a geometric wait for p = 1/2) and V0 = V1 = x = 1 + 3/4 (2x + 2) / 3, so x = 3.
    No action improves: ADVANCE in 0 gives 1 + (3 + 3)/2 = 4, in 1 gives 1 + (3 + 2)/2 = 3.5;
    GAMBLE in 2 gives 1 + 3/4 * 8/3 = 3; WAIT gives 1 + V(s).
    """
    n, a = 3, 3
    rows, cols, vals = [], [], []
    for s in range(n):
        r = s * a + ADVANCE
        rows += [r]; cols += [s]; vals += [0.5]  # noqa: E702
        if s < 2:
            rows += [r]; cols += [s + 1]; vals += [0.5]  # noqa: E702
        rows += [s * a + WAIT]; cols += [s]; vals += [1.0]  # noqa: E702
    ordinary = sp.csr_matrix((vals, (rows, cols)), shape=(n * a, n))
    weights = sp.csr_matrix((np.full(n, 0.75), (np.arange(n) * a + GAMBLE, np.zeros(n, dtype=int))), shape=(n * a, 1))
    mixtures = np.full((1, n), 1.0 / n)
    terminal = np.zeros(n * a)
    terminal[2 * a + ADVANCE] = 0.5
    terminal[np.arange(n) * a + GAMBLE] = 0.25
    if reward is None:
        reward = np.zeros(n * a)
    return MixtureModel(n, a, ordinary, weights, mixtures, terminal, reward)


def dense_transitions(model):
    """``P`` as a dense ``(n_states, n_actions, n_states)`` array."""
    p = model.ordinary.toarray() + model.mixture_weights.toarray() @ np.asarray(
        model.mixtures.toarray() if sp.issparse(model.mixtures) else model.mixtures)
    return p.reshape(model.n_states, model.n_actions, model.n_states)


def random_model(seed, n=4, a=3, k=2, sparse_mixtures=True):
    """A random model with ordinary, mixture and terminal parts in every row."""
    rng = np.random.default_rng(seed)
    ordinary = rng.random((n * a, n)) * (rng.random((n * a, n)) < 0.6)
    weights = rng.random((n * a, k)) * (rng.random((n * a, k)) < 0.5)
    terminal = rng.random(n * a) * 0.5 + 0.05
    total = ordinary.sum(1) + weights.sum(1) + terminal
    ordinary, weights, terminal = ordinary / total[:, None], weights / total[:, None], terminal / total
    mixtures = rng.random((k, n))
    mixtures /= mixtures.sum(1, keepdims=True)
    reward = rng.normal(size=n * a) * 10
    return MixtureModel(n, a, sp.csr_matrix(ordinary), sp.csr_matrix(weights),
                        sp.csr_matrix(mixtures) if sparse_mixtures else mixtures, terminal, reward)


def deterministic_policies(model):
    return [np.array(p, dtype=np.int64) for p in itertools.product(range(model.n_actions), repeat=model.n_states)]


def brute_steps(model, policy):
    p = dense_transitions(model)[np.arange(model.n_states), policy]
    return np.linalg.solve(np.eye(model.n_states) - p, np.ones(model.n_states))


def brute_discounted(model, policy, gamma):
    p = dense_transitions(model)[np.arange(model.n_states), policy]
    r = model.global_reward.reshape(model.n_states, model.n_actions)[np.arange(model.n_states), policy]
    return np.linalg.solve(np.eye(model.n_states) - gamma * p, r)


# -- the hand-solved chain --


def test_min_steps_on_the_chain():
    result = planning.min_steps_policy(chain(), tol=1e-12)
    np.testing.assert_allclose(result.values, [3.0, 3.0, 2.0], atol=1e-10)
    np.testing.assert_array_equal(result.policy, [GAMBLE, GAMBLE, ADVANCE])
    assert 10 < result.iterations < 1000


def test_policy_evaluation_on_the_chain():
    model = chain()
    advance = np.array([ADVANCE] * 3)
    np.testing.assert_allclose(planning.steps_to_termination(model, advance), [6.0, 4.0, 2.0], atol=1e-12)
    assert planning.expected_steps(model, advance) == pytest.approx(4.0)
    assert planning.expected_steps(model, advance, starts=[0, 0, 2]) == pytest.approx(14 / 3)
    # Geometric with p = 1/2 from state 2: E T^2 = (2 - p) / p^2 = 6.
    mean, second = planning.steps_moments(model, advance)
    assert second[2] == pytest.approx(6.0)
    # Every terminating policy's variance is non-negative, and the optimal one matches value iteration.
    for policy in deterministic_policies(model):
        mean, second = planning.steps_moments(model, policy)
        finite = np.isfinite(mean)
        assert (second[finite] - mean[finite] ** 2 >= -1e-9).all(), policy
    opt = np.array([GAMBLE, GAMBLE, ADVANCE])
    optimal = planning.min_steps_policy(model, tol=1e-12).values
    np.testing.assert_allclose(planning.steps_to_termination(model, opt), optimal, atol=1e-9)


def test_policy_that_never_terminates_is_infinite():
    model = chain()
    np.testing.assert_array_equal(planning.steps_to_termination(model, np.array([WAIT] * 3)), [np.inf] * 3)
    # Waiting in 0 only: 0 never terminates; 1 and 2 advance and terminate.
    steps = planning.steps_to_termination(model, np.array([WAIT, ADVANCE, ADVANCE]))
    np.testing.assert_allclose(steps, [np.inf, 4.0, 2.0])
    assert planning.expected_steps(model, np.array([WAIT, ADVANCE, ADVANCE])) == np.inf
    assert planning.expected_steps(model, np.array([WAIT, ADVANCE, ADVANCE]), starts=[1, 2]) == pytest.approx(3.0)
    # Gambling in 2 while waiting in 0: 2 may land in 0 and never finish.
    steps = planning.steps_to_termination(model, np.array([WAIT, ADVANCE, GAMBLE]))
    assert np.isinf(steps).all()


def test_stochastic_policy_matches_the_average_chain():
    model = chain()
    probs = np.array([[0.5, 0.5, 0.0], [0.2, 0.3, 0.5], [1.0, 0.0, 0.0]])
    p = np.einsum("sa,sat->st", probs, dense_transitions(model))
    want = np.linalg.solve(np.eye(3) - p, np.ones(3))
    for solver in ("auto", "direct", "iterative"):
        np.testing.assert_allclose(planning.steps_to_termination(model, probs, solver=solver), want, rtol=1e-9)


def test_discounted_on_the_chain():
    # Reward 1 for GAMBLE everywhere, 0 otherwise: with gamma = 0.5, V(s) = 1 + 0.5 * 0.75 * mean(V) for
    # gamble-everywhere, i.e. V = 1 / (1 - 0.375) = 1.6; WAIT/ADVANCE give 0 + 0.5 * V <= 0.8 < 1.6.
    reward = np.zeros(9)
    reward[np.arange(3) * 3 + GAMBLE] = 1.0
    result = planning.discounted_policy(chain(reward), gamma=0.5, tol=1e-12)
    np.testing.assert_allclose(result.values, [1.6] * 3, atol=1e-11)
    np.testing.assert_array_equal(result.policy, [GAMBLE] * 3)


# -- brute force on random models --


@pytest.mark.parametrize("seed", range(6))
def test_discounted_policy_is_the_brute_force_optimum(seed):
    model = random_model(seed, sparse_mixtures=seed % 2 == 0)
    gamma = 0.9
    result = planning.discounted_policy(model, gamma=gamma, tol=1e-10)
    values = np.array([brute_discounted(model, p, gamma) for p in deterministic_policies(model)])
    best = values.max(axis=0)  # one policy attains the maximum in every state
    assert np.isclose(values, best).all(axis=1).any()
    np.testing.assert_allclose(result.values, best, atol=1e-9)
    np.testing.assert_allclose(brute_discounted(model, result.policy, gamma), best, atol=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_min_steps_policy_is_the_brute_force_optimum(seed):
    model = random_model(100 + seed)
    result = planning.min_steps_policy(model, tol=1e-12)
    steps = np.array([brute_steps(model, p) for p in deterministic_policies(model)])
    best = steps.min(axis=0)
    np.testing.assert_allclose(result.values, best, atol=1e-9)
    np.testing.assert_allclose(planning.steps_to_termination(model, result.policy), best, atol=1e-9)
    for p in deterministic_policies(model)[:10]:
        np.testing.assert_allclose(planning.steps_to_termination(model, p), brute_steps(model, p), rtol=1e-10)


def test_variance_matches_simulation_of_a_random_model():
    model = random_model(5)
    policy = np.array([0, 1, 2, 0])
    mean, second = planning.steps_moments(model, policy)
    p = dense_transitions(model)[np.arange(4), policy]
    term = model.terminal_probability.reshape(4, 3)[np.arange(4), policy]
    rng = np.random.default_rng(0)
    lengths = []
    for _ in range(20000):
        s, t = 0, 0
        while True:
            t += 1
            u = rng.random()
            if u < term[s]:
                break
            s = int(np.searchsorted(np.cumsum(p[s]), u - term[s], side="right"))
        lengths.append(t)
    lengths = np.array(lengths)
    se = np.sqrt(second[0] - mean[0] ** 2) / np.sqrt(len(lengths))
    assert abs(lengths.mean() - mean[0]) < 4 * se
    assert lengths.var() == pytest.approx(second[0] - mean[0] ** 2, rel=0.05)


# -- errors --


def test_unreachable_termination_and_non_convergence():
    model = chain()
    with pytest.raises(planning.ConvergenceError, match="did not converge"):
        planning.min_steps_policy(model, max_iterations=3)
    with pytest.raises(planning.ConvergenceError, match="did not converge"):
        planning.discounted_policy(chain(np.ones(9)), gamma=0.99, max_iterations=3)
    # A fourth state that only loops on itself.
    n, a = 4, 1
    stuck = MixtureModel(n, a, sp.csr_matrix(np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1.0]])),
                         sp.csr_matrix((n, 0)), np.zeros((0, n)), np.array([0, 1, 1, 0.0]), np.zeros(n))
    with pytest.raises(ValueError, match="1 state\\(s\\) cannot reach termination .*state 3"):
        planning.min_steps_policy(stuck)
    np.testing.assert_array_equal(planning.steps_to_termination(stuck, np.zeros(n, dtype=np.int64)), [2, 1, 1, np.inf])


def _replace(model, **changes):
    return model._replace(**changes)


@pytest.mark.parametrize("change, message", [
    (lambda m: _replace(m, n_states=0), "n_states must be a positive integer"),
    (lambda m: _replace(m, n_actions=2.0), "n_actions must be a positive integer"),
    (lambda m: _replace(m, ordinary=m.ordinary.toarray()), "ordinary must be a scipy.sparse"),
    (lambda m: _replace(m, mixture_weights=[[1]]), "mixture_weights must be a scipy.sparse"),
    (lambda m: _replace(m, mixtures=[[1 / 3] * 3]), "mixtures must be a scipy.sparse matrix or a numpy array"),
    (lambda m: _replace(m, ordinary=m.ordinary[:-1]), "ordinary has shape"),
    (lambda m: _replace(m, mixture_weights=m.mixture_weights[:-1]), "mixture_weights has shape"),
    (lambda m: _replace(m, mixtures=np.full((2, 3), 1 / 3)), "mixtures has shape"),
    (lambda m: _replace(m, mixtures=np.full((1, 4), 1 / 4)), "mixtures has shape"),
    (lambda m: _replace(m, terminal_probability=m.terminal_probability[:-1]), "terminal_probability has shape"),
    (lambda m: _replace(m, global_reward=np.zeros(2)), "global_reward has shape"),
    (lambda m: _replace(m, global_reward=np.full(9, np.nan)), "global_reward holds a value that is not finite"),
    (lambda m: _replace(m, mixtures=np.array([[0.5, 0.7, -0.2]])), "mixtures holds a negative probability"),
    (lambda m: _replace(m, mixtures=np.array([[0.5, 0.6, 0.0]])), "mixtures row 0 sums to"),
    (lambda m: _replace(m, ordinary=_scaled(m.ordinary, 0, -1.0)), "ordinary holds a negative probability"),
    (lambda m: _replace(m, ordinary=_scaled(m.ordinary, 0, 0.9)), r"row 0 \(state 0, action 0\).* sum to"),
    (lambda m: _replace(m, ordinary=_scaled(m.ordinary, 0, np.inf)), "ordinary holds a value that is not finite"),
    (lambda m: _replace(m, terminal_probability=np.where(np.arange(9) == 4, 0.25 + 1e-6, m.terminal_probability)),
     r"row 4 \(state 1, action 1\)"),
    (lambda m: _replace(m, terminal_probability=np.full(9, 1.5)), "terminal_probability holds a value above 1"),
    (lambda m: _replace(m, terminal_probability=m.terminal_probability.astype(str)),
     "terminal_probability must hold real numbers, got dtype <U"),
    (lambda m: _replace(m, mixtures=m.mixtures.astype(object)), "mixtures must hold real numbers, got dtype object"),
    (lambda m: _replace(m, global_reward=m.global_reward + 5j),
     "global_reward must hold real numbers, got dtype complex128"),
])
def test_malformed_model_is_named(change, message):
    bad = change(chain())
    for call in (planning.validate_model, planning.min_steps_policy, planning.discounted_policy,
                 lambda m: planning.expected_steps(m, np.zeros(3, dtype=np.int64))):
        with pytest.raises(ValueError, match=message):
            call(bad)


def _scaled(matrix, row, factor):
    """``matrix`` with the first stored entry of ``row`` multiplied by ``factor``."""
    out = sp.csr_matrix(matrix, copy=True)
    out.data[out.indptr[row]] *= factor
    return out


def test_missing_attribute_is_named():
    class Partial:
        n_states, n_actions = 3, 3

    with pytest.raises(ValueError, match="no attribute 'ordinary'"):
        planning.validate_model(Partial())


@pytest.mark.parametrize("form", ["dok", "lil", "coo", "csc"])
def test_every_sparse_format_plans_as_csr(form):
    """The module docstring takes any scipy.sparse matrix: dok has no .data, lil's is lists."""
    model = chain()
    other = model._replace(ordinary=model.ordinary.asformat(form), mixture_weights=model.mixture_weights.asformat(form))
    planning.validate_model(other)
    assert planning.min_steps_policy(other).values.tolist() == planning.min_steps_policy(model).values.tolist()
    bad = other._replace(ordinary=_scaled(model.ordinary, 0, -1.0).asformat(form))
    with pytest.raises(ValueError, match="ordinary holds a negative probability"):
        planning.validate_model(bad)


def test_a_float32_policy_is_checked_as_it_is_used():
    """0.33333334 three times is 1 in float32, 1 + 3e-8 in float64, where the solve runs."""
    model = chain()
    with pytest.raises(ValueError, match="do not sum to 1"):
        planning.steps_to_termination(model, np.full((3, 3), 1 / 3, dtype=np.float32))
    exact = np.array([[0.5, 0.25, 0.25]] * 3)
    assert np.array_equal(planning.steps_to_termination(model, exact.astype(np.float32)),
                          planning.steps_to_termination(model, exact))


def test_numbers_of_any_real_type():
    model = chain(reward=np.arange(9.0))
    discounted = planning.discounted_policy(model, np.int64(0)).values
    assert discounted.tolist() == planning.discounted_policy(model, 0).values.tolist()
    fewest = planning.min_steps_policy(model, tol=np.int64(1))
    assert fewest.iterations == planning.min_steps_policy(model, tol=1).iterations
    for tol in (np.inf, np.nan, True):
        with pytest.raises(ValueError, match="tol must be a positive finite number"):
            planning.min_steps_policy(model, tol=tol)


def test_expected_steps_names_a_model_without_states():
    with pytest.raises(ValueError, match="model has no attribute 'n_states'"):
        planning.expected_steps(object(), np.zeros(3, dtype=np.int64), starts=[0])


def test_bad_arguments_are_named():
    model = chain()
    with pytest.raises(ValueError, match="gamma"):
        planning.discounted_policy(model, gamma=1.0)
    with pytest.raises(ValueError, match="tol"):
        planning.min_steps_policy(model, tol=0)
    with pytest.raises(ValueError, match="max_iterations"):
        planning.min_steps_policy(model, max_iterations=0)
    with pytest.raises(ValueError, match="policy must be"):
        planning.steps_to_termination(model, np.zeros(2, dtype=np.int64))
    with pytest.raises(ValueError, match="outside"):
        planning.steps_to_termination(model, np.full(3, 3))
    with pytest.raises(ValueError, match="do not sum to 1"):
        planning.steps_to_termination(model, np.full((3, 3), 0.5))
    with pytest.raises(ValueError, match="starts"):
        planning.expected_steps(model, np.zeros(3, dtype=np.int64), starts=[3])
    with pytest.raises(ValueError, match="starts"):
        planning.expected_steps(model, np.zeros(3, dtype=np.int64), starts=[])
    with pytest.raises(ValueError, match="solver"):
        planning.steps_to_termination(model, np.zeros(3, dtype=np.int64), solver="lu")
    with pytest.raises(ValueError, match="no global_reward"):
        planning.discounted_policy(chain()._replace(global_reward=None))


def test_planning_does_not_import_the_game():
    import ast
    import pathlib

    tree = ast.parse(pathlib.Path(planning.__file__).read_text())
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not any(name.startswith("pursuit_env") for name in imported), imported


def test_auto_solver_falls_back_to_direct_where_bicgstab_stalls():
    """A triangular three-state chain (0 -> 1 -> 2 -> end under action 1; action 0 steps
    back) on which BiCGSTAB stops at a relative residual of 0.2: the default solver still
    answers, with the direct solve's exact steps; asked for by name, iterative still refuses."""
    ordinary = np.zeros((6, 3))
    ordinary[0, 1] = ordinary[2, 2] = 1.0  # state 0 or 1, action 0: one state on
    ordinary[1, 0] = ordinary[3, 1] = ordinary[5, 2] = 1.0  # action 1: back (state 2, action 1: stay)
    terminal = np.zeros(6)
    terminal[4] = 1.0  # state 2, action 0: the end
    model = MixtureModel(3, 2, sp.csr_matrix(ordinary), sp.csr_matrix((6, 0)), sp.csr_matrix((0, 3)), terminal,
                         -np.ones(6))
    half = np.full((3, 2), 0.5)
    with pytest.raises(planning.ConvergenceError, match="BiCGSTAB did not converge"):
        planning.steps_to_termination(model, half, solver="iterative")
    direct = planning.steps_to_termination(model, half, solver="direct")
    np.testing.assert_allclose(direct, [6.0, 4.0, 2.0], rtol=1e-12)
    np.testing.assert_array_equal(planning.steps_to_termination(model, half), direct)
