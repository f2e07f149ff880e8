"""The compiled engine: whole training and evaluation loops in numba, on a compiled model.

A *compiled model* (the protocol, documented in ``docs/learners.md``) is any object with
``n_agents``, ``n_actions``, ``n_states``, ``state_size``, ``max_steps``, ``data`` and
the ``numba.njit`` functions ``reset(state, rng, data)``,
``step(state, actions, rng, data, rewards_out) -> terminated`` and
``index(state, data) -> state index``, plus the Python function
``start_state(options) -> state``. Environments offer one through
``env.unwrapped.compiled_model()``.

The loops (:mod:`sparse_learners.episode_loop`) call the same kernels
(:mod:`sparse_learners.kernels`) as the generic loop and draw the same random numbers in
the same order, so from the same seeds both produce the same tables, bit for bit.

The loop is specialised on one model's functions, which numba compiles inline into it
(5-20 s; the coordination-graph loop 1-2 min). To pay that once rather than in every
process, the engine writes the loop as a module of its own per model into
:func:`cache_dir`, importing the model's functions by their qualified names, and numba
caches that module on disk (``cache=True``); a new process loads it in milliseconds. The
module's name carries a hash of every source the loop compiles in (the loop's template,
the kernels, the modules of the model's functions and of the functions they reach), so an
edit of any of them gives a new module, compiled afresh. Models whose functions cannot be
imported by name (closures, functions defined in a function, ``__main__`` without a file)
get the same loop compiled in the process, uncached. Either way a compile announces itself
with one line on stderr.

Coordination-graph learners run :mod:`sparse_learners.graph_loop` the same way
(:func:`graph_episode_runner`), on a model that also offers ``coordination_graph``.
"""

import functools
import hashlib
import importlib.util
import inspect
import os
import pathlib
import sys
import tempfile
import threading
import time
import types

import numba
import numpy as np
from numba.core import event
from numba.core.registry import CPUDispatcher

from sparse_learners import graphs, kernels

_TEMPLATE = pathlib.Path(__file__).with_name("episode_loop.py")
_GRAPH_TEMPLATE = pathlib.Path(__file__).with_name("graph_loop.py")  # coordination-graph learners
# What a compile of each template's loop takes on 2 shared cores (docs/performance.md), for the note on stderr.
_COMPILE_TIMES = {_TEMPLATE: "5-20 s", _GRAPH_TEMPLATE: "1-2 min"}
_MARKER = "reset = step = index = CACHE = None"  # the template's line that the model's imports replace
_LIBRARIES = {"numba", "numpy", "llvmlite"}  # compiled by numba's own implementations, not from their source
_build_lock = threading.Lock()
_IMPORTED_AT = time.time()


