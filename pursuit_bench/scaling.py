"""The scaling study: independent, coordination-graph and joint learners, and the manual
policy, on the ``n``-predator game, against the number of predators (docs/scaling.md).

Each ``n`` plays :class:`~pursuit_env.env.PredatorPreyEnv` ``(n_predators=n)`` under the
protocol of :mod:`pursuit_bench.protocol` (the paper's hyperparameters, greedy capture
time from fixed random starts, every ``eval_every`` episodes). Methods:

- ``IL``: :class:`~sparse_learners.CoordinationGraphLearners` whose graph is always empty
  (``coordinating_pairs`` at distance -1, which no pair meets), each predator keyed by its
  own position relative to the prey (:class:`~pursuit_env.GroupContexts` with
  ``pairs=False``: the single predators' tables only, 99 contexts each).
- ``CG``: the same learner with the paper's predicate on every pair
  (:func:`~pursuit_env.coordinating_pairs`) and pair contexts.
- ``MDP``: :class:`~sparse_learners.MDPLearners` over the global state, where its table
  fits in ``mdp_memory_gb``; elsewhere a row gives the size it needs.
- ``manual``: the n-predator manual policy (:func:`pursuit_env.policies.manual_policy`).
"""

import dataclasses
import functools
import json
import math
import time
from dataclasses import dataclass

import numpy as np

from pursuit_bench.protocol import learning_curve
from pursuit_env import GroupContexts, PredatorPreyEnv, coordinating_pairs, rules
from pursuit_env.policies import manual_policy
from sparse_learners import CoordinationGraphLearners, MDPLearners, graphs

METHODS = ("IL", "CG", "MDP", "manual")
DEFAULT_N = (2, 3, 4, 6, 8)
_METHOD_KEYS = {"IL": 1, "CG": 2, "MDP": 3, "manual": 4}
_BYTES_PER_VALUE = 8  # float64 tables


def mdp_values(n, grid_size=10):
    """State-action values of the joint learner at ``n`` predators: states x 5**n joint actions."""
    return rules.n_states_of(grid_size, n) * rules.N_ACTIONS**n


@dataclass(frozen=True)
class ScalingProtocol:
    """Everything that determines the scaling study's results; stored in ``protocol.json``."""

    # Not a field: what a protocol.json older than a field implies (runner.check_out); before
    # --enumeration-limit, CG ran at the learner's default.
    added_fields = {"enumeration_limit": graphs.ENUMERATION_LIMIT}

    n_predators: tuple = DEFAULT_N
    """Numbers of predators to study (each >= 2)."""
    episodes: int = 20_000
    """Training episodes per run (the paper's 200,000 is ``--episodes 200000``)."""
    runs: int = 5
    """Independent runs per method and n."""
    eval_every: int = 500
    """Training episodes between evaluations."""
    starts: int = 100
    """Fixed random start configurations per n, shared by every run and method."""
    repeats: int = 5
    """Greedy episodes from each start per evaluation."""
    methods: tuple = METHODS
    """Methods to run, among IL, CG, MDP, manual."""
    seed: int = 0
    """Root seed of the starts and of every run."""
    eval_cap: int = 1_000
    """Step cap of an evaluation episode."""
    mdp_memory_gb: float = 8.0
    """The MDP learner runs only where its float64 table fits in this many GB."""
    max_cycles: int = 1_000
    """Truncation of a training episode (the env's ``max_cycles``; its default is 100,000). An
    own-context IL learns to wait beside the prey (it cannot see whether a partner is there),
    so its episodes would otherwise run to 100,000 steps."""
    enumeration_limit: int = graphs.ENUMERATION_LIMIT
    """CG's ``enumeration_limit``: components with more joint actions are decided by max-plus
    (the learner's default, ``5 ** 6``: exact up to six predators)."""

    def validate(self):
        for name in ("episodes", "runs", "eval_every", "starts", "repeats", "eval_cap", "max_cycles",
                     "enumeration_limit"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be a positive integer, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"--seed must be a non-negative integer, got {self.seed!r}")
        if not self.n_predators or any(isinstance(n, bool) or not isinstance(n, int) or n < 2 for n in self.n_predators):
            raise ValueError(f"--n-predators must list integers >= 2, got {self.n_predators!r}")
        if len(set(self.n_predators)) != len(self.n_predators):
            raise ValueError(f"--n-predators lists a number twice: {self.n_predators!r}")
        for n in self.n_predators:
            try:
                PredatorPreyEnv(n_predators=n)  # the game's own limit (the cells it has)
            except ValueError as error:
                raise ValueError(f"--n-predators {n}: {error}") from None
        if self.episodes % self.eval_every:
            raise ValueError(f"--eval-every {self.eval_every} does not divide --episodes {self.episodes}")
        if self.eval_cap > self.max_cycles:
            raise ValueError(f"--eval-cap {self.eval_cap} exceeds --max-cycles {self.max_cycles} (the env would"
                             " truncate evaluation episodes first)")
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown or not self.methods or len(set(self.methods)) != len(self.methods):
            raise ValueError(f"--methods must list distinct methods among {', '.join(METHODS)}, got {self.methods!r}")
        if not 0.0 < self.mdp_memory_gb < math.inf:
            raise ValueError(f"--mdp-memory-gb must be a positive number, got {self.mdp_memory_gb!r}")

    @property
    def eval_episodes(self):
        return np.arange(0, self.episodes + 1, self.eval_every)

    def as_dict(self):
        return {**dataclasses.asdict(self), "methods": list(self.methods), "n_predators": list(self.n_predators)}

    def mdp_fits(self, n):
        return mdp_values(n) * _BYTES_PER_VALUE <= self.mdp_memory_gb * 1e9

    def cells(self):
        """``(method, n)`` for every method and n the study runs (MDP only where it fits)."""
        return [(m, n) for n in self.n_predators for m in self.methods if m != "MDP" or self.mdp_fits(n)]

    def tasks(self):
        """``("<method>-n<n>", run)`` pairs for :func:`pursuit_bench.runner.run_all`; the manual
        policy does not learn and is evaluated in one run."""
        return [(f"{m}-n{n}", r) for m, n in self.cells() for r in range(1 if m == "manual" else self.runs)]

    def run_task(self, task, run_index):
        method, _, n = task.rpartition("-n")
        return run(self, method, int(n), run_index) | {"method": task}


