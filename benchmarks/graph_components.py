"""What the coordination-graph engine decides over on the n-predator pursuit game: the mix
of connected components per decision, which sets its speed (docs/performance.md).

A learner with the scaling study's configuration (``coordinating_pairs``,
``GroupContexts(n)``) is trained ``--warmup`` episodes with the engine, then ``--episodes``
episodes are played with its exploring (Boltzmann) policy through the ParallelEnv. For every
decision the active graph's components are counted by shape (agents, pair rules; a single
agent is ``(1, 1)``, its own rule). Reported: each shape's share of the decisions and the
mean number of joint actions a decision enumerates (the sum over its components of
``5 ** agents``).

    python benchmarks/graph_components.py [--n 4] [--warmup 2000] [--episodes 300]
"""

import argparse
import collections
import itertools

from pursuit_env import GroupContexts, coordinating_pairs, predator_prey_v0
from sparse_learners import CoordinationGraphLearners, graphs


def component_shapes(pairs, n):
    """The sorted ``(agents, rules)`` of each component of the graph of ``pairs`` on ``n`` agents."""
    covered = set(itertools.chain.from_iterable(pairs))
    groups = [tuple(p) for p in pairs] + [(i,) for i in range(n) if i not in covered]
    return tuple(sorted((len(c), sum(set(g) <= set(c) for g in groups)) for c in graphs.components(n, groups)))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=4, help="number of predators")
    parser.add_argument("--warmup", type=int, default=2_000)
    parser.add_argument("--episodes", type=int, default=300)
    args = parser.parse_args(argv)
    env = predator_prey_v0.parallel_env(n_predators=args.n)
    learner = CoordinationGraphLearners(env, coordination=coordinating_pairs, context=GroupContexts(args.n), seed=0)
    learner.learn(env, args.warmup, backend="compiled")
    shapes = collections.Counter()
    for episode in range(args.episodes):
        observations, _ = env.reset(seed=episode)
        while env.agents:
            state = env.state()
            shapes[component_shapes(coordinating_pairs(state), args.n)] += 1
            observations, *_ = env.step(learner.act(observations, state, explore=True))
    decisions = sum(shapes.values())
    print(f"{decisions:,d} decisions; share, components as (agents, rules):")
    for shape, count in shapes.most_common():
        print(f"{count / decisions:6.3f}  {shape}")
    enumerated = sum(count * sum(5**agents for agents, _ in shape) for shape, count in shapes.items())
    print(f"mean joint actions enumerated per decision: {enumerated / decisions:.1f}")


if __name__ == "__main__":
    main()
