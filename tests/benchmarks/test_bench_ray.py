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

# Runs main with the local threads disabled and the runner's Ray submissions counted (printed
# last), so that a --backend ray that ran locally fails instead of matching trivially.
_DRIVER = """
import sys
import ray
import pursuit_bench.runner as runner
from pursuit_bench.cli import main

submitted, real_check_ray = [], runner.check_ray


def no_threads(*args, **kwargs):
    raise AssertionError("--backend ray ran the local threads")


class CountingRay:
    \"\"\"The ray module, as the runner sees it, with its remote functions' calls counted.\"\"\"

    def __init__(self, ray):
        self.ray = ray

    def __getattr__(self, name):
        return getattr(self.ray, name)

    def remote(self, function):
        remote_function = self.ray.remote(function)

        class Counted:
            def remote(self, *args):
                submitted.append(args)
                return remote_function.remote(*args)
        return Counted()


runner.ThreadPoolExecutor = no_threads
runner.check_ray = lambda address: CountingRay(real_check_ray(address))
try:
    code = main(sys.argv[1:])
finally:
    ray.shutdown()
print(len(submitted))
sys.exit(code)
"""


def _run_on_ray(*argv):
    """``pursuit-bench argv... --backend ray --quiet`` in a child process; fails the test
    unless it succeeds; returns the number of runs submitted to Ray."""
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
    return int(stdout.split()[-1])


def test_ray_backend_gives_the_same_curves_as_the_local_backend(baseline_dir, tmp_path):
    out = tmp_path / "ray"
    assert _run_on_ray("reproduce", *SMALL, "--out", out) == len(list((out / "runs").iterdir())) > 0
    assert (out / "curves.csv").read_bytes() == (baseline_dir / "curves.csv").read_bytes()
    ours, local = (json.loads((d / "summary.json").read_text()) for d in (out, baseline_dir))
    assert ours["methods"] == local["methods"]
    assert ours["protocol"] == local["protocol"]


def test_scaling_on_ray_gives_the_local_rows(tmp_path):
    out = tmp_path / "ray"
    assert _run_on_ray("scaling", *TINY, "--out", out) == len(list((out / "runs").iterdir())) > 0
    assert bench("scaling", *TINY, "--out", tmp_path / "local") == 0
    assert _rows_without_times(out) == _rows_without_times(tmp_path / "local")
