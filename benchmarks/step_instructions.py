"""Instructions per learning step of CoordinationGraphLearners' compiled engine on the
n-predator pursuit game, counted by valgrind's callgrind.

Timings on the project's shared 2-core machines vary by 30% and more between runs, even in
pairs run side by side; an instruction count does not vary at all, so it shows a change of
a few percent that timings cannot. It is not a time: it says nothing of cache misses,
mispredicted branches or dependency chains.

For each ``n`` a child process (this file with ``--child``) builds the learner of
``graph_speed.py`` (the scaling study's configuration, seed 0), trains it with the engine
for ``--warmup`` episodes, then learns ``E`` more; it runs under callgrind once for each of
the two ``--episodes`` ``E``, counting only the instructions run inside compiled code called
from Python (numba's ``call_cfunc``; the interpreter's own instructions vary by tens of
millions from run to run, with the hash seed). The difference of the two counts over the
difference of the two runs' steps is the count per learning step: the construction and the
warmup cancel out. The two runs take the same trajectory as far as the shorter goes (same
seeds), and the steps are printed so that two builds can be checked to have taken the same one.

Valgrind presents this machine's CPU to the program as an older one, and numba keys its
cache on the CPU, so the children compile for the CPU valgrind presents (``NUMBA_CPU_NAME``
and ``NUMBA_CPU_FEATURES``, read under valgrind from llvmlite), once natively before they are
counted; the first run per build and ``n`` pays that compile (1-4 min).

    python benchmarks/step_instructions.py [--n 2 3 4] [--warmup 2000] [--episodes 200 2200] [--json PATH]

Needs valgrind (Debian: ``apt install valgrind``); each counted run takes 1-3 minutes.
"""

import argparse
import os
import pathlib
import re
import subprocess
import sys
import tempfile

from pursuit_bench.machine import machine, write_figures

PRESENTED_CPU = ("import llvmlite.binding as b; b.initialize_native_target(); "
                 "print(b.get_host_cpu_name(), b.get_host_cpu_features().flatten())")


def child(n, warmup, episodes):
    """Train for ``warmup`` episodes, then learn ``episodes`` more; print the latter's steps."""
    from pursuit_env import GroupContexts, coordinating_pairs, predator_prey_v0
    from sparse_learners import CoordinationGraphLearners

    env = predator_prey_v0.parallel_env(n_predators=n)
    learner = CoordinationGraphLearners(env, coordination=coordinating_pairs, context=GroupContexts(n), seed=0)
    learner.learn(env, warmup, backend="compiled")
    steps = int(learner.learn(env, episodes, backend="compiled")["steps"].sum()) if episodes else 0
    print(steps)


def counted(n, warmup, episodes, environment, directory):
    """``(instructions in compiled code, steps)`` of one child run under callgrind."""
    out = pathlib.Path(directory) / f"callgrind.{n}.{episodes}"
    run = subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=call_cfunc*", f"--callgrind-out-file={out}",
                          sys.executable, __file__, "--child", str(n), str(warmup), str(episodes)],
                         env=environment, capture_output=True, text=True, check=True)
    instructions = int(re.search(r"Collected\s*:\s*(\d+)", run.stderr).group(1))
    return instructions, int(run.stdout.split()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[2, 3, 4], help="numbers of predators")
    parser.add_argument("--warmup", type=int, default=2_000)
    parser.add_argument("--episodes", type=int, nargs=2, default=[200, 2_200], metavar=("E1", "E2"))
    parser.add_argument("--json", help="also write the figures to this file")
    parser.add_argument("--child", type=int, nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return child(*args.child)
    if args.episodes[0] >= args.episodes[1]:
        parser.error(f"--episodes: E1 must be below E2, got {args.episodes[0]} and {args.episodes[1]}")
    presented = subprocess.run(["valgrind", "--tool=none", "-q", sys.executable, "-c", PRESENTED_CPU],
                               capture_output=True, text=True, check=True).stdout.split()
    environment = dict(os.environ, NUMBA_CPU_NAME=presented[0], NUMBA_CPU_FEATURES=presented[1])
    print(f"valgrind presents the CPU as {presented[0]}; numba compiles for it")
    print(f"{'n':>2s} {'steps E1':>9s} {'steps E2':>9s} {'instructions / step':>20s}")
    figures = {}
    with tempfile.TemporaryDirectory() as directory:
        for n in args.n:
            subprocess.run([sys.executable, __file__, "--child", str(n), "10", "0"], env=environment, check=True,
                           stdout=subprocess.DEVNULL)  # compiled natively, outside valgrind
            (i1, s1), (i2, s2) = (counted(n, args.warmup, e, environment, directory) for e in args.episodes)
            figures[n] = {"steps": [s1, s2], "instructions": [i1, i2], "instructions_per_step": (i2 - i1) / (s2 - s1)}
            print(f"{n:2d} {s1:9,d} {s2:9,d} {figures[n]['instructions_per_step']:20,.0f}", flush=True)
    if args.json:
        write_figures(args.json, machine(), presented_cpu=presented[0], predators=figures)


if __name__ == "__main__":
    main()
