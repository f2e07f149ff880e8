"""Exact planning on a finite MDP given in the *mixture format*: value iteration for the
fewest expected steps to termination and for the discounted global reward, and exact
evaluation of a policy's expected steps to termination.

The format (``docs/planning.md``; :func:`pursuit_env.exact.transition_model` builds one)
is any object with these attributes; :class:`MixtureModel` is a plain container of them:

- ``n_states``, ``n_actions``: ints (``n_actions`` actions, e.g. joint actions, in every state);
- row ``r = s * n_actions + a`` of every array below is the step from state ``s`` under
  action ``a``, with ``P(s' | s, a) = ordinary[r, s'] + sum_k mixture_weights[r, k] *
  mixtures[k, s']`` and ``P(terminal | s, a) = terminal_probability[r]``;
- ``ordinary``: scipy.sparse ``(n_states * n_actions, n_states)``, non-negative;
- ``mixture_weights``: scipy.sparse ``(n_states * n_actions, n_mixtures)``, non-negative;
- ``mixtures``: scipy.sparse or dense ``(n_mixtures, n_states)``, each row a probability
  distribution (shared next-state distributions: the mixture part of a row costs one
  weight per distribution instead of one entry per next state);
- ``terminal_probability``: ``(n_states * n_actions,)`` in ``[0, 1]``; termination absorbs
  (no reward or cost after it);
- ``global_reward``: ``(n_states * n_actions,)`` expected reward of the step (needed only by
  :func:`discounted_policy`); ``local_rewards`` ``(n_states * n_actions, n_agents)`` may be
  present too (not used here).

Every row must be a distribution: ``ordinary`` + mixtures + terminal sum to 1 within
1e-9. :func:`validate_model` checks all of this and raises ``ValueError`` naming the
problem; every function below calls it.

This module knows nothing about any particular game.
"""

import math
from numbers import Real
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

ROW_SUM_TOLERANCE = 1e-9
ITERATIVE_RESIDUAL = 1e-9


class MixtureModel(NamedTuple):
    """A model in the mixture format (see the module docstring)."""

    n_states: int
    n_actions: int
    ordinary: Any
    mixture_weights: Any
    mixtures: Any
    terminal_probability: np.ndarray
    global_reward: np.ndarray


class PlanResult(NamedTuple):
    values: np.ndarray
    """float64 ``(n_states,)``: the value-iteration values (expected steps, or discounted return)."""
    policy: np.ndarray
    """int64 ``(n_states,)``: the greedy action (joint-action index) of every state."""
    iterations: int
    """Value-iteration sweeps until the change fell below the tolerance."""


class ConvergenceError(RuntimeError):
    """Value iteration did not reach its tolerance within ``max_iterations``."""


# -- the model --


