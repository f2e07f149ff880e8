"""``pursuit-bench``: reproduce Kok & Vlassis' Figure 3 and Table 1.

    pursuit-bench reproduce [--episodes 200000] [--runs 10] [--eval-every 500] [--starts 100]
                            [--repeats 5] [--eval-cap 1000] [--methods IL,MDP,sparse,manual,optimal]
                            (utile, the learned coordination, is opt-in: --methods ...,utile)
                            [--seed 0] [--out results] [--workers N] [--backend local|ray]
                            [--ray-address A] [--quiet]
    pursuit-bench scaling [--n-predators 2,3,4,6,8] [--methods IL,CG,MDP,manual] [--episodes 20000]
                          [--runs 5] [--mdp-memory-gb 8] [the other options of reproduce] [--out results/scaling]
    pursuit-bench --version
    pursuit-bench sensitivity [same options] [--initial-q 0,-10,10] [--relocate-on-collision true,false]
                              [--greedy-ties random,first] [--utile-significance 0.001,0.01]
                              [--utile-criterion gain,dependence] [--utile-min-gain 0,5]

``scaling`` runs the learners on the n-predator game against n (docs/scaling.md); its defaults
are a shortened protocol that fits 15 minutes on 2 cores, not the paper's.
``sensitivity`` varies one open choice at a time from the default protocol
(the ``--utile-*`` choices only with utile among ``--methods``; by default they are not varied).
"""

import argparse
import signal
import sys
import threading
import time
from importlib import metadata
from pathlib import Path

from pursuit_bench import protocol as protocol_module
from pursuit_bench import report as report_module
from pursuit_bench import scaling as scaling_module
from pursuit_bench.runner import BenchError, check_ours, check_out, check_ray, run_all, write_atomic


class _Formatter(argparse.HelpFormatter):
    def __init__(self, prog):
        super().__init__(prog, max_help_position=38)  # the longest option, --relocate-on-collision, fits its line


class _Parser(argparse.ArgumentParser):
    def __init__(self, **kwargs):
        super().__init__(formatter_class=_Formatter, **kwargs)

    def error(self, message):
        raise BenchError(message)


_MOST = 10**12  # beyond any run's counts, and within the int64 arrays they are kept in


