"""Finished runs are kept: resume, interruption, unreadable run files, and refusal of changed arguments."""

import json
import shutil
import signal
import threading
import time

import pytest

from bench_helpers import (
    ALL_METHODS,
    REPORT_FILES,
    RUNS,
    SMALL,
    bench,
    load_npz,
    one_error_line,
    same_run_arrays,
    snapshot,
)
from pursuit_bench import protocol as protocol_module

ALL_TASKS = [(m, r) for m in ALL_METHODS for r in range(RUNS)]


def _run_files(out):
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in (out / "runs").iterdir()}


def test_rerun_recomputes_only_the_missing_run(baseline_dir, baseline_copy, calls):
    (baseline_copy / "runs" / "sparse-1.npz").unlink()
    kept = _run_files(baseline_copy)
    assert bench("reproduce", *SMALL, "--workers", "2", "--out", baseline_copy) == 0
    assert calls == [("sparse", 1)]
    after = _run_files(baseline_copy)
    assert {name: after[name] for name in kept} == kept  # the other runs are not rewritten
    assert same_run_arrays(load_npz(baseline_copy / "runs" / "sparse-1.npz"),
                           load_npz(baseline_dir / "runs" / "sparse-1.npz"))
    assert (baseline_copy / "curves.csv").read_bytes() == (baseline_dir / "curves.csv").read_bytes()
    assert (baseline_copy / "table.md").read_bytes() == (baseline_dir / "table.md").read_bytes()


def test_rerun_of_a_finished_out_computes_nothing_and_prints_the_table(baseline_dir, baseline_copy, calls, capsys):
    before = _run_files(baseline_copy)
    # --workers is not part of the protocol: a different worker count resumes the same results.
    assert bench("reproduce", *SMALL, "--workers", "1", "--out", baseline_copy, quiet=False) == 0
    assert calls == []
    assert _run_files(baseline_copy) == before
    assert (baseline_copy / "curves.csv").read_bytes() == (baseline_dir / "curves.csv").read_bytes()
    stdout = capsys.readouterr().out
    assert stdout.startswith((baseline_dir / "table.md").read_text())
    assert f"results in {baseline_copy}/" in stdout
    # The runs' times are the ones they were computed in; the rerun's own is its own.
    first, again = (json.loads((out / "summary.json").read_text()) for out in (baseline_dir, baseline_copy))
    assert again["mean_run_wall_time_s"] == first["mean_run_wall_time_s"]
    assert again["wall_time_s"] < first["wall_time_s"]  # it computed nothing (0.01 s against 3.4 s here)