def validate_model(model):
    """Raise ``ValueError`` naming the first problem of ``model`` (see the module docstring)."""
    for name in ("n_states", "n_actions", "ordinary", "mixture_weights", "mixtures", "terminal_probability"):
        if not hasattr(model, name):
            raise ValueError(f"model has no attribute {name!r}")
    n_states, n_actions = model.n_states, model.n_actions
    for name, value in (("n_states", n_states), ("n_actions", n_actions)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"model.{name} must be a positive integer, got {value!r}")
    n_rows = n_states * n_actions
    ordinary, weights, mixtures = model.ordinary, model.mixture_weights, model.mixtures
    if not sp.issparse(ordinary):
        raise ValueError(f"model.ordinary must be a scipy.sparse matrix, got {type(ordinary).__name__}")
    if not sp.issparse(weights):
        raise ValueError(f"model.mixture_weights must be a scipy.sparse matrix, got {type(weights).__name__}")
    if not sp.issparse(mixtures) and not isinstance(mixtures, np.ndarray):
        raise ValueError(f"model.mixtures must be a scipy.sparse matrix or a numpy array, got {type(mixtures).__name__}")
    if ordinary.shape != (n_rows, n_states):
        raise ValueError(f"model.ordinary has shape {ordinary.shape}, expected (n_states * n_actions, n_states) = {(n_rows, n_states)}")
    if weights.ndim != 2 or weights.shape[0] != n_rows:
        raise ValueError(f"model.mixture_weights has shape {weights.shape}, expected ({n_rows}, n_mixtures)")
    n_mixtures = weights.shape[1]
    if mixtures.shape != (n_mixtures, n_states):
        raise ValueError(f"model.mixtures has shape {mixtures.shape}, expected (n_mixtures, n_states) = {(n_mixtures, n_states)}")
    terminal = np.asarray(model.terminal_probability)
    if terminal.shape != (n_rows,):
        raise ValueError(f"model.terminal_probability has shape {terminal.shape}, expected ({n_rows},)")
    if hasattr(model, "global_reward") and model.global_reward is not None:
        reward = np.asarray(model.global_reward)
        if reward.shape != (n_rows,):
            raise ValueError(f"model.global_reward has shape {reward.shape}, expected ({n_rows},)")
        _check_real("global_reward", reward)
        if not np.isfinite(reward).all():
            raise ValueError("model.global_reward holds a value that is not finite")
    for name, values in (("ordinary", _entries(ordinary)), ("mixture_weights", _entries(weights)),
                         ("mixtures", _entries(mixtures)), ("terminal_probability", terminal)):
        _check_real(name, values)
        if not np.isfinite(values).all():
            raise ValueError(f"model.{name} holds a value that is not finite")
        if (values < 0).any():
            raise ValueError(f"model.{name} holds a negative probability ({values.min()!r})")
    if (terminal > 1).any():
        raise ValueError(f"model.terminal_probability holds a value above 1 ({terminal.max()!r})")
    mixture_sums = _row_sums(mixtures)
    bad = np.flatnonzero(np.abs(mixture_sums - 1.0) > ROW_SUM_TOLERANCE)
    if len(bad):
        k = bad[0]
        raise ValueError(f"model.mixtures row {k} sums to {mixture_sums[k]!r}, not 1 ({len(bad)} such rows)")
    totals = _row_sums(ordinary) + weights @ mixture_sums + terminal
    bad = np.flatnonzero(np.abs(totals - 1.0) > ROW_SUM_TOLERANCE)
    if len(bad):
        r = bad[0]
        raise ValueError(
            f"row {r} (state {r // n_actions}, action {r % n_actions}): ordinary + mixtures + terminal "
            f"probabilities sum to {totals[r]!r}, not 1 ({len(bad)} such rows)"
        )


def _entries(matrix):
    """The stored entries of a sparse matrix of any format (dok and lil included), or every
    entry of an array."""
    return matrix.tocoo().data if sp.issparse(matrix) else np.asarray(matrix).ravel()


def _check_real(name, values):
    """A ValueError unless ``values`` (an array) holds real numbers (not strings, objects or
    complex numbers, whose parts the solvers would drop)."""
    if values.dtype.kind not in "iuf":
        raise ValueError(f"model.{name} must hold real numbers, got dtype {values.dtype}")


def _row_sums(matrix):
    return np.asarray(matrix.sum(axis=1), dtype=np.float64).ravel()


def _prepared(model):
    """``(ordinary CSR, weights CSR, mixtures CSR-or-array, terminal)`` of a validated model."""
    validate_model(model)
    mixtures = model.mixtures
    mixtures = mixtures.tocsr() if sp.issparse(mixtures) else np.asarray(mixtures, dtype=np.float64)
    return (model.ordinary.tocsr(), model.mixture_weights.tocsr(), mixtures,
            np.asarray(model.terminal_probability, dtype=np.float64))


def _expected_next(ordinary, weights, mixtures, values):
    """``E[V(s') | s, a]`` for every row (0 for termination)."""
    return ordinary @ values + weights @ (mixtures @ values)


# -- value iteration --


def min_steps_policy(model, *, tol=1e-9, max_iterations=100_000):
    """The policy with the fewest expected steps to termination (stochastic shortest path).

    Cost 1 per step, termination absorbs at cost 0. Plain (Jacobi) value iteration from
    ``V = 0``: ``V(s) <- min_a [1 + E V(s')]`` until no value changes by more than
    ``tol`` (an absolute number of steps) in a sweep. Starting from 0 the iterates rise
    monotonically to the optimum. Raises ``ValueError`` if some state cannot reach
    termination under any action (no policy terminates from it), :class:`ConvergenceError`
    after ``max_iterations`` sweeps. ``PlanResult.values`` are the expected steps.
    """
    ordinary, weights, mixtures, terminal = _prepared(model)
    _check_iteration_args(tol, max_iterations)
    n_states, n_actions = model.n_states, model.n_actions
    stuck = _never_terminating(ordinary, weights, mixtures, terminal, n_states, n_actions)
    if len(stuck):
        raise ValueError(f"{len(stuck)} state(s) cannot reach termination under any action (e.g. state {stuck[0]}): "
                         "every policy takes infinitely many steps from them")

    def backup(values):
        return (1.0 + _expected_next(ordinary, weights, mixtures, values)).reshape(n_states, n_actions)

    return _value_iteration(backup, n_states, tol, tol, max_iterations, maximise=False, what="min-steps")


