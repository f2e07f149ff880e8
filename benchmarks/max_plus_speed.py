"""Microseconds per call of ``graphs.max_plus_kernel`` called from compiled code, as the engine calls it.

For each number of agents ``n`` (``--n``, default 6 and 8) the component is the complete
pair graph with 5 actions an agent: ``n (n - 1) / 2`` pair factors and ``n`` single-agent
factors, standard-normal tables (seed 0), ``--iterations`` rounds (default 10; a random
complete graph almost never reaches a fixed point, so every round runs). One timed repeat
is a compiled loop of ``--calls`` kernel calls with fresh uniforms, in work arrays
allocated once; repeats alternate between the ``n`` (noise hits them alike) and the report
is the median over ``--repeats`` of the time per call. The compile is paid before timing.

    python benchmarks/max_plus_speed.py [--n 6 8] [--repeats 7] [--calls 2000] [--json PATH]
"""

import argparse
import itertools
import statistics
import time

import numpy as np
from numba import njit

from pursuit_bench.machine import machine, write_figures
from sparse_learners import graphs

N_ACTIONS = 5


@njit(_nrt=False)
def calls(repeat, uniforms, row, action_counts, n_factors, factor_sizes, factor_positions, factor_bases, flat,
          iterations, messages, beliefs, towards, scratch, holders, acts, actions_out):
    """``repeat`` kernel calls, the ``r``-th with the uniforms ``uniforms[r]`` (copied into
    ``row``, as the engine fills its buffers); the sum of the values."""
    n = action_counts.shape[0]
    total = 0.0
    for r in range(repeat):
        for m in range(n):
            row[m] = uniforms[r, m]
        total += graphs.max_plus_kernel(n, action_counts, n_factors, factor_sizes, factor_positions, factor_bases,
                                        flat, row, False, iterations, messages, beliefs, towards, scratch, holders,
                                        acts, actions_out)
    return total


def complete_graph(n, rng):
    """The complete pair graph on ``n`` agents plus each agent's own table: a factor list."""
    factors = [(pair, rng.standard_normal((N_ACTIONS, N_ACTIONS))) for pair in itertools.combinations(range(n), 2)]
    return factors + [((i,), rng.standard_normal(N_ACTIONS)) for i in range(n)]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[6, 8], help="numbers of agents")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--calls", type=int, default=2_000)
    parser.add_argument("--iterations", type=int, default=graphs.MAX_PLUS_ITERATIONS)
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    setups = {}
    for n in args.n:
        factors = complete_graph(n, rng)
        packed = graphs.pack_factors(factors, tuple(range(n)), [N_ACTIONS] * n)
        work = graphs.max_plus_workspace(n, len(factors), 2, N_ACTIONS)
        setups[n] = (packed, len(factors), work, rng.random((args.calls, n)))

    def run(n):
        (counts, sizes, positions, bases, flat), n_factors, work, uniforms = setups[n]
        start = time.perf_counter()
        calls(args.calls, uniforms, np.zeros(n), counts, n_factors, sizes, positions, bases, flat, args.iterations, *work,
              np.zeros(n, dtype=np.int64))
        return (time.perf_counter() - start) / args.calls * 1e6
    for n in args.n:
        run(n)  # compile
    times = {n: [] for n in args.n}
    for _ in range(args.repeats):
        for n in args.n:
            times[n].append(run(n))
    figures = {}
    print(f"{'n':>2s} {'factors':>7s} {'us/call':>8s}")
    for n in args.n:
        median = statistics.median(times[n])
        figures[n] = {"factors": setups[n][1], "median_us_per_call": median, "us_per_call": times[n]}
        print(f"{n:2d} {setups[n][1]:7d} {median:8.2f}")
    if args.json:
        write_figures(args.json, machine(), iterations=args.iterations, n_actions=N_ACTIONS, agents=figures)


if __name__ == "__main__":
    main()
