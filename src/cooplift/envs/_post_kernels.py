"""What follows an environment's control period, compiled: task error, reward, requirement flags.

:func:`post` computes, for every world that stepped, the numbers
:class:`~cooplift.envs.worlds.EnvWorlds` used to compute with NumPy after each
step (one Python call instead of a dozen NumPy calls per step, which cost more
than one world's period).  The sums are NumPy's pairwise summation
(:func:`npsum`), so the task error and the reward are bit for bit those of
:func:`~cooplift.envs.worlds.task_errors` and
:func:`~cooplift.envs.worlds.rewards` (the suite checks it against the Python
period's environment).

Flags of a world after :func:`post` (``flag[w]``; ``which[w]`` and ``value[w]``
say more):

``OK``         the period ran, nothing ended the episode;
``STOPPED``    the period did not run to its end (the loop's code says why);
``OVER_LIMIT`` the task error is above ``error_limit``;
``ENVELOPE``   a commanded input (``which``) outside its actuator envelope;
``GROUND``     the task went below the ground (``value`` the lowest z [m]);
``GROUP``      a task group's error (group ``which``, ``value`` [m]) above ``E_max``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "ENVELOPE",
    "GROUND",
    "GROUP",
    "OK",
    "OVER_LIMIT",
    "STOPPED",
    "npsum",
    "post",
    "post_one",
    "rewind",
    "started",
    "take",
]

OK, STOPPED, OVER_LIMIT, ENVELOPE, GROUND, GROUP = 0, 1, 2, 3, 4, 5


@njit(cache=True)
def npsum(v):
    """``np.sum`` of a 1-D float array as NumPy sums it (pairwise, blocks of 8)."""
    n = v.shape[0]
    if n < 8:
        res = 0.0
        for i in range(n):
            res += v[i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = v[0], v[1], v[2], v[3]
        r4, r5, r6, r7 = v[4], v[5], v[6], v[7]
        i = 8
        while i < n - (n % 8):
            r0 += v[i]
            r1 += v[i + 1]
            r2 += v[i + 2]
            r3 += v[i + 3]
            r4 += v[i + 4]
            r5 += v[i + 5]
            r6 += v[i + 6]
            r7 += v[i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += v[i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return npsum(v[:n2]) + npsum(v[n2:])


#: Slots of :func:`post`'s constants ``k`` (one float array: fewer arguments to dispatch).
K_TASK_NAN, K_ES2, K_EFFORT, K_DT, K_LIMIT, K_ENVELOPE, K_FLOOR, K_AFTER, K_BOUND, K_CHUNK = range(
    10
)


@njit(cache=True, inline="always")
def task_error(y, task, w, task_nan, e):
    """World ``w``'s task error ``||y - task||`` [m] (0 where the task is NaN), with
    the sum in NumPy's order (:func:`npsum`, so it has the bits of
    :func:`cooplift.envs.worlds.task_errors`); ``e`` is scratch of ``y.shape[1]``
    entries or more.  One definition for :func:`post` and :func:`started`."""
    if task_nan:
        return 0.0
    ny = y.shape[1]
    for j in range(ny):
        d = y[w, j] - task[w, j]
        e[j] = d * d
    return math.sqrt(npsum(e[:ny]))


@njit(cache=True)
def post(todo, codes, i, y, task, ua, uc, lo, hi, u_scale, k, zcols, groups, out, out_i):
    """Error, reward and flag of every world; ``i[w] += 1`` where the period ran.

    ``k`` holds the constants (slots ``K_*``: whether the reference has no task,
    ``error_scale ** 2``, the effort weight, ``dt``, ``error_limit``, whether the
    actuator envelope is required, the ground's floor, ``error_after``,
    ``E_max``, the code of a period that ran); ``groups`` the first and
    one-past-last task column of each group (rows 0 and 1); ``out`` gets the
    error, the reward and the value (rows 0, 1, 2) and ``out_i`` the flag and
    which (rows 0, 1) of each world.

    Returns the number of worlds whose flag is not ``OK``.  Worlds not in
    ``todo`` keep their flag ``STOPPED`` and their ``i``.
    """
    task_nan = k[K_TASK_NAN] != 0.0
    es2, effort_weight, dt = k[K_ES2], k[K_EFFORT], k[K_DT]
    error_limit, envelope, ground_floor = k[K_LIMIT], k[K_ENVELOPE] != 0.0, k[K_FLOOR]
    error_after, error_bound, run_chunk = k[K_AFTER], k[K_BOUND], np.int64(k[K_CHUNK])
    group_lo, group_hi = groups[0], groups[1]
    err, reward, value = out[0], out[1], out[2]
    flag, which = out_i[0], out_i[1]
    W, ny = y.shape
    m = ua.shape[1]
    e = np.empty(max(ny, 1))
    un = np.empty(m)
    bad = 0
    for w in range(W):
        err[w] = task_error(y, task, w, task_nan, e)
        for j in range(m):
            q = ua[w, j] / u_scale[j]
            un[j] = q * q
        reward[w] = -(err[w] * err[w] / es2 + effort_weight * npsum(un)) * dt
        if not todo[w] or codes[w] != run_chunk:
            flag[w] = STOPPED
            bad += 1
            continue
        i[w] += 1
        flag[w] = OK
        if err[w] > error_limit:
            flag[w] = OVER_LIMIT
            bad += 1
            continue
        if envelope:
            for j in range(m):
                if uc[w, j] < lo[w, j] or uc[w, j] > hi[w, j]:
                    flag[w] = ENVELOPE
                    which[w] = j
                    break
            if flag[w] != OK:
                bad += 1
                continue
        if zcols.shape[0]:
            z = y[w, zcols[0]]
            for k in range(1, zcols.shape[0]):
                z = min(z, y[w, zcols[k]])
            if z < ground_floor:
                flag[w] = GROUND
                value[w] = z
                bad += 1
                continue
        if not task_nan and i[w] * dt >= error_after:
            for k in range(group_lo.shape[0]):
                for j in range(group_lo[k], group_hi[k]):
                    d = y[w, j] - task[w, j]
                    e[j - group_lo[k]] = d * d
                en = math.sqrt(npsum(e[: group_hi[k] - group_lo[k]]))
                if en > error_bound:
                    flag[w] = GROUP
                    which[w] = k
                    value[w] = en
                    bad += 1
                    break
    return bad


@njit(cache=True)
def post_one(
    todo, codes, i, y, task, ua, uc, lo, hi, u_scale, k, zcols, groups, out, out_i, X, qr, qdr, obs
):
    """:func:`post`, then world 0's observation ``[X[0], qr[0], qdr[0]]`` into ``obs``.

    The step of a single environment (one world): returns the number of worlds
    whose flag is not ``OK``, world 0's reward, task error and step (``i[0]``),
    so that the caller reads no array element from Python.
    """
    bad = post(todo, codes, i, y, task, ua, uc, lo, hi, u_scale, k, zcols, groups, out, out_i)
    n, nq = X.shape[1], qr.shape[1]
    for j in range(n):
        obs[j] = X[0, j]
    for j in range(nq):
        obs[n + j] = qr[0, j]
        obs[n + nq + j] = qdr[0, j]
    return bad, out[1, 0], out[0, 0], i[0]


@njit(cache=True)
def take(actions, active, A, X, x_before, todo, codes, unfinished):
    """Before a step: each active world's finite action into ``A``; the step's bookkeeping.

    ``todo[w]``: world ``w`` is active and its action finite (its row of
    ``actions`` copied into ``A``); ``x_before`` gets ``X`` (the state a world
    whose kernel raises is put back to) and ``codes`` the code of a world that
    has not finished its call.  Returns the number of active worlds whose
    action is not finite (``NaN`` or infinite in any entry).
    """
    W, m = actions.shape
    n_bad = 0
    for w in range(W):
        codes[w] = unfinished
        for j in range(X.shape[1]):
            x_before[w, j] = X[w, j]
        finite = True
        for j in range(m):
            if not math.isfinite(actions[w, j]):
                finite = False
                break
        todo[w] = active[w] and finite
        if todo[w]:
            for j in range(m):
                A[w, j] = actions[w, j]
        elif active[w]:
            n_bad += 1
    return n_bad


@njit(cache=True)
def rewind(mask, X, X0, i):
    """Each world of ``mask`` back at its first step: ``X[w] = X0[w]``, ``i[w] = 0``."""
    for w in range(X.shape[0]):
        if mask[w]:
            for j in range(X.shape[1]):
                X[w, j] = X0[w, j]
            i[w] = 0


@njit(cache=True)
def started(mask, codes, y, task, k, err, X, qr, qdr, obs):
    """After a reset's reference and task (``observe``): each world of ``mask``'s task
    error into ``err`` (as :func:`post` computes it) and observation into ``obs``.

    Returns the number of worlds of ``mask`` whose reference was not valid
    (``codes[w] != 0``).
    """
    task_nan = k[K_TASK_NAN] != 0.0
    W, ny = y.shape
    n, nq = X.shape[1], qr.shape[1]
    e = np.empty(max(ny, 1))
    bad = 0
    for w in range(W):
        if not mask[w]:
            continue
        if codes[w] != 0:
            bad += 1
        err[w] = task_error(y, task, w, task_nan, e)
        for j in range(n):
            obs[w, j] = X[w, j]
        for j in range(nq):
            obs[w, n + j] = qr[w, j]
            obs[w, n + nq + j] = qdr[w, j]
    return bad
