"""Return codes of the compiled loops.

Every compiled loop returns one of these codes with the step at which it
stopped; :func:`cooplift.sim.compiled.compose.run_composed` turns it into the
status and message of :mod:`cooplift.sim.period`, the same ones the Python loop
(:func:`cooplift.sim.simulate`) records for the same event.
"""

from __future__ import annotations

RUN_DONE = 0
RUN_NEED_SOLVE = 1
RUN_DIVERGED = 2
RUN_NON_FINITE = 3
RUN_BAD_REFERENCE = 4
RUN_NON_FINITE_COMMAND = 5
RUN_CHUNK = 6  # the call ran its chunk of steps; call again from the returned step
#: A plant that steps itself (``advance``) failed in the returned step: its request is the
#: plant's code (its spec's ``on_request`` raises the error), -1 a disturbance that reads
#: the state.
RUN_PLANT_FAILED = 7

#: Control steps per call of a compiled loop: a bounded wall time per call (well under a
#: second for the built-in loops), so Ctrl-C is seen between calls and the run keeps what
#: it has computed (status ``interrupted``), as the Python loop does.
CHUNK_STEPS = 4096
