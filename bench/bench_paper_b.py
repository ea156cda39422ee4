"""Paper B Case 2 closed loop: 5 s at 1 kHz with a Riccati solve every step.

Timed two ways in this process, same scenario (``paper-b-cooperative``):

- **ours**: the Python reference loop with the robust SDRE's warm-started,
  block-aware :class:`~cooplift.riccati.WarmCARE` (overall policy, two 6x6
  blocks) and the compiled plant, bound and load-split kernels;
- **naive**: the same loop with the stacked 12-state auxiliary Riccati equation
  solved densely by ``scipy.linalg.solve_continuous_are`` at every step.

Figures: wall time of one run (median of a few) and the real-time factor
``simulated seconds / wall seconds``.  A later issue asks for >= 20x real time,
which needs a compiled closed loop; this bench tracks the way there.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from _common import Row, ratio


class _ScipyArmRiccati:
    """Drop-in for ``ArmRiccati``: the stacked equation, dense, by scipy every step."""

    def __init__(self, n_arms: int, n_x: int, n_u: int) -> None:
        import scipy.linalg

        self._solve = scipy.linalg.solve_continuous_are
        self.n_arms, self.n_x, self.n_u = n_arms, n_x, n_u

    def reset(self) -> None:
        pass

    def solve(self, A, B, Q, R):
        import scipy.linalg as sla

        P = self._solve(
            sla.block_diag(*A), sla.block_diag(*B), sla.block_diag(*Q), sla.block_diag(*R)
        )
        nx = self.n_x
        return [P[k * nx : (k + 1) * nx, k * nx : (k + 1) * nx] for k in range(self.n_arms)]


def _time(make, repeat: int) -> tuple[float, object]:
    times, res = [], None
    for _ in range(repeat):
        run = make()
        t0 = time.perf_counter()
        res = run()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), res


def run(quick: bool) -> list[Row]:
    from cooplift.scenarios import load_scenario, with_overrides

    sc = load_scenario("paper-b-cooperative")
    if quick:
        sc = with_overrides(sc, {"sim.t_final": 1.0})
    sim_s = sc.sim.t_final
    sc.prepare().run()  # load kernels, fill the reference memo (shared by both variants)

    def ours():
        return sc.prepare().run

    def naive():
        prep = sc.prepare()
        prep.controller.riccati = _ScipyArmRiccati(2, 6, 6)
        return prep.run

    t_ours, r1 = _time(ours, 1 if quick else 3)
    t_naive, r2 = _time(naive, 1)
    dev = float(np.max(np.abs(r1.input_applied - r2.input_applied)))  # type: ignore[union-attr]
    fig = "closed_loop.paper_b_case2.python"
    note = f"{sim_s:g} s simulated at 1 kHz; max |u_ours - u_naive| = {dev:.2e} N m"
    return [
        Row(fig, t_ours, "s", "", None, None, f"{sim_s / t_ours:.2f}x real time; {note}"),
        Row(
            fig,
            t_ours,
            "s",
            "naive (scipy CARE every step, dense 12x12)",
            t_naive,
            ratio(t_naive, t_ours),
            f"naive: {sim_s / t_naive:.2f}x real time",
        ),
    ]


if __name__ == "__main__":
    import sys

    for row in run("--quick" in sys.argv):
        print(row)
