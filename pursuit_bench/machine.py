"""What machine a benchmark ran on, and how fast a learner learned on it, for the figures in
docs/performance.md."""

import json
import os
import platform
import sys
import time
from datetime import datetime, timezone

import numpy as np


def learning_speed(learner, env, episodes, backend):
    """``(steps per wall second, steps per CPU second)`` of ``learner.learn(env, episodes,
    backend=backend)``; a learning step is one env step plus one update, and the CPU second
    is the calling thread's (``time.thread_time``: on a shared, loaded machine the wall
    figure depends on the other jobs, the CPU figure much less)."""
    wall, cpu = time.perf_counter(), time.thread_time()
    steps = learner.learn(env, episodes, backend=backend)["steps"].sum()
    return steps / (time.perf_counter() - wall), steps / (time.thread_time() - cpu)


def cpu_model():
    """The CPU's model name from /proc/cpuinfo (Linux), else what ``platform`` says."""
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine(**versions):
    """Cores, CPU model, Python and numpy versions, plus ``versions`` (e.g. ``scipy=scipy.__version__``)."""
    return {
        "cpus": os.cpu_count(),
        "cpus_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "cpu_model": cpu_model(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        **versions,
    }


def write_figures(path, machine_info, **figures):
    """Write a benchmark's ``figures`` to ``path`` as JSON, with the date, command and machine."""
    record = {
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command": [sys.executable, *sys.argv],
        "machine": machine_info,
        **figures,
    }
    with open(path, "w") as f:
        json.dump(record, f, indent=2)
        f.write("\n")
