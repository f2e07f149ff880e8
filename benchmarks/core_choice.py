"""The paper's three learners against their coordination-graph presets, side by side in one
run: the measurement behind keeping two cores (docs/learners.md, "One core, not two").

Each pair learns the same tables bit for bit (tests/sparse_learners/test_graph_engine.py,
test_graphs_learners.py) on the paper's game; the presets key every rule by the global
state (``GroupContexts(2, whole_state=True)``) and coordinate on
``coordinating_pairs`` at distance -1 (no pair: ``IndependentLearners``), 2 (the paper's
predicate: ``SparseTabularLearners``) and inf (always: ``MDPLearners``). Every learner is
first trained ``--warmup`` episodes with the engine (compile paid, learned episode
lengths), then the six are timed in turn, ``--repeats`` rounds of ``--engine-episodes``
engine episodes each (and ``--python-episodes`` generic-loop episodes, if given), so the
noise of a shared machine hits all alike. Per CPU second of the timing thread
(``time.thread_time``); medians of the rounds, and the median of each round's preset /
dedicated ratio.

    python benchmarks/core_choice.py [--repeats 7] [--warmup 20000] [--engine-episodes 20000]
                                     [--python-episodes 0] [--json PATH]
"""

import argparse
import functools
import math
import statistics

from pursuit_bench.machine import learning_speed, machine, write_figures
from pursuit_env import GroupContexts, close_to_coordinate, coordinating_pairs, predator_prey_v0
from sparse_learners import CoordinationGraphLearners, IndependentLearners, MDPLearners, SparseTabularLearners

DEDICATED = {
    "IL": lambda env: IndependentLearners(env, seed=0),
    "sparse": lambda env: SparseTabularLearners(env, coordinated=close_to_coordinate, seed=0),
    "MDP": lambda env: MDPLearners(env, seed=0),
}
PRESET_DISTANCE = {"IL": -1, "sparse": 2, "MDP": math.inf}


def preset(name, env):
    """The coordination-graph learner that learns ``name``'s tables."""
    return CoordinationGraphLearners(env, coordination=functools.partial(coordinating_pairs,
                                                                         distance=PRESET_DISTANCE[name]),
                                     context=GroupContexts(2, whole_state=True), seed=0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--warmup", type=int, default=20_000)
    parser.add_argument("--engine-episodes", type=int, default=20_000)
    parser.add_argument("--python-episodes", type=int, default=0, help="also time the generic loops (0: no)")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args(argv)
    learners = {}
    for name, make in DEDICATED.items():
        for kind, build in (("dedicated", make), ("graph", functools.partial(preset, name))):
            env = predator_prey_v0.parallel_env()
            learner = build(env)
            learner.learn(env, args.warmup, backend="compiled")
            learners[name, kind] = learner, env
    backends = ["compiled"] + (["python"] * bool(args.python_episodes))
    times = {(name, kind, backend): [] for name, kind in learners for backend in backends}
    for _ in range(args.repeats):
        for backend in backends:
            episodes = args.engine_episodes if backend == "compiled" else args.python_episodes
            for (name, kind), (learner, env) in learners.items():
                times[name, kind, backend].append(learning_speed(learner, env, episodes, backend)[1])
    figures = {}
    print(f"{'learner':8s} {'backend':9s} {'dedicated /cpu s':>17s} {'graph /cpu s':>13s} {'graph/dedicated':>16s}")
    for name in DEDICATED:
        for backend in backends:
            dedicated, graph = times[name, "dedicated", backend], times[name, "graph", backend]
            ratio = statistics.median(g / d for g, d in zip(graph, dedicated))
            figures[f"{name} {backend}"] = {"dedicated": dedicated, "graph": graph, "median_ratio": ratio}
            print(f"{name:8s} {backend:9s} {statistics.median(dedicated):17,.0f} {statistics.median(graph):13,.0f}"
                  f" {ratio:16.2f}")
    if args.json:
        write_figures(args.json, machine(), learners=figures)


if __name__ == "__main__":
    main()