@functools.lru_cache(maxsize=8)
def start_positions(seed, n, count, grid_size=10):
    """``count`` fixed random starts of the ``n``-predator game: ``reset(options=...)`` dicts."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0, n)))
    cells = np.zeros(n + 1, dtype=np.int64)
    names = ["prey"] + [f"predator_{i}" for i in range(n)]
    starts = []
    for _ in range(count):
        rules.random_start_into(cells, rng, grid_size * grid_size)
        starts.append({"positions": {name: (int(c) % grid_size, int(c) // grid_size) for name, c in zip(names, cells)}})
    return tuple(starts)


def make_learner(method, env, seed, enumeration_limit=graphs.ENUMERATION_LIMIT):
    """The method's learner with the paper's hyperparameters (the learners' defaults)."""
    n = env.n_predators
    if method == "MDP":
        return MDPLearners(env, seed=seed)
    if method == "IL":  # no pair is ever within -1: the empty graph, and tables for the single predators only
        coordinate, context = functools.partial(coordinating_pairs, distance=-1), GroupContexts(n, pairs=False)
    else:
        coordinate, context = coordinating_pairs, GroupContexts(n)
    return CoordinationGraphLearners(env, coordination=coordinate, context=context,
                                     enumeration_limit=enumeration_limit, seed=seed)


def evaluate_manual(env, starts, repeats, max_steps, seed):
    """The manual policy's greedy evaluation: ``(mean steps, capped episodes)``."""
    rng = np.random.default_rng(seed)
    lengths, capped = [], 0
    for start in starts:
        for _ in range(repeats):
            env.reset(seed=int(rng.integers(2**63)), options=start)
            for step in range(1, max_steps + 1):
                actions = manual_policy(env.state(), env.grid_size, env.capture_support)
                _, _, terminations, truncations, _ = env.step(dict(zip(env.agents, actions)))
                if any(terminations.values()) or any(truncations.values()):
                    break
            done = any(terminations.values())
            capped += not done
            lengths.append(step if done else max_steps)
    return float(np.mean(lengths)), capped


def run(protocol, method, n, run_index):
    """Train and evaluate one run of ``method`` at ``n`` predators; the fields of
    :func:`pursuit_bench.protocol.run` plus ``"n_predators"``."""
    began = time.perf_counter()
    seeds = np.random.SeedSequence(protocol.seed, spawn_key=(_METHOD_KEYS[method], n, run_index))
    learner_seed, eval_seed = (int(s.generate_state(1)[0]) for s in seeds.spawn(2))
    env = PredatorPreyEnv(n_predators=n, max_cycles=protocol.max_cycles)
    starts = list(start_positions(protocol.seed, n, protocol.starts))
    if method == "manual":
        mean_steps, capped = evaluate_manual(env, starts, protocol.repeats, protocol.eval_cap, eval_seed)
        points, capture_time, capped, n_values = np.array([0]), np.array([mean_steps]), np.array([capped]), 0
    else:
        learner = make_learner(method, env, learner_seed, protocol.enumeration_limit)
        points = protocol.eval_episodes
        capture_time, capped = learning_curve(learner, env, starts, points, protocol, eval_seed)
        n_values = int(learner.n_values)
    return {
        "method": method,
        "run": run_index,
        "n_predators": n,
        "episode": np.asarray(points, dtype=np.int64),
        "capture_time": capture_time,
        "capped": np.asarray(capped, dtype=np.int64),
        "n_values": int(n_values),
        "wall_time_s": time.perf_counter() - began,
    }


# -- report: scaling.csv, scaling.json, scaling.md, scaling.png --
LABELS = {"IL": "Independent learners", "CG": "Coordination graph", "MDP": "MDP learners", "manual": "Manual policy"}
COLORS = {"IL": "tab:orange", "CG": "tab:blue", "MDP": "tab:green", "manual": "tab:gray"}
# Results only, so that equal arguments write equal bytes; the runs' times are in scaling.json.
CSV_FIELDS = ("method", "n_predators", "runs", "final_capture_time", "ci95_low", "ci95_high", "n_values",
              "table_bytes", "capped_final_evaluation", "status")


def _is_paper_protocol(protocol):
    """200,000 episodes x 10 runs, evaluated as the paper evaluates: every 500 episodes, 5 greedy
    episodes from each of 100 starts; training and evaluation episodes capped at no fewer than
    our default 1,000 steps (the paper caps neither; docs/scaling.md)."""
    return (protocol.episodes, protocol.runs, protocol.eval_every, protocol.starts, protocol.repeats) == (
        200_000, 10, 500, 100, 5) and min(protocol.eval_cap, protocol.max_cycles) >= 1_000


def summarize(protocol, results, wall_time_s):
    """The ``scaling.json`` dictionary: one row per method and n (``results``: the runs of
    :func:`pursuit_bench.runner.run_all`); an MDP row that did not run gives the size it needs."""
    from pursuit_bench.report import _versions, bootstrap_ci, mean_run_wall_time

    rows = []
    for n in protocol.n_predators:
        for method in protocol.methods:
            runs = [r for r in results if r["method"] == f"{method}-n{n}"]
            if not runs:  # MDP where it does not fit
                values = mdp_values(n)
                rows.append({"method": method, "n_predators": n, "runs": 0, "final_capture_time": None,
                             "ci95_low": None, "ci95_high": None, "n_values": values,
                             "table_bytes": values * _BYTES_PER_VALUE, "capped_final_evaluation": None,
                             "mean_run_wall_time_s": None, "status": _mdp_refusal(protocol, n)})
                continue
            final = np.array([r["capture_time"][-1] for r in runs])
            low, high = bootstrap_ci(final, seed=protocol.seed) if len(final) > 1 else (final[0], final[0])
            values = None if method == "manual" else int(runs[0]["n_values"])
            rows.append({
                "method": method, "n_predators": n, "runs": len(runs), "final_capture_time": float(final.mean()),
                "ci95_low": float(low), "ci95_high": float(high), "n_values": values,
                "table_bytes": None if values is None else values * _BYTES_PER_VALUE,
                "capped_final_evaluation": int(sum(int(r["capped"][-1]) for r in runs)),
                "mean_run_wall_time_s": mean_run_wall_time(runs),
                "status": "ran",
            })
    return {"protocol": protocol.as_dict(), "paper_protocol": _is_paper_protocol(protocol),
            "versions": _versions(), "wall_time_s": round(wall_time_s, 2), "rows": rows}


def _mdp_refusal(protocol, n):
    needs, digits = mdp_values(n) * _BYTES_PER_VALUE / 1e9, 3
    while float(f"{needs:.{digits}g}") <= protocol.mdp_memory_gb and digits < 17:  # never "needs 0.941 > 0.941"
        digits += 1
    return f"not run: needs {needs:.{digits}g} GB > {protocol.mdp_memory_gb:g} GB"


def scaling_csv(summary):
    lines = [",".join(CSV_FIELDS)]
    for row in summary["rows"]:
        lines.append(",".join("" if row[f] is None else (f"{row[f]:.4f}" if isinstance(row[f], float) else str(row[f]))
                              for f in CSV_FIELDS))
    return "\n".join(lines) + "\n"


def scaling_md(summary):
    p = summary["protocol"]
    kind = "the paper's protocol" if summary["paper_protocol"] else "a SHORTENED protocol, not the paper's"
    computing = sum(r["mean_run_wall_time_s"] * r["runs"] for r in summary["rows"] if r["runs"])
    head = (f"Scaling study, {kind}: {p['episodes']:,} episodes x {p['runs']} runs, evaluated every "
            f"{p['eval_every']} on {p['starts']} starts x {p['repeats']}; wall time {summary['wall_time_s']:.0f} s"
            f" (this invocation; its runs took {computing:.0f} s, resumed or not).\n\n")
    lines = ["| method | n | final capture time | 95% CI | values held | table | capped (final) | status |",
             "|---|---|---|---|---|---|---|---|"]
    for r in summary["rows"]:
        t = "" if r["final_capture_time"] is None else f"{r['final_capture_time']:.2f}"
        ci = "" if r["ci95_low"] is None or r["runs"] < 2 else f"[{r['ci95_low']:.2f}, {r['ci95_high']:.2f}]"
        values = "" if r["n_values"] is None else f"{r['n_values']:,}"
        size = "" if r["table_bytes"] is None else _bytes(r["table_bytes"])
        capped = "" if r["capped_final_evaluation"] is None else str(r["capped_final_evaluation"])
        lines.append(f"| {r['method']} | {r['n_predators']} | {t} | {ci} | {values} | {size} | {capped} | {r['status']} |")
    return head + "\n".join(lines) + "\n"


def _bytes(count):
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if count >= scale:
            return f"{count / scale:.3g} {unit}"
    return f"{count} B"


def scaling_png(summary):
    """PNG bytes: values held against n (log scale), and final greedy capture time against n
    with 95% bootstrap bands, the manual policy beside."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pursuit_bench.report import png_bytes

    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2), dpi=110)
    for method in summary["protocol"]["methods"]:
        rows = sorted((r for r in summary["rows"] if r["method"] == method), key=lambda r: r["n_predators"])
        if method != "manual":
            ran = [r for r in rows if r["runs"]]
            if ran:  # a method with no point gets no legend entry
                left.plot([r["n_predators"] for r in ran], [r["n_values"] for r in ran], "o-", color=COLORS[method],
                          label=LABELS[method])
            needed = [r for r in rows if not r["runs"]]
            if needed:
                left.plot([r["n_predators"] for r in needed], [r["n_values"] for r in needed], "x:",
                          color=COLORS[method], label=f"{LABELS[method]} (needed, not run)")
        ran = [r for r in rows if r["runs"]]
        if not ran:
            continue
        ns = [r["n_predators"] for r in ran]
        right.plot(ns, [r["final_capture_time"] for r in ran], "o--" if method == "manual" else "o-",
                   color=COLORS[method], label=LABELS[method])
        right.fill_between(ns, [r["ci95_low"] for r in ran], [r["ci95_high"] for r in ran], color=COLORS[method],
                           alpha=0.25, linewidth=0)
    left.set_yscale("log")
    left.set_xlabel("predators n")
    left.set_ylabel("state-action values held")
    left.set_title("Values held")
    right.set_yscale("log")
    right.set_xlabel("predators n")
    right.set_ylabel("final greedy capture time (steps)")
    p = summary["protocol"]
    right.set_title(f"Capture time, {p['episodes']:,} episodes x {p['runs']} runs (95% band)", fontsize=10)
    for axes in (left, right):
        axes.set_xticks(p["n_predators"])
        axes.grid(alpha=0.3)
        if axes.get_legend_handles_labels()[0]:  # a panel may have no line (manual alone has no values)
            axes.legend(fontsize=8)
    return png_bytes(figure)


REPORTS = ("scaling.csv", "scaling.json", "scaling.md", "scaling.png")


def write_reports(out, protocol, results, wall_time_s):
    """Write ``scaling.csv``, ``scaling.json``, ``scaling.md`` and ``scaling.png`` into ``out``
    (each atomically); returns the summary."""
    from pursuit_bench.runner import write_atomic

    summary = summarize(protocol, results, wall_time_s)
    write_atomic(out / "scaling.csv", scaling_csv(summary).encode())
    write_atomic(out / "scaling.json", (json.dumps(summary, indent=2) + "\n").encode())
    write_atomic(out / "scaling.md", scaling_md(summary).encode())
    write_atomic(out / "scaling.png", scaling_png(summary))
    return summary