@pytest.mark.parametrize("damage", ["truncated", "empty", "not a zip"])
def test_an_unreadable_run_file_is_recomputed(baseline_dir, baseline_copy, calls, damage):
    path = baseline_copy / "runs" / "IL-0.npz"
    data = path.read_bytes()
    path.write_bytes({"truncated": data[: len(data) // 2], "empty": b"", "not a zip": b"hello"}[damage])
    assert bench("reproduce", *SMALL, "--out", baseline_copy) == 0
    assert calls == [("IL", 0)]
    assert (baseline_copy / "curves.csv").read_bytes() == (baseline_dir / "curves.csv").read_bytes()


def wait_for(path, timeout=60):
    """Until ``path`` exists (at most ``timeout`` seconds)."""
    deadline = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.01)


def test_interruption_keeps_the_finished_run_and_a_rerun_completes(baseline_dir, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    first = out / "runs" / "IL-0.npz"
    real = protocol_module.run
    started = []

    def interrupted(protocol, method, run_index):
        started.append((method, run_index))
        if len(started) == 1:
            return real(protocol, method, run_index)
        wait_for(first)  # interrupt only once the first finished run has been stored
        raise KeyboardInterrupt

    monkeypatch.setattr(protocol_module, "run", interrupted)
    assert bench("reproduce", *SMALL, "--workers", "1", "--out", out) == 130
    assert started[:2] == [("IL", 0), ("IL", 1)]
    assert "interrupted" in capsys.readouterr().err
    # The finished run is kept, complete; nothing else was written, no temporary file is left.
    assert sorted(p.name for p in out.rglob("*")) == ["IL-0.npz", "protocol.json", "runs"]
    assert same_run_arrays(load_npz(first), load_npz(baseline_dir / "runs" / "IL-0.npz"))
    stored = first.read_bytes()

    recomputed = []

    def counting(protocol, method, run_index):
        recomputed.append((method, run_index))
        return real(protocol, method, run_index)

    monkeypatch.setattr(protocol_module, "run", counting)
    assert bench("reproduce", *SMALL, "--workers", "1", "--out", out) == 0
    assert sorted(recomputed) == sorted(t for t in ALL_TASKS if t != ("IL", 0))
    assert first.read_bytes() == stored
    for name in REPORT_FILES[1:]:
        assert (out / name).is_file()
    assert (out / "curves.csv").read_bytes() == (baseline_dir / "curves.csv").read_bytes()


def test_ctrl_c_keeps_the_runs_in_progress_and_starts_no_other(baseline_dir, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    real = protocol_module.run
    started = []
    both_running, interrupt_seen = threading.Barrier(2), threading.Event()

    said, said_lock = [], threading.Lock()

    def interrupted_while_two_run(protocol, method, run_index):
        started.append((method, run_index))
        both_running.wait(timeout=60)
        if (method, run_index) == ("IL", 0):  # Ctrl-C, delivered to the main thread as the terminal does
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
        interrupt_seen.wait(timeout=60)  # both still running when the main thread takes the interrupt
        # Until the main thread has dropped the queued runs and counted these (it says so then):
        # a fixed pause was too short on a loaded machine.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with said_lock:
                said.append(capsys.readouterr().err)
                if "keeping the 2 run(s)" in "".join(said):
                    break
            time.sleep(0.01)
        return real(protocol, method, run_index)

    def default_handler_noting_it(signum, frame):
        interrupt_seen.set()
        signal.default_int_handler(signum, frame)  # raises KeyboardInterrupt

    monkeypatch.setattr(protocol_module, "run", interrupted_while_two_run)
    previous = signal.signal(signal.SIGINT, default_handler_noting_it)
    try:
        assert bench("reproduce", *SMALL, "--workers", "2", "--out", out) == 130
    finally:
        signal.signal(signal.SIGINT, previous)
    assert "keeping the 2 run(s) in progress when they finish" in "".join(said) + capsys.readouterr().err
    assert sorted(started) == [("IL", 0), ("IL", 1)]  # the queued runs were dropped
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["IL-0.npz", "IL-1.npz"]
    for name in ("IL-0.npz", "IL-1.npz"):
        assert same_run_arrays(load_npz(out / "runs" / name), load_npz(baseline_dir / "runs" / name))


def test_a_failing_run_keeps_the_run_in_progress_beside_it(baseline_dir, tmp_path, monkeypatch):
    out = tmp_path / "out"
    real = protocol_module.run
    both_running = threading.Barrier(2)

    def one_fails(protocol, method, run_index):
        if (method, run_index) in (("IL", 0), ("IL", 1)):
            both_running.wait(timeout=60)
        if (method, run_index) == ("IL", 0):
            raise RuntimeError("a bug in run 0")
        time.sleep(0.5)  # still running when run 0 fails
        return real(protocol, method, run_index)

    monkeypatch.setattr(protocol_module, "run", one_fails)
    with pytest.raises(RuntimeError, match="a bug in run 0"):
        bench("reproduce", *SMALL, "--workers", "2", "--out", out)
    # IL-1 is kept (and so is a run the freed worker may have started before the error was seen)
    kept = sorted(p.name for p in (out / "runs").iterdir())
    assert "IL-1.npz" in kept and "IL-0.npz" not in kept and len(kept) < len(ALL_TASKS)
    assert same_run_arrays(load_npz(out / "runs" / "IL-1.npz"), load_npz(baseline_dir / "runs" / "IL-1.npz"))


@pytest.mark.parametrize(
    "extra, differing",
    [
        (["--runs", "3"], "runs"),
        (["--seed", "1"], "seed"),
        (["--methods", "IL,MDP,sparse"], "methods"),
        (["--episodes", "300"], "episodes"),
        (["--eval-every", "50"], "eval_every"),
        (["--starts", "6"], "starts"),
        (["--repeats", "3"], "repeats"),
        (["--eval-cap", "500"], "eval_cap"),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_a_changed_argument_is_refused_and_nothing_changes(baseline_copy, calls, capsys, extra, differing):
    before = snapshot(baseline_copy)
    assert bench("reproduce", *SMALL, "--out", baseline_copy, *extra) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"--out {baseline_copy} holds results of different arguments ({differing})" in line
    assert calls == []
    assert snapshot(baseline_copy) == before


def test_all_changed_arguments_are_named(baseline_copy, capsys):
    before = snapshot(baseline_copy)
    assert bench("reproduce", *SMALL, "--runs", "3", "--seed", "2", "--out", baseline_copy) == 2
    assert "different arguments (runs, seed)" in one_error_line(capsys.readouterr().err)
    assert snapshot(baseline_copy) == before


def test_sensitivity_into_results_of_another_initial_q_is_refused(baseline_dir, tmp_path, capsys):
    # initial_q is part of the protocol: results of initial Q 0 never mix with those of 5,
    # and the conflict is found before any setting (here "default") runs.
    out = tmp_path / "sens"
    shutil.copytree(baseline_dir, out / "initial_q=5")
    before = snapshot(out)
    assert bench("sensitivity", *SMALL, "--initial-q", "5", "--out", out) == 2
    assert "different arguments (initial_q)" in one_error_line(capsys.readouterr().err)
    assert snapshot(out) == before


@pytest.mark.parametrize("content", [b"{not json", b"\xff\xfe\x00", b"[1, 2]"])
def test_an_unreadable_protocol_json_is_refused(baseline_copy, capsys, content):
    (baseline_copy / "protocol.json").write_bytes(content)
    before = snapshot(baseline_copy)
    assert bench("reproduce", *SMALL, "--out", baseline_copy) == 2
    assert "holds results, but its protocol.json is unreadable" in one_error_line(capsys.readouterr().err)
    assert snapshot(baseline_copy) == before


def _without_results(out):
    """``out`` as a run stopped before its first result leaves it: protocol.json, an empty runs/."""
    for path in (out / "runs").iterdir():
        path.unlink()
    for name in REPORT_FILES:
        (out / name).unlink()


@pytest.mark.parametrize("content", [None, b"{not json"])
def test_a_run_stopped_before_any_result_is_started_afresh_with_other_arguments(baseline_copy, calls, content):
    """protocol.json is written before the first run: a study stopped before any run finished
    holds no results of its arguments, so other arguments replace them (not a refusal)."""
    _without_results(baseline_copy)
    if content is not None:
        (baseline_copy / "protocol.json").write_bytes(content)
    assert bench("reproduce", *SMALL, "--seed", "1", "--methods", "manual", "--out", baseline_copy) == 0
    assert sorted(calls) == [("manual", r) for r in range(RUNS)]
    stored = json.loads((baseline_copy / "protocol.json").read_text())
    assert stored["seed"] == 1 and stored["methods"] == ["manual"]


def test_reports_without_runs_are_results_still(baseline_copy, capsys):
    for path in (baseline_copy / "runs").iterdir():
        path.unlink()
    before = snapshot(baseline_copy)
    assert bench("reproduce", *SMALL, "--seed", "1", "--out", baseline_copy) == 2
    assert "different arguments (seed)" in one_error_line(capsys.readouterr().err)
    assert snapshot(baseline_copy) == before


def test_fields_only_one_side_records_are_named(baseline_copy, capsys):
    """A protocol.json of another command or version: the fields it records that this command
    does not take, and those it lacks, are named (it was called unreadable)."""
    stored = json.loads((baseline_copy / "protocol.json").read_text())
    stored["new_field"] = 1
    del stored["starts"]
    (baseline_copy / "protocol.json").write_text(json.dumps(stored))
    before = snapshot(baseline_copy)
    assert bench("reproduce", *SMALL, "--out", baseline_copy) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "different arguments (not taken here: new_field; not recorded there: starts)" in line
    assert snapshot(baseline_copy) == before


def _without_greedy_ties(out):
    """Rewrite ``out/protocol.json`` as a results directory from before the greedy_ties field."""
    stored = json.loads((out / "protocol.json").read_text())
    assert stored.pop("greedy_ties") == "random"
    (out / "protocol.json").write_text(json.dumps(stored, indent=2))


def test_results_from_before_greedy_ties_resume_as_random_ties(baseline_dir, baseline_copy, calls):
    _without_greedy_ties(baseline_copy)
    assert bench("reproduce", *SMALL, "--out", baseline_copy) == 0
    assert calls == []  # the default protocol (random ties): every stored run is kept
    assert (baseline_copy / "curves.csv").read_bytes() == (baseline_dir / "curves.csv").read_bytes()


def test_results_from_before_greedy_ties_are_refused_for_first_index_ties(baseline_dir, tmp_path, capsys):
    out = tmp_path / "sens"
    shutil.copytree(baseline_dir, out / "greedy_ties=first")
    _without_greedy_ties(out / "greedy_ties=first")
    before = snapshot(out)
    assert bench("sensitivity", *SMALL, "--greedy-ties", "first", "--out", out) == 2
    assert "different arguments (greedy_ties)" in one_error_line(capsys.readouterr().err)
    assert snapshot(out) == before


def test_sigterm_is_an_interrupt_too(baseline_dir, tmp_path, monkeypatch, capsys):
    """SIGTERM (a job scheduler's stop, ``timeout``) is taken as Ctrl-C: the run in progress is
    kept when it finishes, exit status 143, no temporary file left; a rerun completes the study."""
    out = tmp_path / "out"
    first = out / "runs" / "IL-0.npz"
    real = protocol_module.run
    started = []

    def terminated(protocol, method, run_index):
        started.append((method, run_index))
        if len(started) == 2:
            wait_for(first)  # once the first finished run has been stored
            signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)
            time.sleep(0.5)
        return real(protocol, method, run_index)

    monkeypatch.setattr(protocol_module, "run", terminated)
    assert bench("reproduce", *SMALL, "--workers", "1", "--out", out) == 143
    assert "interrupted; finished runs are kept" in capsys.readouterr().err
    assert started == [("IL", 0), ("IL", 1)]
    assert sorted(p.name for p in out.rglob("*")) == ["IL-0.npz", "IL-1.npz", "protocol.json", "runs"]
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # main() put the handler back
    monkeypatch.setattr(protocol_module, "run", real)
    assert bench("reproduce", *SMALL, "--workers", "1", "--out", out) == 0
    assert (out / "curves.csv").read_bytes() == (baseline_dir / "curves.csv").read_bytes()


def test_a_full_disk_is_one_line_and_keeps_the_finished_runs(baseline_dir, tmp_path, monkeypatch, capsys):
    import errno

    from pursuit_bench import runner

    out = tmp_path / "out"
    real, saved = runner.save_run, []

    def filling(runs_dir, result):
        if saved:
            raise OSError(errno.ENOSPC, "No space left on device", str(runs_dir / "next.npz"))
        saved.append(result["method"])
        real(runs_dir, result)

    monkeypatch.setattr(runner, "save_run", filling)
    assert bench("reproduce", *SMALL, "--workers", "1", "--out", out) == 1
    line = one_error_line(capsys.readouterr().err)
    assert "next.npz: No space left on device; finished runs are kept" in line
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["IL-0.npz"]
    monkeypatch.setattr(runner, "save_run", real)
    assert bench("reproduce", *SMALL, "--workers", "1", "--out", out) == 0
    assert (out / "curves.csv").read_bytes() == (baseline_dir / "curves.csv").read_bytes()


def test_running_out_of_memory_is_one_line_and_keeps_the_finished_runs(tmp_path, monkeypatch, capsys):
    out, real, started = tmp_path / "out", protocol_module.run, []

    def exhausting(protocol, method, run_index):
        started.append((method, run_index))
        if len(started) > 1:
            raise MemoryError
        return real(protocol, method, run_index)

    monkeypatch.setattr(protocol_module, "run", exhausting)
    assert bench("reproduce", *SMALL, "--workers", "1", "--out", out) == 1
    line = one_error_line(capsys.readouterr().err)
    assert line.startswith("pursuit-bench: error: out of memory (the tables, or the runs and evaluations the counts")
    assert line.endswith("finished runs are kept, rerun to resume")
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["IL-0.npz"]
