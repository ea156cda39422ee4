"""Benchmark: one SDRE gain update (P and K = R^-1 B'P) per control step.

Cases (SPEC §3, §5), each a 1 kHz slowly varying state sequence:

* ``arm_n6_m3``      one 3-link arm, A = [[0, I], [0, -D^-1(C + Bv)]], B = [0; D^-1]
* ``arms_n12_m6``    two arms, block diagonal (2 blocks of 6 states / 3 inputs)
* ``robust_n12_m18`` robust auxiliary model of the two arms: B̄ = [B, α(I - BB#)],
  R̄ = diag(R̂, (a²+b²) I), Q̄ = H + a² M + c² Q̂ (2 blocks of 6 states / 9 inputs)
* ``quad_n12_m4``    one quadrotor, full 12-state SDC with U = (F, τφ, τθ, τψ): the x/y
  chains are driven through the attitude (thrust as a state-dependent coefficient),
  so the blocks are {rotation + x + y} (10 states / 3 inputs) and {z} (2 / 1)
* ``quad_n12_m6``    one quadrotor as SPEC §4 controls it: the rotational 6-state block
  plus three translational 2-state chains with virtual inputs (4 blocks)
* ``dense_n12_m6``   the two Paper B arms' own stacked SDC matrices along the shipped
  ``paper-b-cooperative`` path, with its weights, rotated by fixed orthogonal changes of
  state and input coordinates (``bench/dense_care.py``): no block structure
* ``dense_n12_m6_spec`` the same with SPEC §9's p = 4 weights (worse conditioned)

Each case also times the cold solve (``riccati.cold_solve.*``): our
:func:`cooplift.riccati.solve_care` against the same baselines, interleaved on
the same matrices (best of a few calls each).

``riccati.warm_step.*`` time the warm step alone
(:func:`cooplift.riccati.kernels.warm_solve_blocks`, as the compiled controllers call it)
now and at :data:`WARM_BASELINE_REV` (its ``kernels.py`` from git; both compiled as private
copies in the bench's process), interleaved on the same sequences: the grasp's per-vehicle
6x3 law (B with three non-zeros, 200 Hz), Paper B's robust 12x18 auxiliary model (two 6x9
blocks) and the whole-team SDC of ``two-panda-box`` (28 states, 14 inputs, recorded from
its run); each row says whether the two give the same solutions to the last bit.

Ours: :class:`cooplift.riccati.WarmCARE` (warm Newton–Kleinman, blocks from
:func:`cooplift.riccati.detect_blocks`), timed call by call along the sequence.
Baselines, on the same matrices: ``scipy.linalg.solve_continuous_are``,
``control.care`` and ``slycot.sb02md`` (its G = B R^-1 B' included), each
timed on every ``stride``-th step.  The arm cases use the real
``cooplift.plants.arm.PlanarArm`` model when it is importable, otherwise
structurally identical matrices built here.
"""

from __future__ import annotations

import dataclasses
import math
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable, Iterator

import numpy as np
import scipy.linalg as sla

from _common import Row, per_call_ns, ratio
from dense_care import dense_arm_sequence

Case = tuple[str, list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], str]

DT = 1e-3  # control period [s]
# SPEC §9 design values
Q_HAT = 5e4  # 5 * 10^p with p = 4
R_HAT_L = 1e-2 * np.array([0.1, 0.1, 1.0])
R_HAT_R = 0.01 * np.array([0.1, 0.1, 0.1])
A_W, B_W, C_W, ALPHA = 15.0, 30.0, 5.0, 0.5
GAMMA0 = np.array([0.3, 0.1, 0.05, 0.5, 0.3, 0.2])


# ----------------------------------------------------------------- arm models
def _arm_sdc_factory() -> tuple[Callable, Callable, str]:
    """``(nominal_sdc, perturbed_sdc, source)``; each sdc maps (q, qd) -> (A, B)."""
    try:
        from cooplift.plants.arm import ArmParams, PlanarArm

        p0 = ArmParams()
        p1 = dataclasses.replace(
            p0,
            lengths=tuple(np.asarray(p0.lengths) * (1 + GAMMA0[:3])),
            masses=tuple(np.asarray(p0.masses) * (1 + GAMMA0[3:])),
        )
        a0, a1 = PlanarArm(p0), PlanarArm(p1)
        return a0.sdc, a1.sdc, "cooplift.plants.arm"
    except ImportError:
        return _own_arm_sdc(0.0), _own_arm_sdc(1.0), "bench stand-in"


