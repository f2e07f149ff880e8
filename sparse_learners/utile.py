"""Learned coordination: sparse tabular learners that find their coordinated states.

:class:`UtileCoordinationLearners` start as independent learners (no coordinated state)
and, while they learn, make a state coordinated when its statistics pass a test:
``criterion="gain"`` (:func:`coordination_test`, the idea of utile coordination, Kok,
't Hoen, Bakker & Vlassis 2005): the best joint action's mean TD target is significantly
above that of the agents' independent choice; ``criterion="dependence"``
(:func:`dependence_test`): some joint action's mean is significantly off what the agents'
actions predict separately. The tests are this library's (``docs/learned-coordination.md``).
A coordinated state gets joint values, initialised from what was learned there, and is
learned as in :class:`SparseTabularLearners` from then on. The learned set is a product:
:meth:`UtileCoordinationLearners.coordinated_states` returns a :class:`CoordinatedStates`,
which can be saved and passed to ``SparseTabularLearners(env, coordinated=...)``.

Statistics (per uncoordinated state ``s`` and joint action ``a``, rows in the layout of the
individual table ``ind_q``): ``count``, ``mean`` and ``spread`` (the sum of squared
deviations, Welford's algorithm) of ``sum_i y_i - sum_i max_b Q_i(s, b)``, where ``y_i``
is agent ``i``'s target in the update just made (Eq. 3 or 6, so the sum is the target a
joint value would have had, Eq. 5), taken relative to the state's independent value so
that values drifting as they are learned look alike across joint actions. With
``window=W`` the statistics forget exponentially: once ``count`` reaches ``W``, old samples
are down-weighted by ``(W - 1) / W`` per new one.
"""

import json
import math
import zipfile
from numbers import Integral

import numpy as np
from gymnasium import spaces

from sparse_learners import kernels
from sparse_learners.learners import (SHARED_KEYS, TabularLearners, _as_key, _check_count, _check_number,
                                      _state_space, shared_key_encoder)
from sparse_learners.spaces import key_encoder


def _t_tail(t, df):
    """Student's t upper tail ``P(T > t)`` with ``df`` degrees of freedom (``scipy.stats.t.sf``).

    scipy.stats is imported here, on the first test, not with the package: importing it costs
    about half a second, which every ``import sparse_learners`` would otherwise pay.
    """
    from scipy import stats

    return stats.t.sf(t, df)

STATES_FORMAT_VERSION = 1


def pooled_means(count, mean, n_actions):
    """Each agent's pooled mean per own action: list over agents of float ``(n_states,
    n_i)``, its cells' means over all the others' actions weighted by their counts (nan
    where there is no sample)."""
    grid = (count.shape[0],) + tuple(int(k) for k in n_actions)
    weighted, counts = (count * mean).reshape(grid), count.reshape(grid)
    pooled = []
    for i in range(len(n_actions)):
        others = tuple(axis + 1 for axis in range(len(n_actions)) if axis != i)
        total = counts.sum(axis=others)
        with np.errstate(divide="ignore", invalid="ignore"):
            pooled.append(np.where(total > 0, weighted.sum(axis=others) / total, np.nan))
    return pooled


