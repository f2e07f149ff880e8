"""The engine's episode loop, the template of the modules :mod:`sparse_learners.engine` generates.

This file is not imported as it is. For each compiled model the engine writes a copy of
it with the marked line below replaced by imports of that model's ``reset``, ``step``
and ``index`` (and ``CACHE = True``), so that the loop refers to them as module globals:
numba compiles them inline into it, and can cache the result on disk, which it cannot
for a loop that closes over other compiled functions. The loop is compiled without
numba's reference counting (``_nrt=False``: the atomic counts on every array passed
around took half its time), so neither it nor the model's functions may allocate arrays
or create array views: it works in the buffers of :func:`sparse_learners.engine.workspace`.
It is entered through ``run_episodes``, compiled with reference counting, which releases
what numba holds on the Generators it is passed (without it every call leaked them).
``nogil`` lets threads run it in parallel.
"""

import math

from numba import njit

from sparse_learners import kernels

reset = step = index = CACHE = None  # the model's functions: sparse_learners.engine replaces this line


@njit(nogil=True, cache=CACHE)
def run_episodes(*args):
    """:func:`loop`, called with reference counting (see the module's docstring)."""
    loop(*args)


@njit(nogil=True, _nrt=False, cache=CACHE)
def loop(data, starts, n_episodes, max_steps, env_rng, rng, joint_q, ind_flat, joint_w, ind_w, n_actions,
         coordinated_of, row_of, mode, temperature, epsilon, first_ties, learn, alpha, gamma, share_scheme, record,
         statistics, window, work, out_steps, out_returns, out_terminated, fault):
    """Run ``n_episodes`` episodes; learn from them if ``learn``.

    Episode ``k`` starts from ``starts[k % len(starts)]`` (int64 ``(n_starts, state_size)``)
    or, when ``starts`` has no rows, from ``reset``. ``env_rng`` drives the game, ``rng``
    the agents (one uniform per agent per decision). ``joint_q`` and ``ind_flat`` are
    the values tables in the kernels' layout, ``joint_w`` and ``ind_w`` their weights
    (:mod:`sparse_learners.kernels`). ``coordinated_of`` / ``row_of`` (``(n_states,)``)
    map a state index to its situation. ``mode``, ``temperature``, ``epsilon`` and
    ``first_ties`` choose actions as in :func:`sparse_learners.kernels.select`; ``alpha``,
    ``gamma`` and ``share_scheme`` update as in :func:`sparse_learners.kernels.update`.
    With ``record`` (utile coordination; false for every other learner), each learning
    update in an uncoordinated state adds its sample to ``statistics`` = ``(count, mean,
    spread)``, float64 ``(ind rows, n_joint_actions)``, with ``window`` as in
    :func:`sparse_learners.kernels.record`; otherwise ``statistics`` is not touched.
    Episodes end on termination or after ``max_steps`` steps (truncation: the last update
    bootstraps). Per-episode steps, global return and termination go to ``out_*`` (length
    ``n_episodes``); ``work`` is a :func:`sparse_learners.engine.workspace`.

    A state index outside ``0 .. n_states - 1`` or a step's rewards summing to no finite
    number stops the loop before it is used: :func:`sparse_learners.kernels.flag_fault`
    writes it into ``fault`` (int64 ``(5,)``, zeros on entry) and the episode's return so far
    into ``out_returns`` (the engine raises naming it).
    """
    n_agents = len(n_actions)
    n_states = len(row_of)
    state, actions, rewards, uniforms, ind_rows, next_ind_rows, scratch = work
    for episode in range(n_episodes):
        if not kernels.given_start(state, starts, episode):
            reset(state, env_rng, data)
        s = index(state, data)
        if not 0 <= s < n_states:
            kernels.flag_fault(fault, kernels.FAULT_STATE_INDEX, episode, 0, s, 0)
            return
        coordinated = coordinated_of[s]
        for i in range(n_agents):
            ind_rows[i] = row_of[s]
        steps = 0
        episode_return = 0.0
        terminated = False
        while True:
            kernels.draw_uniforms(rng, uniforms)
            kernels.select(joint_q, ind_flat, joint_w, ind_w, n_actions, coordinated, row_of[s], ind_rows,
                           uniforms, mode, temperature, epsilon, actions, scratch, first_ties)
            terminated = step(state, actions, env_rng, data, rewards)
            steps += 1
            global_reward = kernels.reward_sum(rewards)
            if not math.isfinite(global_reward):
                out_returns[episode] = episode_return
                kernels.flag_fault(fault, kernels.FAULT_REWARD, episode, steps, 0, 0)
                return
            episode_return += global_reward
            s_next, next_coordinated, next_row = s, False, 0
            if not terminated:
                # A terminal step looks nothing up: nothing is bootstrapped from it, and a
                # captured configuration is not one of the model's states.
                s_next = index(state, data)
                if not 0 <= s_next < n_states:
                    kernels.flag_fault(fault, kernels.FAULT_STATE_INDEX, episode, steps, s_next, 0)
                    return
                next_coordinated = coordinated_of[s_next]
                next_row = row_of[s_next]
            for i in range(n_agents):
                next_ind_rows[i] = next_row
            if learn:
                kernels.update(joint_q, ind_flat, joint_w, ind_w, n_actions, coordinated, row_of[s], ind_rows,
                               actions, rewards, global_reward, next_coordinated, next_row, next_ind_rows,
                               terminated, alpha, gamma, share_scheme, temperature, scratch)
                if record and not coordinated:
                    kernels.record(statistics[0], statistics[1], statistics[2], row_of[s], actions, n_actions,
                                   scratch, ind_flat, window)
            if terminated or steps >= max_steps:
                break
            s = s_next
            coordinated = next_coordinated
            for i in range(n_agents):
                ind_rows[i] = next_ind_rows[i]
        out_steps[episode] = steps
        out_returns[episode] = episode_return
        out_terminated[episode] = terminated

