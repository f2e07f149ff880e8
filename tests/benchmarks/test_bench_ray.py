"""``--backend ray`` on a local Ray instance gives the same results as the local threads.

The reproduction runs in a child process: Ray's global state (its local cluster, logging
handlers, atexit hooks) stays out of the test process, and a hung start is killed after
``RAY_TIMEOUT_S`` instead of hanging the suite. Starting Ray and loading the engine in its
workers takes some 30 s here; with a cold engine cache (a fresh machine) the workers compile
it first, which took over 240 s once, so the limit is generous.
"""

import importlib.util
import json
import os
import signal
import subprocess
import sys

import pytest

from bench_helpers import SMALL, bench
from test_bench_scaling import TINY, _rows_without_times

RAY_TIMEOUT_S = 900

pytestmark = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="Ray is not installed")

_DRIVER = """
import sys
import ray
from pursuit_bench.cli import main
try:
    code = main(sys.argv[1:])
finally:
    ray.shutdown()
sys.exit(code)
"""


def _run_on_ray(*argv):
    """``pursuit-bench argv... --backend ray --quiet`` in a child process; fails the test unless it succeeds."""
    argv = [sys.executable, "-c", _DRIVER, *map(str, argv), "--backend", "ray", "--quiet"]
    child = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    try:
        stdout, stderr = child.communicate(timeout=RAY_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)  # the child and what it started in its session
        child.communicate()
        pytest.fail(f"pursuit-bench --backend ray did not finish within {RAY_TIMEOUT_S} s")
    assert child.returncode == 0, stderr[-2000:]


def test_ray_backend_gives_the_same_curves_as_the_local_backend(baseline_dir, tmp_path):
    out = tmp_path / "ray"
    _run_on_ray("reproduce", *SMALL, "--out", out)
    assert (out / "curves.csv").read_bytes() == (baseline_dir / "curves.csv").read_bytes()
    ours, local = (json.loads((d / "summary.json").read_text()) for d in (out, baseline_dir))
    assert ours["methods"] == local["methods"]
    assert ours["protocol"] == local["protocol"]


def test_scaling_on_ray_gives_the_local_rows(tmp_path):
    _run_on_ray("scaling", *TINY, "--out", tmp_path / "ray")
    assert bench("scaling", *TINY, "--out", tmp_path / "local") == 0
    assert _rows_without_times(tmp_path / "ray") == _rows_without_times(tmp_path / "local")