def dependence_test(count, mean, spread, n_actions, *, significance, min_samples, min_gain):
    """Which states' statistics show that the agents' actions interact (the dependence test).

    Same arrays as :func:`coordination_test`. In each state the additive prediction of a
    joint action is ``sum_i pooled_i(a_i) - (n_agents - 1) * grand mean``
    (:func:`pooled_means`); its residual ``mean[a] - prediction`` is tested against the
    state's within-cell variance ``sum spread / (N - K)`` (``N`` samples in ``K`` tried
    joint actions; needs ``N - K >= min_samples``): a two-sided t-test with ``N - K``
    degrees of freedom, ``t = residual / sqrt(variance / count[a])``, for every tried joint
    action, Bonferroni over the ``K``. A state passes if some residual exceeds ``min_gain``
    in size with ``p < significance / K``. One sample of a joint action is enough (a
    collision met once is evidence).

    Returns ``(passed, cell, residual, p)``, arrays of ``(n_states,)``: the joint action of
    the smallest p-value, its residual and p (nan / 1 where nothing could be tested).
    """
    n_states, n_joint = count.shape
    pooled = pooled_means(count, mean, n_actions)
    total = count.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        grand = (count * mean).sum(axis=1) / total
        n_agents = len(n_actions)
        prediction = np.broadcast_to((-(n_agents - 1) * grand).reshape((n_states,) + (1,) * n_agents),
                                     (n_states,) + tuple(int(k) for k in n_actions))
        for i, p in enumerate(pooled):
            shape = [n_states] + [1] * n_agents
            shape[i + 1] = int(n_actions[i])
            prediction = prediction + p.reshape(shape)
        prediction = prediction.reshape(n_states, n_joint)
        tried = count > 0
        cells = tried.sum(axis=1)
        df = total - cells
        testable = df >= min_samples
        variance = np.maximum(spread, 0.0).sum(axis=1) / df
        residual = np.where(tried, mean - prediction, 0.0)
        t = np.abs(residual) / np.sqrt(variance[:, None] / count)
        p_cell = np.ones_like(mean)
        ok = tried & testable[:, None] & (np.abs(residual) > min_gain)
        exact = ok & (variance[:, None] == 0.0)
        noisy = ok & ~exact
        p_cell[exact] = 0.0
        p_cell[noisy] = 2.0 * _t_tail(t[noisy], np.broadcast_to(df[:, None], t.shape)[noisy])
    cell = np.argmin(p_cell, axis=1)
    rows = np.arange(n_states)
    p = p_cell[rows, cell]
    passed = testable & (p < significance / np.maximum(cells, 1))
    return passed, cell, np.where(testable, residual[rows, cell], np.nan), p


def coordination_test(count, mean, spread, n_actions, *, significance, min_samples, min_gain):
    """Which states' statistics show that coordinating pays (the utile test).

    ``count``, ``mean``, ``spread``: float64 ``(n_states, n_joint_actions)``, joint actions
    in the kernels' row-major order over ``n_actions``. In each state:

    - ``independent``: the joint action of each agent's best action by its *pooled*
      mean (over all the others' actions, weighted by the counts: what an independent
      learner estimates from the same samples);
    - ``best``: among the other joint actions with at least ``min_samples`` samples, the
      one of highest mean.

    A state passes if ``independent`` has ``min_samples`` samples too, ``gain =
    mean[best] - mean[independent] > min_gain``, and a one-sided Welch t-test of
    ``mean[best] > mean[independent]`` has a p-value below ``significance /
    (n_joint_actions - 1)`` (Bonferroni: ``best`` is the largest of up to that many
    candidates). Two cells without variance pass on any gain above ``min_gain``.

    Returns ``(passed, best, independent, gain, p)``, arrays of ``(n_states,)`` (``gain``
    -inf and ``p`` 1 where nothing could be tested).
    """
    n_states, n_joint = count.shape
    rows = np.arange(n_states)
    pooled = pooled_means(count, mean, n_actions)
    choice = tuple(np.argmax(np.where(np.isnan(p), -np.inf, p), axis=1) for p in pooled)
    independent = np.ravel_multi_index(choice, tuple(int(k) for k in n_actions))
    enough = count >= min_samples
    candidates = enough.copy()
    candidates[rows, independent] = False
    best = np.argmax(np.where(candidates, mean, -np.inf), axis=1)
    testable = enough[rows, independent] & candidates.any(axis=1)
    gain = np.where(testable, mean[rows, best] - mean[rows, independent], -np.inf)
    p = np.ones(n_states)
    tested = gain > min_gain
    if tested.any():
        b, g = best[tested], independent[tested]
        n_b, n_g = count[tested, b], count[tested, g]
        v_b = np.maximum(spread[tested, b], 0.0) / (n_b - 1.0) / n_b  # squared standard errors
        v_g = np.maximum(spread[tested, g], 0.0) / (n_g - 1.0) / n_g
        se2 = v_b + v_g
        with np.errstate(divide="ignore", invalid="ignore"):
            t = gain[tested] / np.sqrt(se2)
            df = se2**2 / (v_b**2 / (n_b - 1.0) + v_g**2 / (n_g - 1.0))
            p[tested] = np.where(se2 > 0.0, _t_tail(t, np.where(se2 > 0.0, df, 1.0)), 0.0)
    passed = tested & (p < significance / max(n_joint - 1, 1))
    return passed, best, independent, gain, p


