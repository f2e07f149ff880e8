"""The speed benchmarks run as written, at tiny scale, and record their figures.

Their speed targets are measured by running them (docs/performance.md), never asserted here.
"""

import json
import sys

import pytest

from benchmarks import env_speed, learner_speed, planning_speed


@pytest.mark.parametrize(
    "script, argv, keys",
    [
        (env_speed, ["--repeats", "1", "--steps", "2000"], {"median_steps_per_second", "ratio_of_medians"}),
        (learner_speed, ["--repeats", "1", "--warmup", "50", "--python-episodes", "2", "--engine-episodes", "20"],
         {"learners"}),
        (planning_speed, ["--repeats", "1"], {"median_seconds", "total_seconds", "results"}),
    ],
    ids=["env_speed", "learner_speed", "planning_speed"],
)
def test_speed_script_runs_and_writes_its_figures(script, argv, keys, tmp_path, monkeypatch, capsys):
    path = tmp_path / "figures.json"
    monkeypatch.setattr(sys, "argv", [script.__file__, *argv, "--json", str(path)])
    script.main([*argv, "--json", str(path)])
    record = json.loads(path.read_text())
    assert {"date", "command", "machine"} <= set(record)
    assert record["machine"]["cpus"] >= 1 and record["machine"]["python"]
    assert keys <= set(record)
    assert capsys.readouterr().out  # it printed its table
