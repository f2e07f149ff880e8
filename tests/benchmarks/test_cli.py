"""``pursuit-bench`` end to end at a small scale: the report files, bad input, the console script, sensitivity."""

import json
import re
import socket
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

import pursuit_env

from bench_helpers import (
    ALL_METHODS,
    CSV_HEADER,
    EPISODES,
    EVAL_EVERY,
    PNG_SIGNATURE,
    REPEATS,
    REPORT_FILES,
    RUNS,
    SMALL,
    STARTS,
    bench,
    curve_lines,
    load_npz,
    one_error_line,
    read_curves,
    snapshot,
)
from pursuit_bench import report
from pursuit_bench import cli as cli_module
from pursuit_bench.cli import main
from pursuit_bench.protocol import Protocol

N_VALUES = {"IL": 97_020, "MDP": 242_550, "sparse": 115_740, "manual": None, "optimal": None}
EVAL_CAP = Protocol().eval_cap
SMALL_PROTOCOL = Protocol(episodes=EPISODES, eval_every=EVAL_EVERY, runs=RUNS, starts=STARTS, repeats=REPEATS)


def _evaluation_episodes(method):
    return [0] if method in ("manual", "optimal") else list(range(0, EPISODES + 1, EVAL_EVERY))


def _summary(out):
    return json.loads((Path(out) / "summary.json").read_text())


# -- the report files ------------------------------------------------------------------------------------------


def test_reproduce_writes_the_four_reports_and_one_file_per_run(baseline_dir):
    for name in REPORT_FILES:
        assert (baseline_dir / name).is_file() and (baseline_dir / name).stat().st_size > 0, name
    assert sorted(p.name for p in (baseline_dir / "runs").iterdir()) == sorted(
        f"{m}-{r}.npz" for m in ALL_METHODS for r in range(RUNS)
    )
    assert json.loads((baseline_dir / "protocol.json").read_text()) == SMALL_PROTOCOL.as_dict()
    # No temporary file of the atomic writes (nor the writability probe) is left behind.
    assert [p for p in baseline_dir.rglob(".*")] == []


def test_result_files_are_readable_by_everyone(baseline_dir):
    """Atomic writes go through mkstemp (mode 0600); the results still get the umask's mode."""
    for path in [*baseline_dir.glob("*.*"), *(baseline_dir / "runs").iterdir()]:
        assert path.stat().st_mode & 0o044 == 0o044, path


def test_curves_csv_has_the_header_and_one_row_per_method_run_and_evaluation(baseline_dir):
    header, rows = read_curves(baseline_dir)
    assert header == CSV_HEADER
    expected = [(m, r, e) for m in ALL_METHODS for r in range(RUNS) for e in _evaluation_episodes(m)]
    assert [(row["method"], row["run"], row["episode"]) for row in rows] == expected
    n_episodes = STARTS * REPEATS
    for row in rows:
        assert 1 <= row["capture_time"] <= EVAL_CAP
        assert 0 <= row["capped"] <= n_episodes
        if row["capped"] == n_episodes:
            assert row["capture_time"] == EVAL_CAP  # capped episodes count as eval_cap steps
        # A mean of n_episodes integer step counts: written exactly with 4 decimals.
        assert abs(row["capture_time"] * n_episodes - round(row["capture_time"] * n_episodes)) < 1e-6