def discounted_policy(model, gamma=0.9, *, tol=1e-9, max_iterations=100_000):
    """The policy maximising the expected discounted sum of ``model.global_reward``.

    Value iteration from ``V = 0``: ``V(s) <- max_a [R(s, a) + gamma * E V(s')]``
    (termination contributes 0 after it) until a sweep changes no value by more than
    ``tol * (1 - gamma) / gamma``, which bounds the distance of the returned values from
    the optimal ones by ``tol``. Raises :class:`ConvergenceError` after ``max_iterations``
    sweeps. ``PlanResult.values`` are the discounted returns.
    """
    ordinary, weights, mixtures, terminal = _prepared(model)
    _check_iteration_args(tol, max_iterations)
    if not _is_real(gamma) or not 0.0 <= gamma < 1.0:
        raise ValueError(f"gamma must be a number in [0, 1), got {gamma!r}")
    if getattr(model, "global_reward", None) is None:
        raise ValueError("model has no global_reward")
    reward = np.asarray(model.global_reward, dtype=np.float64)
    n_states, n_actions = model.n_states, model.n_actions
    threshold = tol * (1.0 - gamma) / gamma if gamma > 0 else np.inf

    def backup(values):
        return (reward + gamma * _expected_next(ordinary, weights, mixtures, values)).reshape(n_states, n_actions)

    return _value_iteration(backup, n_states, threshold, tol, max_iterations, maximise=True, what="discounted")


def _value_iteration(backup, n_states, threshold, tol, max_iterations, *, maximise, what):
    """``V <- best_a backup(V)[s, a]`` from ``V = 0`` until a sweep changes no value by more
    than ``threshold``; the greedy policy of the final values. ``backup(V)`` has shape
    ``(n_states, n_actions)``; ``tol`` and ``what`` only word the error."""
    values = np.zeros(n_states)
    for iteration in range(1, max_iterations + 1):
        q = backup(values)
        new = q.max(axis=1) if maximise else q.min(axis=1)
        change = np.abs(new - values).max()
        values = new
        if change <= threshold:
            break
    else:
        raise ConvergenceError(f"{what} value iteration did not converge to tol={tol} in {max_iterations} sweeps "
                               f"(last change {change:.3g})")
    q = backup(values)
    policy = q.argmax(axis=1) if maximise else q.argmin(axis=1)
    return PlanResult(values=values, policy=policy.astype(np.int64), iterations=iteration)


def _is_real(value):
    """Whether ``value`` is a real number (a Python or numpy one, not a bool)."""
    return isinstance(value, Real) and not isinstance(value, (bool, np.bool_))


def _check_iteration_args(tol, max_iterations):
    if not _is_real(tol) or not 0 < tol < math.inf:
        raise ValueError(f"tol must be a positive finite number, got {tol!r}")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
        raise ValueError(f"max_iterations must be a positive integer, got {max_iterations!r}")


# -- policy evaluation --


def steps_to_termination(model, policy, *, solver="auto"):
    """Expected steps to termination from every state under ``policy``: float64 ``(n_states,)``.

    ``policy``: int ``(n_states,)`` action indices, or float ``(n_states, n_actions)``
    action probabilities (rows summing to 1). The linear system ``T = 1 + P_pi T`` is
    written with one extra unknown per mixture (its expected ``T``), which keeps it as
    sparse as the model. ``solver="direct"`` solves it by sparse LU (exact up to
    rounding); ``"iterative"`` by BiCGSTAB, accepted when the true residual
    ``||b - (I - P_pi) T||`` is at most ``ITERATIVE_RESIDUAL`` (1e-9) times ``||b||``, else
    :class:`ConvergenceError`; ``"auto"`` (default) is direct for an integer policy and
    iterative for a stochastic one (whose LU fills in badly: on the 9,702-state game, 0.05 s
    iterative against about 5 minutes and 1.2 GB direct), falling back to direct where
    BiCGSTAB stalls (it can on small triangular chains). States from which the policy
    does not terminate with probability 1 get ``inf``.
    """
    return _policy_moments(model, policy, second=False, solver=solver)[0]


def steps_moments(model, policy, *, solver="auto"):
    """``(mean, second_moment)`` of the number of steps to termination from every state under
    ``policy`` (see :func:`steps_to_termination`); ``inf`` where the policy may not terminate.
    The variance from a start distribution ``w`` is ``w @ second - (w @ mean) ** 2``."""
    return _policy_moments(model, policy, second=True, solver=solver)


