"""``pursuit-bench scaling``: a tiny study end to end, resume, refusal of changed arguments,
and the report's fields on constructed results."""

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from bench_helpers import PNG_SIGNATURE, bench, one_error_line
from pursuit_bench import scaling

TINY = ("--n-predators", "2,3", "--episodes", "20", "--eval-every", "10", "--runs", "2", "--starts", "3",
        "--repeats", "1", "--eval-cap", "60", "--max-cycles", "60", "--mdp-memory-gb", "0.5")
FILES = ("scaling.csv", "scaling.json", "scaling.md", "scaling.png")


@pytest.fixture(scope="module")
def tiny_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("scaling") / "out"
    assert bench("scaling", *TINY, "--workers", "2", "--out", out) == 0
    return out


@pytest.fixture
def calls(monkeypatch):
    """Record every (method, n, run) the runner computes."""
    recorded, lock, real = [], threading.Lock(), scaling.run

    def counting(protocol, method, n, run_index):
        with lock:
            recorded.append((method, n, run_index))
        return real(protocol, method, n, run_index)

    monkeypatch.setattr(scaling, "run", counting)
    return recorded


def test_tiny_study_writes_every_row_with_exact_value_counts(tiny_dir):
    # exactly the files the --out check guards (scaling.REPORTS), beside protocol.json and runs/
    assert sorted(p.name for p in tiny_dir.iterdir()) == sorted(("protocol.json", "runs") + FILES)
    assert set(FILES) == set(scaling.REPORTS)
    assert (tiny_dir / "scaling.png").read_bytes().startswith(PNG_SIGNATURE)
    summary = json.loads((tiny_dir / "scaling.json").read_text())
    rows = {(r["method"], r["n_predators"]): r for r in summary["rows"]}
    assert set(rows) == {(m, n) for m in scaling.METHODS for n in (2, 3)}
    # IL: 5 actions x 99 own contexts per predator; CG adds 25 x 9,702 per pair; MDP 25 x 9,702.
    assert rows["IL", 2]["n_values"] == 2 * 99 * 5 and rows["IL", 3]["n_values"] == 3 * 99 * 5
    assert rows["CG", 2]["n_values"] == 2 * 99 * 5 + 9702 * 25
    assert rows["CG", 3]["n_values"] == 3 * 99 * 5 + 3 * 9702 * 25
    assert rows["MDP", 2]["n_values"] == 9702 * 25 and rows["MDP", 2]["runs"] == 2
    assert rows["MDP", 3]["runs"] == 0 and rows["MDP", 3]["n_values"] == 99 * 98 * 97 * 125
    assert rows["MDP", 3]["status"] == "not run: needs 0.941 GB > 0.5 GB"  # 117,636,750 values x 8 bytes
    assert rows["manual", 2]["runs"] == 1 and rows["manual", 2]["n_values"] is None
    for key in (("IL", 2), ("CG", 3), ("manual", 3)):
        row = rows[key]
        assert 1 <= row["final_capture_time"] <= 60
        assert row["ci95_low"] <= row["final_capture_time"] <= row["ci95_high"]
    assert summary["paper_protocol"] is False
    assert "SHORTENED" in (tiny_dir / "scaling.md").read_text()
    assert (tiny_dir / "scaling.csv").read_text().splitlines()[0] == ",".join(scaling.CSV_FIELDS)


@pytest.mark.parametrize("change, paper", [({}, True), ({"runs": 5}, False), ({"episodes": 20_000}, False),
                                           ({"eval_every": 1000}, False), ({"starts": 10}, False),
                                           ({"repeats": 1}, False), ({"eval_cap": 5}, False),
                                           ({"max_cycles": 999, "eval_cap": 999}, False),
                                           ({"max_cycles": 100_000}, True)])
def test_only_the_papers_training_and_evaluation_is_called_the_papers_protocol(change, paper):
    protocol = scaling.ScalingProtocol(**{"episodes": 200_000, "runs": 10, **change})
    assert scaling._is_paper_protocol(protocol) is paper


