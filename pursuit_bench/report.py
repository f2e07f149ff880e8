"""Statistics and report files of a reproduction: curves.csv, summary.json, table.md, figure3.png;
with utile among the methods also utile.md and utile_states.png (the learned coordinated states)."""

import csv
import functools
import io
import json
import platform
from importlib import metadata

import numpy as np

from pursuit_env import PredatorPreyEnv, close_to_coordinate
from pursuit_bench.protocol import FIXED_POLICIES, exact_capture_time
from pursuit_bench.runner import write_atomic

# Kok & Vlassis, Table 1 (capture time after 200,000 episodes) and the text of section 4.
PAPER_TABLE1 = {"IL": 16.08, "manual": 14.44, "sparse": 12.70, "MDP": 13.92}
LABELS = {"IL": "Independent learners", "manual": "Manual policy", "sparse": "Sparse Tabular", "MDP": "MDP Learners",
          "optimal": "Optimal policy", "utile": "Utile coordination"}
COLORS = {"IL": "tab:orange", "manual": "tab:gray", "sparse": "tab:blue", "MDP": "tab:green", "optimal": "black",
          "utile": "tab:red"}
BOOTSTRAP_RESAMPLES = 10_000


def bootstrap_ci(values, seed=0, confidence=0.95):
    """Percentile bootstrap interval of the mean over runs; ``values`` has shape ``(n_runs, ...)``.

    Returns ``(low, high)``, each of shape ``values.shape[1:]``.
    """
    values = np.asarray(values, dtype=np.float64)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(values), size=(BOOTSTRAP_RESAMPLES, len(values)))
    means = values[picks].mean(axis=1)
    tail = (1.0 - confidence) / 2 * 100
    return np.percentile(means, tail, axis=0), np.percentile(means, 100 - tail, axis=0)


def converged_episode(episodes, mean_curve, tolerance=0.02):
    """First evaluation episode whose run-mean is within ``tolerance`` (relative) of the final level."""
    final = mean_curve[-1]
    within = np.abs(mean_curve - final) <= tolerance * abs(final)
    return int(episodes[np.argmax(within)])


def mean_run_wall_time(runs):
    """The mean of ``runs``' own wall times in seconds, as they were computed (resumed or not), rounded to 0.01."""
    return round(float(np.mean([r["wall_time_s"] for r in runs])), 2)


def summarize(protocol, results, wall_time_s):
    """The ``summary.json`` dictionary. ``results``: the runs of :func:`pursuit_bench.runner.run_all`."""
    methods, run_times = {}, {}
    for method in protocol.methods:
        runs = [r for r in results if r["method"] == method]
        run_times[method] = mean_run_wall_time(runs)
        curves = np.array([r["capture_time"] for r in runs])
        final = curves[:, -1]
        low, high = bootstrap_ci(final, seed=protocol.seed)
        episodes = runs[0]["episode"]
        methods[method] = {
            "final_capture_time": float(final.mean()),
            "ci95": [float(low), float(high)],
            "n_values": None if method in FIXED_POLICIES else runs[0]["n_values"],
            "converged_episode": converged_episode(episodes, curves.mean(axis=0)) if len(episodes) > 1 else 0,
            "capped_episodes": int(sum(int(r["capped"].sum()) for r in runs)),
            "capped_final_evaluation": int(sum(int(r["capped"][-1]) for r in runs)),
            "paper_capture_time": PAPER_TABLE1.get(method) if protocol.episodes == 200_000 else None,
        }
        if method == "optimal":
            methods[method]["exact_capture_time"] = exact_capture_time(protocol)
        if method == "utile":
            methods[method].update(utile_summary(protocol, runs))
    return {
        "protocol": protocol.as_dict(),
        "versions": _versions(),
        "seed": protocol.seed,
        "wall_time_s": round(wall_time_s, 2),
        "mean_run_wall_time_s": run_times,
        "methods": methods,
    }


@functools.lru_cache(maxsize=4)
def hand_written_states(distance=2):
    """The hand-written coordinated set: every state of the default game (as ``env.state()``
    gives it, a tuple of ints) with ``close_to_coordinate(state, distance)``; 1,248 of 9,702 at 2."""
    env = PredatorPreyEnv()
    states = (env.state_from_index(i) for i in range(env.n_states))
    return frozenset(tuple(int(v) for v in s) for s in states if close_to_coordinate(s, distance=distance))


def overlap(learned, hand):
    """``(precision, recall)`` of the set ``learned`` against ``hand`` (precision ``None`` for an empty set)."""
    both = len(learned & hand)
    return (both / len(learned) if learned else None), both / len(hand)


