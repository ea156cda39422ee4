"""Closed-loop speed: whole runs against real time, compiled vs Python vs a naive baseline.

For each scenario the same run is timed three ways in this process:

- **compiled**: ``sim.engine = "compiled"`` (one numba kernel per run);
- **python**: the reference loop of :func:`cooplift.sim.simulate` with the
  warm-started :class:`~cooplift.riccati.WarmCARE`;
- **naive**: the reference loop with the controller's Riccati solver replaced
  by ``scipy.linalg.solve_continuous_are`` at every control step (the
  straightforward SDRE implementation).

Figures are wall times of one run (median of a few), and the real-time factor
``simulated seconds / wall seconds``.  Start-up (imports, loading the cached
kernels, the first step) is timed in a fresh interpreter.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

from _common import Row, ratio

CASES = {
    # name: (scenario, overrides applied to every engine)
    "single_arm": ("single-arm-line", {}),
    # Paper A spiral: 4 quadrotors, decentralised ROSMC, 1-cos gust, 40 s
    "quad_spiral": ("paper-a-spiral", {}),
    # Paper B Case 2: two arms, one object, robust SDRE (overall policy), 5 s at 1 kHz
    "dual_arm": ("paper-b-cooperative", {}),
}


class _ScipySolver:
    """Drop-in for WarmCARE that calls scipy's solver every step (the naive baseline)."""

    def __init__(self) -> None:
        import scipy.linalg

        self._solve = scipy.linalg.solve_continuous_are

    def solve(self, A, B, Q, R):
        return self._solve(A, B, Q, R)

    def solve_with_gain(self, A, B, Q, R, *, copy=True):
        """``(P, K)`` as WarmCARE returns them (the dual-arm ArmRiccati calls this)."""
        import numpy as np

        P = self._solve(A, B, Q, R)
        return P, np.linalg.solve(R, B.T @ P)


def _time_run(make, repeat: int) -> tuple[float, object]:
    times = []
    res = None
    for _ in range(repeat):
        sc = make()
        t0 = time.perf_counter()
        res = sc()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), res


def _naive(scenario):
    prep = scenario.prepare()
    prep.controller.solver = _ScipySolver()
    for law in getattr(prep.controller, "laws", ()):  # quad_team: one solver per vehicle law
        law.solver = _ScipySolver()
    # dual_arm: ArmRiccati (RobustSDRE, MiSS; StackedSDRE wraps a MiSS as ``_law``) holds one
    # stacked solver (overall policy) or one per arm (independent policy)
    from cooplift.controllers.robust_sdre import ArmRiccati

    ctrl = getattr(prep.controller, "_law", prep.controller)
    ric = getattr(ctrl, "riccati", None)
    if isinstance(ric, ArmRiccati):
        if ric.policy == "overall":
            ric.solver = _ScipySolver()
        else:
            ric.solvers = [_ScipySolver() for _ in ric.solvers]
    return prep.run


def _compiled_run(scenario):
    """The compiled run (``sim.engine = "compiled"``: an error if it is not available)."""
    from cooplift.scenarios import with_overrides

    return with_overrides(scenario, {"sim.engine": "compiled"}).run


def _startup() -> float:
    code = (
        "import time; t0 = time.perf_counter();"
        "from cooplift.scenarios import load_scenario, with_overrides;"
        "sc = with_overrides(load_scenario('single-arm-line'), "
        "{'sim.t_final': 0.001, 'sim.engine': 'compiled'}); sc.run();"
        "print(time.perf_counter() - t0)"
    )
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    total = time.perf_counter() - t0
    del out
    return total


def run(quick: bool) -> list[Row]:
    from cooplift.scenarios import load_scenario, with_overrides
    from cooplift.status import ExitStatus

    rows: list[Row] = []
    repeat = 1 if quick else 3
    for label, (name, overrides) in CASES.items():
        base = with_overrides(load_scenario(name), overrides)
        if quick:
            t = min(base.sim.t_final, 2.0)  # E_max from 0 on: a shortened run checks something
            base = with_overrides(base, {"sim.t_final": t, "requirements.error_after": 0.0})
        sim_s = base.sim.t_final
        fast = with_overrides(base, {"sim.engine": "compiled"})
        slow = with_overrides(base, {"sim.engine": "python"})
        _compiled_run(fast)()  # load (or compile) the kernels outside the timing
        t_fast, _ = _time_run(lambda fast=fast: _compiled_run(fast), repeat)
        t_py, _ = _time_run(lambda slow=slow: slow.run, repeat)
        t_naive, naive_res = _time_run(lambda slow=slow: _naive(slow), 1)
        if getattr(naive_res, "status", None) is not ExitStatus.COMPLETED:
            raise RuntimeError(
                f"{label}: the naive baseline did not complete ({naive_res.status.value}: "
                f"{naive_res.message}); its time would be no baseline"
            )
        note = f"{sim_s:g} s simulated, dt_control {base.sim.dt_control:g} s"
        fig = f"closed_loop.{label}.compiled"
        rows += [
            Row(fig, t_fast, "s", "", None, None, f"{sim_s / t_fast:.1f}x real time; {note}"),
            Row(
                fig,
                t_fast,
                "s",
                "python loop (WarmCARE)",
                t_py,
                ratio(t_py, t_fast),
                f"python: {sim_s / t_py:.1f}x real time",
            ),
            Row(
                fig,
                t_fast,
                "s",
                "naive (scipy CARE every step)",
                t_naive,
                ratio(t_naive, t_fast),
                f"naive: {sim_s / t_naive:.2f}x real time",
            ),
        ]
    t_start = _startup()
    note = "fresh interpreter: imports + cached kernels + one step"
    rows.append(
        Row(
            "startup.first_closed_loop_step", t_start, "s", "target", 2.0, ratio(2.0, t_start), note
        )
    )
    return rows