CRITERIA = {"gain": coordination_test, "dependence": dependence_test}


class UtileCoordinationLearners(TabularLearners):
    """Sparse tabular Q-learning whose coordinated states are learned (utile coordination).

    Starts with no coordinated state (independent learners). Every ``test_every`` training
    episodes (and whenever :meth:`test_coordination` is called) each uncoordinated state
    whose statistics pass the ``criterion``'s test becomes coordinated; its joint values
    start at ``Q(s, a) = sum_i Q_i(s, a_i)``, except the joint actions with at least
    ``min_samples`` samples, which start at their measured mean TD target.

    Args (besides :class:`TabularLearners`' ``key`` (``"state"`` or ``"observations"``),
    ``alpha``, ``gamma``, ``temperature``, ``initial_q``, ``exploration``, ``epsilon``,
    ``shares``, ``greedy_ties``, ``seed``, ``state_encoder``):
        criterion: ``"gain"`` (:func:`coordination_test`: coordinate where the best joint
            action beats the independent choice, utile coordination) or ``"dependence"``
            (:func:`dependence_test`: coordinate where the actions interact at all).
        significance: the test's level in (0, 1), per state and test, before the
            Bonferroni division (by the number of joint actions compared).
        min_samples: (>= 2) for ``"gain"``, the samples a joint action needs before it takes
            part in a test; for ``"dependence"``, the samples a state needs beyond one per
            joint action tried (the degrees of freedom of its noise estimate).
        min_gain: the least gain (``"gain"``) or residual (``"dependence"``) of the global
            TD target, in reward units (>= 0), worth coordinating for.
        window: ``None`` (every sample counts equally) or the count (>= ``min_samples``)
            at which the statistics start to forget exponentially.
        test_every: training episodes between tests.

    The statistics are kept for uncoordinated states only (``n_statistics``: three numbers
    per uncoordinated state and joint action). Training and ``evaluate`` run in the
    compiled engine where the env offers it (``backend="auto"``), as for the other learners.
    """

    def __init__(self, env, *, criterion="gain", significance=0.001, min_samples=10, min_gain=0.0, window=100,
                 test_every=100, **kwargs):
        if "coordinated" in kwargs:
            raise TypeError("UtileCoordinationLearners learn their coordinated states; they take no coordinated=")
        self._hold_utile(criterion, significance, min_samples, min_gain, window, test_every)
        self._ind_keys = []  # row of the individual table -> state key, for the rows in use
        super().__init__(env, coordinated=_uncoordinated, **kwargs)
        self._state_space = _state_space(env) if self.key == "state" else None  # for decoding the learned states
        self._key_index = {key: i for i, key in enumerate(self._rows)} if self._exact else None
        shape = (len(self._ind_q), self._n_joint_actions)
        self._count, self._mean, self._spread = np.zeros(shape), np.zeros(shape), np.zeros(shape)

    # The test's settings are read-only (they constrain each other, and the statistics were
    # gathered under them); build a new learner, or load one, to change them.
    criterion = property(lambda self: self._criterion, doc='The test: "gain" or "dependence".')
    significance = property(lambda self: self._significance, doc="The test's level, before Bonferroni.")
    min_samples = property(lambda self: self._min_samples, doc="Samples a joint action (or state) needs.")
    min_gain = property(lambda self: self._min_gain, doc="Least gain or residual worth coordinating for.")
    window = property(lambda self: self._window, doc="None, or the count at which statistics start forgetting.")
    test_every = property(lambda self: self._test_every, doc="Training episodes between tests.")

    def _hold_utile(self, criterion, significance, min_samples, min_gain, window, test_every):
        """Check and hold the test's settings (the constructor's and a loaded archive's)."""
        _check_utile(criterion, significance, min_samples, min_gain, window, test_every)
        self._criterion, self._significance, self._min_samples = criterion, float(significance), int(min_samples)
        self._min_gain, self._window = float(min_gain), None if window is None else int(window)
        self._test_every = int(test_every)

    # -- representation --
    @property
    def n_statistics(self):
        """Number of statistics held: count, mean and spread per uncoordinated state and joint action."""
        return 3 * self._n_ind_rows * self._n_joint_actions

    def statistics(self, observations, state):
        """The statistics held for a situation (copies), or ``None`` if it is coordinated:
        ``{"count", "mean", "variance"}``, arrays of shape ``(|A_1|, ..., |A_n|)`` over the
        joint actions (``mean``: of the global TD target relative to ``sum_i max_b Q_i(s,
        b)``; ``count`` is a weight once ``window`` is reached; ``variance`` nan below 2)."""
        self._check_agents(observations)
        rows = np.empty(len(self.agents), dtype=np.int64)
        with self._rows_removed_on_error():
            coordinated, row = self._situation(observations, state, rows)
        if coordinated:
            return None
        shape = tuple(self.n_actions)
        count = self._count[row].copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            variance = np.where(count >= 2, self._spread[row] / (count - 1.0), np.nan)
        return {"count": count.reshape(shape), "mean": self._mean[row].reshape(shape).copy(),
                "variance": variance.reshape(shape)}

    def _add_state(self, key, state):
        coordinated, row = super()._add_state(key, state)
        self._ind_keys.append(key)  # every new state starts uncoordinated
        return coordinated, row

    def _rows_removed(self, n_ind):
        del self._ind_keys[n_ind:]

    def _grow(self):
        super()._grow()
        if len(self._ind_q) > len(self._count):
            extra = np.zeros((len(self._ind_q) - len(self._count), self._n_joint_actions))
            self._count, self._mean, self._spread = (np.concatenate([a, extra]) for a in
                                                     (self._count, self._mean, self._spread))

    def _updated(self, coordinated, row, actions):
        if not coordinated:
            kernels.record(self._count, self._mean, self._spread, row, actions, self.n_actions, self._scratch,
                           self._ind_flat, 0 if self.window is None else self.window)

    def _engine_statistics(self):
        return True, (self._count, self._mean, self._spread), 0 if self.window is None else self.window

    # -- the learned set --
    def coordinated_states(self):
        """The states made coordinated so far, as a :class:`CoordinatedStates` predicate."""
        return CoordinatedStates([key for key, (c, _) in self._rows.items() if c], self._state_space,
                                 self._encode_state, key=self.key, custom_keys=self._custom_keys)

    def test_coordination(self):
        """Test every uncoordinated state now (see :func:`coordination_test`) and coordinate
        those that pass; returns their keys (tuples of ints), in row order.

        A state's outcome depends on its own statistics and the test's settings only, so a
        state that failed the last test and whose statistics have not changed since fails
        again: only the others are computed (:meth:`_rows_to_test`)."""
        n = self._n_ind_rows
        if n == 0:
            return []
        rows = self._rows_to_test(n)
        passed = CRITERIA[self.criterion](self._count[rows], self._mean[rows], self._spread[rows], self.n_actions,
                                          significance=self.significance, min_samples=self.min_samples,
                                          min_gain=self.min_gain)[0]
        keys = [self._ind_keys[r] for r in rows[passed]]
        for key in keys:
            self._coordinate(key)
        n = self._n_ind_rows
        self._last_test = (self._test_settings(), self._count[:n].copy(), self._mean[:n].copy(),
                           self._spread[:n].copy())
        return keys

    def _test_settings(self):
        return self.criterion, self.significance, self.min_samples, self.min_gain

    def _rows_to_test(self, n):
        """The individual rows (int64, ascending) whose outcome may differ from the last test's:
        every row in use if there was none (or it had other settings), else those whose
        count, mean or spread changed since (rows are in use after the last test's
        promotions, so a row moved by one is compared where it went)."""
        last = getattr(self, "_last_test", None)  # absent in a loaded learner: test all
        if last is None or last[0] != self._test_settings():
            return np.arange(n)
        m = min(n, len(last[1]))
        unchanged = np.zeros(n, dtype=np.bool_)
        unchanged[:m] = ((self._count[:m] == last[1][:m]) & (self._mean[:m] == last[2][:m])
                         & (self._spread[:m] == last[3][:m])).all(axis=1)
        return np.flatnonzero(~unchanged)

    def _coordinate(self, key):
        """Move state ``key`` from the individual table to a new joint row (values kept, see
        the class docstring); the last individual row takes its place, so the rows in use
        stay ``0 .. n_ind_rows - 1`` as in every other learner."""
        _, row = self._rows[key]
        joint_row = self._n_joint_rows
        self._n_joint_rows += 1
        self._grow()
        n_agents = len(self.agents)
        joint = np.zeros(tuple(self.n_actions))
        for i, k in enumerate(self.n_actions):
            shape = [1] * n_agents
            shape[i] = int(k)
            joint = joint + self._ind_q[row, i, :k].reshape(shape)
        joint = joint.ravel()
        measured = self._count[row] >= self.min_samples
        joint[measured] = self._mean[row, measured] + sum(
            self._ind_q[row, i, :k].max() for i, k in enumerate(self.n_actions))
        self._joint_q[joint_row] = joint
        kernels.refresh_weights(self._joint_q[joint_row : joint_row + 1], self._joint_w[joint_row : joint_row + 1],
                                self.temperature)
        last = self._n_ind_rows - 1
        if row != last:
            moved = self._ind_keys[last]
            self._copy_row(last, row)
            self._ind_keys[row] = moved
            self._rows[moved] = (False, row)
            if self._exact:
                self._index_row[self._key_index[moved]] = row
        self._ind_keys.pop()
        self._clear_row(last)
        self._n_ind_rows -= 1
        self._rows[key] = (True, joint_row)
        if self._exact:
            self._index_coordinated[self._key_index[key]] = True
            self._index_row[self._key_index[key]] = joint_row

    def _flat_rows(self, row):
        n_agents = len(self.agents)
        return slice(row * n_agents, (row + 1) * n_agents)

    def _copy_row(self, source, target):
        self._ind_q[target] = self._ind_q[source]
        self._ind_w[self._flat_rows(target)] = self._ind_w[self._flat_rows(source)]
        for table in (self._count, self._mean, self._spread):
            table[target] = table[source]

    def _clear_row(self, row):
        """A free row as a new state expects it: values at ``initial_q``, no samples."""
        self._ind_q[row] = self.initial_q
        kernels.refresh_weights(self._ind_flat[self._flat_rows(row)], self._ind_w[self._flat_rows(row)],
                                self.temperature)
        for table in (self._count, self._mean, self._spread):
            table[row] = 0.0

    # -- training --
    def learn(self, env, episodes, *, callback=None, backend="auto"):
        """Train for ``episodes`` episodes, testing every ``test_every`` episodes (counted
        over all calls, from the first); otherwise as :meth:`TabularLearners.learn`
        (``backend`` ``"compiled"``, ``"python"`` or ``"auto"``). Both loops run in chunks
        that end where a test is due; the compiled engine records the statistics inside
        its loop (:func:`sparse_learners.kernels.record`, the kernel the generic loop
        calls), and the test runs in Python between chunks, so both give the same tables,
        statistics and learned set from the same seed."""
        _check_count("episodes", episodes)
        parts = []
        while episodes > 0:
            chunk = min(episodes, self.test_every - self.episodes_trained % self.test_every)
            parts.append(super().learn(env, chunk, callback=callback, backend=backend))
            episodes -= chunk
            if self.episodes_trained % self.test_every == 0:
                self.test_coordination()
        return {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}

    # -- persistence --
    def _archive(self, meta, arrays):
        meta["utile"] = {"criterion": self.criterion, "significance": self.significance,
                         "min_samples": self.min_samples,
                         "min_gain": self.min_gain, "window": self.window, "test_every": self.test_every}
        n = self._n_ind_rows
        arrays.update(utile_count=self._count[:n], utile_mean=self._mean[:n], utile_spread=self._spread[:n])

    @classmethod
    def load(cls, path, *, state_encoder=None, env=None):
        """Read a learner written by :meth:`save` (``ValueError`` on a bad file). ``env``
        (optional) gives the state space that :meth:`coordinated_states` decodes states
        with; a learner built with a ``state_encoder`` needs the same again."""
        learner = super().load(path, coordinated=_uncoordinated, state_encoder=state_encoder)
        learner._state_space = _state_space(env) if env is not None and learner.key == "state" else None
        return learner

    def _restore(self, meta, arrays, coordinated, state_encoder=None, observation_encoders=None):
        super()._restore(meta, arrays, coordinated, state_encoder, observation_encoders)
        h = meta["utile"]
        self._hold_utile(h["criterion"], h["significance"], h["min_samples"], h["min_gain"], h["window"],
                         h["test_every"])
        self._ind_keys = [None] * self._n_ind_rows
        for key, (c, row) in self._rows.items():
            if not c:
                self._ind_keys[row] = key
        if None in self._ind_keys:
            raise ValueError("the individual rows in use are not 0 .. n - 1")
        self._key_index = {key: i for i, key in enumerate(self._rows)} if self._exact else None
        shape = (self._n_ind_rows, self._n_joint_actions)
        self._count, self._mean, self._spread = (np.array(arrays[f"utile_{name}"], dtype=np.float64)
                                                 for name in ("count", "mean", "spread"))
        if any(a.shape != shape for a in (self._count, self._mean, self._spread)):
            raise ValueError("statistics shapes do not match the stored states")


