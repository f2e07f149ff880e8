"""The rules of the pursuit game, written once, as pure functions on integer cells.

Every entity is a *cell* ``y * grid_size + x`` on the torus, with ``x`` the column
(``right`` is ``+x``) and ``y`` the row (``up`` is ``-y``; row 0 is drawn on top).
Randomness comes only from a ``numpy.random.Generator`` passed in, and only
through ``rng.random()``, so that every caller (the ParallelEnv, the learning engine's
compiled model, the tests' interpreted calls) consumes the same stream in the same order
and produces identical games.

The functions are plain Python in the subset numba compiles. ``register_jitable``
leaves them plain Python when called from Python and lets numba compile them inline
when they are called from ``numba.njit`` code; there is no second copy of any rule but
the two-predator fast paths below, each proved equal to the general one.
The ParallelEnv steps through :func:`compiled_play_step`, the same functions compiled
(cached on disk with this file, so an edit here recompiles them).

Any number ``n >= 2`` of predators: a configuration is ``cells = [prey, predator_0, ...,
predator_{n-1}]`` (an int64 array where a function writes into it; any sequence where it
only reads it). :func:`step_into` is the game for every ``n``; the scalar functions
(:func:`step`, :func:`move_predators`, ...) are the two-predator game on plain integers,
the ParallelEnv's and the engine's fast path for ``n = 2`` (measured faster:
docs/performance.md). They share the prey's rule (:func:`prey_choice`) and the relocation
draws (:func:`random_cell`). Three rules exist twice, for ``n = 2`` and for any ``n``, each
pair proved equal by the tests: the predators' move (:func:`move_predators` /
:func:`move_predators_into`, on every two-predator state, joint action and random draw,
``tests/pursuit_env/test_npred_rules.py``), the start (:func:`random_start` /
:func:`random_start_into`) and the state index (:func:`relative_index` /
:func:`relative_cells_index`, on every state).
"""

import ctypes
import functools
from numbers import Integral

from llvmlite import ir
from numba import float64, int64, njit, types
from numba.core import cgutils
from numba.extending import intrinsic, make_attribute_wrapper, models, overload_method, register_jitable, register_model

# Actions.
STAY, UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3, 4
N_ACTIONS = 5
ACTION_NAMES = ("stay", "up", "down", "left", "right")
DX = (0, 0, 0, -1, 1)
DY = (0, -1, 1, 0, 0)
OPPOSITE = (0, 2, 1, 4, 3)  # the action that undoes each action

# Events of a step, as returned by :func:`step` and given in ``infos[agent]["event"]``;
# ``EVENT_NAMES[event]`` is an event's name. The same codes are the per-predator outcomes
# of :func:`move_predators_into`.
NONE, CAPTURE, COLLISION, FAILED_CAPTURE = 0, 1, 2, 3
EVENT_NAMES = ("none", "capture", "collision", "failed_capture")
_SENT_BACK = 4  # move_predators_into's mark of a collider already sent back (never returned)


@register_jitable
def move(cell, action, grid_size):
    """Cell reached from ``cell`` by ``action`` on the torus."""
    x = cell % grid_size
    y = cell // grid_size
    x = (x + DX[action]) % grid_size
    y = (y + DY[action]) % grid_size
    return y * grid_size + x


