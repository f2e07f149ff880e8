"""``utile`` (learned coordinated states) in pursuit-bench: opt-in runs, resume, refusal, its report fields."""

import json
import shutil

import numpy as np
import pytest

from bench_helpers import (
    PNG_SIGNATURE,
    REPORT_FILES,
    RUNS,
    SMALL,
    bench,
    curve_lines,
    load_npz,
    one_error_line,
    same_run_arrays,
    snapshot,
)
from pursuit_bench import protocol as protocol_module
from pursuit_bench import report
from pursuit_bench.protocol import Protocol
from pursuit_env import PredatorPreyEnv, close_to_coordinate

UTILE_REPORTS = ("utile.md", "utile_states.png")


@pytest.fixture(scope="module")
def utile_dir(tmp_path_factory):
    """sparse and utile at the small scale; tests must not modify it (copy it first)."""
    out = tmp_path_factory.mktemp("utile") / "out"
    assert bench("reproduce", *SMALL, "--methods", "sparse,utile", "--workers", "2", "--out", out) == 0
    return out


@pytest.fixture
def utile_copy(utile_dir, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(utile_dir, copy)
    return copy


def _summary(out):
    return json.loads((out / "summary.json").read_text())


# -- runs end to end -------------------------------------------------------------------------------------------


def test_utile_runs_are_stored_with_their_statistics_and_learned_set(utile_dir):
    assert sorted(p.name for p in (utile_dir / "runs").iterdir()) == sorted(
        f"{m}-{r}.npz" for m in ("sparse", "utile") for r in range(RUNS))
    # exactly the files the --out check guards (report.REPORTS), beside protocol.json and runs/
    assert sorted(p.name for p in utile_dir.iterdir()) == sorted(("protocol.json", "runs") + REPORT_FILES
                                                                 + UTILE_REPORTS)
    assert set(REPORT_FILES + UTILE_REPORTS) == set(report.REPORTS)
    assert (utile_dir / "utile_states.png").read_bytes().startswith(PNG_SIGNATURE)
    env = PredatorPreyEnv()
    for r in range(RUNS):
        stored = load_npz(utile_dir / "runs" / f"utile-{r}.npz")
        learned = stored["coordinated_states"]
        assert learned.dtype == np.int64 and learned.ndim == 2 and learned.shape[1] == 4
        # Every learned state is a state of the game, each once.
        assert len({tuple(s) for s in learned.tolist()}) == len(learned)
        assert all(env.state_index(s) in range(env.n_states) for s in learned)
        # Exact tables: 2 x 5 individual values per uncoordinated state, 25 joint values per learned
        # state; statistics: count, mean and spread per uncoordinated state and joint action.
        k = len(learned)
        assert int(stored["n_values"]) == 10 * (env.n_states - k) + 25 * k
        assert int(stored["n_statistics"]) == 3 * 25 * (env.n_states - k)


def test_adding_utile_changes_no_other_methods_runs(utile_dir, baseline_dir):
    # Stable seed keys: the sparse runs beside utile are the default protocol's sparse runs.
    assert curve_lines(utile_dir, {"sparse"}) == curve_lines(baseline_dir, {"sparse"})
    for r in range(RUNS):
        assert same_run_arrays(load_npz(utile_dir / "runs" / f"sparse-{r}.npz"),
                               load_npz(baseline_dir / "runs" / f"sparse-{r}.npz"))


def test_summary_and_table_carry_utiles_fields(utile_dir):
    summary = _summary(utile_dir)
    m = summary["methods"]["utile"]
    runs = [load_npz(utile_dir / "runs" / f"utile-{r}.npz") for r in range(RUNS)]
    assert m["n_statistics"] == round(np.mean([int(r["n_statistics"]) for r in runs]))
    assert m["n_values"] == round(np.mean([int(r["n_values"]) for r in runs]))
    assert m["coordinated_states"] == np.mean([len(r["coordinated_states"]) for r in runs])
    assert m["hand_written_states"] == 1_248
    assert [r["run"] for r in m["runs"]] == list(range(RUNS))
    assert summary["protocol"]["utile_significance"] == 0.001
    lines = (utile_dir / "table.md").read_text().splitlines()
    assert lines[2] == ("| Method | Paper | Ours | 95% CI | State-action values | Statistics held | Converged at episode "
                        "| Capped (last eval / all) | Coordinated states (precision / recall) |")
    sparse_row, utile_row = ([c.strip() for c in line.split("|")[1:-1]] for line in lines[4:6])
    assert sparse_row[4:6] == ["115,740", "-"] and sparse_row[8] == "1,248 (hand-written)"
    assert utile_row[0] == "Utile coordination" and utile_row[4:6] == [f"{m['n_values']:,}", f"{m['n_statistics']:,}"]
    assert utile_row[8].startswith(f"{m['coordinated_states']:,.1f} (")


# -- resume and refusal ----------------------------------------------------------------------------------------


def test_a_missing_utile_run_is_recomputed_identically_and_nothing_else(utile_dir, utile_copy, calls):
    (utile_copy / "runs" / "utile-1.npz").unlink()
    assert bench("reproduce", *SMALL, "--methods", "sparse,utile", "--out", utile_copy) == 0
    assert calls == [("utile", 1)]
    assert same_run_arrays(load_npz(utile_copy / "runs" / "utile-1.npz"), load_npz(utile_dir / "runs" / "utile-1.npz"))
    for name in ("curves.csv", "table.md", "utile.md"):
        assert (utile_copy / name).read_bytes() == (utile_dir / name).read_bytes()


def test_a_utile_run_file_without_its_learned_set_is_recomputed(utile_dir, utile_copy, calls):
    path = utile_copy / "runs" / "utile-0.npz"
    stored = load_npz(path)
    del stored["coordinated_states"]
    np.savez(path, **stored)
    assert bench("reproduce", *SMALL, "--methods", "sparse,utile", "--out", utile_copy) == 0
    assert calls == [("utile", 0)]
    assert (utile_copy / "utile.md").read_bytes() == (utile_dir / "utile.md").read_bytes()


def test_a_finished_utile_out_computes_nothing(utile_copy, calls):
    assert bench("reproduce", *SMALL, "--methods", "sparse,utile", "--out", utile_copy) == 0
    assert calls == []


@pytest.mark.parametrize("extra, differing", [(["--methods", "sparse"], "methods"),
                                              (["--methods", "sparse,utile", "--seed", "3"], "seed")])
def test_changed_arguments_are_refused_for_utile_results(utile_copy, calls, capsys, extra, differing):
    before = snapshot(utile_copy)
    assert bench("reproduce", *SMALL, "--out", utile_copy, *extra) == 2
    assert f"different arguments ({differing})" in one_error_line(capsys.readouterr().err)
    assert calls == []
    assert snapshot(utile_copy) == before


def test_sensitivity_into_results_of_another_significance_is_refused(utile_dir, tmp_path, capsys):
    out = tmp_path / "sens"
    shutil.copytree(utile_dir, out / "utile_significance=0.01")  # holds significance 0.001
    before = snapshot(out)
    assert bench("sensitivity", *SMALL, "--methods", "sparse,utile", "--utile-significance", "0.01",
                 "--out", out) == 2
    assert "different arguments (utile_significance)" in one_error_line(capsys.readouterr().err)
    assert snapshot(out) == before


# -- sensitivity over the significance level -------------------------------------------------------------------


def test_sensitivity_varies_the_utile_choices_one_at_a_time(tmp_path):
    out = tmp_path / "sens"
    assert bench("sensitivity", *SMALL, "--runs", "1", "--methods", "utile", "--initial-q", "0",
                 "--relocate-on-collision", "true", "--greedy-ties", "random", "--utile-significance", "0.001,0.5",
                 "--utile-criterion", "gain,dependence", "--utile-min-gain", "5", "--out", out) == 0
    settings = {"default": (0.001, "gain", 0.0), "utile_significance=0.5": (0.5, "gain", 0.0),
                "utile_criterion=dependence": (0.001, "dependence", 0.0), "utile_min_gain=5": (0.001, "gain", 5.0)}
    assert sorted(p.name for p in out.iterdir()) == sorted([*settings, "sensitivity.md"])
    for name, values in settings.items():
        stored = json.loads((out / name / "protocol.json").read_text())
        assert (stored["utile_significance"], stored["utile_criterion"], stored["utile_min_gain"]) == values
        assert (out / name / "utile.md").is_file()
    lines = (out / "sensitivity.md").read_text().splitlines()
    assert lines[:2] == ["| choice | value | Utile coordination |", "|---|---|---|"]
    assert [line.split(" | ")[:2] for line in lines[3:]] == [
        ["| utile_significance", "0.5"], ["| utile_criterion", "dependence"], ["| utile_min_gain", "5"]]


@pytest.mark.parametrize("option, value", [("--utile-significance", "0.01"), ("--utile-criterion", "dependence"),
                                           ("--utile-min-gain", "5")])
def test_a_utile_choice_without_utile_is_refused_before_anything_runs(tmp_path, capsys, option, value):
    out = tmp_path / "sens"
    assert bench("sensitivity", *SMALL, "--methods", "sparse", option, value, "--out", out) == 2
    line = one_error_line(capsys.readouterr().err)
    assert option in line and "add utile to --methods" in line
    assert not out.exists()


@pytest.mark.parametrize("option, values", [
    *(("--utile-significance", v) for v in ["0", "1", "0.01,-0.5", "nan", "x", ""]),
    *(("--utile-criterion", v) for v in ["pays", "gain,Dependence", ""]),
    *(("--utile-min-gain", v) for v in ["-1", "inf", "nan", "x"]),
])
def test_bad_utile_choices_are_refused_before_anything_runs(tmp_path, capsys, option, values):
    out = tmp_path / "sens"
    assert bench("sensitivity", *SMALL, "--methods", "utile", option, values, "--out", out) == 2
    assert option in one_error_line(capsys.readouterr().err)
    assert not out.exists()


def test_the_protocols_utile_fields_reach_the_learner():
    env = PredatorPreyEnv()
    protocol = Protocol(utile_significance=0.01, utile_criterion="dependence", utile_min_gain=5.0, initial_q=-1.0,
                        greedy_ties="first")
    learner = protocol_module.make_learner("utile", env, protocol, seed=3)
    assert (learner.significance, learner.criterion, learner.min_gain) == (0.01, "dependence", 5.0)
    assert learner.greedy_ties == "first" and learner.n_values == 10 * env.n_states
    default = protocol_module.make_learner("utile", env, Protocol(), seed=3)
    assert (default.significance, default.criterion, default.min_gain) == (0.001, "gain", 0.0)


# -- defaults unchanged ----------------------------------------------------------------------------------------


def test_utile_is_opt_in_and_has_its_own_seed_key():
    assert "utile" in protocol_module.METHODS
    assert Protocol().methods == ("IL", "MDP", "sparse", "manual", "optimal")
    keys = protocol_module._METHOD_KEYS
    assert keys["utile"] not in [keys[m] for m in Protocol().methods]


def test_default_table_has_no_utile_columns_and_no_utile_files(baseline_dir):
    assert "Statistics held" not in (baseline_dir / "table.md").read_text()
    assert not any((baseline_dir / name).exists() for name in UTILE_REPORTS)


def test_results_from_before_the_utile_fields_resume(baseline_dir, baseline_copy, calls):
    stored = json.loads((baseline_copy / "protocol.json").read_text())
    assert [stored.pop(field) for field in ("utile_significance", "utile_criterion", "utile_min_gain")] == [
        0.001, "gain", 0.0]
    (baseline_copy / "protocol.json").write_text(json.dumps(stored, indent=2))
    assert bench("reproduce", *SMALL, "--out", baseline_copy) == 0
    assert calls == []
    assert (baseline_copy / "curves.csv").read_bytes() == (baseline_dir / "curves.csv").read_bytes()


# -- the report's utile fields on constructed results ----------------------------------------------------------

HAND = report.hand_written_states(2)


def _all_states():
    env = PredatorPreyEnv()
    return [tuple(int(v) for v in env.state_from_index(i)) for i in range(env.n_states)]


def test_hand_written_set_is_close_to_coordinate_over_all_states():
    states = _all_states()
    assert len(HAND) == 1_248 and len(states) == 9_702
    assert HAND == {s for s in states if close_to_coordinate(np.array(s), distance=2)}


def _utile_run(run, learned, capture_time, n_values, n_statistics):
    return {"method": "utile", "run": run, "episode": np.array([0, 100]), "capture_time": np.array([50.0, capture_time]),
            "capped": np.array([0, 0]), "n_values": n_values, "n_statistics": n_statistics, "wall_time_s": 2.0 + run,
            "coordinated_states": np.array(learned, dtype=np.int64).reshape(len(learned), 4)}


def test_report_fields_on_constructed_utile_runs():
    hand = sorted(HAND)
    outside = sorted(set(_all_states()) - HAND)
    protocol = Protocol(episodes=100, eval_every=100, runs=3, methods=("utile",))
    results = [_utile_run(0, hand[:3] + outside[:1], 20.0, 1000, 300),    # precision 3/4
               _utile_run(1, [], 30.0, 900, 375),                          # nothing learned: no precision
               _utile_run(2, hand[:6], 40.0, 1100, 225)]                   # precision 1
    summary = report.summarize(protocol, results, 1.0)
    assert "(criterion gain, significance 0.001, least gain 0)" in report.utile_md(summary).splitlines()[0]
    m = summary["methods"]["utile"]
    assert [(r["coordinated_states"], r["precision"], r["recall"]) for r in m["runs"]] == [
        (4, 0.75, 3 / 1248), (0, None, 0.0), (6, 1.0, 6 / 1248)]
    assert m["coordinated_states"] == pytest.approx(10 / 3)
    assert m["precision"] == pytest.approx(0.875)  # over the runs that learned something
    assert m["recall"] == pytest.approx(3 / 1248)
    assert (m["n_values"], m["n_statistics"], m["final_capture_time"]) == (1000, 300, 30.0)
    assert summary["mean_run_wall_time_s"] == {"utile": 3.0}
    row = [c.strip() for c in report.table_md(summary).splitlines()[4].split("|")[1:-1]]
    assert row == ["Utile coordination", "-", "30.00", row[3], "1,000", "300", "100", "0 / 0", "3.3 (0.88 / 0.00)"]
    assert report.utile_md(summary).splitlines()[4:] == [
        "| 0 | 20.00 | 4 | 0.75 | 0.00 | 1,000 | 300 |",
        "| 1 | 30.00 | 0 | - | 0.00 | 900 | 375 |",
        "| 2 | 40.00 | 6 | 1.00 | 0.00 | 1,100 | 225 |",
        "| mean | 30.00 | 3.3 | 0.88 | 0.00 | 1,000 | 300 |",
    ]


def test_coordinated_fractions_bins_constructed_states():
    # (dx0, dy0, dx1, dy1): predator offsets from the prey on the 10x10 torus.
    states = [(1, 0, 0, 1),   # both at distance 1 from the prey, 2 apart
              (9, 0, 0, 9),   # the same distances across the edges
              (0, 3, 0, 5),   # the nearer at 3, 2 apart
              (5, 5, 4, 5)]   # the nearer at 9, 1 apart
    marked = {(1, 0, 0, 1), (0, 3, 0, 5)}
    fraction, count = report.coordinated_fractions(states, marked.__contains__, 10)
    assert count.sum() == 4 and (count[1, 2], count[3, 2], count[9, 1]) == (2, 1, 1)
    assert (fraction[1, 2], fraction[3, 2], fraction[9, 1]) == (0.5, 1.0, 0.0)
    assert np.isnan(fraction[0, 0]) and np.isnan(fraction).sum() == 11 * 11 - 3


def test_coordinated_states_png_is_a_png_of_every_run():
    assert report.coordinated_states_png([set(), set(sorted(HAND)[:5])]).startswith(PNG_SIGNATURE)


@pytest.mark.parametrize("field, value", [("utile_min_gain", True), ("utile_significance", "0.05"),
                                          ("initial_q", [0.0])])
def test_a_protocol_of_bad_types_is_refused_by_run_all_before_anything_is_written(tmp_path, field, value):
    from pursuit_bench.runner import run_all

    protocol = Protocol(**{field: value})
    with pytest.raises(ValueError, match=f"--{field.replace('_', '-')} must be a number"):
        protocol.validate()
    with pytest.raises(ValueError, match="must be a number"):
        run_all(protocol, tmp_path / "out", quiet=True)
    assert not (tmp_path / "out").exists()
