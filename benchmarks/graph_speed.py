"""Learning steps per second of CoordinationGraphLearners on the n-predator pursuit game,
generic loop and compiled engine, per wall second and per CPU second.

For each ``n`` a learner with the scaling study's configuration (pairs from
``pursuit_env.coordinating_pairs``, each group keyed by its own predators' positions
relative to the prey, ``pursuit_env.GroupContexts``) is first trained for ``--warmup``
episodes with the engine (the compile is paid, episodes get their learned length), then
timed ``--repeats`` times, interleaved: ``--python-episodes`` through the generic loop, then
``--engine-episodes`` through the engine, and again. A learning step is one env step plus
one update. Reported: medians of the repeats, per wall-clock second and per CPU second of
the timing thread (``time.thread_time``: on a shared, loaded machine the wall figure
depends on the other jobs, the CPU figure much less), and the engine / generic ratio.

    python benchmarks/graph_speed.py [--n 2 4] [--repeats 5] [--json PATH]
"""

import argparse
import statistics

from pursuit_bench.machine import learning_speed, machine, write_figures
from pursuit_env import GroupContexts, coordinating_pairs, predator_prey_v0
from sparse_learners import CoordinationGraphLearners


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[2, 4], help="numbers of predators")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=2_000)
    parser.add_argument("--python-episodes", type=int, default=100)
    parser.add_argument("--engine-episodes", type=int, default=2_000)
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args(argv)
    figures = {}
    print(f"{'n':>2s} {'values':>10s} {'generic /s':>11s} {'/cpu s':>11s} {'engine /s':>11s} {'/cpu s':>11s}"
          f" {'ratio':>6s} {'mean steps':>10s}")
    for n in args.n:
        env = predator_prey_v0.parallel_env(n_predators=n)
        learner = CoordinationGraphLearners(env, coordination=coordinating_pairs, context=GroupContexts(n), seed=0)
        learner.learn(env, args.warmup, backend="compiled")
        generic, engine = [], []
        for _ in range(args.repeats):
            generic.append(learning_speed(learner, env, args.python_episodes, "python"))
            engine.append(learning_speed(learner, env, args.engine_episodes, "compiled"))
        mean_steps = learner.learn(env, 200, backend="compiled")["steps"].mean()
        g, gc = (statistics.median(x) for x in zip(*generic))
        e, ec = (statistics.median(x) for x in zip(*engine))
        figures[n] = {"values": learner.n_values, "generic_steps_per_s": g, "generic_steps_per_cpu_s": gc,
                      "engine_steps_per_s": e, "engine_steps_per_cpu_s": ec, "generic": generic, "engine": engine,
                      "mean_episode_steps": float(mean_steps)}
        print(f"{n:2d} {learner.n_values:10,d} {g:11,.0f} {gc:11,.0f} {e:11,.0f} {ec:11,.0f} {e / g:6.0f}"
              f" {mean_steps:10,.1f}")
    if args.json:
        write_figures(args.json, machine(), predators=figures)


if __name__ == "__main__":
    main()
