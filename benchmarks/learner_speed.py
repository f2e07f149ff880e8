"""Learning steps per second of each learner on the pursuit game, generic loop and engine.

Each learner is first trained for ``--warmup`` episodes with the engine (so that episodes
have their typical learned length and the compile time is paid), then timed repeatedly:
``--python-episodes`` episodes through the generic loop (the ParallelEnv API) and
``--engine-episodes`` through the compiled engine, interleaved (python, engine, python,
...) so that the noise of a shared machine hits both alike. A learning step is one
``env.step`` plus one update. Reported: the median steps/s of the repeats and the ratio.
The utile learners' times include their tests (every 100 episodes, in Python, both loops).

    python benchmarks/learner_speed.py [--repeats 5] [--json PATH]
"""

import argparse
import statistics

from pursuit_bench.machine import learning_speed, machine, write_figures
from pursuit_env import close_to_coordinate, predator_prey_v0
from sparse_learners import IndependentLearners, MDPLearners, SparseTabularLearners, UtileCoordinationLearners

LEARNERS = {
    "IL": lambda env: IndependentLearners(env, seed=0),
    "MDP": lambda env: MDPLearners(env, seed=0),
    "sparse": lambda env: SparseTabularLearners(env, coordinated=close_to_coordinate, seed=0),
    # utile coordination at its defaults (coordinates no pursuit state) and with the criterion
    # that learns states (docs/learned-coordination.md); its tests are timed too
    "utile": lambda env: UtileCoordinationLearners(env, seed=0),
    "utile-dep": lambda env: UtileCoordinationLearners(env, seed=0, criterion="dependence", min_gain=5.0),
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=20_000)
    parser.add_argument("--python-episodes", type=int, default=300)
    parser.add_argument("--engine-episodes", type=int, default=20_000)
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args(argv)
    figures = {}
    print(f"{'learner':10s} {'generic steps/s':>16s} {'engine steps/s':>16s} {'ratio':>7s}")
    for name, make in LEARNERS.items():
        env = predator_prey_v0.parallel_env()
        learner = make(env)
        learner.learn(env, args.warmup, backend="compiled")
        generic, compiled = [], []
        for _ in range(args.repeats):
            generic.append(learning_speed(learner, env, args.python_episodes, "python")[0])
            compiled.append(learning_speed(learner, env, args.engine_episodes, "compiled")[0])
        g, c = statistics.median(generic), statistics.median(compiled)
        figures[name] = {"generic_steps_per_s": g, "engine_steps_per_s": c, "generic": generic, "engine": compiled}
        print(f"{name:10s} {g:16,.0f} {c:16,.0f} {c / g:7.1f}")
    if args.json:
        write_figures(args.json, machine(), learners=figures)


if __name__ == "__main__":
    main()