def cache_dir():
    """Where the generated loop modules go (numba's cache of each goes beside it, in its
    ``__pycache__``, unless ``NUMBA_CACHE_DIR`` is set): ``$SPARSE_LEARNERS_CACHE_DIR``,
    else ``$NUMBA_CACHE_DIR/sparse_learners``, else ``$XDG_CACHE_HOME/sparse_learners``
    (``XDG_CACHE_HOME`` defaults to ``~/.cache``)."""
    if os.environ.get("SPARSE_LEARNERS_CACHE_DIR"):
        return pathlib.Path(os.environ["SPARSE_LEARNERS_CACHE_DIR"])
    if os.environ.get("NUMBA_CACHE_DIR"):
        return pathlib.Path(os.environ["NUMBA_CACHE_DIR"]) / "sparse_learners"
    return pathlib.Path(os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache") / "sparse_learners"


def episode_runner(reset, step, index):
    """``run_episodes`` of :mod:`sparse_learners.episode_loop` for one model's ``reset``,
    ``step`` and ``index``: from the disk cache when it can be (see the module docstring),
    else compiled in the process. Built once per model and process; safe to call from
    several threads at once."""
    with _build_lock:
        return _episode_runner(reset, step, index)


def graph_episode_runner(reset, step, index, active_pairs, context_index, run_actions=0):
    """``run_episodes`` of :mod:`sparse_learners.graph_loop` (coordination-graph learners) for
    one model's functions and its compiled graph's ``active_pairs`` and ``context_index``;
    cached on disk like :func:`episode_runner`. ``run_actions``: every agent's number of
    actions if they all have the same (compiled in as a constant: the loops along one
    agent's actions then have a known length), else 0."""
    with _build_lock:
        return _graph_episode_runner(reset, step, index, active_pairs, context_index, int(run_actions))


@functools.lru_cache(maxsize=None)
def _episode_runner(reset, step, index):
    return _runner({"reset": reset, "step": step, "index": index}, None)


@functools.lru_cache(maxsize=None)
def _graph_episode_runner(reset, step, index, active_pairs, context_index, run_actions):
    functions = {"reset": reset, "step": step, "index": index, "active_pairs": active_pairs,
                 "context_index": context_index}
    return _runner(functions, _GRAPH_TEMPLATE, {"RUN_ACTIONS": run_actions})


def _runner(functions, template, constants=None):
    """The template's (``None``: :data:`_TEMPLATE`) ``run_episodes`` on ``functions`` and the
    integer ``constants`` (``{name: value}``) it takes."""
    template = template or _TEMPLATE
    constants = constants or {}
    generated = loop_module_source(functions, template, constants)
    edited = edited_since_start(functions)
    if generated is None:
        module = _compile_in_process(functions, "not cached: its functions cannot be imported by name, see"
                                                " docs/learners.md", template, constants)
    elif edited:
        # This process may hold the code from before the edit: caching it under the new
        # sources' hash would hand it to every later process.
        module = _compile_in_process(functions, f"not cached: {edited[0]} changed after this process started",
                                     template, constants)
    else:
        try:
            module = _import_generated(*generated, cache_dir(), template)
        except OSError as error:  # an unwritable cache directory: compile in the process instead
            module = _compile_in_process(functions, f"not cached: cannot write {cache_dir()} ({error.strerror})",
                                         template, constants)
    return module.run_episodes


def loop_module_source(functions, template=None, constants=None):
    """``(name, text)`` of the loop module generated for a model's ``functions``
    (``{"reset": ..., "step": ..., "index": ...}``, ``numba.njit`` dispatchers), or ``None``
    when one of them cannot be imported by its qualified name or a source it compiles in
    cannot be read.

    ``text`` is the template (``None``: :mod:`sparse_learners.episode_loop`; or
    :mod:`sparse_learners.graph_loop`) with the model's imports and the integer ``constants``
    (``{name: value}``) in place of its marked line; ``name`` ends in a hash of ``text``, of the sources the
    loop compiles in (:func:`_compiled_in_files`, the kernels and graphs modules included) and of numba's and
    numpy's versions.
    """
    header = []
    for name, function in functions.items():
        qualified = _qualified_name(function)
        if qualified is None:
            return None
        module, qualname = qualified
        header += [f"import {module} as _{name}_module", f"{name} = _{name}_module.{qualname}"]
    constants = constants or {}
    header += [f"{name} = {int(value)}" for name, value in constants.items()]
    header.append("CACHE = True")
    template = template or _TEMPLATE
    text = (f"# Generated by sparse_learners.engine from sparse_learners/{template.name} for the model functions"
            f" imported below.\n{_template_with(header, template, [*functions, *constants])}")
    digest = hashlib.sha256(text.encode())
    try:
        contents = [pathlib.Path(f).read_bytes()
                    for f in _compiled_in_files(functions.values()) | {kernels.__file__, graphs.__file__}]
    except OSError:
        return None
    for content in sorted(hashlib.sha256(c).hexdigest() for c in contents):  # path- and order-independent
        digest.update(content.encode())
    digest.update(f"numba {numba.__version__} numpy {np.__version__}".encode())
    model_module = _qualified_name(functions["step"])[0].replace(".", "_")
    return f"{template.stem}_{model_module}_{digest.hexdigest()[:20]}", text


def edited_since_start(functions):
    """The sources the loop would compile in for ``functions`` that were modified after this
    process started (so that its functions may predate them), sorted."""
    started = _process_start_time()
    return sorted(f for f in _compiled_in_files(functions.values()) if os.stat(f).st_mtime >= started)


def _process_start_time():
    """When this process started, in seconds since the epoch, rounded down to the second
    (Linux's ``/proc``); elsewhere, when this module was imported."""
    try:
        with open("/proc/self/stat") as stat:
            start_ticks = int(stat.read().rsplit(")", 1)[1].split()[19])  # field 22, the start time
        with open("/proc/stat") as stat:
            boot = next(int(line.split()[1]) for line in stat if line.startswith("btime "))
        return boot + start_ticks // os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return _IMPORTED_AT


def _template_with(lines, template, names):
    """The text of ``template`` (a path) with its marked line (``reset = step = index = ...
    = CACHE = None``, one of ``names`` each) replaced by ``lines``."""
    marker = " = ".join([*names, "CACHE = None"])
    template = template.read_text()
    start = template.index(marker)
    end = template.index("\n", start)
    return template[:start] + "\n".join(lines) + template[end:]


def _qualified_name(function):
    """``(module, qualname)`` under which ``function`` can be imported, or ``None``."""
    py_func = getattr(function, "py_func", None)
    if py_func is None or "<" in py_func.__qualname__:  # "<locals>", "<lambda>"
        return None
    module = sys.modules.get(py_func.__module__)
    if not str(getattr(module, "__file__", None) or "").endswith(".py"):
        return None
    found = module
    for part in py_func.__qualname__.split("."):
        found = getattr(found, part, None)
    return (py_func.__module__, py_func.__qualname__) if found is function else None


def _compiled_in_files(functions):
    """Source files of the Python functions the loop may compile in: ``functions`` and,
    transitively, the functions (compiled or ``register_jitable``) their globals and
    closures reach, numba's, numpy's and the standard library's excepted."""
    files, seen = set(), set()
    todo = list(functions)
    while todo:
        function = todo.pop()
        if isinstance(function, CPUDispatcher):
            function = function.py_func
        if not isinstance(function, types.FunctionType) or function in seen or _is_library(function):
            continue
        seen.add(function)
        files.add(function.__code__.co_filename)
        names = _global_names(function.__code__)
        for name in names:
            value = function.__globals__.get(name)
            if inspect.ismodule(value):  # module.attribute: any of the names may be the attribute
                todo += [getattr(value, attribute, None) for attribute in names]
            else:
                todo.append(value)
        todo += [cell.cell_contents for cell in function.__closure__ or ()]
    return files


def _global_names(code):
    """The global and attribute names ``code`` and the code nested in it use."""
    names = set(code.co_names)
    for constant in code.co_consts:
        if isinstance(constant, types.CodeType):
            names |= _global_names(constant)
    return names


def _is_library(function):
    """Whether ``function`` belongs to numba, numpy, llvmlite or the standard library."""
    top = (function.__module__ or "").split(".")[0]
    return top in _LIBRARIES or top in sys.stdlib_module_names


def _import_generated(name, text, directory, template):
    """Write the module ``name`` with ``text`` (generated from ``template``) into
    ``directory`` unless it is there already, and import it."""
    path = directory / f"{name}.py"
    if not (path.exists() and path.read_text() == text):
        directory.mkdir(parents=True, exist_ok=True)
        _write_atomically(path, text)
    module = sys.modules.get(name)
    if module is None:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # numba's cached code refers to its module by name
        spec.loader.exec_module(module)
        _announce_compiles(module, template, f"cached in {directory}")
    return module


def _write_atomically(path, text):
    """Write ``text`` to a temporary file beside ``path`` and rename it into place, so that
    two processes or threads writing at once never leave (or let anyone read) half a file."""
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w") as file:
            file.write(text)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def _compile_in_process(functions, why, template=None, constants=None):
    """The template's loop compiled on ``functions`` (and ``constants``) in this process,
    without a disk cache."""
    template = template or _TEMPLATE
    constants = constants or {}
    module = types.ModuleType(f"sparse_learners.{template.stem}")
    module.__dict__.update(functions, **constants, CACHE=False)
    names = [*functions, *constants]
    text = _template_with([f"# {', '.join(names)}: set by sparse_learners.engine; CACHE = False"], template, names)
    exec(compile(text, str(template), "exec"), module.__dict__)  # the template's line numbers in tracebacks
    _announce_compiles(module, template, why)
    return module


def _announce_compiles(module, template, where):
    """Say on stderr, once, when numba starts compiling ``module``'s loop, made from
    ``template`` (a disk-cache hit compiles nothing and says nothing)."""
    model = getattr(module.step, "py_func", module.step).__module__
    message = (f"sparse_learners: compiling the engine's loop for the compiled model of {model}"
               f" ({_COMPILE_TIMES[template]}; {where})")
    event.register("numba:compile", _CompileNote({module.run_episodes, module.loop}, message))


class _CompileNote(event.Listener):
    """Prints ``message`` on stderr at the start of the first compile of one of ``dispatchers``."""

    def __init__(self, dispatchers, message):
        self._dispatchers, self._message = dispatchers, message

    def on_start(self, compile_event):
        if self._message is not None and compile_event.data["dispatcher"] in self._dispatchers:
            print(self._message, file=sys.stderr, flush=True)
            self._message = None

    def on_end(self, compile_event):
        pass


class ModelFault(ValueError):
    """A compiled model (or its graph) returned what the protocol does not allow; the loop
    stopped before using it. ``episodes``: the episodes of the call completed before it."""

    def __init__(self, message, episodes):
        super().__init__(message)
        self.episodes = episodes


def fault_array():
    """The ``fault`` buffer of the loops (see :func:`sparse_learners.kernels.flag_fault`)."""
    return np.zeros(5, dtype=np.int64)


def check_fault(fault, *, n_states=None, row_counts=None, groups=None, n_pairs=None):
    """Raise :class:`ModelFault` naming what a loop recorded in ``fault``, if anything
    (``n_states``, ``row_counts``, ``groups`` and ``n_pairs``: the bounds broken, for the
    message)."""
    code, episode, steps, value, group = (int(v) for v in fault)
    if code == 0:
        return
    if code == kernels.FAULT_STATE_INDEX:
        what = f"the compiled model's index returned {value}, outside 0 .. {n_states} - 1 (n_states)"
    elif code == kernels.FAULT_REWARD:
        what = "the compiled model's step returned rewards whose sum is not a finite number"
    elif code == kernels.FAULT_PAIR:
        what = f"the compiled graph's active_pairs returned pair {value}, outside 0 .. {n_pairs} - 1"
    elif code == kernels.FAULT_PAIR_COUNT:
        what = f"the compiled graph's active_pairs returned a count of {value}, outside 0 .. {n_pairs} (its pairs)"
    else:
        what = (f"the compiled graph's context_index returned {value} for group {groups[group]}, outside"
                f" 0 .. {row_counts[group] - 1}")
    where = f"in episode {episode} of this call, after {steps} step(s); the engine stopped before using it"
    raise ModelFault(f"{what}, {where} (the compiled model protocol is in docs/learners.md)", episode)


def workspace(state_size, n_actions, n_joint_actions):
    """The buffers ``run_episodes`` works in (it allocates nothing itself): ``state``,
    ``actions``, ``rewards``, ``uniforms``, ``ind_rows``, ``next_ind_rows``, ``scratch``."""
    n_agents = len(n_actions)
    return (np.empty(state_size, np.int64), np.empty(n_agents, np.int64), np.empty(n_agents), np.empty(n_agents),
            np.empty(n_agents, np.int64), np.empty(n_agents, np.int64),
            np.empty(kernels.scratch_size(n_joint_actions, n_actions)))


def graph_workspace(state_size, n_agents, n_pairs, largest_enumerated, max_actions):
    """The buffers :mod:`sparse_learners.graph_loop`'s ``run_episodes`` works in:
    ``state``, ``actions``, ``rewards``, ``uniforms``, ``best`` (the greedy next joint action),
    ``pair_ids``, two situations of ``rule_groups``, ``rule_rows`` (up to ``n_pairs + n_agents``
    rules each), ``roots`` (each agent's component), ``members``, ``covered``, ``values``
    (the values of the rules at the actions taken), ``targets``, ``agent_values``, an
    enumerated component's ``joint`` values and ``weights`` (``(1, largest_enumerated)``),
    ``scratch``, for enumerating a component each agent's ``position`` in it and prefix
    ``digits`` (``digits[1 + k]`` the action of the agent at position ``k``; ``digits[0]``
    stays 0, the row of a single-agent rule), its rules' ``bases``, ``lowers``,
    ``level_starts``, the ``levels`` of partial combinations (float64, two halves of
    ``largest_enumerated``: no level before the last holds more), a tuple for max-plus
    (:func:`sparse_learners.graphs.max_plus_workspace`'s arrays, then the component's
    ``action_counts``, ``factor_sizes``, ``factor_positions``, uniforms ``by_position`` and
    ``chosen`` actions), the last-level rules' row ``bounds`` (float64
    ``(n_rules, max_actions)``) of a first-maximum enumeration, and for an update each
    active rule's ``cells`` (its entry at the actions taken, in the flat tables) and the
    ``next_values`` of the next state's rules at ``a*``; and for the decisions each
    component's ``rule_counts`` (by its lowest agent)."""
    n_rules = n_pairs + n_agents
    integers = [np.empty(n, np.int64) for n in (state_size, n_agents)]
    floats = [np.empty(n) for n in (n_agents, n_agents)]
    integers_2 = [np.empty(n, np.int64) for n in (n_agents, n_pairs, n_rules, n_rules, n_rules, n_rules, n_agents,
                                                   n_agents, n_agents)]
    floats_2 = [np.empty(n) for n in (n_rules, n_rules, n_agents)]
    component = [np.empty((1, largest_enumerated)), np.empty((1, largest_enumerated)),
                 np.empty(max(largest_enumerated, max_actions))]
    enumeration = [np.empty(n_agents, np.int64), np.zeros(n_agents + 1, np.int64)] + [
        np.empty(n, np.int64) for n in (n_rules, n_rules, n_agents + 1)]
    max_plus = graphs.max_plus_workspace(max(n_agents, 2), n_rules, 2, max_actions) + (
        np.empty(n_agents, np.int64), np.empty(n_rules, np.int64), np.zeros((n_rules, 2), np.int64),
        np.empty(n_agents), np.empty(n_agents, np.int64))
    return tuple(integers + floats + integers_2 + floats_2 + component + enumeration
                 + [np.empty(2 * largest_enumerated), max_plus, np.empty((n_rules, max_actions)),
                    np.empty(n_rules, np.int64), np.empty(n_rules), np.empty(n_agents, np.int64)])