def utile_summary(protocol, runs):
    """The utile runs' extra ``summary.json`` fields: values and statistics held (means over
    runs, which differ as each run learns its own set) and the learned sets' size and
    precision/recall against :func:`hand_written_states`, per run and as means."""
    hand = hand_written_states(protocol.coordination_distance)
    per_run = []
    for r in runs:
        learned = {tuple(int(v) for v in s) for s in r["coordinated_states"]}
        precision, recall = overlap(learned, hand)
        per_run.append({"run": r["run"], "coordinated_states": len(learned), "precision": precision, "recall": recall,
                        "n_values": r["n_values"], "n_statistics": r["n_statistics"],
                        "final_capture_time": float(r["capture_time"][-1])})
    precisions = [p["precision"] for p in per_run if p["precision"] is not None]
    return {
        "n_values": round(float(np.mean([p["n_values"] for p in per_run]))),
        "n_statistics": round(float(np.mean([p["n_statistics"] for p in per_run]))),
        "coordinated_states": float(np.mean([p["coordinated_states"] for p in per_run])),
        "precision": float(np.mean(precisions)) if precisions else None,
        "recall": float(np.mean([p["recall"] for p in per_run])),
        "hand_written_states": len(hand),
        "runs": per_run,
    }


def _versions():
    versions = {"python": platform.python_version()}
    for package in ("sparse-pursuit", "numpy", "numba", "pettingzoo", "gymnasium"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return versions


def curves_csv(results):
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["method", "run", "episode", "capture_time", "capped"])
    for r in results:
        for episode, capture_time, capped in zip(r["episode"], r["capture_time"], r["capped"]):
            writer.writerow([r["method"], r["run"], int(episode), f"{capture_time:.4f}", int(capped)])
    return buffer.getvalue()


def _share(value):
    return "-" if value is None else f"{value:.2f}"