def test_rerun_resumes_and_recomputes_only_the_missing_run(tiny_dir, tmp_path, calls):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(tiny_dir, copy)
    (copy / "runs" / "CG-n3-1.npz").unlink()
    assert bench("scaling", *TINY, "--workers", "2", "--out", copy) == 0
    assert calls == [("CG", 3, 1)]
    # Same seeds, same run: every field but the runs' wall times is as before, and the csv, byte for byte.
    assert _rows_without_times(copy) == _rows_without_times(tiny_dir)
    assert (copy / "scaling.csv").read_bytes() == (tiny_dir / "scaling.csv").read_bytes()


def test_a_protocol_json_from_before_the_enumeration_limit_resumes_at_its_default(tiny_dir, tmp_path, calls):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(tiny_dir, copy)
    stored = json.loads((copy / "protocol.json").read_text())
    assert stored.pop("enumeration_limit") == 15_625  # the learner's default, which CG ran at before the option
    (copy / "protocol.json").write_text(json.dumps(stored))
    assert bench("scaling", *TINY, "--workers", "2", "--out", copy) == 0
    assert calls == []
    assert bench("scaling", *TINY, "--enumeration-limit", "625", "--out", copy) == 2  # another limit: refused


def _rows_without_times(out):
    rows = json.loads((out / "scaling.json").read_text())["rows"]
    return [{k: v for k, v in row.items() if k != "mean_run_wall_time_s"} for row in rows]


def test_changed_arguments_are_refused_and_nothing_is_written(tiny_dir, tmp_path, capsys, calls):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(tiny_dir, copy)
    before = {p: p.read_bytes() for p in copy.rglob("*") if p.is_file()}
    changed = [a if a != "2,3" else "2,4" for a in TINY]
    assert bench("scaling", *changed, "--out", copy) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "n_predators" in line and "different arguments" in line
    assert calls == []
    assert {p: p.read_bytes() for p in copy.rglob("*") if p.is_file()} == before


