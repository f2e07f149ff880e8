"""Running the protocol's runs on workers, keeping every finished run, and resuming.

Layout of ``--out``: ``protocol.json`` (the arguments the results belong to),
``runs/<method>-<run>.npz`` (one finished run each, written atomically), then the report
files of :mod:`pursuit_bench.report`. A rerun with the same ``--out`` and arguments skips
the finished runs; different arguments are refused rather than mixed.
"""

import json
import logging
import os
import queue
import socket
import sys
import tempfile
import threading
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np



_UMASK = os.umask(0)
os.umask(_UMASK)


class BenchError(Exception):
    """A user error: reported as one line, exit status 2, nothing written half."""


def check_out(out, protocol, reports=()):
    """Refuse an ``out`` that holds results of another protocol (reads only; an absent ``out``
    passes). Returns whether its ``protocol.json`` is of another protocol but it holds no
    results (no finished run, none of the ``reports``): a run stopped before its first
    result, which :func:`prepare_out` starts afresh with the new protocol."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BenchError(f"--out {out}: exists and is not a directory")
    if (out / "runs").exists() and not (out / "runs").is_dir():
        raise BenchError(f"--out {out}: its runs exists and is not a directory")
    stored = out / "protocol.json"
    if not stored.exists():
        return False
    wanted = protocol.as_dict()
    try:
        existing = json.loads(stored.read_text())
    except (OSError, ValueError):  # ValueError: json.JSONDecodeError, UnicodeDecodeError
        existing = None
    if isinstance(existing, dict):
        added = {k: v for k, v in getattr(protocol, "added_fields", {}).items() if k in wanted}
        existing = {**added, **existing}  # a protocol.json older than a field
    if existing == wanted:
        return False
    if not _finished_runs(out) and not any((out / name).exists() for name in reports):
        return True
    if not isinstance(existing, dict):
        raise BenchError(f"--out {out} holds results, but its protocol.json is unreadable; use another --out or"
                         " delete it")
    differing = sorted(k for k in wanted if k in existing and existing[k] != wanted[k])
    unknown = sorted(set(existing) - set(wanted))  # another command's fields, or a newer version's
    missing = sorted(set(wanted) - set(existing))
    named = [", ".join(differing)] if differing else []
    named += [f"not taken here: {', '.join(unknown)}"] if unknown else []
    named += [f"not recorded there: {', '.join(missing)}"] if missing else []
    raise BenchError(f"--out {out} holds results of different arguments ({'; '.join(named)}); use another --out or"
                     " delete it")


def _finished_runs(out):
    """Whether ``out/runs`` holds a run file (temporary files start with a dot)."""
    runs = Path(out) / "runs"
    return runs.is_dir() and any(not p.name.startswith(".") for p in runs.iterdir())


def check_ours(out, reports):
    """Refuse an ``out`` without ``protocol.json`` that holds runs or one of the ``reports``
    (the files the command writes there): they would be overwritten, and nothing says they are
    pursuit-bench's, or of which arguments (reads only). Other files and directories (the
    other commands' results under ``results/``, say) are left alone."""
    out = Path(out)
    if not out.is_dir() or (out / "protocol.json").exists():
        return
    held = [name for name in reports if (out / name).exists()]
    if _finished_runs(out):
        held.insert(0, "runs/")
    if held:
        raise BenchError(f"--out {out} holds {', '.join(held)} but no protocol.json of pursuit-bench; use a new or"
                         " empty directory")


def prepare_out(out, protocol):
    """Create ``out`` (or check it holds the same protocol) and return its ``runs`` directory."""
    out = Path(out)
    stale = check_out(out, protocol)
    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
        for directory in (out, out / "runs"):  # protocol.json and the reports, the runs
            tempfile.NamedTemporaryFile(dir=directory, prefix=".write-test-", delete=True).close()
    except OSError as error:
        raise BenchError(f"--out {out}: not writable ({error.strerror or error})") from None
    stored = out / "protocol.json"
    if stale or not stored.exists():
        write_atomic(stored, json.dumps(protocol.as_dict(), indent=2).encode())
    return out / "runs"


