"""The speed benchmarks run as written, at tiny scale, and record their figures.

Their speed targets are measured by running them (docs/performance.md), never asserted here.
"""

import importlib.util
import json
import sys
from pathlib import Path

import pytest

# The scripts live in the repository's benchmarks/ folder, which installs nothing: loaded by path.
SCRIPTS = Path(__file__).resolve().parents[2] / "benchmarks"


def _load(name):
    spec = importlib.util.spec_from_file_location(f"speed_script_{name}", SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    "name, argv, keys",
    [
        ("env_speed", ["--repeats", "1", "--steps", "2000"], {"median_steps_per_second", "ratio_of_medians"}),
        ("learner_speed", ["--repeats", "1", "--warmup", "50", "--python-episodes", "2", "--engine-episodes", "20"],
         {"learners"}),
        ("planning_speed", ["--repeats", "1"], {"median_seconds", "total_seconds", "results"}),
        ("model_speed", ["--n-predators", "2", "--repeats", "1", "--steps", "2000"],
         {"median_steps_per_cpu_second", "uses_index"}),
        ("first_learn", ["--cold", "1", "--warm", "1"], {"medians", "runs"}),
        ("graph_speed", ["--n", "3", "--repeats", "1", "--warmup", "5", "--python-episodes", "1", "--engine-episodes",
                         "5"], {"predators"}),
        ("max_plus_speed", ["--repeats", "1", "--calls", "10"], {"agents"}),
        ("core_choice", ["--repeats", "1", "--warmup", "5", "--engine-episodes", "5", "--python-episodes", "1"],
         {"learners"}),
    ],
)
def test_speed_script_runs_and_writes_its_figures(name, argv, keys, tmp_path, monkeypatch, capsys):
    script = _load(name)
    path = tmp_path / "figures.json"
    monkeypatch.setattr(sys, "argv", [script.__file__, *argv, "--json", str(path)])
    script.main([*argv, "--json", str(path)])
    record = json.loads(path.read_text())
    assert {"date", "command", "machine"} <= set(record)
    assert record["machine"]["cpus"] >= 1 and record["machine"]["python"]
    assert keys <= set(record)
    assert capsys.readouterr().out  # it printed its table


def test_step_instructions_child_prints_the_steps_it_learned(capsys):
    """The counted child (run under valgrind by the script, which the suite does not need): its
    steps are those of the same learner's learn, from the same seed."""
    from pursuit_env import GroupContexts, coordinating_pairs, predator_prey_v0
    from sparse_learners import CoordinationGraphLearners

    _load("step_instructions").main(["--child", "2", "3", "4"])
    env = predator_prey_v0.parallel_env(n_predators=2)
    learner = CoordinationGraphLearners(env, coordination=coordinating_pairs, context=GroupContexts(2), seed=0)
    learner.learn(env, 3, backend="compiled")
    assert capsys.readouterr().out.split() == [str(learner.learn(env, 4, backend="compiled")["steps"].sum())]


def test_step_instructions_refuses_a_first_count_not_below_the_second(capsys):
    with pytest.raises(SystemExit):
        _load("step_instructions").main(["--episodes", "5", "5"])
    assert "E1 must be below E2, got 5 and 5" in capsys.readouterr().err
