"""The paper's experimental protocol (Kok & Vlassis, section 4), one run at a time.

A *run* trains one method from scratch and evaluates its greedy policy at episode 0 and
after every ``eval_every`` training episodes: ``repeats`` episodes from each of the
``starts`` fixed start configurations. The starts are drawn once from the seed and shared
by every run and method. Each run has its own seeds, derived from ``(seed, method, run)``
only, so a run's result does not depend on which worker runs it or in which order.
"""

import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from numbers import Real

import numpy as np

from pursuit_env import PredatorPreyEnv, close_to_coordinate, rules
from pursuit_env.exact import joint_action_table, transition_model
from pursuit_env.policies import manual_policy_table
from sparse_learners import IndependentLearners, MDPLearners, SparseTabularLearners, UtileCoordinationLearners, planning
from sparse_learners.utile import CRITERIA as UTILE_CRITERIA

METHODS = ("IL", "MDP", "sparse", "manual", "optimal", "utile")
DEFAULT_METHODS = METHODS[:5]  # the paper's; utile (learned coordinated states) is opt-in
FIXED_POLICIES = ("manual", "optimal")  # evaluated once, at episode 0: they do not learn
GREEDY_TIES = ("random", "first")
# Fields added after results directories were first written, with the value that every
# protocol.json written before them implies (those runs had no other behaviour).
ADDED_FIELDS = {"greedy_ties": "random", "utile_significance": 0.001, "utile_criterion": "gain", "utile_min_gain": 0.0}
# Stable per-method seed keys: a run's seeds do not change when --methods changes.
_METHOD_KEYS = {"IL": 1, "MDP": 2, "sparse": 3, "manual": 4, "optimal": 5, "utile": 6}


@dataclass(frozen=True)
class Protocol:
    """Everything that determines the results; stored in ``summary.json`` and checked on resume."""

    added_fields = ADDED_FIELDS  # not a field: what an older protocol.json implies (runner.check_out)

    episodes: int = 200_000
    """Training episodes per run."""
    runs: int = 10
    """Independent runs per method."""
    eval_every: int = 500
    """Training episodes between evaluations."""
    starts: int = 100
    """Fixed random start configurations, shared by all runs and methods."""
    repeats: int = 5
    """Greedy episodes from each start per evaluation."""
    methods: tuple = DEFAULT_METHODS
    """Methods to run, among IL, MDP, sparse, manual, optimal, utile."""
    seed: int = 0
    """Root seed of the starts and of every run."""
    eval_cap: int = 1_000
    """Step cap of an evaluation episode (a greedy policy may never capture)."""
    initial_q: float = 0.0
    """Initial value of every table entry (the paper does not say; 0 here)."""
    coordination_distance: int = 2
    """Distance of the sparse learners' coordination predicate (the paper's 2)."""
    relocate_on_collision: bool = True
    """The game's collision rule (``PredatorPreyEnv(relocate_on_collision=...)``; the paper does not say)."""
    greedy_ties: str = "random"
    """How the learners break ties among greedy actions: ``"random"`` or ``"first"`` (the lowest
    index); the paper does not say."""
    utile_significance: float = 0.001
    """The utile learners' test level in (0, 1) (``UtileCoordinationLearners(significance=...)``);
    used only when ``utile`` is among the methods."""
    utile_criterion: str = "gain"
    """The utile learners' test: ``"gain"`` (utile coordination: coordinate where the best joint
    action beats the independent choice) or ``"dependence"`` (where the actions interact)."""
    utile_min_gain: float = 0.0
    """The utile learners' least gain (or residual) worth coordinating for, in reward units (>= 0)."""

    def validate(self):
        for name in ("episodes", "runs", "eval_every", "starts", "repeats", "eval_cap"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be a positive integer, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"--seed must be a non-negative integer, got {self.seed!r}")
        if not isinstance(self.relocate_on_collision, bool):
            raise ValueError(f"--relocate-on-collision must be true or false, got {self.relocate_on_collision!r}")
        if self.greedy_ties not in GREEDY_TIES:
            raise ValueError(f"--greedy-ties must be one of {', '.join(GREEDY_TIES)}, got {self.greedy_ties!r}")
        for name in ("initial_q", "utile_significance", "utile_min_gain"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, Real):  # the CLI's are floats; Python callers'
                raise ValueError(f"--{name.replace('_', '-')} must be a number, got {value!r}")
        if not math.isfinite(self.initial_q):
            raise ValueError(f"--initial-q must be a finite number, got {self.initial_q!r}")
        if not 0.0 < self.utile_significance < 1.0:  # also refuses nan
            raise ValueError(f"--utile-significance must lie in (0, 1), got {self.utile_significance!r}")
        if self.utile_criterion not in UTILE_CRITERIA:
            raise ValueError(f"--utile-criterion must be one of {', '.join(UTILE_CRITERIA)}, got {self.utile_criterion!r}")
        if not 0.0 <= self.utile_min_gain < math.inf:  # also refuses nan
            raise ValueError(f"--utile-min-gain must be a finite number >= 0, got {self.utile_min_gain!r}")
        if self.episodes % self.eval_every:
            raise ValueError(f"--eval-every {self.eval_every} does not divide --episodes {self.episodes}")
        max_cycles = self.make_env().max_cycles
        if self.eval_cap > max_cycles:
            raise ValueError(f"--eval-cap {self.eval_cap} exceeds the game's max_cycles {max_cycles} (the env would"
                             " truncate evaluation episodes first)")
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown or not self.methods:
            raise ValueError(f"unknown method(s) {unknown or self.methods!r}; choose among {', '.join(METHODS)}")
        if len(set(self.methods)) != len(self.methods):
            raise ValueError(f"--methods lists a method twice: {','.join(self.methods)}")

    @property
    def eval_episodes(self):
        """Training episode counts at which the policy is evaluated: 0, eval_every, ..., episodes."""
        return np.arange(0, self.episodes + 1, self.eval_every)

    def make_env(self):
        """The game this protocol plays."""
        return PredatorPreyEnv(relocate_on_collision=self.relocate_on_collision)

    def as_dict(self):
        return {**dataclasses.asdict(self), "methods": list(self.methods)}

    def tasks(self):
        """The ``(method, run)`` pairs :func:`pursuit_bench.runner.run_all` runs, in report order."""
        return [(m, r) for m in self.methods for r in range(self.runs)]

    def run_task(self, method, run_index):
        return run(self, method, run_index)


