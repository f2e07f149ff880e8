"""The engine's disk cache of its loop: one generated module per model, named by a hash of
every source the loop compiles in, loaded by a new process instead of compiled, with the
same tables bit for bit; models whose functions cannot be imported by name compile in the
process; concurrent builders never see a half-written module."""

import hashlib
import importlib
import json
import os
import pathlib
import subprocess
import sys
import textwrap
import threading
import types

import numpy as np
import pytest
from numba import njit
from test_engine import WalkEnv, _walk_index, _walk_reset, _walk_step

from sparse_learners import MDPLearners, engine

WALK = {"reset": _walk_reset, "step": _walk_step, "index": _walk_index}

MODEL = '''
from numba import njit
import {package}.rules as rules


@njit
def reset(state, rng, data):
    state[0] = 0


@njit
def step(state, actions, rng, data, rewards_out):
    state[0] = rules.advance(state[0], actions[0])
    rewards_out[0] = 0.0
    return False


@njit
def index(state, data):
    return state[0]
'''

RULES = '''
from numba.extending import register_jitable


@register_jitable
def advance(s, a):
    return (s + a) % 3
'''


@pytest.fixture
def model_package(tmp_path, monkeypatch):
    """A package ``pkg_<id>`` on sys.path with a model module and the rules module it calls,
    plus an unrelated module; returns ``(directory, model functions)``."""
    package = f"cache_test_model_{tmp_path.name.replace('-', '_')}"
    directory = tmp_path / package
    directory.mkdir()
    (directory / "__init__.py").write_text("")
    (directory / "rules.py").write_text(RULES)
    (directory / "model.py").write_text(MODEL.format(package=package))
    (directory / "unrelated.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    model = importlib.import_module(f"{package}.model")
    yield directory, {"reset": model.reset, "step": model.step, "index": model.index}
    for name in [m for m in sys.modules if m.startswith(package)]:
        del sys.modules[name]


def test_the_module_imports_the_models_functions_by_name(model_package):
    directory, functions = model_package
    name, text = engine.loop_module_source(functions)
    package = directory.name
    assert name.startswith(f"episode_loop_{package}_model_")
    assert f"import {package}.model as _step_module\nstep = _step_module.step\n" in text
    assert "CACHE = True" in text and engine._MARKER not in text
    assert engine._compiled_in_files(functions.values()) == {str(directory / "model.py"), str(directory / "rules.py")}


def test_the_name_changes_with_every_source_the_loop_compiles_in(model_package, tmp_path, monkeypatch):
    directory, functions = model_package
    original = engine.loop_module_source(functions)[0]
    names = {}
    for edited in ("rules.py", "model.py", "unrelated.py"):
        path = directory / edited
        text = path.read_text()
        path.write_text(text + "# an edit\n")
        names[edited] = engine.loop_module_source(functions)[0]
        path.write_text(text)
    template = tmp_path / "episode_loop.py"
    template.write_text(engine._TEMPLATE.read_text() + "# an edit of the loop\n")
    monkeypatch.setattr(engine, "_TEMPLATE", template)
    names["template"] = engine.loop_module_source(functions)[0]
    monkeypatch.undo()
    assert names["rules.py"] != original and names["model.py"] != original and names["template"] != original
    assert len({names["rules.py"], names["model.py"], names["template"]}) == 3
    assert names["unrelated.py"] == original  # a file the loop does not compile in
    assert engine.loop_module_source(functions)[0] == original  # the same sources, the same name


def test_sources_edited_after_the_process_started_are_not_cached(model_package):
    """This process may hold the functions from before such an edit: caching them under
    the new sources' hash would give later processes stale code."""
    directory, functions = model_package  # written just now, after this process started
    assert engine.edited_since_start(functions) == [str(directory / "model.py"), str(directory / "rules.py")]
    for source in ("model.py", "rules.py", "unrelated.py"):
        os.utime(directory / source, (0, 0))
    assert engine.edited_since_start(functions) == []
    (directory / "unrelated.py").write_text("X = 2\n")
    assert engine.edited_since_start(functions) == []  # not a source the loop compiles in
    (directory / "rules.py").write_text(RULES + "# an edit\n")
    assert engine.edited_since_start(functions) == [str(directory / "rules.py")]
    engine._episode_runner.cache_clear()
    try:
        runner = engine.episode_runner(*functions.values())
    finally:
        engine._episode_runner.cache_clear()
    assert runner.py_func.__module__ == "sparse_learners.episode_loop"  # compiled in the process, uncached


def test_the_kernels_are_in_the_hash(model_package, monkeypatch):
    _, functions = model_package
    original = engine.loop_module_source(functions)[0]
    kernels_text = pathlib.Path(engine.kernels.__file__).read_bytes()
    real_read_bytes = pathlib.Path.read_bytes

    def read_bytes(path):
        return kernels_text + b"# an edit\n" if str(path) == engine.kernels.__file__ else real_read_bytes(path)

    monkeypatch.setattr(pathlib.Path, "read_bytes", read_bytes)
    assert engine.loop_module_source(functions)[0] != original


def _local_walk_functions():
    """The walk model's functions, defined in a function: they cannot be imported by name."""

    @njit
    def reset(state, rng, data):
        _walk_reset(state, rng, data)

    @njit
    def step(state, actions, rng, data, rewards_out):
        return _walk_step(state, actions, rng, data, rewards_out)

    @njit
    def index(state, data):
        return _walk_index(state, data)

    return {"reset": reset, "step": step, "index": index}


LOCAL_WALK = _local_walk_functions()


class LocalWalkEnv(WalkEnv):
    def compiled_model(self):
        return types.SimpleNamespace(**{**vars(super().compiled_model()), **LOCAL_WALK})


def test_functions_not_importable_by_name_compile_in_the_process(tmp_path, monkeypatch):
    monkeypatch.setenv("SPARSE_LEARNERS_CACHE_DIR", str(tmp_path / "cache"))
    assert engine.loop_module_source(LOCAL_WALK) is None
    assert engine.loop_module_source({**WALK, "step": njit(_walk_step.py_func)}) is None  # not the module's step
    runner = engine.episode_runner(*LOCAL_WALK.values())
    assert runner.py_func.__module__ == "sparse_learners.episode_loop"
    tables = []
    for backend in ("compiled", "python"):
        env = LocalWalkEnv()
        learner = MDPLearners(env, seed=3, temperature=1.0)
        learner.learn(env, 60, backend=backend)
        tables.append(learner._joint_q)
    assert np.array_equal(*tables) and (tables[0] != 0).sum() > 10
    assert not (tmp_path / "cache").exists()


def test_an_unwritable_cache_directory_compiles_in_the_process(tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("SPARSE_LEARNERS_CACHE_DIR", str(blocker / "cache"))
    engine._episode_runner.cache_clear()
    try:
        runner = engine.episode_runner(*WALK.values())
    finally:
        engine._episode_runner.cache_clear()
    assert runner.py_func.__module__ == "sparse_learners.episode_loop"


def test_two_threads_building_at_once_get_one_runner(tmp_path, monkeypatch):
    monkeypatch.setenv("SPARSE_LEARNERS_CACHE_DIR", str(tmp_path))
    name, text = engine.loop_module_source(WALK)
    sys.modules.pop(name, None)
    engine._episode_runner.cache_clear()
    barrier = threading.Barrier(2)
    runners = []

    def build():
        barrier.wait()
        runners.append(engine.episode_runner(*WALK.values()))

    threads = [threading.Thread(target=build) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(runners) == 2 and runners[0] is runners[1]
    assert runners[0].py_func.__module__ == name
    # one module written, no stray copy; numba's cache beside it unless NUMBA_CACHE_DIR puts it elsewhere
    assert {p.name for p in tmp_path.iterdir()} - {"__pycache__"} == {f"{name}.py"}
    assert (tmp_path / f"{name}.py").read_text() == text


def test_writers_racing_on_one_module_leave_it_whole(tmp_path):
    """What two processes do when both find the module missing: each writes a temporary
    file and renames it into place; a reader sees the whole text or nothing."""
    text = "X = 1\n" + "# padding\n" * 100_000
    path = tmp_path / "module.py"
    seen, errors = set(), []
    barrier, written = threading.Barrier(9), threading.Event()

    def write():
        barrier.wait()
        for _ in range(20):
            engine._write_atomically(path, text)

    def read():  # until every writer is done
        barrier.wait()
        while not written.is_set():
            if path.exists():
                seen.add(hashlib.sha256(path.read_bytes()).hexdigest())

    def recording(work):
        def run():
            try:
                work()
            except Exception as error:  # an exception in a thread would otherwise go unnoticed
                errors.append(error)
        return run

    threads = [threading.Thread(target=recording(write)) for _ in range(8)] + [threading.Thread(target=recording(read))]
    for thread in threads:
        thread.start()
    for thread in threads[:-1]:
        thread.join()
    written.set()
    threads[-1].join()
    assert not errors
    assert path.read_text() == text
    assert seen == {hashlib.sha256(text.encode()).hexdigest()}  # read while writers ran (up to the last), always whole
    assert [p.name for p in tmp_path.iterdir()] == ["module.py"]  # no temporary file left


LEARN = textwrap.dedent("""
    import hashlib, json, sys
    from pursuit_env import PredatorPreyEnv, close_to_coordinate
    from sparse_learners import SparseTabularLearners, engine
    env = PredatorPreyEnv(max_cycles=300)
    learner = SparseTabularLearners(env, coordinated=close_to_coordinate, seed=11, shares="q")
    learner.learn(env, 40, backend=sys.argv[1])
    model = env.compiled_model()
    runner = engine.episode_runner(model.reset, model.step, model.index)
    print(json.dumps({
        "tables": hashlib.sha256(learner._joint_q.tobytes() + learner._ind_q.tobytes()).hexdigest(),
        "hits": sum(runner.stats.cache_hits.values()), "misses": sum(runner.stats.cache_misses.values()),
        "module": runner.py_func.__module__,
    }))
""")


def _learn_in_a_new_process(backend, cache):
    env = {**os.environ, "SPARSE_LEARNERS_CACHE_DIR": str(cache)}
    done = subprocess.run([sys.executable, "-c", LEARN, backend], env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout), done.stderr


def test_a_new_process_loads_the_loop_from_disk_and_learns_the_same_tables(tmp_path):
    cold, cold_err = _learn_in_a_new_process("compiled", tmp_path)
    warm, warm_err = _learn_in_a_new_process("compiled", tmp_path)
    generic, _ = _learn_in_a_new_process("python", tmp_path)
    assert cold["misses"] == 1 and cold["hits"] == 0
    assert warm["misses"] == 0 and warm["hits"] == 1
    assert cold["module"] == warm["module"] and cold["module"].startswith("episode_loop_pursuit_env_model_")
    assert cold["tables"] == warm["tables"] == generic["tables"]
    # the compile says so, once, on stderr; loading from the cache says nothing
    assert cold_err.count("sparse_learners: compiling the engine's loop") == 1
    assert f"cached in {tmp_path}" in cold_err
    assert "compiling" not in warm_err