class CoordinatedStates:
    """A set of global states, and the predicate ``state -> bool`` that tests membership.

    Pass it as ``SparseTabularLearners(env, coordinated=states)`` (with the learner's
    ``key``, which the set records: ``"state"`` or ``"observations"``). States are held as keys
    (tuples of ints: what the learner's key encoder makes of ``env.state()``, or of the tuple
    of observations with ``key="observations"``). Iterating
    yields the states in key order, decoded for ``Discrete`` (an int) and ``MultiDiscrete``
    (an int64 array of the space's shape) state spaces, else as keys; keys of a custom
    ``state_encoder`` (``custom_keys``, by default whether one is given) are not states and are
    yielded as keys. With such a space, keys that are no state of it are a ``ValueError``.
    """

    def __init__(self, keys, state_space=None, state_encoder=None, *, key="state", custom_keys=None):
        if key not in SHARED_KEYS:
            raise ValueError(f"key must be one of {list(SHARED_KEYS)}, got {key!r}")
        self.key = key
        self._keys = frozenset(tuple(int(v) for v in k) for k in keys)
        self.custom_keys = state_encoder is not None if custom_keys is None else bool(custom_keys)
        self._space = None if self.custom_keys else state_space
        unfit = _keys_unfit(self._keys, self._space) if key == "state" else None
        if unfit is not None:
            raise ValueError(unfit)
        if state_encoder is not None:
            self._encode = state_encoder
        elif state_space is not None:
            self._encode = key_encoder(state_space, "state")
        else:
            self._encode = _as_key

    def __call__(self, state):
        return self._encode(state) in self._keys

    def __contains__(self, state):
        return self(state)

    def __len__(self):
        return len(self._keys)

    def keys(self):
        """The keys, sorted."""
        return sorted(self._keys)

    def __iter__(self):
        for key in self.keys():
            if isinstance(self._space, spaces.Discrete):
                yield key[0]
            elif isinstance(self._space, spaces.MultiDiscrete):
                yield np.array(key, dtype=np.int64).reshape(self._space.shape)
            else:
                yield key

    def __repr__(self):
        return f"CoordinatedStates({len(self)} states)"

    def save(self, path):
        """Write the keys to a numpy ``.npz`` archive."""
        keys = self.keys()
        width = len(keys[0]) if keys else 0
        if any(len(k) != width for k in keys):
            raise ValueError("keys of different lengths cannot be saved as one array")
        meta = {"format_version": STATES_FORMAT_VERSION, "class": type(self).__name__, "key": self.key,
                "custom_keys": self.custom_keys}
        with open(path, "wb") as f:
            np.savez(f, meta=np.array(json.dumps(meta)), keys=np.array(keys, dtype=np.int64).reshape(len(keys), width))

    @classmethod
    def load(cls, path, env=None, *, state_encoder=None):
        """Read a set written by :meth:`save`; ``env`` gives the state space (for the
        predicate's encoding and the decoded states), or for a set of ``key="observations"``
        the agents' observation spaces. ``ValueError`` on a bad file, on keys that are no states
        of ``env``'s state space, and on a set of a custom ``state_encoder`` loaded without one."""
        try:
            with np.load(path, allow_pickle=False) as archive:
                meta = json.loads(str(archive["meta"]))
                keys = np.array(archive["keys"])
        except (OSError, ValueError, KeyError, TypeError, AttributeError, json.JSONDecodeError, EOFError,
                zipfile.BadZipFile) as error:
            raise ValueError(f"{path}: not a readable coordinated-states archive ({error})") from error
        if not isinstance(meta, dict) or meta.get("class") != cls.__name__ or (
                meta.get("format_version") != STATES_FORMAT_VERSION):
            raise ValueError(f"{path}: not a {cls.__name__} archive of format {STATES_FORMAT_VERSION}")
        if keys.ndim != 2 or keys.dtype.kind not in "iu":
            raise ValueError(f"{path}: keys must be a 2-D integer array, got {keys.dtype} {keys.shape}")
        key = meta.get("key", "state")  # archives from before the key was recorded hold states
        if key not in SHARED_KEYS:
            raise ValueError(f"{path}: unknown key {key!r}")
        custom = bool(meta.get("custom_keys", False))
        if custom and state_encoder is None:
            raise ValueError(f"{path}: saved with a custom state_encoder; pass the same to load()")
        space = None
        if env is not None and key == "state":
            space = _state_space(env)
        elif env is not None and state_encoder is None:
            state_encoder = shared_key_encoder(env, key, list(env.possible_agents))
        try:
            return cls([tuple(k) for k in keys.tolist()], space, state_encoder, key=key, custom_keys=custom)
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from error