def start_positions(protocol):
    """The fixed start configurations: a list of ``reset(options=...)`` dicts."""
    rng = np.random.default_rng(np.random.SeedSequence(protocol.seed, spawn_key=(0,)))
    g = PredatorPreyEnv().grid_size
    starts = []
    for _ in range(protocol.starts):
        cells = rules.random_start(rng, g * g)
        names = ("prey", "predator_0", "predator_1")
        starts.append({"positions": {name: (cell % g, cell // g) for name, cell in zip(names, cells)}})
    return starts


@functools.lru_cache(maxsize=2)
def optimal_solution(relocate_on_collision=True):
    """``(model, policy)``: the exact model of the default game (under either collision rule)
    and its fewest-steps policy, once per process."""
    model = transition_model(PredatorPreyEnv(relocate_on_collision=relocate_on_collision))
    return model, planning.min_steps_policy(model).policy


def exact_capture_time(protocol):
    """The optimal policy's exact expected capture time from the protocol's fixed starts."""
    model, policy = optimal_solution(protocol.relocate_on_collision)
    env = protocol.make_env()
    indices = []
    for start in start_positions(protocol):
        env.reset(options=start)
        indices.append(env.state_index(env.state()))
    return planning.expected_steps(model, policy, starts=indices)


def make_learner(method, env, protocol, seed):
    """The method's learner (the fixed policies as fixed joint actions) with the paper's hyperparameters."""
    common = dict(seed=seed, initial_q=protocol.initial_q, greedy_ties=protocol.greedy_ties)
    if method == "IL":
        return IndependentLearners(env, **common)
    if method == "MDP":
        return MDPLearners(env, **common)
    if method == "sparse":
        d = protocol.coordination_distance
        return SparseTabularLearners(env, coordinated=lambda s: close_to_coordinate(s, distance=d), **common)
    if method == "utile":
        return UtileCoordinationLearners(env, criterion=protocol.utile_criterion, significance=protocol.utile_significance,
                                         min_gain=protocol.utile_min_gain, **common)
    if method == "optimal":
        model, policy = optimal_solution(protocol.relocate_on_collision)
        return MDPLearners.from_joint_actions(env, joint_action_table(model, policy), **common)
    return MDPLearners.from_joint_actions(env, manual_policy_table(env), **common)


def learning_curve(learner, env, starts, points, protocol, eval_seed):
    """Train ``learner`` up to each episode count of ``points`` (every ``protocol.eval_every``)
    and evaluate it greedily there; returns ``(capture_time, capped)``: float64 mean steps and
    int64 capped episodes, each ``(len(points),)``."""
    capture_time = np.zeros(len(points))
    capped = np.zeros(len(points), dtype=np.int64)
    for k, episode in enumerate(points):
        if episode > 0:
            learner.learn(env, protocol.eval_every)
        result = learner.evaluate(env, starts=starts, repeats=protocol.repeats, max_steps=protocol.eval_cap,
                                  seed=[eval_seed, k])
        capture_time[k] = result["mean_steps"]
        capped[k] = int((~result["terminated"]).sum())
    return capture_time, capped


def run(protocol, method, run_index):
    """Train and evaluate one run; returns its learning curve.

    Returns ``{"method", "run", "episode": int64 (n_evals,), "capture_time": float64
    (n_evals,) mean evaluation episode length in steps (capped episodes count as
    eval_cap), "capped": int64 (n_evals,) capped episodes, "n_values", "wall_time_s"}``;
    for utile also ``"n_statistics"`` and ``"coordinated_states"``: int64 ``(n, 4)``, the
    learned set at the end of training, as ``env.state()`` gives its states, sorted.
    The fixed policies (manual, optimal) do not learn: they are evaluated once, at episode 0.
    """
    began = time.perf_counter()
    seeds = np.random.SeedSequence(protocol.seed, spawn_key=(_METHOD_KEYS[method], run_index))
    learner_seed, eval_seed = (int(s.generate_state(1)[0]) for s in seeds.spawn(2))
    env = protocol.make_env()
    learner = make_learner(method, env, protocol, learner_seed)
    starts = start_positions(protocol)
    points = protocol.eval_episodes if method not in FIXED_POLICIES else protocol.eval_episodes[:1]
    capture_time, capped = learning_curve(learner, env, starts, points, protocol, eval_seed)
    result = {
        "method": method,
        "run": run_index,
        "episode": np.asarray(points, dtype=np.int64),
        "capture_time": capture_time,
        "capped": capped,
        "n_values": int(learner.n_values),
    }
    if method == "utile":
        width = env.state_space.shape[0]
        learned = [np.asarray(state, dtype=np.int64) for state in learner.coordinated_states()]
        result["n_statistics"] = int(learner.n_statistics)
        result["coordinated_states"] = np.array(learned, dtype=np.int64).reshape(len(learned), width)
    result["wall_time_s"] = time.perf_counter() - began
    return result