def write_atomic(path, data):
    """Write ``data`` (bytes) to ``path`` so that it is either absent or complete."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; results are for everyone to read
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _run_path(runs_dir, method, run):
    return Path(runs_dir) / f"{method}-{run}.npz"


def save_run(runs_dir, result):
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **{k: np.asarray(v) for k, v in result.items()})
    write_atomic(_run_path(runs_dir, result["method"], result["run"]), buffer.getvalue())


def load_run(runs_dir, method, run):
    """A finished run, or ``None`` if it is absent (or unreadable, then it is rerun)."""
    path = _run_path(runs_dir, method, run)
    if not path.exists():
        return None
    try:
        with np.load(path) as archive:
            result = {k: archive[k] for k in archive.files}
        result["method"], result["run"] = str(result["method"]), int(result["run"])
        result["n_values"], result["wall_time_s"] = int(result["n_values"]), float(result["wall_time_s"])
        if method == "utile":
            result["n_statistics"] = int(result["n_statistics"])
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
        return None
    # A file missing a field the reports read is damaged too: rerun, not a traceback in the report.
    needed = {"episode", "capture_time", "capped"} | ({"coordinated_states"} if method == "utile" else set())
    return result if needed <= set(result) else None


def run_all(protocol, out, *, workers=None, backend="local", ray_address=None, quiet=False):
    """Every task ``(method, run)`` of ``protocol.tasks()``, run by ``protocol.run_task``, finished
    ones loaded from ``out``; returns the results in task order. A protocol that fails its
    ``validate()`` is refused (``ValueError``) before ``out`` is touched."""
    protocol.validate()
    runs_dir = prepare_out(out, protocol)
    tasks = protocol.tasks()
    results = {task: load_run(runs_dir, *task) for task in tasks}
    todo = [task for task in tasks if results[task] is None]
    progress = _progress(len(tasks), len(tasks) - len(todo), quiet)

    def keep(result):
        task = (result["method"], result["run"])
        if results[task] is None:  # once, though an interrupt may have come between this and its caller's record
            save_run(runs_dir, result)
            results[task] = result
            progress.update(1)

    try:
        _execute(protocol, todo, workers, backend, ray_address, keep)
    finally:
        progress.close()
    return [results[task] for task in tasks]


def _execute(protocol, todo, workers, backend, ray_address, keep):
    """Run the tasks ``todo``, passing each finished run to ``keep`` (once) as it completes.

    Local threads: on Ctrl-C (KeyboardInterrupt), or a run that raises, the runs not started
    are dropped and those in progress are kept when they finish, then the exception
    propagates; a second Ctrl-C while they finish stops the process at once without them
    (the worker threads cannot be interrupted, and would hold its exit). Ray: an exception
    cancels the tasks not finished.
    """
    if not todo:
        return
    if backend == "ray":
        _execute_ray(protocol, todo, ray_address, keep)
        return
    # The workers hand their results over through a queue, and report under a lock which
    # runs are in progress, so that an interrupt at any point (even inside submit, whose
    # thread start it may cut short) loses no run that finishes.
    finished, lock = queue.Queue(), threading.Condition()
    in_progress, stopped = set(), []

    def work(task):
        with lock:
            if stopped:  # dropped: not started before the interrupt
                return
            in_progress.add(task)
        try:
            item = (_run_task(protocol, *task), None)
        except BaseException as error:  # handed to the main thread, which raises it
            item = (None, error)
        finished.put(item)
        with lock:
            in_progress.discard(task)
            lock.notify_all()

    # Threads, not processes: the compiled engine releases the GIL, and one process
    # compiles it once instead of once per worker.
    pool = ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1)
    result = None  # the run being kept, kept again should an interrupt cut that short
    try:
        for task in todo:
            pool.submit(work, task)
        for _ in todo:
            result, error = _next_finished(finished)
            if error is not None:
                raise error
            keep(result)
    except BaseException as error:
        try:
            with lock:
                stopped.append(True)
                running = len(in_progress)
            if isinstance(error, KeyboardInterrupt) and running:
                print(f"pursuit-bench: interrupted; keeping the {running} run(s) in progress when they finish"
                      " (Ctrl-C again to stop now without them)", file=sys.stderr)
            if result is not None:
                keep(result)
            with lock:
                while in_progress:  # each puts its result before it leaves
                    lock.wait(_SIGNAL_LATENCY)
            while not finished.empty():
                result, failure = finished.get()
                if failure is None:  # a run that failed (or was itself interrupted) has nothing to keep
                    keep(result)
        except KeyboardInterrupt:
            print("pursuit-bench: stopped; the runs in progress are lost, finished runs are kept, rerun to resume",
                  file=sys.stderr)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(getattr(error, "exit_status", 130))  # 130 for Ctrl-C, cli.Terminated's 143 for SIGTERM
        raise
    finally:
        pool.shutdown(wait=True)


# A wait without a timeout can miss a signal that lands just before it blocks (it wakes only
# when a run finishes, which let a queued run start after Ctrl-C); with one, the main thread
# sees Ctrl-C within this many seconds.
_SIGNAL_LATENCY = 0.1


def _next_finished(finished):
    """The next ``(result, error)`` a worker put in ``finished``."""
    while True:
        try:
            return finished.get(timeout=_SIGNAL_LATENCY)
        except queue.Empty:
            continue


def _run_task(protocol, method, run):
    """One task of ``protocol`` (a module-level function, so Ray can ship it)."""
    return protocol.run_task(method, run)


def check_ray(ray_address):
    """Import Ray and connect, or raise :class:`BenchError` naming the problem."""
    try:
        import ray
    except ImportError:
        raise BenchError('--backend ray needs Ray: pip install "sparse-pursuit[ray]"') from None
    if not ray.is_initialized():
        problem = _unreachable(ray_address)
        if problem:
            raise BenchError(f"--ray-address {ray_address}: cannot connect to Ray ({problem})")
        try:
            ray.init(address=ray_address, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING,
                     runtime_env={"env_vars": {"PYTHONWARNINGS": "ignore"}})
        except Exception as error:  # ray raises ConnectionError, RuntimeError, ValueError...
            raise BenchError(f"--ray-address {ray_address}: cannot connect to Ray ({type(error).__name__}: {error})") from None
    return ray


def _unreachable(address, timeout=5.0):
    """Why a ``host:port`` address refuses a TCP connection, or ``None``.

    ``ray.init`` would retry such an address for many minutes; "auto", ``ray://`` and
    other forms are left to Ray.
    """
    host, sep, port = (address or "").rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return None
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as error:
        return error.strerror or type(error).__name__
    return None


def _execute_ray(protocol, todo, ray_address, keep):
    ray = check_ray(ray_address)
    remote_run = ray.remote(_run_task)
    pending = [remote_run.remote(protocol, m, r) for m, r in todo]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            keep(ray.get(done[0]))
    except BaseException:
        for ref in pending:  # no worker keeps computing what would not be kept
            ray.cancel(ref)
        raise


def _progress(total, done, quiet):
    try:
        from tqdm import tqdm
    except ImportError:
        quiet = True
    if quiet:
        return _NoProgress()
    return tqdm(total=total, initial=done, desc="runs", unit="run", file=sys.stderr)


class _NoProgress:
    def update(self, n):
        pass

    def close(self):
        pass
