"""Return codes of the compiled loops and their translation into an :class:`ExitStatus`.

Every compiled loop returns one of these codes with the step at which it
stopped; :func:`stop_status` gives the status, time and message the Python loop
(:func:`cooplift.sim.simulate`) records for the same event.
"""

from __future__ import annotations

import numpy as np

from cooplift.sim.result import ExitStatus

RUN_DONE = 0
RUN_NEED_SOLVE = 1
RUN_DIVERGED = 2
RUN_NON_FINITE = 3
RUN_BAD_REFERENCE = 4
RUN_NON_FINITE_COMMAND = 5
RUN_CHUNK = 6  # the call ran its chunk of steps; call again from the returned step

#: Control steps per call of a compiled loop: a bounded wall time per call (well under a
#: second for the built-in loops), so Ctrl-C is seen between calls and the run keeps what
#: it has computed (status ``interrupted``), as the Python loop does.
CHUNK_STEPS = 4096


def interrupted(t: float) -> tuple[ExitStatus, float, str]:
    """``(status, status_time, message)`` of a compiled run stopped by Ctrl-C at ``t``."""
    return ExitStatus.INTERRUPTED, t, "interrupted by the user"


def stop_status(
    code: int, t_stop: float, x: np.ndarray, bound: float
) -> tuple[ExitStatus, float, str]:
    """``(status, status_time, message)`` of a loop that stopped early with ``code``.

    ``x`` is the state the loop stopped at, ``bound`` the divergence bound.
    """
    if code == RUN_DIVERGED:
        return (
            ExitStatus.DIVERGED,
            t_stop,
            f"state magnitude {float(np.max(np.abs(x))):.3g} exceeded the bound "
            f"{bound:g} at t = {t_stop:.4g} s",
        )
    if code == RUN_NON_FINITE:
        return ExitStatus.NON_FINITE, t_stop, f"state became non-finite at t = {t_stop:.4g} s"
    if code == RUN_NON_FINITE_COMMAND:
        return ExitStatus.NON_FINITE, t_stop, "controller returned a non-finite command"
    if code == RUN_BAD_REFERENCE:
        return (
            ExitStatus.CONTROLLER_ERROR,
            t_stop,
            f"the reference left the workspace at t = {t_stop:.4g} s",
        )
    raise ValueError(f"unknown compiled-loop code {code}")
