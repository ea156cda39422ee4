"""Paper A's input figures in ``cooplift reproduce paper-a``: each vehicle's thrust and
body torques (from its applied rotor speeds through its own rotor map, SPEC §1), the
team wrench the allocation delivered (carry mode), and the wind profile the run saw.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cooplift.sim import SimulationResult

__all__ = ["input_figures", "vehicle_wrenches", "wind_figure"]


def vehicle_wrenches(res: SimulationResult, sc) -> np.ndarray:
    """Each vehicle's ``(F, tau_phi, tau_theta, tau_psi)`` from its applied rotor speeds,
    ``(N, n, 4)`` [N, N m]."""
    gamma = sc.quadrotor.params().gamma
    W = res.input_applied
    n = W.shape[1] // 4
    return np.einsum("ij,tkj->tki", gamma, (W * W).reshape(len(res.time), n, 4))


def input_figures(key: str, res: SimulationResult, sc, d: Path) -> list[str]:
    """``<key>_inputs.png``: per-vehicle thrust and torques (and the team wrench in carry
    mode, from the composite rotor map)."""
    from cooplift_studies.paper_a import _fig, _save

    t = res.time
    U = vehicle_wrenches(res, sc)
    n = U.shape[1]
    carry = getattr(sc, "mode", "carry") == "carry"
    rows = 5 if carry else 4
    fig, ax = _fig(rows, 1, (8, 2.0 * rows + 1))
    labels = ("thrust F [N]", "tau_phi [N m]", "tau_theta [N m]", "tau_psi [N m]")
    for i, lab in enumerate(labels):
        for k in range(n):
            ax[i, 0].plot(t, U[:, k, i], lw=0.6, label=f"quad {k}" if i == 0 else None)
        ax[i, 0].set_ylabel(lab, fontsize=8)
    ax[0, 0].legend(fontsize=7, ncol=n, loc="upper right")
    if carry:
        from cooplift.plants.quad_team import QuadTeam

        team = QuadTeam(sc.team_params())
        Ut = np.array([team.delivered_wrench(w) for w in res.input_applied])
        a = ax[4, 0]
        a.plot(t, Ut[:, 0] - team.params.mass * team.params.gravity, lw=0.8, label="F - m g [N]")
        for i, nm in enumerate(("tau_x", "tau_y", "tau_z")):
            a.plot(t, Ut[:, 1 + i], lw=0.8, label=f"{nm} [N m]")
        a.set_ylabel("team wrench", fontsize=8)
        a.legend(fontsize=7, ncol=4, loc="upper right")
    ax[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{key}: thrust and torque inputs (from the applied rotor speeds)")
    return [_save(fig, d / f"{key}_inputs.png")]


def wind_figure(key: str, res: SimulationResult, sc, d: Path) -> str:
    """``wind_profile.png``: the world wind velocity the run's disturbance produced, with
    the same seed as the run (SPEC §4 gust; Dryden if configured)."""
    from cooplift_studies.paper_a import _fig, _save

    wind = sc.wind.build(np.random.default_rng([sc.seed, 1]))
    t = res.time
    V = np.array([wind.force(float(ti), x) for ti, x in zip(t, res.states)])
    fig, ax = _fig(1, 1, (8, 4))
    a = ax[0, 0]
    for i, nm in enumerate("xyz"):
        a.plot(t, V[:, i], label=f"V_w,{nm}")
    a.set_xlabel("t [s]")
    a.set_ylabel("wind velocity [m/s]")
    a.legend(fontsize=8)
    a.set_title(f"wind profile ({key}: {sc.wind.type}, seed {sc.seed})")
    return _save(fig, d / "wind_profile.png")