def test_summary_json_schema_and_statistics_recomputed_from_the_csv(baseline_dir):
    summary = _summary(baseline_dir)
    assert {"protocol", "versions", "seed", "wall_time_s", "methods"} <= set(summary)
    assert summary["protocol"] == SMALL_PROTOCOL.as_dict()
    assert summary["seed"] == 0
    assert isinstance(summary["wall_time_s"], (int, float)) and summary["wall_time_s"] >= 0
    assert list(summary["mean_run_wall_time_s"]) == list(ALL_METHODS)
    for method, seconds in summary["mean_run_wall_time_s"].items():
        runs = [load_npz(baseline_dir / "runs" / f"{method}-{r}.npz") for r in range(RUNS)]
        assert seconds == round(float(np.mean([run["wall_time_s"] for run in runs])), 2)
    for package in ("python", "numpy", "numba"):
        assert isinstance(summary["versions"][package], str)
    assert list(summary["methods"]) == list(ALL_METHODS)

    _, rows = read_curves(baseline_dir)
    for method in ALL_METHODS:
        m = summary["methods"][method]
        assert {"final_capture_time", "ci95", "n_values", "converged_episode", "capped_episodes"} <= set(m)
        mine = [row for row in rows if row["method"] == method]
        episodes = _evaluation_episodes(method)
        curves = np.array([[row["capture_time"] for row in mine if row["run"] == r] for r in range(RUNS)])
        assert curves.shape == (RUNS, len(episodes))
        final = curves[:, -1].mean()
        assert m["final_capture_time"] == pytest.approx(final, abs=1e-4)
        low, high = m["ci95"]
        assert low <= m["final_capture_time"] <= high
        # Two runs: the bootstrap means are a, (a+b)/2 or b, so the 95% interval is [min, max].
        assert (low, high) == pytest.approx((curves[:, -1].min(), curves[:, -1].max()), abs=1e-4)
        assert m["n_values"] == N_VALUES[method]
        mean_curve = curves.mean(axis=0)
        within = [e for e, v in zip(episodes, mean_curve) if abs(v - mean_curve[-1]) <= 0.02 * mean_curve[-1]]
        assert m["converged_episode"] == within[0]
        assert m["capped_episodes"] == sum(row["capped"] for row in mine)
        assert m["capped_final_evaluation"] == sum(row["capped"] for row in mine if row["episode"] == episodes[-1])
        assert m["paper_capture_time"] is None  # not the paper's 200,000 episodes


def _table_rows(text):
    """The data rows of table.md as lists of cell strings."""
    lines = text.splitlines()
    start = lines.index("| Method | Paper | Ours | 95% CI | State-action values | Converged at episode | Capped (last eval / all) |")
    assert lines[start + 1] == "|---|---|---|---|---|---|---|"
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[start + 2 :] if line]


def test_table_md_has_the_paper_column_beside_ours(baseline_dir):
    text = (baseline_dir / "table.md").read_text()
    assert text.startswith(
        f"Capture times after {EPISODES:,} episodes: mean over {RUNS} runs of the last evaluation "
        f"({STARTS} starts x {REPEATS} greedy episodes each), 95% bootstrap interval over runs."
    )
    summary = _summary(baseline_dir)
    rows = _table_rows(text)
    assert [row[0] for row in rows] == [report.LABELS[m] for m in ALL_METHODS]
    for method, row in zip(ALL_METHODS, rows):
        m = summary["methods"][method]
        if method == "optimal":  # beside ours: its exact expectation from the same starts
            assert row[1] == f"- (exact: {m['exact_capture_time']:.2f})"
        else:
            assert row[1] == "-"  # the paper's numbers are for 200,000 episodes only
        assert row[2] == f"{m['final_capture_time']:.2f}"
        assert row[3] == f"[{m['ci95'][0]:.2f}, {m['ci95'][1]:.2f}]"
        assert row[4] == (f"{N_VALUES[method]:,}" if N_VALUES[method] else "-")
        assert row[5] == f"{m['converged_episode']:,}"
        assert row[6] == f"{m['capped_final_evaluation']} / {m['capped_episodes']}"


def _synthetic_results(protocol, finals):
    """Runs whose curves fall linearly from 30 to ``finals[method][run]``."""
    results = []
    for method in protocol.methods:
        episodes = protocol.eval_episodes if method not in ("manual", "optimal") else protocol.eval_episodes[:1]
        for run, final in enumerate(finals[method]):
            results.append({
                "method": method, "run": run, "episode": episodes,
                "capture_time": np.linspace(30.0, final, len(episodes)) if len(episodes) > 1 else np.array([final]),
                "capped": np.zeros(len(episodes), dtype=np.int64), "n_values": N_VALUES[method] or 0,
                "wall_time_s": 0.0,
            })
    return results