def _positive(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if not 1 <= value <= _MOST:
        raise argparse.ArgumentTypeError(f"expected a positive integer up to 10^12, got {value}")
    return value


def _method_list(known):
    """An argparse type: a comma-separated list of methods among ``known``."""

    def methods_of(text):
        methods = tuple(m.strip() for m in text.split(",") if m.strip())
        unknown = [m for m in methods if m not in known]
        if unknown or not methods:
            raise argparse.ArgumentTypeError(
                f"unknown method(s) {', '.join(unknown) or repr(text)}; choose among {','.join(known)}")
        return methods

    return methods_of


def _directory(text):
    """An argparse type: a directory path, not empty (``Path("")`` is the current directory)."""
    if not text:
        raise argparse.ArgumentTypeError("expected a directory, got an empty path")
    return Path(text)


def _value_list(convert, kind):
    """An argparse type: comma-separated values, each ``convert(value)`` (``kind`` names them)."""

    def values_of(text):
        try:
            return tuple(convert(v) for v in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated {kind}, got {text!r}") from None

    return values_of


_methods = _method_list(protocol_module.METHODS)
_floats = _value_list(float, "numbers")


def _booleans(text):
    values = {"true": True, "false": False}
    try:
        return tuple(values[v.strip().lower()] for v in text.split(","))
    except KeyError:
        raise argparse.ArgumentTypeError(f"expected comma-separated true/false, got {text!r}") from None


def shown(value):
    """``value`` as one types it on the command line: ``0,-10,10`` for a tuple, ``true`` for True."""
    if isinstance(value, tuple):
        return ",".join(shown(v) for v in value)
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _choice_list(choices):
    """An argparse type: a comma-separated list of some of ``choices``, as a tuple."""
    def parse(text):
        values = tuple(v.strip() for v in text.split(","))
        if not all(value in choices for value in values):
            raise argparse.ArgumentTypeError(f"expected comma-separated {' or '.join(choices)}, got {text!r}")
        return values
    return parse


_ties = _choice_list(protocol_module.GREEDY_TIES)
_criteria = _choice_list(protocol_module.UTILE_CRITERIA)


# The open choices `sensitivity` varies: protocol field -> its option.
CHOICES = {
    "initial_q": "--initial-q",
    "relocate_on_collision": "--relocate-on-collision",
    "greedy_ties": "--greedy-ties",
    "utile_significance": "--utile-significance",
    "utile_criterion": "--utile-criterion",
    "utile_min_gain": "--utile-min-gain",
}
UTILE_CHOICES = ("utile_significance", "utile_criterion", "utile_min_gain")  # meaningful only when utile runs


def package_version():
    """The installed distribution's version (the source tree's, when it is not installed)."""
    try:
        return metadata.version("sparse-pursuit")
    except metadata.PackageNotFoundError:
        import pursuit_env

        return pursuit_env.__version__


def _parser():
    parser = _Parser(prog="pursuit-bench", description="Reproduce Kok & Vlassis' pursuit experiments.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    defaults = protocol_module.Protocol()
    for name, help_text in (
        ("reproduce", "the paper's protocol: learning curves (Figure 3) and final capture times (Table 1)"),
        ("sensitivity", "the protocol across the choices the paper leaves open"),
    ):
        command = commands.add_parser(name, help=help_text, description=help_text)

        def option(flag, text, default, default_shown=None, **kwargs):
            """``flag`` with a one-line help that ends in its default, as one would type it."""
            help_text = f"{text} (default: {default_shown or shown(default)})"
            command.add_argument(flag, default=default, help=help_text, **kwargs)

        option("--episodes", "training episodes per run", defaults.episodes, type=_positive, metavar="N")
        option("--runs", "independent runs per method", defaults.runs, type=_positive, metavar="N")
        option("--eval-every", "training episodes between evaluations; divides --episodes", defaults.eval_every,
               type=_positive, metavar="N")
        option("--starts", "fixed random start configurations, shared by every run and method", defaults.starts,
               type=_positive, metavar="N")
        option("--repeats", "greedy episodes from each start per evaluation", defaults.repeats, type=_positive, metavar="N")
        option("--eval-cap", "step cap of an evaluation episode; a capped episode counts as this many steps",
               defaults.eval_cap, type=_positive, metavar="N")
        option("--methods", f"comma-separated methods, among {','.join(protocol_module.METHODS)}", defaults.methods,
               type=_methods, metavar="M,...")
        option("--seed", "root seed of the starts and of every run", defaults.seed, type=int, metavar="N")
        option("--out", "results directory; a rerun with the same arguments resumes it",
               Path("results" if name == "reproduce" else "results/sensitivity"), type=_directory, metavar="DIR")
        option("--workers", "local worker threads", None, "all cores", type=_positive, metavar="N")
        option("--backend", "run the runs in local threads or as Ray tasks", "local", choices=("local", "ray"))
        option("--ray-address", "Ray cluster address", None, "start a local Ray", metavar="ADDRESS")
        option("--quiet", "no progress bar, and no table of each protocol on the terminal", False, "off", action="store_true")
        if name == "sensitivity":
            option("--initial-q", "initial Q-values to compare, comma-separated", (0.0, -10.0, 10.0), type=_floats,
                   metavar="Q,...")
            option("--relocate-on-collision", "collision rules to compare: relocate the colliding predators (true) "
                   "or send them back (false)", (True, False), type=_booleans, metavar="BOOL,...")
            option("--greedy-ties", "greedy tie-breaking rules to compare: random, or first (the lowest action index)",
                   protocol_module.GREEDY_TIES, type=_ties, metavar="RULE,...")
            option("--utile-significance", "utile test levels to compare, comma-separated; needs utile among "
                   "--methods", None, "not varied", type=_floats, metavar="P,...")
            option("--utile-criterion", "utile tests to compare: gain (coordinate where it pays) or dependence "
                   "(where the actions interact); needs utile among --methods", None, "not varied", type=_criteria,
                   metavar="C,...")
            option("--utile-min-gain", "utile least gains worth coordinating for (reward units), comma-separated; "
                   "needs utile among --methods", None, "not varied", type=_floats, metavar="G,...")
    _scaling_parser(commands)
    return parser


_integers = _value_list(int, "integers")
_scaling_methods = _method_list(scaling_module.METHODS)


def _scaling_parser(commands):
    help_text = ("the scaling study on the n-predator game: IL, CG, MDP (where it fits), manual against n; the defaults"
                 " are a SHORTENED protocol (20,000 episodes, 5 runs) that fits 15 minutes on 2 cores; the"
                 " paper's is --episodes 200000 --runs 10 (docs/scaling.md)")
    command = commands.add_parser("scaling", help=help_text, description=help_text)
    defaults = scaling_module.ScalingProtocol()

    def option(flag, text, default, default_shown=None, **kwargs):
        command.add_argument(flag, default=default, help=f"{text} (default: {default_shown or shown(default)})", **kwargs)

    option("--n-predators", "comma-separated numbers of predators",
           defaults.n_predators, type=_integers, metavar="N,...")
    option("--methods", f"comma-separated methods, among {','.join(scaling_module.METHODS)}", defaults.methods,
           type=_scaling_methods, metavar="M,...")
    option("--episodes", "training episodes per run (the paper's: 200000)", defaults.episodes, type=_positive,
           metavar="N")
    option("--runs", "independent runs per method and n (the paper's: 10)", defaults.runs, type=_positive, metavar="N")
    option("--eval-every", "training episodes between evaluations; divides --episodes", defaults.eval_every,
           type=_positive, metavar="N")
    option("--starts", "fixed random start configurations per n", defaults.starts, type=_positive, metavar="N")
    option("--repeats", "greedy episodes from each start per evaluation", defaults.repeats, type=_positive, metavar="N")
    option("--eval-cap", "step cap of an evaluation episode; a capped episode counts as this many steps",
           defaults.eval_cap, type=_positive, metavar="N")
    option("--mdp-memory-gb", "run the MDP learner only where its value table fits in this many GB (a run holds"
           " about twice that, with the table's weights twin)", defaults.mdp_memory_gb,
           type=float, metavar="GB")
    option("--max-cycles", "truncation of a training episode in steps", defaults.max_cycles, type=_positive,
           metavar="N")
    option("--enumeration-limit", "CG: the most joint actions of a component decided exactly; larger ones by max-plus",
           defaults.enumeration_limit, type=_positive, metavar="N")
    option("--seed", "root seed of the starts and of every run", defaults.seed, type=int, metavar="N")
    option("--out", "results directory; a rerun with the same arguments resumes it", Path("results/scaling"),
           type=_directory, metavar="DIR")
    option("--workers", "local worker threads", None, "all cores", type=_positive, metavar="N")
    option("--backend", "run the runs in local threads or as Ray tasks", "local", choices=("local", "ray"))
    option("--ray-address", "Ray cluster address", None, "start a local Ray", metavar="ADDRESS")
    option("--quiet", "no progress bar, and no table on the terminal", False, "off", action="store_true")


def _scaling_protocol(args):
    protocol = scaling_module.ScalingProtocol(
        n_predators=args.n_predators, episodes=args.episodes, runs=args.runs, eval_every=args.eval_every,
        starts=args.starts, repeats=args.repeats, methods=args.methods, seed=args.seed, eval_cap=args.eval_cap,
        mdp_memory_gb=args.mdp_memory_gb, max_cycles=args.max_cycles, enumeration_limit=args.enumeration_limit,
    )
    try:
        protocol.validate()
    except ValueError as error:
        raise BenchError(str(error)) from None
    return protocol


def scaling(args, protocol):
    """Run (or resume) the scaling study into ``args.out``; write its reports; return the summary."""
    began = time.perf_counter()
    results = run_all(protocol, args.out, workers=args.workers, backend=args.backend, ray_address=args.ray_address,
                      quiet=args.quiet)
    summary = scaling_module.write_reports(args.out, protocol, results, time.perf_counter() - began)
    if not args.quiet:
        print((args.out / "scaling.md").read_text(), end="")
        print(f"results in {args.out}/")
    return summary


def _protocol(args, **overrides):
    protocol = protocol_module.Protocol(
        episodes=args.episodes, runs=args.runs, eval_every=args.eval_every, starts=args.starts,
        repeats=args.repeats, methods=args.methods, seed=args.seed, eval_cap=args.eval_cap, **overrides,
    )
    try:
        protocol.validate()
    except ValueError as error:
        raise BenchError(str(error)) from None
    return protocol


def reproduce(args, protocol, out):
    """Run (or resume) one protocol into ``out``; write the reports; return the summary."""
    from pursuit_bench.report import write_reports

    began = time.perf_counter()
    results = run_all(protocol, out, workers=args.workers, backend=args.backend, ray_address=args.ray_address,
                      quiet=args.quiet)
    summary = write_reports(out, protocol, results, time.perf_counter() - began)
    if not args.quiet:
        print((out / "table.md").read_text(), end="")
        print(f"wall time {summary['wall_time_s']:.1f} s; results in {out}/")
    return summary


def sensitivity_variants(args):
    """``{directory name: protocol}``: the default protocol, then one variant per non-default
    value of each open choice (:data:`CHOICES`), the other choices at their defaults."""
    if "utile" not in args.methods:
        for field in UTILE_CHOICES:
            if getattr(args, field) is not None:
                raise BenchError(f"{CHOICES[field]} varies the utile learners: add utile to --methods")
    base = _protocol(args)
    variants = {"default": base}
    for field, option in CHOICES.items():
        listed = set()
        for value in getattr(args, field) or ():  # None: not varied
            variant = _protocol(args, **{field: value})
            name = f"{field}={shown(value)}"
            if name in listed:
                raise BenchError(f"{option} lists {shown(value)} twice (or values that print alike)")
            listed.add(name)
            if variant != base:
                variants[name] = variant
    return variants


def sensitivity(args, variants):
    """Run (or resume) each variant in ``out/<name>``; a table of final capture times, ``sensitivity.md``."""
    from pursuit_bench.report import LABELS

    rows = ["| choice | value | " + " | ".join(LABELS[m] for m in args.methods) + " |",
            "|---|---|" + "---|" * len(args.methods)]
    for name, protocol in variants.items():
        summary = reproduce(args, protocol, args.out / name)
        cells = [f"{summary['methods'][m]['final_capture_time']:.2f}" for m in args.methods]
        choice, _, value = name.partition("=")
        rows.append(f"| {choice} | {value} | " + " | ".join(cells) + " |")
    table = "\n".join(rows) + "\n"
    write_atomic(args.out / "sensitivity.md", table.encode())
    print(table, end="")


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C is: finished runs kept, and those in progress when they finish."""

    exit_status = 143  # 128 + SIGTERM, as the shell reports a process it ended (Ctrl-C's is 130)


def _terminate(signum, frame):
    raise Terminated


def _sigterm_is_ours():
    """Whether SIGTERM may be taken as an interrupt here: in the main thread (the only one that
    sets handlers), where the process has not set SIGTERM to be ignored or handled in C."""
    if threading.current_thread() is not threading.main_thread():
        return False
    current = signal.getsignal(signal.SIGTERM)
    return current is not None and current is not signal.SIG_IGN


def _start_ray(args, sigterm):
    """Connect to Ray (:func:`pursuit_bench.runner.check_ray`); then, if ``sigterm``, SIGTERM as
    :class:`Terminated` again, as ``ray.init`` installs a handler of its own (which dumps a stack)."""
    check_ray(args.ray_address)
    if sigterm:
        signal.signal(signal.SIGTERM, _terminate)


def main(argv=None):
    if not _sigterm_is_ours():
        return _main(argv, False)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _main(argv, True)
    finally:
        signal.signal(signal.SIGTERM, previous)


_NUMBER_LISTS = ("--initial-q", "--utile-significance", "--utile-min-gain")


def _negative_lists_joined(argv):
    """``argv`` with ``--initial-q -10,10`` as ``--initial-q=-10,10``: argparse takes a value
    that starts with ``-`` for an option unless it is one negative number."""
    joined = []
    for token in argv:
        previous = joined[-1] if joined else None
        if previous in _NUMBER_LISTS and isinstance(token, str) and token.startswith("-"):
            try:
                _floats(token)
            except argparse.ArgumentTypeError:
                pass
            else:
                joined[-1] = f"{previous}={token}"
                continue
        joined.append(token)
    return joined


def _main(argv, sigterm):
    try:
        args = _parser().parse_args(_negative_lists_joined(sys.argv[1:] if argv is None else list(argv)))
        # Every argument is checked before anything starts or is written.
        if args.ray_address is not None and args.backend != "ray":
            raise BenchError("--ray-address is the Ray cluster of --backend ray; add --backend ray")
        if args.workers is not None and args.backend == "ray":
            raise BenchError("--workers is the number of local threads; --backend ray runs as many tasks as the"
                             " cluster has cores")
        if args.command == "scaling":
            protocol = _scaling_protocol(args)
            check_out(args.out, protocol, scaling_module.REPORTS)
            check_ours(args.out, scaling_module.REPORTS)
            if args.backend == "ray":
                _start_ray(args, sigterm)
            scaling(args, protocol)
            return 0
        variants = {"": _protocol(args)} if args.command == "reproduce" else sensitivity_variants(args)
        for name, protocol in variants.items():  # every setting's --out before any runs
            check_out(args.out / name, protocol, report_module.REPORTS)
            check_ours(args.out / name, report_module.REPORTS)
        if args.command == "sensitivity" and (args.out / "sensitivity.md").exists() and not (
                args.out / "default" / "protocol.json").exists():  # written only after its default setting
            raise BenchError(f"--out {args.out} holds sensitivity.md but no default/protocol.json of pursuit-bench;"
                             " use a new or empty directory")
        if args.backend == "ray":
            _start_ray(args, sigterm)
        if args.command == "reproduce":
            reproduce(args, variants[""], args.out)
        else:
            sensitivity(args, variants)
    except BenchError as error:
        print(f"pursuit-bench: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as interrupt:
        print("pursuit-bench: interrupted; finished runs are kept, rerun to resume", file=sys.stderr)
        return getattr(interrupt, "exit_status", 130)
    except OSError as error:  # a full disk, say, while results are written: the finished runs are kept
        where = f"{error.filename}: " if error.filename else ""
        print(f"pursuit-bench: error: {where}{error.strerror or error}; finished runs are kept, rerun to resume",
              file=sys.stderr)
        return 1
    except MemoryError:
        print("pursuit-bench: error: out of memory (the tables, or the runs and evaluations the counts ask for;"
              " docs/scaling.md gives each method's table sizes); finished runs are kept, rerun to resume",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