def expected_steps(model, policy, starts=None, *, solver="auto"):
    """Expected steps to termination of ``policy`` from a start drawn uniformly from ``starts``
    (state indices; a state listed twice counts twice), or from a uniformly random state
    when ``starts`` is ``None``. ``inf`` if the policy may not terminate from a start."""
    validate_model(model)  # before reading it (the solve validates again: 12 ms on the pursuit game)
    if starts is not None:
        starts = np.asarray(starts)
        if starts.ndim != 1 or len(starts) == 0 or starts.dtype.kind not in "iu":
            raise ValueError(f"starts must be a non-empty list of state indices, got {starts!r}")
        if (starts < 0).any() or (starts >= model.n_states).any():
            raise ValueError(f"starts holds a state index outside [0, {model.n_states})")
    steps = steps_to_termination(model, policy, solver=solver)
    return float(steps.mean() if starts is None else steps[starts].mean())


def _policy_matrix(policy, n_states, n_actions):
    """CSR ``(n_states, n_states * n_actions)``: row ``s`` the action probabilities of ``s``."""
    policy = np.asarray(policy)
    if policy.shape == (n_states,) and policy.dtype.kind in "iu":
        if (policy < 0).any() or (policy >= n_actions).any():
            raise ValueError(f"policy holds an action outside [0, {n_actions})")
        cols = np.arange(n_states) * n_actions + policy
        return sp.csr_matrix((np.ones(n_states), (np.arange(n_states), cols)), shape=(n_states, n_states * n_actions))
    if policy.shape == (n_states, n_actions) and policy.dtype.kind == "f":
        policy = policy.astype(np.float64)  # checked as it is used: float32 rows summing to 1 may not in float64
        if not np.isfinite(policy).all() or (policy < 0).any():
            raise ValueError("policy probabilities must be finite and non-negative")
        sums = policy.sum(axis=1)
        if np.abs(sums - 1.0).max() > ROW_SUM_TOLERANCE:
            raise ValueError(f"policy probabilities of state {int(np.abs(sums - 1.0).argmax())} do not sum to 1")
        rows, acts = np.nonzero(policy)
        return sp.csr_matrix((policy[rows, acts], (rows, rows * n_actions + acts)), shape=(n_states, n_states * n_actions))
    raise ValueError(f"policy must be integer actions of shape ({n_states},) or float probabilities of shape "
                     f"({n_states}, {n_actions}), got {policy.dtype} {policy.shape}")


def _policy_moments(model, policy, *, second, solver):
    if solver not in ("auto", "direct", "iterative"):
        raise ValueError(f'solver must be "auto", "direct" or "iterative", got {solver!r}')
    ordinary, weights, mixtures, terminal = _prepared(model)
    n_states = model.n_states
    pi = _policy_matrix(policy, n_states, model.n_actions)
    fallback = solver == "auto"  # iterative first for a stochastic policy, direct should BiCGSTAB stall
    if solver == "auto":
        solver = "direct" if np.asarray(policy).dtype.kind in "iu" else "iterative"
    s_pi = (pi @ ordinary).tocsr()
    w_pi = (pi @ weights).tocsr()
    d = sp.csr_matrix(mixtures)
    t_pi = pi @ terminal
    finite = ~_may_not_terminate(s_pi, w_pi, d, t_pi)
    mean = np.full(n_states, np.inf)
    second_moment = np.full(n_states, np.inf) if second else None
    if not finite.any():
        return mean, second_moment
    # Unknowns: T on the finite states, then y_k = sum_s' D[k, s'] T(s') for the mixtures used.
    # A mixture reached from a finite state puts weight on finite states only (else that
    # state could reach an infinite one), and so do its ordinary rows: restricting loses nothing.
    keep = np.flatnonzero(finite)
    used = np.flatnonzero(np.asarray(w_pi[keep].sum(axis=0)).ravel() > 0)
    s_f = s_pi[keep][:, keep]
    w_f = w_pi[keep][:, used]
    d_f = d[used][:, keep]
    # T = 1 + T' gives E T^2 = 1 + 2 E T' + E T'^2 = 2 E T - 1 + E T'^2: the same system.
    second_rhs = (lambda m1: 2.0 * m1 - 1.0) if second else None
    try:
        m1, m2 = (_solve_iterative if solver == "iterative" else _solve_direct)(s_f, w_f, d_f, second_rhs)
    except ConvergenceError:
        if not fallback:
            raise
        m1, m2 = _solve_direct(s_f, w_f, d_f, second_rhs)
    mean[keep] = m1
    if second:
        second_moment[keep] = m2
    return mean, second_moment