def _own_arm_sdc(pert: float) -> Callable:
    """SPEC §6 arm (uniform bars), used only if the plant module is missing."""
    ls = np.array([0.5, 0.5, 0.2]) * (1 + pert * GAMMA0[:3])
    ms = np.array([4.0, 3.0, 1.0]) * (1 + pert * GAMMA0[3:])
    rs = ls / 2
    Is = ms * ls**2 / 12
    bv = np.array([0.5, 0.4, 0.2])
    l1, l2, _ = ls
    m1, m2, m3 = ms
    r1, r2, r3 = rs

    def sdc(q, qd):
        c2, c3, c23 = math.cos(q[1]), math.cos(q[2]), math.cos(q[1] + q[2])
        s2, s3, s23 = math.sin(q[1]), math.sin(q[2]), math.sin(q[1] + q[2])
        D = np.empty((3, 3))
        D[0, 0] = Is.sum() + m1 * r1**2 + m2 * (l1**2 + r2**2 + 2 * l1 * r2 * c2)
        D[0, 0] += m3 * (
            l1**2 + l2**2 + r3**2 + 2 * l1 * l2 * c2 + 2 * l1 * r3 * c23 + 2 * l2 * r3 * c3
        )
        D[0, 1] = Is[1] + Is[2] + m2 * (r2**2 + l1 * r2 * c2)
        D[0, 1] += m3 * (l2**2 + r3**2 + l1 * l2 * c2 + l1 * r3 * c23 + 2 * l2 * r3 * c3)
        D[0, 2] = Is[2] + m3 * (r3**2 + l1 * r3 * c23 + l2 * r3 * c3)
        D[1, 1] = Is[1] + Is[2] + m2 * r2**2 + m3 * (l2**2 + r3**2 + 2 * l2 * r3 * c3)
        D[1, 2] = Is[2] + m3 * (r3**2 + l2 * r3 * c3)
        D[2, 2] = Is[2] + m3 * r3**2
        D = np.triu(D) + np.triu(D, 1).T
        # partial derivatives dD/dq_k (k = 1, 2; dD/dq_0 = 0)
        ha = -(m2 * l1 * r2 + m3 * l1 * l2) * s2 - m3 * l1 * r3 * s23
        d2 = np.array([[2 * ha, ha, -m3 * l1 * r3 * s23], [ha, 0, 0], [-m3 * l1 * r3 * s23, 0, 0]])
        t = -m3 * r3 * (l1 * s23 + l2 * s3)
        d3 = np.array(
            [
                [2 * t, -m3 * l1 * r3 * s23 - 2 * m3 * l2 * r3 * s3, t],
                [
                    -m3 * l1 * r3 * s23 - 2 * m3 * l2 * r3 * s3,
                    -2 * m3 * l2 * r3 * s3,
                    -m3 * l2 * r3 * s3,
                ],
                [t, -m3 * l2 * r3 * s3, 0],
            ]
        )
        dD = [np.zeros((3, 3)), d2, d3]
        C = np.zeros((3, 3))
        for k in range(3):
            for j in range(3):
                C[k, j] = sum(
                    0.5 * (dD[i][k, j] + dD[j][k, i] - dD[k][i, j]) * qd[i] for i in range(3)
                )
        Dinv = np.linalg.inv(D)
        A = np.zeros((6, 6))
        A[:3, 3:] = np.eye(3)
        A[3:, 3:] = -Dinv @ (C + np.diag(bv))
        B = np.zeros((6, 3))
        B[3:] = Dinv
        return A, B

    return sdc