@pytest.mark.parametrize("argv, named", [
    (("--n-predators", "1,2"), "--n-predators"),
    (("--n-predators", "2,2"), "--n-predators"),
    (("--methods", "IL,sparse"), "--methods"),
    (("--episodes", "25", "--eval-every", "10"), "--eval-every"),
    (("--eval-cap", "100", "--max-cycles", "50"), "--eval-cap"),
    (("--enumeration-limit", "0"), "--enumeration-limit"),
    (("--n-predators", "2,99"), "--n-predators 99: n_predators=99 is too many for a 10x10 grid"),  # the game's limit
    (("--out", ""), "--out: expected a directory, got an empty path"),  # not the current directory
    (("--ray-address", "127.0.0.1:1"), "--ray-address is the Ray cluster of --backend ray"),
])
def test_bad_arguments_are_one_line_errors(argv, named, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert bench("scaling", "--out", tmp_path / "out", *argv) == 2  # argv's --out, if any, is the one used
    assert named in one_error_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def _run(method, n, finals, values):
    return [{"method": f"{method}-n{n}", "run": r, "n_predators": n, "episode": np.array([0, 10]),
             "capture_time": np.array([100.0, final]), "capped": np.array([3, r]), "n_values": values,
             "wall_time_s": 1.0} for r, final in enumerate(finals)]


def test_summary_of_constructed_results():
    protocol = scaling.ScalingProtocol(n_predators=(2, 4), methods=("CG", "MDP", "manual"), episodes=10, eval_every=10,
                                       runs=3)
    results = (_run("CG", 2, [10.0, 12.0, 14.0], 7) + _run("MDP", 2, [20.0, 20.0, 20.0], 9)
               + _run("manual", 2, [11.0], 0) + _run("CG", 4, [30.0, 30.0, 33.0], 8) + _run("manual", 4, [13.0], 0))
    summary = scaling.summarize(protocol, results, 5.0)
    rows = {(r["method"], r["n_predators"]): r for r in summary["rows"]}
    assert rows["CG", 2]["final_capture_time"] == 12.0
    assert 10.0 <= rows["CG", 2]["ci95_low"] < 12.0 < rows["CG", 2]["ci95_high"] <= 14.0
    assert rows["MDP", 2]["ci95_low"] == rows["MDP", 2]["ci95_high"] == 20.0
    assert rows["CG", 2]["capped_final_evaluation"] == 0 + 1 + 2
    assert rows["CG", 4]["final_capture_time"] == 31.0 and rows["CG", 4]["table_bytes"] == 64
    # MDP at n = 4: 99*98*97*96 states x 625 joint actions x 8 bytes = 452 GB > 8 GB.
    mdp4 = rows["MDP", 4]
    assert mdp4["runs"] == 0 and mdp4["n_values"] == 99 * 98 * 97 * 96 * 625
    assert mdp4["table_bytes"] == 99 * 98 * 97 * 96 * 625 * 8 and "needs 452 GB > 8 GB" in mdp4["status"]
    assert rows["manual", 4]["final_capture_time"] == 13.0 and rows["manual", 4]["n_values"] is None
    table = scaling.scaling_md(summary)
    assert "| CG | 2 | 12.00 |" in table and "| MDP | 4 |" in table


def test_an_mdp_refusal_never_prints_its_need_equal_to_the_cap():
    # n = 3 needs 0.9411 GB (117,636,750 values x 8 bytes): at 3 digits that would read "0.941 > 0.941"
    assert scaling._mdp_refusal(scaling.ScalingProtocol(mdp_memory_gb=0.941), 3) == "not run: needs 0.9411 GB > 0.941 GB"
    assert scaling._mdp_refusal(scaling.ScalingProtocol(), 4) == "not run: needs 452 GB > 8 GB"


def test_the_default_studys_figure_is_drawn_again_from_its_json_byte_for_byte():
    """docs/figures/scaling.png is scaling_png of docs/figures/scaling.json (the default study)."""
    docs = Path(__file__).parents[2] / "docs" / "figures"
    summary = json.loads((docs / "scaling.json").read_text())
    assert scaling.scaling_png(summary) == (docs / "scaling.png").read_bytes()


def test_the_figure_draws_each_method_in_order_of_n_and_names_only_methods_it_draws(monkeypatch):
    """Rows given for n = 4, 2, 3 are drawn as for 2, 3, 4; MDP, with no run, has no legend entry."""
    import matplotlib.axes

    protocol = scaling.ScalingProtocol(n_predators=(4, 2, 3), methods=("CG", "MDP"), episodes=10, eval_every=10,
                                       runs=1, mdp_memory_gb=0)
    results = _run("CG", 4, [30.0], 8) + _run("CG", 2, [10.0], 7) + _run("CG", 3, [20.0], 6)
    summary = scaling.summarize(protocol, results, 1.0)
    drawn, real = [], matplotlib.axes.Axes.plot
    monkeypatch.setattr(matplotlib.axes.Axes, "plot", lambda self, x, y, *a, **k: drawn.append(
        (list(x), k.get("label"))) or real(self, x, y, *a, **k))
    scaling.scaling_png(summary)
    assert drawn == [([2, 3, 4], "Coordination graph"), ([2, 3, 4], "Coordination graph"),
                     ([2, 3, 4], "MDP learners (needed, not run)")]


def test_the_default_study_runs_mdp_wherever_its_table_fits():
    """n in {2, 3, 4, 6, 8}; MDP at n = 2 and 3 (0.94 GB at 3 fits 8 GB), not from n = 4 (452 GB)."""
    protocol = scaling.ScalingProtocol()
    assert protocol.n_predators == (2, 3, 4, 6, 8)
    assert [n for m, n in protocol.cells() if m == "MDP"] == [2, 3]
    assert not scaling.ScalingProtocol(mdp_memory_gb=0.9).mdp_fits(3)


def test_the_enumeration_limit_reaches_cg_and_il():
    env = scaling.PredatorPreyEnv(n_predators=3)
    for method in ("CG", "IL"):
        assert scaling.make_learner(method, env, 0, 625).enumeration_limit == 625
        assert scaling.make_learner(method, env, 0).enumeration_limit == 5**6


def test_a_run_builds_cg_with_the_protocols_enumeration_limit(monkeypatch):
    built = []
    real = scaling.make_learner
    monkeypatch.setattr(scaling, "make_learner", lambda *a: built.append(a[3]) or real(*a))
    protocol = scaling.ScalingProtocol(n_predators=(3,), methods=("CG",), episodes=2, eval_every=2, runs=1, starts=1,
                                       repeats=1, eval_cap=5, max_cycles=5, enumeration_limit=25)
    scaling.run(protocol, "CG", 3, 0)
    assert built == [25]