def _solve_direct(s_f, w_f, d_f, second_rhs):
    """Sparse LU of ``[[I - S, -W], [-D, I]]``; returns ``(T, T2 or None)`` on the states."""
    n_f, n_u = s_f.shape[0], d_f.shape[0]
    system = sp.bmat([[sp.identity(n_f) - s_f, -w_f], [-d_f, sp.identity(n_u)]], format="csc")
    lu = spla.splu(system)
    m1 = lu.solve(np.concatenate([np.ones(n_f), np.zeros(n_u)]))[:n_f]
    m2 = lu.solve(np.concatenate([second_rhs(m1), np.zeros(n_u)]))[:n_f] if second_rhs else None
    return m1, m2


def _solve_iterative(s_f, w_f, d_f, second_rhs, rtol=1e-12, accept=ITERATIVE_RESIDUAL):
    """BiCGSTAB on ``(I - S - W D) T = b`` (iterating to ``rtol``, accepting a true relative
    residual up to ``accept``); returns ``(T, T2 or None)``."""
    n_f = s_f.shape[0]
    operator = spla.LinearOperator((n_f, n_f), matvec=lambda x: x - s_f @ x - w_f @ (d_f @ x), dtype=np.float64)

    def solve(b):
        x, info = spla.bicgstab(operator, b, rtol=rtol, atol=0.0, maxiter=100 * n_f)
        residual = np.linalg.norm(operator @ x - b)
        if not np.isfinite(x).all() or residual > accept * np.linalg.norm(b):
            raise ConvergenceError(f"BiCGSTAB did not converge (info {info}, relative residual "
                                   f"{residual / np.linalg.norm(b):.3g}); use solver='direct'")
        return x

    m1 = solve(np.ones(n_f))
    return m1, (solve(second_rhs(m1)) if second_rhs else None)


def _graph(s, w, d, t):
    """Adjacency (CSR) of the nodes: the states, the mixtures, then the terminal node (the last)."""
    edges = sp.bmat([[s, w, sp.csr_matrix(np.asarray(t).reshape(-1, 1))], [d, None, None],
                     [None, None, sp.csr_matrix((1, 1))]], format="csr")
    edges.eliminate_zeros()
    return edges


def _may_not_terminate(s_pi, w_pi, d, t_pi):
    """Boolean ``(n_states,)``: states from which the chain ``(s_pi, w_pi, d, t_pi)`` may never terminate.

    Nodes: the states, the mixtures, and one terminal node. A state terminates with
    probability 1 iff it cannot reach a state from which termination is unreachable.
    """
    n_states = s_pi.shape[0]
    edges = _graph(s_pi, w_pi, d, t_pi)
    n = edges.shape[0]
    can_terminate = _reaches(edges, [n - 1], n)
    dead = np.flatnonzero(~can_terminate[:n_states])
    if not len(dead):
        return np.zeros(n_states, dtype=bool)
    return _reaches(edges, dead, n)[:n_states]


def _reaches(edges, targets, n):
    """Boolean ``(n,)``: nodes with a path (possibly empty) to one of ``targets`` in the graph ``edges``."""
    # Breadth-first search on the reversed graph from a virtual node linked to every target.
    reverse = sp.bmat([[edges.T, None], [sp.csr_matrix((np.ones(len(targets)), (np.zeros(len(targets)), targets)),
                                                          shape=(1, n)), sp.csr_matrix((1, 1))]], format="csr")
    order = csgraph.breadth_first_order(reverse, n, directed=True, return_predecessors=False)
    reached = np.zeros(n + 1, dtype=bool)
    reached[order] = True
    return reached[:n]


def _never_terminating(ordinary, weights, mixtures, terminal, n_states, n_actions):
    """State indices from which termination is unreachable under every action."""
    # Merge the actions: state s -> every state/mixture any of its rows reaches.
    merge = sp.csr_matrix((np.ones(n_states * n_actions), (np.repeat(np.arange(n_states), n_actions),
                                                            np.arange(n_states * n_actions))),
                          shape=(n_states, n_states * n_actions))
    s_all = (merge @ (ordinary != 0).astype(np.float64)).tocsr()
    w_all = (merge @ (weights != 0).astype(np.float64)).tocsr()
    t_all = merge @ (terminal > 0).astype(np.float64)
    edges = _graph(s_all, w_all, sp.csr_matrix(mixtures), t_all)
    n = edges.shape[0]
    return np.flatnonzero(~_reaches(edges, [n - 1], n)[:n_states])