@register_jitable
def distance(a, b, grid_size):
    """Toroidal Manhattan distance between cells ``a`` and ``b``."""
    dx = abs(a % grid_size - b % grid_size)
    dy = abs(a // grid_size - b // grid_size)
    return min(dx, grid_size - dx) + min(dy, grid_size - dy)


def neighbor_table(grid_size):
    """``table[cell][action]``: the cell each action leads to, for every cell (see :func:`move`).

    The step functions below take this table rather than recomputing moves; pass it
    as a list of tuples from Python (fast indexing) or as an int64 array of shape
    ``(grid_size**2, 5)`` from compiled code.
    """
    return [tuple(move(cell, action, grid_size) for action in range(N_ACTIONS)) for cell in range(grid_size * grid_size)]


@register_jitable
def random_cell(rng, n_cells, blocked):
    """Uniformly random cell not in the sequence ``blocked`` (rejection: ``int(u * n_cells)``
    for draws ``u`` of ``rng.random()`` until one is free)."""
    while True:
        cell = int(rng.random() * n_cells)
        free = True
        for k in range(len(blocked)):
            if blocked[k] == cell:
                free = False
                break
        if free:
            return cell


@register_jitable
def random_start(rng, n_cells):
    """Uniformly random valid configuration ``(prey, predator_0, predator_1)``."""
    prey = int(rng.random() * n_cells)
    p0 = random_cell(rng, n_cells, (prey, prey))
    p1 = random_cell(rng, n_cells, (prey, p0))
    return prey, p0, p1


@register_jitable
def random_start_into(cells, rng, n_cells):
    """Write a uniformly random valid configuration into ``cells`` (int64 ``(n + 1,)``): the
    prey anywhere, then each predator in agent order anywhere free. For ``n = 2`` the draws
    and the result are :func:`random_start`'s."""
    cells[0] = int(rng.random() * n_cells)
    for i in range(1, len(cells)):
        cells[i] = cells[0]  # a placeholder, blocked anyway
    for i in range(1, len(cells)):
        cells[i] = random_cell(rng, n_cells, cells)


@register_jitable
def move_predators(prey, p0, p1, a0, a1, rng, neighbors, grid_size, relocate_on_collision=True):
    """Move both predators simultaneously and judge the outcome against ``prey``.

    Returns ``(event, failed, p0, p1)``: the event code, the index of the predator
    whose unsupported move onto the prey failed (``-1`` if none), and the predators'
    new cells after any relocation. Colliding predators are relocated, or with
    ``relocate_on_collision=False`` go back to the cells they came from.
    """
    n_cells = len(neighbors)
    n0 = neighbors[p0][a0]
    n1 = neighbors[p1][a1]
    if n0 == n1:
        # Collision (both moved there, or one moved onto the other standing still;
        # two predators swapping cells never meet).
        if not relocate_on_collision:
            return COLLISION, -1, p0, p1
        r0 = random_cell(rng, n_cells, (prey, prey))
        r1 = random_cell(rng, n_cells, (prey, r0))
        return COLLISION, -1, r0, r1
    if n0 == prey:
        if a1 == STAY and distance(p1, prey, grid_size) == 1:
            return CAPTURE, -1, n0, n1
        return FAILED_CAPTURE, 0, random_cell(rng, n_cells, (prey, n1)), n1
    if n1 == prey:
        if a0 == STAY and distance(p0, prey, grid_size) == 1:
            return CAPTURE, -1, n0, n1
        return FAILED_CAPTURE, 1, n0, random_cell(rng, n_cells, (prey, n0))
    return NONE, -1, n0, n1


@register_jitable
def _is_relocated(outcome, relocate_on_collision):
    return outcome == FAILED_CAPTURE or (outcome == COLLISION and relocate_on_collision)


@register_jitable
def move_predators_into(cells, actions, rng, neighbors, grid_size, relocate_on_collision, capture_support, outcomes):
    """Move all ``n`` predators simultaneously and judge the outcome against the prey's cell.

    ``cells``: int64 ``(n + 1,)``, ``[prey, predator_0, ...]``; the predators' cells are
    replaced by their cells after the move and any relocation. ``actions``: ``(n,)``.
    ``outcomes``: int64 ``(n,)``, overwritten with each predator's outcome: ``COLLISION``
    (its destination is another's, or with ``relocate_on_collision=False`` a collider's
    that went back), ``CAPTURE`` (the lone mover onto the prey and its supporters, when at
    least ``capture_support`` other predators next to the prey stayed and were not collided
    with), ``FAILED_CAPTURE`` (the lone mover onto the prey without that support) or
    ``NONE``. Colliders are relocated (or sent back), then failed capturers: every relocated
    predator, in agent order, goes to a uniformly random cell that is neither the prey's nor
    that of a predator not relocated or relocated before it. Returns the step's event:
    ``CAPTURE`` if any, else ``COLLISION`` if any, else ``FAILED_CAPTURE`` if any, else ``NONE``.
    Allocates nothing (compiled with ``_nrt=False`` by the engine).
    """
    n = len(actions)
    prey = cells[0]
    for i in range(n):
        cells[1 + i] = neighbors[cells[1 + i]][actions[i]]
        outcomes[i] = NONE
    collided = False
    for i in range(n):
        for j in range(i + 1, n):
            if cells[1 + i] == cells[1 + j]:
                outcomes[i] = COLLISION
                outcomes[j] = COLLISION
                collided = True
    if collided and not relocate_on_collision:
        # Colliders go back where they came from; a predator that moved into such a cell
        # collides too, and goes back in turn (until no destination is taken).
        pending = True
        while pending:
            pending = False
            for i in range(n):
                if outcomes[i] == COLLISION:
                    back = neighbors[cells[1 + i]][OPPOSITE[actions[i]]]
                    cells[1 + i] = back
                    outcomes[i] = _SENT_BACK
                    for j in range(n):
                        if outcomes[j] == NONE and cells[1 + j] == back:
                            outcomes[j] = COLLISION
                            pending = True
        for i in range(n):
            if outcomes[i] == _SENT_BACK:
                outcomes[i] = COLLISION
    event = COLLISION if collided else NONE
    mover = -1  # the lone mover onto the prey (several movers onto it collide)
    for i in range(n):
        if outcomes[i] == NONE and cells[1 + i] == prey:
            mover = i
    if mover >= 0:
        support = 0
        for j in range(n):
            if j != mover and outcomes[j] == NONE and actions[j] == STAY and distance(cells[1 + j], prey, grid_size) == 1:
                support += 1
        if support >= capture_support:
            outcomes[mover] = CAPTURE
            for j in range(n):
                if j != mover and outcomes[j] == NONE and actions[j] == STAY and distance(cells[1 + j], prey, grid_size) == 1:
                    outcomes[j] = CAPTURE
            event = CAPTURE
        else:
            outcomes[mover] = FAILED_CAPTURE
            if not collided:
                event = FAILED_CAPTURE
    # Relocation: the relocated predators first stand on the prey's cell (so that they block
    # nothing extra), then each in agent order draws a cell free of the prey and of the others.
    relocated = False
    for i in range(n):
        if _is_relocated(outcomes[i], relocate_on_collision):
            cells[1 + i] = prey
            relocated = True
    if relocated:
        n_cells = len(neighbors)
        for i in range(n):
            if _is_relocated(outcomes[i], relocate_on_collision):
                cells[1 + i] = random_cell(rng, n_cells, cells)
    return event


@register_jitable
def prey_choice(u, cells, neighbors, stay_probability):
    """The prey's fixed policy, for ``cells = [prey, predator_0, ...]`` (any sequence) and one
    uniform draw ``u`` in ``[0, 1)``: stay with ``stay_probability``, else move to a uniformly
    chosen free 4-neighbour (not a predator's cell); stay when none is free (possible from
    four predators on). Returns the prey's new cell.

    ``u`` decides both: the prey stays iff ``u < stay_probability``; otherwise
    ``(u - stay_probability) / (1 - stay_probability)`` is again uniform on ``[0, 1)`` and
    picks among the free neighbours, taken in the order up, down, left, right.
    """
    prey = cells[0]
    if u < stay_probability:
        return prey
    around = neighbors[prey]
    free = 0  # bit k: neighbour UP + k is free
    n_free = 0
    for k in range(4):
        target = around[UP + k]
        blocked = False
        for i in range(1, len(cells)):
            if cells[i] == target:
                blocked = True
                break
        if not blocked:
            free |= 1 << k
            n_free += 1
    if n_free == 0:
        return prey
    choice = int((u - stay_probability) / (1.0 - stay_probability) * n_free)
    last = prey
    for k in range(4):
        if free >> k & 1:
            last = around[UP + k]
            if choice == 0:
                return last
            choice -= 1
    return last  # only if rounding made the choice n_free: the last free neighbour


@register_jitable
def move_prey(prey, p0, p1, rng, neighbors, stay_probability):
    """The prey's move with two predators, at ``p0`` and ``p1``: :func:`prey_choice` of one draw."""
    return prey_choice(rng.random(), (prey, p0, p1), neighbors, stay_probability)


@register_jitable
def step(prey, p0, p1, a0, a1, rng, neighbors, grid_size, stay_probability, relocate_on_collision=True):
    """One whole step of the game: predators move, outcome, then (unless captured) the prey.

    Returns ``(event, failed, prey, p0, p1)``; see :func:`move_predators`.
    """
    event, failed, p0, p1 = move_predators(prey, p0, p1, a0, a1, rng, neighbors, grid_size, relocate_on_collision)
    if event != CAPTURE:
        prey = move_prey(prey, p0, p1, rng, neighbors, stay_probability)
    return event, failed, prey, p0, p1


@register_jitable
def step_into(cells, actions, rng, neighbors, grid_size, stay_probability, relocate_on_collision, capture_support,
              outcomes):
    """One whole step for any number of predators: :func:`move_predators_into`, then (unless
    captured) the prey's :func:`prey_choice` of one draw (``cells[0]``). Returns the step's event;
    ``outcomes`` holds each predator's. For two predators with ``capture_support=1`` it is
    :func:`step`, draw for draw."""
    event = move_predators_into(cells, actions, rng, neighbors, grid_size, relocate_on_collision, capture_support,
                                outcomes)
    if event != CAPTURE:
        cells[0] = prey_choice(rng.random(), cells, neighbors, stay_probability)
    return event


@register_jitable
def outcome_reward(outcome, capture, collision, failed_capture, step_reward):
    """Local reward of a predator whose outcome (:func:`move_predators_into`) is ``outcome``."""
    if outcome == CAPTURE:
        return capture
    if outcome == COLLISION:
        return collision
    if outcome == FAILED_CAPTURE:
        return failed_capture
    return step_reward


@register_jitable
def local_reward(agent, event, failed, capture, collision, failed_capture, step_reward):
    """Local reward of predator ``agent`` (0 or 1) for a step's ``(event, failed)``."""
    if event == CAPTURE:
        return capture
    if event == COLLISION:
        return collision
    if event == FAILED_CAPTURE and failed == agent:
        return failed_capture
    return step_reward


def outcome_rewards(capture, collision, failed_capture, step_reward):
    """:func:`local_reward` of every outcome: ``table[event][failed + 1][agent]`` (nested lists)."""
    values = (capture, collision, failed_capture, step_reward)
    return [
        [[local_reward(agent, event, failed, *values) for agent in range(2)] for failed in (-1, 0, 1)]
        for event in range(len(EVENT_NAMES))
    ]


@register_jitable
def relative_cell(cell, prey, grid_size):
    """Cell of ``cell`` in the frame where the prey sits at cell 0 (``(x, y) = (0, 0)``)."""
    dx = (cell % grid_size - prey % grid_size) % grid_size
    dy = (cell // grid_size - prey // grid_size) % grid_size
    return dy * grid_size + dx


@register_jitable
def relative_position(cell, prey, grid_size):
    """``(dx, dy)``: the column and row of :func:`relative_cell`."""
    r = relative_cell(cell, prey, grid_size)
    return r % grid_size, r // grid_size


@register_jitable
def relative_configuration(prey, p0, p1, grid_size):
    """``r0 * grid_size**2 + r1``: both predators' :func:`relative_cell` s as one integer.

    Defined for every configuration, also after a capture (a predator on the prey's cell,
    ``r = 0``), unlike :func:`state_index`. The observations are a function of it.
    """
    return relative_cell(p0, prey, grid_size) * grid_size * grid_size + relative_cell(p1, prey, grid_size)


def relative_cells(relative, grid_size):
    """Inverse of :func:`relative_configuration`: the predators' relative cells ``(r0, r1)``."""
    return divmod(relative, grid_size * grid_size)


@register_jitable
def relative_index(r0, r1, n_cells):
    """Index in ``0 .. (n_cells - 1) * (n_cells - 2) - 1`` of the relative cells ``(r0, r1)``.

    The state is the pair of predator cells relative to the prey, ``r0 != r1`` and both
    in ``1 .. n_cells - 1`` (0 is the prey's own cell). The bijection is
    ``(r0 - 1) * (n_cells - 2) + (r1 - 1 - [r1 > r0])``: row-major over ``r0``, then
    over ``r1`` with ``r0`` skipped.
    """
    return (r0 - 1) * (n_cells - 2) + r1 - 1 - (1 if r1 > r0 else 0)


@register_jitable
def state_index(prey, p0, p1, grid_size):
    """State index of a configuration: :func:`relative_index` of its :func:`relative_cell` s."""
    r0 = relative_cell(p0, prey, grid_size)
    r1 = relative_cell(p1, prey, grid_size)
    return relative_index(r0, r1, grid_size * grid_size)


@register_jitable
def index_to_relative(index, grid_size):
    """Inverse of :func:`state_index`: the relative cells ``(r0, r1)`` of state ``index``."""
    n_cells = grid_size * grid_size
    r0 = index // (n_cells - 2) + 1
    r1 = index % (n_cells - 2) + 1
    if r1 >= r0:
        r1 += 1
    return r0, r1


def n_states(grid_size):
    """Number of reachable states: ``(n - 1) * (n - 2)`` for ``n = grid_size**2`` cells."""
    n_cells = grid_size * grid_size
    return (n_cells - 1) * (n_cells - 2)


def n_states_of(grid_size, n_predators):
    """Number of reachable states with ``n_predators``: ``(N - 1)(N - 2)...(N - n)`` for
    ``N = grid_size**2`` cells (distinct predators, none on the prey). :func:`n_states` for two."""
    n_cells = grid_size * grid_size
    count = 1
    for i in range(1, n_predators + 1):
        count *= n_cells - i
    return count


def checked_grid_size(grid_size):
    """``grid_size`` as an int, or ``ValueError`` unless it is an integer >= 3 (on a smaller
    torus a cell's four neighbours are not four distinct cells)."""
    if isinstance(grid_size, bool) or not isinstance(grid_size, Integral) or grid_size < 3:
        raise ValueError(f"grid_size must be an integer >= 3, got {grid_size!r}")
    return int(grid_size)


def checked_capture_support(capture_support, n_predators):
    """``capture_support`` as an int, or ``ValueError`` unless it is an integer in
    ``[0, min(n_predators - 1, 3)]``: a mover's supporters are other predators standing on
    the prey's other three neighbours."""
    most = min(n_predators - 1, 3)
    if (isinstance(capture_support, bool) or not isinstance(capture_support, Integral)
            or not 0 <= capture_support <= most):
        raise ValueError(f"capture_support must be an integer in [0, {most}] with {n_predators} predators"
                         f" (the other predators next to the prey, at most 3), got {capture_support!r}")
    return int(capture_support)


@register_jitable
def relative_cells_index(cells, relative, n_cells):
    """State index of ``cells = [prey, predator_0, ...]`` (any sequence), predators on distinct
    cells other than the prey's: ``relative[prey, cell]`` is :func:`relative_cell`.

    The predators' relative cells ``r_i`` in ``1 .. N - 1`` (``N = n_cells``) are ranked as a
    partial permutation: ``k_i = r_i - 1 - #{j < i: r_j < r_i}`` in ``0 .. N - 2 - i``, and the
    index is the mixed-radix number ``(...(k_0 (N - 2) + k_1)(N - 3) + k_2 ...)``, row-major
    over ``r_0``, then ``r_1``, ...: :func:`relative_index` for two predators.
    """
    prey = cells[0]
    n = len(cells) - 1
    index = 0
    for i in range(n):
        r = relative[prey, cells[1 + i]]
        rank = r - 1
        for j in range(i):
            if relative[prey, cells[1 + j]] < r:
                rank -= 1
        index = index * (n_cells - 1 - i) + rank
    return index


def index_to_relative_cells(index, n_predators, n_cells):
    """Inverse of :func:`relative_cells_index`: the predators' relative cells ``(r_0, ...)``."""
    ranks = []
    for i in reversed(range(n_predators)):
        index, rank = divmod(index, n_cells - 1 - i)
        ranks.append(rank)
    relative = []
    for rank in reversed(ranks):
        r = rank + 1  # the rank-th cell of 1 .. N - 1 not taken yet: skip the taken ones up to it
        for taken in sorted(relative):
            if taken <= r:
                r += 1
        relative.append(r)
    return tuple(relative)


# -- the ParallelEnv's compiled step --------------------------------------------------------


def bit_generator_addresses(generator):
    """``(next_double, state)``: addresses of a ``numpy.random.Generator``'s C function that
    :meth:`~numpy.random.Generator.random` calls and of the state it advances (numpy's
    ctypes interface). Valid while ``generator`` lives."""
    try:
        interface = generator.bit_generator.ctypes
    except AttributeError:
        raise TypeError(f"np_random must be a numpy.random.Generator, got {type(generator).__name__}") from None
    return ctypes.cast(interface.next_double, ctypes.c_void_p).value, interface.state_address


@intrinsic
def _call_next_double(typingctx, function, state):
    """``((double (*)(void *)) function)((void *) state)``."""

    def codegen(context, builder, signature, args):
        function_type = ir.FunctionType(ir.DoubleType(), [cgutils.voidptr_t])
        pointer = builder.inttoptr(args[0], function_type.as_pointer())
        return builder.call(pointer, [builder.inttoptr(args[1], cgutils.voidptr_t)])

    return types.float64(types.uintp, types.uintp), codegen


class _BitGeneratorStreamType(types.Type):
    """Numba type of a bit generator's ``(next_double, state)`` addresses, with a ``random()``
    method: a plain value, so the compiled step needs no reference counting."""

    def __init__(self):
        super().__init__(name="BitGeneratorStream")


_bit_generator_stream_type = _BitGeneratorStreamType()


@register_model(_BitGeneratorStreamType)
class _BitGeneratorStreamModel(models.StructModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, [("next_double", types.uintp), ("state", types.uintp)])


make_attribute_wrapper(_BitGeneratorStreamType, "next_double", "next_double")
make_attribute_wrapper(_BitGeneratorStreamType, "state", "state")


@intrinsic
def _bit_generator_stream(typingctx, next_double, state):
    """What the rules need of a Generator, ``random()``, drawn as the Generator itself draws it."""

    def codegen(context, builder, signature, args):
        stream = cgutils.create_struct_proxy(_bit_generator_stream_type)(context, builder)
        stream.next_double, stream.state = args
        return stream._getvalue()

    return _bit_generator_stream_type(types.uintp, types.uintp), codegen


@overload_method(_BitGeneratorStreamType, "random")
def _bit_generator_stream_random(stream):
    return lambda stream: _call_next_double(stream.next_double, stream.state)


@njit(cache=True, _nrt=False)
def play_step(prey, p0, p1, a0, a1, next_double, state, neighbors, grid_size, stay_probability,
              relocate_on_collision):
    """:func:`step` compiled, for a call from Python; also returns the predators' relative configuration.

    ``(next_double, state)`` are :func:`bit_generator_addresses` of the Generator to draw
    from: the draws, and the Generator's state afterwards, are those of :func:`step` with
    that Generator. ``neighbors``: int64 ``(grid_size**2, 5)``. Returns ``(event, failed,
    prey, p0, p1, relative)``, ``relative`` the :func:`relative_configuration` after the step.
    ``relocate_on_collision``: 0 or 1. The ParallelEnv calls it through
    :func:`compiled_play_step`, at well under half the cost of an interpreted :func:`step`
    (docs/performance.md).
    """
    event, failed, prey, p0, p1 = step(prey, p0, p1, a0, a1, _bit_generator_stream(next_double, state), neighbors,
                                       grid_size, stay_probability, relocate_on_collision)
    return event, failed, prey, p0, p1, relative_configuration(prey, p0, p1, grid_size)


# play_step's argument types as the ParallelEnv passes them: Python ints (the two addresses
# unsigned) and floats, and the int64 C-contiguous neighbour table.
PLAY_STEP_SIGNATURE = (int64,) * 5 + (types.uintp,) * 2 + (int64[:, ::1], int64, float64, int64)


@functools.cache
def compiled_play_step():
    """The compiled code of :func:`play_step` for ``PLAY_STEP_SIGNATURE``, as a Python callable.

    Calling it skips numba's per-call typing of the arguments (about a third of the cost of
    calling ``play_step``). Nothing checks the arguments' types: pass exactly those of the
    signature. Loaded from numba's disk cache when present, compiled otherwise.
    """
    return play_step.compile(PLAY_STEP_SIGNATURE)


@njit(cache=True, _nrt=False)
def play_step_into(cells, actions, outcomes, state_out, next_double, state, neighbors, grid_size, stay_probability,
                   relocate_on_collision, capture_support):
    """:func:`step_into` compiled, for a call from Python, with the ParallelEnv's global state.

    Arrays (int64, C-contiguous): ``cells`` ``(n + 1,)`` updated in place, ``actions``
    ``(n,)``, ``outcomes`` ``(n,)`` written, ``state_out`` ``(2 n,)`` written with the state
    after the step (``[dx_0, dy_0, dx_1, ...]``, :func:`relative_position` of each predator).
    ``(next_double, state)`` as for :func:`play_step`. Returns the step's event.
    """
    event = step_into(cells, actions, _bit_generator_stream(next_double, state), neighbors, grid_size,
                      stay_probability, relocate_on_collision, capture_support, outcomes)
    prey = cells[0]
    for i in range(len(actions)):
        dx, dy = relative_position(cells[1 + i], prey, grid_size)
        state_out[2 * i] = dx
        state_out[2 * i + 1] = dy
    return event


PLAY_STEP_INTO_SIGNATURE = (int64[::1],) * 4 + (types.uintp,) * 2 + (int64[:, ::1], int64, float64, int64, int64)


@functools.cache
def compiled_play_step_into():
    """The compiled code of :func:`play_step_into` for ``PLAY_STEP_INTO_SIGNATURE`` (see
    :func:`compiled_play_step`: the same unchecked fast call)."""
    return play_step_into.compile(PLAY_STEP_INTO_SIGNATURE)