def _arm_path(k: int, phase: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth joint motion (rad, rad/s) at step k of the 1 kHz sequence."""
    t = k * DT
    w = np.array([0.6, 0.9, 1.3])
    amp = np.array([0.4, 0.5, 0.6])
    q0 = np.array([0.8, -1.2, 0.9]) + phase
    return q0 + amp * np.sin(w * t + phase), amp * w * np.cos(w * t + phase)


def arm_cases(steps: int) -> tuple[list[Case], str]:
    """Sequences for the one-arm, two-arm and robust auxiliary cases."""
    sdc0, sdc1, source = _arm_sdc_factory()
    Qh = sla.block_diag(Q_HAT * np.eye(3), np.zeros((3, 3)))
    one, two, rob = [], [], []
    ab2 = A_W**2 + B_W**2
    E = ALPHA * sla.block_diag(np.eye(3), np.zeros((3, 3)))
    for k in range(steps):
        per_arm = []
        for arm, phase in ((0, 0.0), (1, 0.3)):
            q, qd = _arm_path(k, phase)
            A, B = sdc0(q, qd)
            A1, _ = sdc1(q, qd)
            Rh = np.diag(R_HAT_L if arm == 0 else R_HAT_R)
            # uncertainty bounds (SPEC §5, only the +γ0 vertex): H, M + ε I
            dA = A1 - A
            Bsharp = np.linalg.solve(B.T @ B, B.T)
            H = (Bsharp @ dA).T @ Rh @ (Bsharp @ dA) + 1e-6 * np.eye(6)
            M = dA.T @ dA / ALPHA**2 + 1e-6 * np.eye(6)
            Qbar = H + A_W**2 * M + C_W**2 * Qh
            Qbar = 0.5 * (Qbar + Qbar.T)
            Bbar = np.hstack([B, E])
            Rbar = sla.block_diag(Rh, ab2 * np.eye(6))
            per_arm.append((A, B, Qh, Rh, Bbar, Qbar, Rbar))
        one.append(per_arm[0][:4])
        a, b = per_arm
        two.append(tuple(sla.block_diag(a[i], b[i]) for i in range(4)))
        rob.append(
            (
                sla.block_diag(a[0], b[0]),
                sla.block_diag(a[4], b[4]),
                sla.block_diag(a[5], b[5]),
                sla.block_diag(a[6], b[6]),
            )
        )
    return (
        [
            ("arm_n6_m3", one, f"one arm ({source})"),
            ("arms_n12_m6", two, f"two arms, 2 blocks 6x3 ({source})"),
            ("robust_n12_m18", rob, f"robust auxiliary, 2 blocks 6x9 ({source})"),
        ],
        source,
    )


# ------------------------------------------------------------ quadrotor models
QUAD = dict(m=0.486, Ix=3.8278e-3, Iy=3.8278e-3, Iz=7.6566e-3, Jr=2.8385e-5, g=9.81)
KFA = np.array([5.567e-4, 5.567e-4, 6.354e-4])
KFT = np.array([5.567e-4, 5.567e-4, 6.354e-4])


def _quad_path(k: int) -> np.ndarray:
    """State [φ,φ̇,θ,θ̇,ψ,ψ̇,z,ż,x,ẋ,y,ẏ] along a gentle spiral-like manoeuvre."""
    t = k * DT
    ang = np.array(
        [0.10 * math.sin(1.1 * t), 0.08 * math.sin(0.9 * t + 0.5), 0.2 * math.sin(0.3 * t)]
    )
    rate = np.array(
        [0.11 * math.cos(1.1 * t), 0.072 * math.cos(0.9 * t + 0.5), 0.06 * math.cos(0.3 * t)]
    )
    pos = np.array([1 + 0.1 * t, math.cos(0.5 * t), math.sin(0.5 * t)])
    vel = np.array([0.1, -0.5 * math.sin(0.5 * t), 0.5 * math.cos(0.5 * t)])
    x = np.empty(12)
    x[0:6:2], x[1:6:2] = ang, rate
    x[6::2], x[7::2] = pos, vel
    return x


def _rot_sdc(x: np.ndarray, omega_bar: float) -> tuple[np.ndarray, np.ndarray]:
    p = QUAD
    Ix, Iy, Iz = p["Ix"], p["Iy"], p["Iz"]
    a1, a2, a3 = (Iy - Iz) / Ix, -KFA[0] / Ix, -p["Jr"] / Ix
    a4, a5, a6 = (Iz - Ix) / Iy, -KFA[1] / Iy, p["Jr"] / Iy
    a7, a8 = (Ix - Iy) / Iz, -KFA[2] / Iz
    dph, dth, dps = x[1], x[3], x[5]
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[1, 1] = a2 * dph
    A[1, 3] = a1 * dps + a3 * omega_bar
    A[3, 1] = a4 * dps + a6 * omega_bar
    A[3, 3] = a5 * dth
    A[5, 1] = a7 * dth
    A[5, 5] = a8 * dps
    B = np.zeros((6, 3))
    B[1, 0], B[3, 1], B[5, 2] = 1 / Ix, 1 / Iy, 1 / Iz
    return A, B


def _channel(b: float, wn: float) -> tuple[np.ndarray, float]:
    """SPEC §4 weights per second-order channel: Q = diag(1, 0), R = (b / wn²)²."""
    return np.diag([1.0, 0.0]), (b / wn**2) ** 2


def quad_cases(steps: int) -> list[Case]:
    """Sequences for the full-SDC (m = 4) and per-subsystem (m = 6) quadrotor cases."""
    p = QUAD
    full, split = [], []
    Qr = np.zeros((6, 6))
    Rr = np.zeros((3, 3))
    for i, inertia in enumerate((p["Ix"], p["Iy"], p["Iz"])):
        q, r = _channel(1 / inertia, 8.0)
        Qr[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = q
        Rr[i, i] = r
    Qt, rt = _channel(1.0, 2.0)
    for k in range(steps):
        x = _quad_path(k)
        Ar, Br = _rot_sdc(x, omega_bar=20.0 * math.sin(0.7 * k * DT))
        phi, th, psi = x[0], x[2], x[4]
        cph, cth = math.cos(phi), math.cos(th)
        F = p["m"] * p["g"] / (cph * cth)  # current thrust, a coefficient here
        sinc_th = math.sin(th) / th if th != 0 else 1.0
        sinc_ph = math.sin(phi) / phi if phi != 0 else 1.0
        # --- full 12-state SDC, U = (F, tau_phi, tau_theta, tau_psi)
        A = np.zeros((12, 12))
        B = np.zeros((12, 4))
        A[:6, :6] = Ar
        B[:6, 1:] = Br
        for j, kk in ((6, KFT[2]), (8, KFT[0]), (10, KFT[1])):
            A[j, j + 1] = 1.0
            A[j + 1, j + 1] = -kk / p["m"]
        B[7, 0] = cph * cth / p["m"]
        f = F / p["m"]
        A[9, 2] = f * cph * math.cos(psi) * sinc_th
        A[9, 0] = f * math.sin(psi) * sinc_ph
        A[11, 2] = f * cph * math.sin(psi) * sinc_th
        A[11, 0] = -f * math.cos(psi) * sinc_ph
        Q = sla.block_diag(Qr, Qt, Qt, Qt)
        _, rz = _channel(cph * cth / p["m"], 2.0)
        R = sla.block_diag([[rz]], Rr)
        full.append((A, B, Q, R))
        # --- SPEC §4: rotation (3 torques) + 3 chains with virtual accelerations
        A2 = np.zeros((12, 12))
        A2[:6, :6] = Ar
        A2[6:, 6:] = A[6:, 6:]
        B2 = np.zeros((12, 6))
        B2[:6, :3] = Br
        B2[7, 3] = B2[9, 4] = B2[11, 5] = 1.0
        split.append((A2, B2, Q, sla.block_diag(Rr, rt * np.eye(3))))
    return [
        ("quad_n12_m4", full, "one quadrotor, full SDC: blocks 10x3 + 2x1"),
        ("quad_n12_m6", split, "one quadrotor, SPEC §4 split: blocks 6x3 + 3 x (2x1)"),
    ]


# ----------------------------------------------------------------- baselines
def _baselines() -> dict[str, Callable | str]:
    """Name -> callable(A, B, Q, R) -> P, or name -> reason it is skipped."""
    out: dict[str, Callable | str] = {"scipy.solve_continuous_are": sla.solve_continuous_are}
    try:
        import control

        def _care(A, B, Q, R):
            return np.asarray(control.care(A, B, Q, R)[0])

        out["control.care"] = _care
    except ImportError as exc:
        out["control.care"] = f"skipped: {exc}"
    try:
        from slycot import sb02md

        def _sb02md(A, B, Q, R):
            G = B @ np.linalg.solve(R, B.T)
            return sb02md(A.shape[0], A, G, Q, "C")[0]

        out["slycot.sb02md"] = _sb02md
    except ImportError as exc:
        out["slycot.sb02md"] = f"skipped: {exc}"
    return out


def _relmax(X: np.ndarray, Y: np.ndarray) -> float:
    return float(np.max(np.abs(X - Y)) / np.max(np.abs(Y)))


def bench_case(name: str, seq, note: str, stride: int, reps: int) -> list[Row]:
    """Rows for one case: ours, each baseline, and the accuracy check."""
    from cooplift.riccati import WarmCARE, detect_blocks, solve_care

    _, B0, Q0, R0 = seq[0]
    pattern_A = np.any(np.stack([s[0] for s in seq]) != 0, axis=0)
    pattern_B = np.any(np.stack([s[1] for s in seq]) != 0, axis=0)
    blocks = detect_blocks(pattern_A, pattern_B, Q0, R0)
    n, m = B0.shape
    sizes = "+".join(f"{len(s)}x{len(i)}" for s, i in blocks)

    # ours: whole sequence, call by call, repeated `reps` times with a fresh solver
    ours_ns: list[float] = []
    Ps: list[np.ndarray] = []
    stats = None
    for rep in range(reps):
        solver = WarmCARE(n, m, blocks=blocks)
        solver.solve(*seq[0])  # first call: cold (not timed)
        out: list[np.ndarray] = []

        def call(data, solver=solver, out=out):
            out.append(solver.solve_with_gain(*data)[0])

        ours_ns += per_call_ns(call, seq[1:])
        if rep == 0:
            Ps = out
            stats = solver.stats
    ours = statistics.median(ours_ns) / 1e3
    rows = [
        Row(
            f"riccati.gain_update.{name}",
            ours,
            "us",
            note=f"median; mean {statistics.fmean(ours_ns) / 1e3:.1f} us, "
            f"p99 {np.percentile(ours_ns, 99) / 1e3:.1f} us; "
            f"WarmCARE blocks {sizes}; {len(seq) - 1} warm steps; "
            f"Lyapunov solves/step {stats.newton_iterations / max(1, stats.calls - 1):.2f} "
            f"(factorisations {stats.factorisations / max(1, stats.calls - 1):.2f}), "
            f"fallbacks {stats.fallbacks}"
            + ("; target <= 25 us" if name.startswith("dense") else ""),
        )
    ]
    # baselines on the same matrices (every `stride`-th step)
    idx = list(range(1, len(seq), stride))
    maxdiff = {}
    for bname, fn in _baselines().items():
        if isinstance(fn, str):
            rows.append(Row(f"riccati.gain_update.{name}", ours, "us", bname, None, None, fn))
            continue
        times = []
        diff = 0.0
        for j in idx:
            A, B, Q, R = seq[j]
            fn(A, B, Q, R)  # warm-up (imports, caches)
            t0 = time.perf_counter_ns()
            P = fn(A, B, Q, R)
            times.append(time.perf_counter_ns() - t0)
            diff = max(diff, _relmax(Ps[j - 1], np.asarray(P)))
        base = statistics.median(times) / 1e3
        maxdiff[bname] = diff
        target = {"scipy.solve_continuous_are": 15.0, "slycot.sb02md": 3.0}.get(bname)
        if name.startswith("dense"):
            target = None
        tnote = f"target >= {target:g}x" if target else ""
        rows.append(
            Row(f"riccati.gain_update.{name}", ours, "us", bname, base, ratio(base, ours), tnote)
        )
    rows += cold_rows(name, seq, idx)
    # accuracy: warm P vs our cold solve on the same matrices
    cold = max(_relmax(Ps[j - 1], solve_care(*seq[j])) for j in idx)
    rows.append(
        Row(
            f"riccati.max_rel_P_diff.{name}",
            cold,
            "rel",
            "cooplift.solve_care (cold)",
            None,
            None,
            "; ".join(f"vs {k}: {v:.1e}" for k, v in maxdiff.items()) + "; target <= 1e-8",
        )
    )
    return rows


def cold_rows(name: str, seq, idx: list[int], best_of: int = 3) -> list[Row]:
    """Cold solve: ours vs each baseline on the same matrices, interleaved."""
    from cooplift.riccati import solve_care

    fns: dict[str, Callable] = {"cooplift.solve_care": solve_care}
    skipped = {}
    for bname, fn in _baselines().items():
        if isinstance(fn, str):
            skipped[bname] = fn
        else:
            fns[bname] = fn
    times: dict[str, list[float]] = {k: [] for k in fns}
    for j in idx:
        for k, fn in fns.items():
            fn(*seq[j])  # warm-up
            best = math.inf
            for _ in range(best_of):
                t0 = time.perf_counter_ns()
                fn(*seq[j])
                best = min(best, time.perf_counter_ns() - t0)
            times[k].append(best)
    ours = statistics.median(times["cooplift.solve_care"]) / 1e3
    rows = []
    for k, v in times.items():
        if k == "cooplift.solve_care":
            continue
        base = statistics.median(v) / 1e3
        note = "target >= 1x" if k == "slycot.sb02md" else ""
        rows.append(Row(f"riccati.cold_solve.{name}", ours, "us", k, base, ratio(base, ours), note))
    for k, why in skipped.items():
        rows.append(Row(f"riccati.cold_solve.{name}", ours, "us", k, None, None, why))
    return rows


def dense_cases(steps: int) -> list[Case]:
    """The dense (rotated) 12×6 Paper B arm sequences (``bench/dense_care.py``)."""
    return [
        (
            "dense_n12_m6",
            dense_arm_sequence(steps),
            "Paper B arms, shipped weights, rotated: one dense 12x6 block",
        ),
        (
            "dense_n12_m6_spec",
            dense_arm_sequence(steps, weights="spec"),
            "Paper B arms, SPEC p = 4 weights, rotated: one dense 12x6 block",
        ),
    ]


# ------------------------------------------------- warm step: before / after
#: The revision whose warm kernel is the "before" of the ``riccati.warm_step.*`` rows (the
#: branch point of the chord step compiled with the quadrotor block's sizes; 91c17e9
#: before it, the branch point of the lean chord step).  Its ``riccati/kernels.py`` is
#: taken from git into a temporary module and timed beside the installed one, on the
#: same sequences.
WARM_BASELINE_REV = "5d253db"


def _clock():
    """``now_ns(ts)`` for compiled code: ``clock_gettime(CLOCK_MONOTONIC)`` through ctypes
    (about 20 ns), so each warm step is timed alone, inside the compiled driver: the
    per-step minimum over repeats leaves out the neighbours' time slices on a shared
    machine, which a timer around a whole sequence cannot."""
    import ctypes

    from numba import njit

    cg = ctypes.CDLL(None).clock_gettime
    cg.argtypes = (ctypes.c_int, ctypes.c_void_p)
    cg.restype = ctypes.c_int

    @njit(inline="always")
    def now_ns(ts):
        cg(1, ts.ctypes)
        return ts[0] * 1000000000 + ts[1]

    return now_ns


def _driver(kernel, now_ns):
    from numba import njit

    @njit
    def drive(As, Bs, Qs, Rs, fs, ist, hp, out, tns, ts):
        bad = 0
        its = 0
        n = As.shape[1]
        for k in range(As.shape[0]):
            t0 = now_ns(ts)
            _, ok, it, _, _ = kernel(As[k], Bs[k], Qs[k], Rs[k], fs, ist)
            tns[k] = now_ns(ts) - t0
            its += it
            bad += 0 if ok else 1
            for i in range(n * n):
                out[k, i] = fs[hp + i]
        return its, bad

    return drive


def _baseline_kernels(tmp: str):
    """The warm kernel module of :data:`WARM_BASELINE_REV` (``None``, reason if unavailable)."""

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        src = subprocess.run(
            ["git", "show", f"{WARM_BASELINE_REV}:src/cooplift/riccati/kernels.py"],
            cwd=root,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        return None, f"skipped: no {WARM_BASELINE_REV} in git ({exc})"
    return _module_copy(src, "riccati_kernels_baseline", tmp), ""


def _module_copy(src: str, name: str, tmp: str):
    """The kernel module of source ``src`` as a private module ``name`` in ``tmp`` (compiled
    in this process, no disk cache)."""
    import importlib.util

    src = src.replace("_kernelcache.refresh(globals())", "")  # a private copy: no cache upkeep
    path = os.path.join(tmp, f"{name}.py")
    with open(path, "w") as fh:
        fh.write(src)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _warm_state(seq, blocks, module):
    """A :class:`WarmCARE` of ``module``'s kernels (its own state layout) after four solves
    of ``seq`` (cold, then warm: the extrapolation history full), as kernel state arrays."""
    import cooplift.riccati as CR
    from cooplift.riccati import WarmCARE

    n, m = seq[0][1].shape
    keep = CR.kernels
    CR.kernels = module  # WarmCARE takes its layout and kernel from this attribute
    try:
        solver = WarmCARE(n, m, blocks=blocks)
    finally:
        CR.kernels = keep
    for data in seq[:4]:
        solver.solve(*data)
    fs, ist, _ = solver.kernel_state()
    return fs.copy(), ist.copy()


def _rotation_sequence(steps: int, dt: float) -> list:
    """The grasp's per-vehicle law: the rotational 6x6 SDC of :func:`_rot_sdc` (B with three
    non-zeros), SPEC §4 channel weights, sampled every ``dt`` (the grasp's 200 Hz)."""
    p = QUAD
    Qr = np.zeros((6, 6))
    Rr = np.zeros((3, 3))
    for i, inertia in enumerate((p["Ix"], p["Iy"], p["Iz"])):
        q, r = _channel(1 / inertia, 8.0)
        Qr[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = q
        Rr[i, i] = r
    out = []
    for k in range(steps):
        x = _quad_path(round(k * dt / DT))
        A, B = _rot_sdc(x, omega_bar=20.0 * math.sin(0.7 * k * dt))
        out.append((A, B, Qr, Rr))
    return out


def _team_sequence(t_final: float):
    """The whole-team SDC of ``two-panda-box`` (28 states, 14 inputs, B = [0; M^-1] in the
    arm-major state) along its own run, recorded from the Python loop; ``None`` if the
    arm-team extra (Pinocchio, example-robot-data) is missing."""
    try:
        from cooplift.controllers import arm_team as AT
        from cooplift.scenarios import load_scenario, with_overrides
    except ImportError:
        return None
    rec: list = []
    inner = AT.TeamSDRE.update

    def update(self, t, state, reference):
        u = inner(self, t, state, reference)
        k = self._k
        rec.append((k["A"].copy(), k["B"].copy(), self.Q.copy(), self.R.copy()))
        return u

    AT.TeamSDRE.update = update
    try:
        sc = with_overrides(
            load_scenario("two-panda-box"), {"sim.engine": "python", "sim.t_final": t_final}
        )
        sc.run()
    except ImportError:
        return None
    finally:
        AT.TeamSDRE.update = inner
    return rec


def warm_step_rows(quick: bool) -> list[Row]:
    """``riccati.warm_step.*``: one warm step (:func:`warm_solve_blocks`) now and at
    :data:`WARM_BASELINE_REV`, interleaved on the same sequences, and whether the two give
    the same solutions to the last bit."""
    from cooplift.riccati import detect_blocks, kernels

    reps = 8 if quick else 20
    cases = [("grasp_n6_m3", _rotation_sequence(120 if quick else 400, 5e-3), None)]
    arms, _ = arm_cases(120 if quick else 400)
    seq = next(s for name, s, _ in arms if name == "robust_n12_m18")
    pa = np.any(np.stack([d[0] for d in seq]) != 0, axis=0)
    pb = np.any(np.stack([d[1] for d in seq]) != 0, axis=0)
    cases.append(("robust_n12_m18", seq, detect_blocks(pa, pb, seq[0][2], seq[0][3])))
    team = _team_sequence(0.12 if quick else 0.3)
    rows: list[Row] = []
    if team is None:
        rows.append(
            Row("riccati.warm_step.team_n28_m14", math.nan, "us", note="skipped: no arm-team extra")
        )
    else:
        cases.append(("team_n28_m14", team, None))
    now_ns = _clock()
    with tempfile.TemporaryDirectory() as tmp:
        base, why = _baseline_kernels(tmp)
        # the installed kernels as a private copy too: both compiled alike in this process
        # (the installed module's cached code called from a new driver timed 1.5x slower
        # than the same source compiled with it, which would favour the baseline)
        with open(kernels.__file__) as fh:
            now = _module_copy(fh.read(), "riccati_kernels_now", tmp)
        mods = {"now": now} if base is None else {"now": now, "before": base}
        drivers = {k: _driver(mod.warm_solve_blocks, now_ns) for k, mod in mods.items()}
        for name, seq, blocks in cases:
            n, m = seq[0][1].shape
            data = [np.ascontiguousarray(np.stack([d[i] for d in seq[4:]])) for i in range(4)]
            steps = data[0].shape[0]
            init = {k: _warm_state(seq, blocks, mod) for k, mod in mods.items()}
            best: dict[str, np.ndarray] = {}
            outs: dict[str, np.ndarray] = {}
            its = {}
            ts = np.zeros(2, np.int64)
            for _ in range(reps):
                for k, drive in drivers.items():  # interleaved: the same load on both
                    fs, ist = init[k][0].copy(), init[k][1].copy()
                    out = np.empty((steps, n * n))
                    tns = np.zeros(steps, np.int64)
                    it, bad = drive(*data, fs, ist, ist[kernels.H_P], out, tns, ts)
                    best[k] = tns if k not in best else np.minimum(best[k], tns)
                    outs[k] = out
                    its[k] = (it / steps, bad)
            now = float(best["now"].mean()) / 1e3
            note = (
                f"{n}x{m}, {steps} warm steps, per-step minimum of {reps} interleaved runs, "
                f"mean over the steps; {its['now'][0]:.2f} Lyapunov solves a step, "
                f"{its['now'][1]} not accepted"
            )
            if "before" in best:
                same = np.array_equal(outs["now"].view(np.int64), outs["before"].view(np.int64))
                before = float(best["before"].mean()) / 1e3
                note += "; solutions bit-identical" if same else "; solutions DIFFER in bits"
                rows.append(
                    Row(
                        f"riccati.warm_step.{name}",
                        now,
                        "us",
                        f"warm step at {WARM_BASELINE_REV}",
                        before,
                        ratio(before, now),
                        note,
                    )
                )
            else:
                rows.append(Row(f"riccati.warm_step.{name}", now, "us", note=f"{note}; {why}"))
    return rows


# ------------------------------------------------------- compile / load times
_STARTUP = textwrap.dedent(
    """
    import time
    t0 = time.perf_counter()
    import numpy as np
    from cooplift.riccati import WarmCARE
    t1 = time.perf_counter()
    A = np.array([[0.0, 1.0], [0.0, -0.5]]); B = np.array([[0.0], [2.0]])
    s = WarmCARE(2, 1)
    s.solve(A, B, np.eye(2), np.eye(1))
    t2 = time.perf_counter()
    s.solve(1.001 * A, B, np.eye(2), np.eye(1))
    t3 = time.perf_counter()
    print(t1 - t0, t2 - t1, t3 - t2)
    """
)


def startup_rows(quick: bool) -> list[Row]:
    """Kernel compile time (empty numba cache) and load time (warm cache), in fresh processes."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        runs = ["cold", "warm"] if not quick else ["warm"]
        if quick:  # populate the temporary cache without timing it
            subprocess.run(
                [sys.executable, "-c", _STARTUP], env=env, check=True, capture_output=True
            )
        for label in runs:
            out = subprocess.run(
                [sys.executable, "-c", _STARTUP],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            )
            imp, first, second = (float(v) for v in out.stdout.split())
            rows.append(
                Row(
                    f"riccati.startup.{label}_cache",
                    imp + first + second,
                    "s",
                    note=f"import {imp:.2f} s + WarmCARE + cold solve {first:.2f} s "
                    f"+ first warm solve {second:.3f} s (kernels "
                    f"{'compiled' if label == 'cold' else 'loaded from cache'})",
                )
            )
    return rows


def _all_cases(steps: int) -> Iterator[Case]:
    cases, _ = arm_cases(steps)
    yield from cases
    yield from quad_cases(steps)
    yield from dense_cases(steps)


def run(quick: bool) -> list[Row]:
    """Benchmark entry point (see the module docstring)."""
    steps = 200 if quick else 1000
    stride = 10 if quick else 20
    reps = 1 if quick else 3
    rows: list[Row] = []
    for name, seq, note in _all_cases(steps):
        rows += bench_case(name, seq, note, stride, reps)
    rows += warm_step_rows(quick)
    rows += startup_rows(quick)
    return rows