@pytest.mark.parametrize("episodes, shown", [(200_000, True), (400_000, False), (200, False)])
def test_paper_numbers_appear_only_for_the_papers_200000_episodes(episodes, shown):
    protocol = Protocol(episodes=episodes, eval_every=episodes // 2, runs=2, methods=("IL", "MDP", "sparse", "manual"))
    finals = {"IL": [16.0, 17.0], "MDP": [14.0, 14.0], "sparse": [12.0, 14.0], "manual": [14.5, 14.5]}
    summary = report.summarize(protocol, _synthetic_results(protocol, finals), 1.234)
    rows = {row[0]: row for row in _table_rows(report.table_md(summary))}
    paper = {"IL": "16.08", "MDP": "13.92", "sparse": "12.70", "manual": "14.44"}
    for method in protocol.methods:
        assert summary["methods"][method]["paper_capture_time"] == (report.PAPER_TABLE1[method] if shown else None)
        assert rows[report.LABELS[method]][1] == (paper[method] if shown else "-")
    # Hand-computed: curves 30 -> final at episodes 0, e/2, e; final level = mean of the finals.
    sparse = summary["methods"]["sparse"]
    assert sparse["final_capture_time"] == 13.0
    assert sparse["ci95"] == [12.0, 14.0]
    assert sparse["converged_episode"] == episodes  # the mid-point 21.5 is far from 13
    assert summary["methods"]["MDP"]["ci95"] == [14.0, 14.0]
    assert summary["methods"]["manual"]["converged_episode"] == 0
    assert summary["methods"]["manual"]["n_values"] is None
    assert summary["wall_time_s"] == 1.23
    assert rows["Sparse Tabular"][2:4] == ["13.00", "[12.00, 14.00]"]


def test_optimal_exact_capture_time_is_the_planner_expectation_over_the_starts(baseline_dir):
    from pursuit_bench.protocol import optimal_solution, start_positions
    from pursuit_env import rules
    from sparse_learners import planning

    model, policy = optimal_solution()
    g = 10
    indices = []  # from the positions by the rule function, not through env.reset as the report does
    for start in start_positions(SMALL_PROTOCOL):
        cells = [y * g + x for x, y in (start["positions"][k] for k in ("prey", "predator_0", "predator_1"))]
        indices.append(rules.state_index(*cells, g))
    optimal = _summary(baseline_dir)["methods"]["optimal"]
    assert optimal["exact_capture_time"] == planning.expected_steps(model, policy, starts=indices)


def test_figure3_png_is_a_valid_png(baseline_dir):
    data = (baseline_dir / "figure3.png").read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    import matplotlib.image

    image = matplotlib.image.imread(baseline_dir / "figure3.png")
    assert image.shape == (540, 840, 4)  # 7 x 4.5 inches at 120 dpi, RGBA
    assert np.ptp(image[..., :3]) > 0  # not a blank canvas


# -- bad input -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--methods", "IL,foo"], "foo"),
        (["--methods", "IL,IL"], "twice"),
        (["--episodes", "0"], "--episodes"),
        (["--runs", "-1"], "--runs"),
        (["--starts", "0"], "--starts"),
        (["--repeats", "0"], "--repeats"),
        (["--eval-cap", "0"], "--eval-cap"),
        (["--workers", "0"], "--workers"),
        (["--episodes", "abc"], "--episodes"),
        (["--episodes", "1000", "--eval-every", "300"], "--eval-every 300 does not divide --episodes 1000"),
        (["--seed", "-1"], "--seed"),
        (["--backend", "dask"], "--backend"),
        (["--no-such-option"], "--no-such-option"),
        # beyond the game's own truncation, every capped episode would count 100,000 steps, not the cap
        (["--eval-cap", "200000"], "--eval-cap 200000 exceeds the game's max_cycles 100000"),
        (["--ray-address", "127.0.0.1:1"], "--ray-address is the Ray cluster of --backend ray; add --backend ray"),
        (["--backend", "ray", "--workers", "2"], "--workers is the number of local threads"),  # before Ray starts
        (["--episodes", str(10**19), "--eval-every", str(10**18)], "expected a positive integer up to 10^12"),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_bad_input_is_one_error_line_exit_2_and_nothing_written(tmp_path, capsys, extra, needle):
    out = tmp_path / "out"
    assert bench("reproduce", *SMALL, "--out", out, *extra) == 2
    captured = capsys.readouterr()
    assert needle in one_error_line(captured.err)
    assert captured.out == ""
    assert not out.exists()


@pytest.mark.parametrize("values, needle", [("0,x", "--initial-q"), ("0,inf", "--initial-q"), ("nan", "--initial-q"),
                                            ("5,5", "--initial-q lists 5 twice"),
                                            ("0,0", "--initial-q lists 0 twice"),  # the default, twice
                                            ("0.1234561,0.1234562", "--initial-q lists 0.123456 twice")])
def test_bad_initial_q_is_refused_before_anything_runs(tmp_path, capsys, values, needle):
    out = tmp_path / "out"
    assert bench("sensitivity", *SMALL, "--methods", "manual", "--initial-q", values, "--out", out) == 2
    assert needle in one_error_line(capsys.readouterr().err)
    assert not out.exists()


def test_an_empty_out_is_not_the_current_directory(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for command in ("reproduce", "sensitivity"):
        assert bench(command, *SMALL, "--methods", "manual", "--out", "") == 2
        assert "--out: expected a directory, got an empty path" in one_error_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_runs_directory_is_one_line_before_any_run(tmp_path, capsys, monkeypatch):
    import tempfile

    from pursuit_bench import protocol as protocol_module

    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    real = tempfile.NamedTemporaryFile

    def refusing_runs(*args, dir=None, **kwargs):  # as an immutable runs/ (chattr +i) refuses even root
        if dir is not None and Path(dir) == out / "runs":
            raise PermissionError(13, "Permission denied")
        return real(*args, dir=dir, **kwargs)

    monkeypatch.setattr(tempfile, "NamedTemporaryFile", refusing_runs)
    monkeypatch.setattr(protocol_module, "run", lambda *a: pytest.fail("a run started"))
    assert bench("reproduce", *SMALL, "--methods", "manual", "--out", out) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"--out {out}: not writable (Permission denied)" in line


def test_no_command_is_an_error(capsys):
    assert bench(quiet=False) == 2
    assert "command" in one_error_line(capsys.readouterr().err)


def test_out_that_cannot_be_created_under_a_file(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("not a directory\n")
    out = afile / "out"
    assert bench("reproduce", *SMALL, "--methods", "manual", "--out", out) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"--out {out}" in line and "not writable" in line
    assert afile.read_text() == "not a directory\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_out_that_is_a_file(tmp_path, capsys):
    out = tmp_path / "results"
    out.write_text("x")
    assert bench("reproduce", *SMALL, "--methods", "manual", "--out", out) == 2
    assert "exists and is not a directory" in one_error_line(capsys.readouterr().err)
    assert out.read_text() == "x"


@pytest.mark.skipif(not hasattr(__import__("os"), "geteuid") or __import__("os").geteuid() == 0,
                    reason="root writes into read-only directories")
def test_out_inside_a_read_only_directory(tmp_path, capsys):
    parent = tmp_path / "readonly"
    parent.mkdir()
    parent.chmod(0o500)
    try:
        out = parent / "out"
        assert bench("reproduce", *SMALL, "--methods", "manual", "--out", out) == 2
        assert "not writable" in one_error_line(capsys.readouterr().err)
        assert list(parent.iterdir()) == []
    finally:
        parent.chmod(0o700)


def test_ray_backend_without_ray(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    out = tmp_path / "out"
    assert bench("reproduce", *SMALL, "--backend", "ray", "--out", out) == 2
    assert "needs Ray" in one_error_line(capsys.readouterr().err)
    assert not out.exists()


@pytest.mark.parametrize("command", ["reproduce", "scaling"])
def test_ray_is_not_started_for_an_out_that_is_refused(tmp_path, capsys, monkeypatch, command):
    ray = pytest.importorskip("ray")
    started = []
    monkeypatch.setattr(ray, "init", lambda *args, **kwargs: started.append(1))
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    out = tmp_path / "a file"
    out.write_text("")
    assert bench(command, *SMALL, "--backend", "ray", "--out", out) == 2
    assert "exists and is not a directory" in one_error_line(capsys.readouterr().err)
    assert started == []


@pytest.fixture
def closed_port():
    """A local port that refuses connections: bound but not listening, and held for the test,
    so that no other process (a Ray cluster another test worker starts) can take it."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        yield s.getsockname()[1]


def test_ray_backend_with_an_unreachable_address(tmp_path, capsys, closed_port):
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        pytest.skip("Ray is already initialized in this process")
    out = tmp_path / "out"
    address = f"127.0.0.1:{closed_port}"
    assert bench("reproduce", *SMALL, "--backend", "ray", "--ray-address", address, "--out", out) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"--ray-address {address}: cannot connect to Ray" in line
    assert not out.exists()
    assert not ray.is_initialized()


def test_ray_init_failure_is_reported_in_one_line(tmp_path, capsys, monkeypatch):
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        pytest.skip("Ray is already initialized in this process")

    def refuse(*args, **kwargs):
        raise ConnectionError("Could not find any running Ray instance.")

    monkeypatch.setattr(ray, "init", refuse)
    out = tmp_path / "out"
    assert bench("reproduce", *SMALL, "--backend", "ray", "--ray-address", "auto", "--out", out) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "--ray-address auto: cannot connect to Ray (ConnectionError: Could not find any running Ray" in line
    assert not out.exists()


# -- help and version ------------------------------------------------------------------------------------------

# Every option of each command and its default as one would type it.
REPRODUCE_DEFAULTS = {
    "--episodes": "200000", "--runs": "10", "--eval-every": "500", "--starts": "100", "--repeats": "5",
    "--eval-cap": "1000", "--methods": "IL,MDP,sparse,manual,optimal", "--seed": "0", "--out": "results",
    "--workers": "all cores", "--backend": "local", "--ray-address": "start a local Ray", "--quiet": "off",
}
SENSITIVITY_DEFAULTS = {**REPRODUCE_DEFAULTS, "--out": "results/sensitivity", "--initial-q": "0,-10,10",
                        "--relocate-on-collision": "true,false", "--greedy-ties": "random,first",
                        "--utile-significance": "not varied", "--utile-criterion": "not varied",
                        "--utile-min-gain": "not varied"}
SCALING_DEFAULTS = {
    "--n-predators": "2,3,4,6,8", "--methods": "IL,CG,MDP,manual", "--episodes": "20000", "--runs": "5",
    "--eval-every": "500", "--starts": "100", "--repeats": "5", "--eval-cap": "1000", "--mdp-memory-gb": "8",
    "--max-cycles": "1000", "--enumeration-limit": "15625", "--seed": "0", "--out": "results/scaling",
    "--workers": "all cores", "--backend": "local", "--ray-address": "start a local Ray", "--quiet": "off",
}


def _help(capsys, monkeypatch, *argv):
    monkeypatch.setenv("COLUMNS", "1000")  # argparse wraps at the terminal's width
    with pytest.raises(SystemExit) as exit_:
        main(list(argv))
    assert exit_.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("command, defaults", [("reproduce", REPRODUCE_DEFAULTS),
                                               ("sensitivity", SENSITIVITY_DEFAULTS), ("scaling", SCALING_DEFAULTS)])
def test_every_option_has_a_one_line_help_that_ends_in_its_default(capsys, monkeypatch, command, defaults):
    text = _help(capsys, monkeypatch, command, "--help")
    found = {}
    option_lines = [line for line in text.splitlines() if line.startswith("  --")]
    for line in option_lines:
        option = re.match(r"^  (--[a-z-]+)(?: [^ ]+)? +(\S.*) \(default: ([^()]+)\)$", line)
        if option:
            flag, description, default = option.groups()
            assert len(description.split()) >= 2, line  # a description, not a word
            found[flag] = default
    assert len(found) == len(option_lines), option_lines  # every option line has its default
    assert found == defaults  # each option once, its default as typed (no Python repr of a tuple)


def test_version_prints_the_distributions_version(capsys, monkeypatch):
    version = _help(capsys, monkeypatch, "--version")
    assert version == f"pursuit-bench {metadata.version('sparse-pursuit')}\n"
    assert metadata.version("sparse-pursuit") == pursuit_env.__version__


def test_version_of_a_source_tree_that_is_not_installed(monkeypatch):
    def not_installed(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(cli_module.metadata, "version", not_installed)
    assert cli_module.package_version() == pursuit_env.__version__


# -- the console script ----------------------------------------------------------------------------------------


def _console_script():
    script = Path(sys.executable).parent / "pursuit-bench"
    if not script.exists():
        pytest.skip(f"no console script at {script}")
    return script


@pytest.mark.parametrize("command, option", [("reproduce", "--ray-address"), ("sensitivity", "--initial-q")])
def test_console_script_help(command, option):
    done = subprocess.run([_console_script(), command, "--help"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    for text in ("--episodes", "--runs", "--eval-every", "--starts", "--repeats", "--methods", "--seed", "--out",
                 "--workers", "--backend", "--quiet", option, "(default: "):
        assert text in done.stdout


def test_console_script_version():
    done = subprocess.run([_console_script(), "--version"], capture_output=True, text=True, timeout=120)
    assert (done.returncode, done.stdout, done.stderr) == (0, f"pursuit-bench {pursuit_env.__version__}\n", "")


def test_console_script_bad_input_has_exactly_one_stderr_line(tmp_path):
    out = tmp_path / "out"
    done = subprocess.run([_console_script(), "reproduce", "--episodes", "0", "--out", out],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "--episodes" in one_error_line(done.stderr)
    assert done.stdout == ""
    assert not out.exists()


@pytest.mark.parametrize("first, second, status", [("SIGTERM", "SIGTERM", 143), ("SIGINT", "SIGINT", 130)])
def test_a_second_interrupt_stops_at_once_without_the_runs_in_progress(tmp_path, first, second, status):
    """The console script, interrupted once while runs are in progress, waits for them; a
    second interrupt ends it at once (those runs lost, the finished ones kept)."""
    import signal
    import time

    out = tmp_path / "out"
    child = subprocess.Popen([_console_script(), "reproduce", "--episodes", "400000", "--eval-every", "200000",
                              "--runs", "6", "--starts", "5", "--repeats", "1", "--methods", "IL,sparse",
                              "--workers", "2", "--out", out, "--quiet"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not (out / "runs").is_dir() or not any(p.suffix == ".npz" for p in (out / "runs").iterdir()):
            assert time.monotonic() < deadline and child.poll() is None, "no run finished"
            time.sleep(0.05)
        child.send_signal(getattr(signal, first))
        time.sleep(0.5)  # the first is taken: the runs in progress (seconds each) are waited for
        child.send_signal(getattr(signal, second))
        _, err = child.communicate(timeout=60)
    finally:
        child.kill()
    assert child.returncode == status
    assert "interrupted; keeping the" in err and "stopped; the runs in progress are lost" in err
    kept = [p.name for p in (out / "runs").iterdir()]
    assert kept and all(name.endswith(".npz") and not name.startswith(".") for name in kept)
    assert len(kept) < 12


# -- sensitivity -----------------------------------------------------------------------------------------------


def test_sensitivity_varies_one_choice_at_a_time_with_one_directory_per_setting(tmp_path, baseline_dir):
    out = tmp_path / "sens"
    assert bench("sensitivity", *SMALL, "--methods", "sparse", "--initial-q", "0,-5",
                 "--relocate-on-collision", "true,false", "--greedy-ties", "random,first", "--out", out) == 0
    names = ["default", "initial_q=-5", "relocate_on_collision=false", "greedy_ties=first"]
    assert sorted(p.name for p in out.iterdir()) == sorted(names + ["sensitivity.md"])
    finals = {}
    for name, q, relocate, ties in zip(names, (0.0, -5.0, 0.0, 0.0), (True, True, False, True),
                                       ("random", "random", "random", "first")):
        setting = out / name
        for report_file in REPORT_FILES:
            assert (setting / report_file).is_file()
        assert sorted(p.name for p in (setting / "runs").iterdir()) == [f"sparse-{r}.npz" for r in range(RUNS)]
        protocol = json.loads((setting / "protocol.json").read_text())
        assert (protocol["initial_q"], protocol["relocate_on_collision"], protocol["greedy_ties"]) == (q, relocate, ties)
        assert protocol["methods"] == ["sparse"]
        finals[name] = _summary(setting)["methods"]["sparse"]["final_capture_time"]
    assert (out / "sensitivity.md").read_text().splitlines() == [
        "| choice | value | Sparse Tabular |",
        "|---|---|---|",
        f"| default |  | {finals['default']:.2f} |",
        f"| initial_q | -5 | {finals['initial_q=-5']:.2f} |",
        f"| relocate_on_collision | false | {finals['relocate_on_collision=false']:.2f} |",
        f"| greedy_ties | first | {finals['greedy_ties=first']:.2f} |",
    ]
    # The default setting is the default protocol: the same curves as the baseline's sparse runs.
    assert curve_lines(out / "default") == curve_lines(baseline_dir, {"sparse"})
    for name in names[1:]:
        assert curve_lines(out / name) != curve_lines(out / "default")


def test_sensitivity_refuses_a_sensitivity_md_it_did_not_write_and_resumes_into_its_own(tmp_path, capsys):
    out = tmp_path / "sens"
    out.mkdir()
    (out / "sensitivity.md").write_text("my notes")
    argv = ("sensitivity", *SMALL, "--methods", "manual", "--initial-q", "5", "--out", out)
    assert bench(*argv) == 2
    assert "holds sensitivity.md but no default/protocol.json" in one_error_line(capsys.readouterr().err)
    assert sorted(p.name for p in out.iterdir()) == ["sensitivity.md"] and (out / "sensitivity.md").read_text() == (
        "my notes")
    (out / "sensitivity.md").unlink()
    assert bench(*argv) == 0
    table = (out / "sensitivity.md").read_bytes()
    assert bench(*argv) == 0  # its own: resumed, the same table
    assert (out / "sensitivity.md").read_bytes() == table


def test_a_setting_whose_out_is_a_file_is_refused_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "sens"
    out.mkdir()
    (out / "initial_q=5").write_text("not a directory")
    assert bench("sensitivity", *SMALL, "--methods", "manual", "--initial-q", "5", "--out", out) == 2
    assert "initial_q=5: exists and is not a directory" in one_error_line(capsys.readouterr().err)
    assert sorted(p.name for p in out.iterdir()) == ["initial_q=5"]  # the default setting did not run


@pytest.mark.parametrize("values", ["yes", "true,maybe", ""])
def test_bad_collision_rule_is_refused_before_anything_runs(tmp_path, capsys, values):
    out = tmp_path / "sens"
    assert bench("sensitivity", *SMALL, "--methods", "manual", "--relocate-on-collision", values, "--out", out) == 2
    assert "--relocate-on-collision" in one_error_line(capsys.readouterr().err)
    assert not out.exists()


@pytest.mark.parametrize("values", ["last", "random,last", "", "Random"])
def test_bad_greedy_ties_are_refused_before_anything_runs(tmp_path, capsys, values):
    out = tmp_path / "sens"
    assert bench("sensitivity", *SMALL, "--methods", "manual", "--greedy-ties", values, "--out", out) == 2
    assert "--greedy-ties" in one_error_line(capsys.readouterr().err)
    assert not out.exists()


def test_a_list_that_starts_with_a_negative_number_is_the_options_value():
    cli = cli_module
    argv = ["sensitivity", "--initial-q", "-10,10", "--utile-min-gain", "-1", "--out", "-o"]
    assert cli._negative_lists_joined(argv) == ["sensitivity", "--initial-q=-10,10", "--utile-min-gain=-1", "--out",
                                                "-o"]  # only after the number-list options, only numbers
    args = cli._parser().parse_args(cli._negative_lists_joined(["sensitivity", "--initial-q", "-10,10"]))
    assert args.initial_q == (-10.0, 10.0)
    assert cli._negative_lists_joined(["sensitivity", "--initial-q", "--quiet"]) == ["sensitivity", "--initial-q",
                                                                                   "--quiet"]


@pytest.mark.parametrize("command, extra, held", [
    ("reproduce", (), "table.md"),
    ("reproduce", (), "runs/IL-0.npz"),
    ("sensitivity", (), "default/table.md"),
    ("scaling", ("--n-predators", "2"), "scaling.md"),
])
def test_an_out_holding_reports_or_runs_but_no_protocol_is_refused(tmp_path, capsys, command, extra, held):
    """Files the command would overwrite, with nothing saying they are pursuit-bench's."""
    out = tmp_path / "out"
    (out / held).parent.mkdir(parents=True)
    (out / held).write_text("mine")
    before = snapshot(out)
    assert bench(command, *SMALL, "--methods", "manual", *extra, "--out", out) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"holds {held.split('/')[-1] if held.endswith('.md') else 'runs/'} but no protocol.json" in line
    assert snapshot(out) == before


def test_reproduce_into_a_results_directory_that_holds_other_results(tmp_path):
    """``results/`` with another command's results (scaling's default --out is results/scaling)
    and files of one's own is reproduce's default --out still."""
    out = tmp_path / "results"
    (out / "scaling" / "runs").mkdir(parents=True)
    (out / "scaling" / "protocol.json").write_text("{}")
    (out / "notes.txt").write_text("mine")
    assert bench("reproduce", *SMALL, "--methods", "manual", "--out", out) == 0
    assert (out / "table.md").is_file() and (out / "notes.txt").read_text() == "mine"


def test_an_ignored_sigterm_stays_ignored(tmp_path, monkeypatch):
    import signal

    from pursuit_bench import protocol as protocol_module

    real, seen = protocol_module.run, []

    def noting(protocol, method, run_index):
        seen.append(signal.getsignal(signal.SIGTERM))
        return real(protocol, method, run_index)

    monkeypatch.setattr(protocol_module, "run", noting)
    previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        assert bench("reproduce", *SMALL, "--methods", "manual", "--out", tmp_path / "out") == 0
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert seen and all(handler is signal.SIG_IGN for handler in seen)


def test_an_out_left_with_an_empty_runs_directory_is_used(tmp_path):
    """What an interrupted start leaves before protocol.json (and hidden temporary files) is not foreign."""
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    (out / "runs" / ".IL-0.npz.tmp").write_bytes(b"")
    assert bench("reproduce", *SMALL, "--methods", "manual", "--out", out) == 0
    assert (out / "protocol.json").is_file() and (out / "table.md").is_file()


def test_a_runs_that_is_a_file_is_refused_before_any_setting_runs(tmp_path, capsys):
    out = tmp_path / "sens"
    (out / "initial_q=5").mkdir(parents=True)
    (out / "initial_q=5" / "runs").write_text("not a directory")
    assert bench("sensitivity", *SMALL, "--methods", "manual", "--initial-q", "5", "--out", out) == 2
    assert "initial_q=5: its runs exists and is not a directory" in one_error_line(capsys.readouterr().err)
    assert sorted(p.name for p in out.iterdir()) == ["initial_q=5"]  # the default setting did not run


def test_main_runs_outside_the_main_thread_too(tmp_path):
    """Only the main thread may set signal handlers: elsewhere main() leaves SIGTERM alone."""
    import threading

    codes = []
    thread = threading.Thread(target=lambda: codes.append(bench("reproduce", *SMALL, "--methods", "manual",
                                                                  "--out", tmp_path / "out")))
    thread.start()
    thread.join(timeout=300)
    assert codes == [0] and (tmp_path / "out" / "table.md").is_file()