def _keys_unfit(keys, space):
    """Why ``keys`` (tuples of ints) are not all states of a ``Discrete`` or ``MultiDiscrete``
    ``space``, or None (also for other spaces, whose keys this does not decode)."""
    if not keys or not isinstance(space, (spaces.Discrete, spaces.MultiDiscrete)):
        return None
    low = np.ravel(space.start).astype(np.int64)
    high = low + np.ravel(space.n if isinstance(space, spaces.Discrete) else space.nvec).astype(np.int64)
    widths = sorted({len(k) for k in keys})
    if widths != [low.size]:
        return f"keys of {widths} values, but a state of {space} has {low.size}"
    array = np.array(sorted(keys), dtype=np.int64)
    outside = ~((array >= low) & (array < high)).all(axis=1)
    if outside.any():
        return f"key {tuple(int(v) for v in array[outside.argmax()])} is no state of {space}"
    return None


def _uncoordinated(state):
    """New states start uncoordinated."""
    return False


def _check_utile(criterion, significance, min_samples, min_gain, window, test_every):
    if not isinstance(criterion, str) or criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {sorted(CRITERIA)}, got {criterion!r}")
    _check_number("significance", significance, 0.0, 1.0, low_open=True, high_open=True)
    if isinstance(min_samples, bool) or not isinstance(min_samples, Integral) or min_samples < 2:
        raise ValueError(f"min_samples must be an integer >= 2, got {min_samples!r}")
    _check_number("min_gain", min_gain, 0.0, math.inf, high_open=True)
    if window is not None and (isinstance(window, bool) or not isinstance(window, Integral) or window < min_samples):
        raise ValueError(f"window must be None or an integer >= min_samples ({min_samples}), got {window!r}")
    _check_count("test_every", test_every)
