"""Compiled kernels of the quadrotor controllers (SPEC §3): the rotational SDC factorisation.

:func:`cooplift.controllers.quad_sdre.rotational_sdc` and the compiled
quadrotor-team loop call :func:`rotational_sdc`, so the formula exists once.
"""

from __future__ import annotations

from numba import njit

from cooplift import _kernelcache


@njit(cache=True)
def rotational_sdc(xr, Ix, Iy, Iz, ka_x, ka_y, ka_z, jr, omega_bar, A, B):
    """SPEC §3 ``(A_r(x), B_r)`` of ``[phi, dphi, theta, dtheta, psi, dpsi]`` into ``A``, ``B``.

    ``Ix, Iy, Iz`` [kg m^2] and ``ka_*`` (rotational drag) of the nominal model,
    ``jr`` the rotor inertia; ``omega_bar`` is the total ``sum_q J_r Omega_bar_q / J_r``
    [rad/s] of the gyroscopic entries; drag enters as ``-K_fa |rate| / I``.
    """
    dph = xr[1]
    dth = xr[3]
    dps = xr[5]
    for i in range(6):
        for j in range(6):
            A[i, j] = 0.0
        for j in range(3):
            B[i, j] = 0.0
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    A[4, 5] = 1.0
    A[1, 1] = -ka_x / Ix * abs(dph)
    A[1, 3] = (Iy - Iz) / Ix * dps + jr / Ix * omega_bar
    A[3, 1] = (Iz - Ix) / Iy * dps - jr / Iy * omega_bar
    A[3, 3] = -ka_y / Iy * abs(dth)
    A[5, 1] = (Ix - Iy) / Iz * dth
    A[5, 5] = -ka_z / Iz * abs(dps)
    B[1, 0] = 1.0 / Ix
    B[3, 1] = 1.0 / Iy
    B[5, 2] = 1.0 / Iz


_kernelcache.refresh(globals())