def table_md(summary):
    """Table 1. With utile among the methods, two more columns: the statistics held (beside the
    values) and the coordinated states (mean count over runs, precision / recall against the
    hand-written set)."""
    protocol = summary["protocol"]
    utile = summary["methods"].get("utile")
    header = ["Method", "Paper", "Ours", "95% CI", "State-action values", "Converged at episode",
              "Capped (last eval / all)"]
    if utile:
        header[5:5] = ["Statistics held"]
        header.append("Coordinated states (precision / recall)")
    lines = [
        f"Capture times after {protocol['episodes']:,} episodes: mean over {protocol['runs']} runs of the last "
        f"evaluation ({protocol['starts']} starts x {protocol['repeats']} greedy episodes each), 95% bootstrap "
        "interval over runs.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for method, m in summary["methods"].items():
        paper = f"{m['paper_capture_time']:.2f}" if m["paper_capture_time"] is not None else "-"
        n_values = f"{m['n_values']:,}" if m["n_values"] is not None else "-"
        if "exact_capture_time" in m:
            paper = f"- (exact: {m['exact_capture_time']:.2f})"
        cells = [LABELS[method], paper, f"{m['final_capture_time']:.2f}", f"[{m['ci95'][0]:.2f}, {m['ci95'][1]:.2f}]",
                 n_values, f"{m['converged_episode']:,}", f"{m['capped_final_evaluation']} / {m['capped_episodes']}"]
        if utile:
            statistics, states = _utile_cells(method, m, utile)
            cells[5:5] = [statistics]
            cells.append(states)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _utile_cells(method, m, utile):
    """The utile columns' cells of one method's row: (statistics held, coordinated states)."""
    if method == "utile":
        return f"{m['n_statistics']:,}", f"{m['coordinated_states']:,.1f} ({_share(m['precision'])} / {_share(m['recall'])})"
    if method == "sparse":
        return "-", f"{utile['hand_written_states']:,} (hand-written)"
    return "-", "-"


def utile_md(summary):
    """``utile.md``: each utile run's learned set against the hand-written one, and the means."""
    protocol, m = summary["protocol"], summary["methods"]["utile"]
    lines = [
        f"Utile coordination after {protocol['episodes']:,} episodes (criterion {protocol['utile_criterion']}, "
        f"significance {protocol['utile_significance']:g}, least gain {protocol['utile_min_gain']:g}): "
        f"the learned coordinated states against the hand-written predicate (close_to_coordinate, distance "
        f"{protocol['coordination_distance']}: {m['hand_written_states']:,} states). Precision: the share of the learned "
        "states that are hand-written ones; recall: the share of the hand-written states learned.",
        "",
        "| Run | Capture time | Coordinated states | Precision | Recall | State-action values | Statistics held |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in m["runs"]:
        lines.append(f"| {r['run']} | {r['final_capture_time']:.2f} | {r['coordinated_states']:,} | "
                     f"{_share(r['precision'])} | {_share(r['recall'])} | {r['n_values']:,} | {r['n_statistics']:,} |")
    lines.append(f"| mean | {m['final_capture_time']:.2f} | {m['coordinated_states']:,.1f} | {_share(m['precision'])} | "
                 f"{_share(m['recall'])} | {m['n_values']:,} | {m['n_statistics']:,} |")
    return "\n".join(lines) + "\n"


def _distance(dx, dy, grid):
    return min(dx, grid - dx) + min(dy, grid - dy)


def coordinated_fractions(states, predicate, grid):
    """``(fraction, count)``: float and int arrays ``(grid + 1, grid + 1)`` indexed by (the
    nearer predator's distance to the prey, the predators' distance to each other), toroidal
    Manhattan distances, over ``states`` (each ``(dx0, dy0, dx1, dy1)``, the predators'
    offsets from the prey as ``env.state()`` gives them); ``fraction`` is nan where no state lies."""
    total = np.zeros((grid + 1, grid + 1), dtype=np.int64)
    hits = np.zeros_like(total)
    for state in states:
        dx0, dy0, dx1, dy1 = (int(v) for v in state)
        to_prey = min(_distance(dx0, dy0, grid), _distance(dx1, dy1, grid))
        apart = _distance((dx0 - dx1) % grid, (dy0 - dy1) % grid, grid)
        total[to_prey, apart] += 1
        hits[to_prey, apart] += bool(predicate(state))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(total > 0, hits / total, np.nan), total


def png_bytes(figure, *, tight=True, **savefig):
    """A matplotlib figure as PNG bytes (laid out tightly unless ``tight=False``), closed afterwards."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    if tight:
        figure.tight_layout()
    figure.savefig(buffer, format="png", **savefig)
    plt.close(figure)
    return buffer.getvalue()


def coordinated_states_png(learned_sets, *, label="learned", distance=2):
    """PNG bytes: where coordinated states lie relative to the prey, the learned sets (a list
    of sets of state tuples; the fraction is averaged over them) beside the hand-written set
    (``close_to_coordinate`` at ``distance``), by :func:`coordinated_fractions`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env = PredatorPreyEnv()
    grid = env.grid_size
    states = [tuple(int(v) for v in env.state_from_index(i)) for i in range(env.n_states)]
    hand = hand_written_states(distance)
    learned = np.mean([coordinated_fractions(states, keys.__contains__, grid)[0] for keys in learned_sets], axis=0)
    size = np.mean([len(keys) for keys in learned_sets])
    runs = f", mean of {len(learned_sets)} runs" if len(learned_sets) > 1 else ""
    panels = [(f"{label} ({size:,.0f} states{runs})", learned),
              (f"hand-written ({len(hand):,} states)", coordinated_fractions(states, hand.__contains__, grid)[0])]
    figure, axes = plt.subplots(1, 2, figsize=(8, 3.6), constrained_layout=True)
    for ax, (title, fraction) in zip(axes, panels):
        image = ax.imshow(fraction, origin="lower", vmin=0, vmax=1, cmap="viridis")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("distance between the predators")
        ax.set_ylabel("nearer predator's distance to the prey")
    figure.colorbar(image, ax=axes, label="fraction of states coordinated")
    return png_bytes(figure, tight=False, dpi=100)


def figure3_png(protocol, results):
    """PNG bytes: mean learning curve and 95% band per method, as the paper's Figure 3."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7, 4.5), dpi=120)
    top = 10.0
    for method in protocol.methods:
        runs = [r for r in results if r["method"] == method]
        curves = np.array([r["capture_time"] for r in runs])
        mean = curves.mean(axis=0)
        if method in FIXED_POLICIES:
            style = "--" if method == "manual" else ":"
            axes.axhline(mean[-1], color=COLORS[method], linestyle=style, label=f"{LABELS[method]} ({mean[-1]:.2f})")
            continue
        episodes = runs[0]["episode"]
        low, high = bootstrap_ci(curves, seed=protocol.seed)
        axes.plot(episodes, mean, color=COLORS[method], linewidth=1.2, label=f"{LABELS[method]} ({mean[-1]:.2f})")
        axes.fill_between(episodes, low, high, color=COLORS[method], alpha=0.25, linewidth=0)
        top = max(top, float(mean[-1]))
    axes.set_ylim(5, max(30.0, 1.8 * top))
    axes.set_xlim(0, protocol.episodes)
    axes.set_xlabel("episode")
    axes.set_ylabel("capture time (steps)")
    axes.set_title(f"Greedy capture time, mean of {protocol.runs} runs (95% bootstrap band)")
    axes.legend(loc="upper right", fontsize=8)
    axes.grid(alpha=0.3)
    return png_bytes(figure)


REPORTS = ("curves.csv", "summary.json", "table.md", "figure3.png", "utile.md", "utile_states.png")


def write_reports(out, protocol, results, wall_time_s):
    """Write the four report files into ``out`` (each atomically), and utile's two when it
    ran (:data:`REPORTS`); returns the summary."""
    summary = summarize(protocol, results, wall_time_s)
    write_atomic(out / "curves.csv", curves_csv(results).encode())
    write_atomic(out / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())
    write_atomic(out / "table.md", table_md(summary).encode())
    write_atomic(out / "figure3.png", figure3_png(protocol, results))
    if "utile" in protocol.methods:
        learned = [{tuple(int(v) for v in s) for s in r["coordinated_states"]} for r in results if r["method"] == "utile"]
        write_atomic(out / "utile.md", utile_md(summary).encode())
        write_atomic(out / "utile_states.png", coordinated_states_png(
            learned, label="learned by utile", distance=protocol.coordination_distance))
    return summary
