"""benchmarks/graph_components.py: the component shapes it counts, and a tiny run."""

import importlib.util
import itertools
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "graph_components.py"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("graph_components_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    "pairs, shapes",
    [
        ([], ((1, 1), (1, 1), (1, 1), (1, 1))),
        ([(1, 3)], ((1, 1), (1, 1), (2, 1))),
        ([(0, 1), (2, 3)], ((2, 1), (2, 1))),
        ([(0, 2), (1, 2)], ((1, 1), (3, 2))),
        ([(0, 1), (0, 2), (1, 2)], ((1, 1), (3, 3))),
        ([(0, 1), (1, 2), (2, 3)], ((4, 3),)),
        (list(itertools.combinations(range(4), 2)), ((4, 6),)),
    ],
)
def test_component_shapes_of_constructed_graphs(script, pairs, shapes):
    assert script.component_shapes(pairs, 4) == shapes


def test_a_tiny_run_reports_shares_of_every_decision(script, capsys):
    script.main(["--n", "3", "--warmup", "5", "--episodes", "3"])
    lines = capsys.readouterr().out.splitlines()
    decisions = int(lines[0].split()[0].replace(",", ""))
    shares = [float(line.split()[0]) for line in lines[1:-1]]
    assert decisions > 0 and sum(shares) == pytest.approx(1.0, abs=1e-3 * len(shares))
    assert lines[-1].startswith("mean joint actions enumerated per decision: ")
