"""SciPy's LAPACK/BLAS tables for numba's loaded code, without importing ``scipy.linalg``."""

from __future__ import annotations

import subprocess
import sys
import textwrap

_SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from cooplift.scenarios import load_scenario, with_overrides
    res = with_overrides(load_scenario("paper-b-cooperative"), {"sim.t_final": 0.05}).run()
    assert res.status.ok, res.status
    used = "scipy.linalg.cython_lapack" in sys.modules
    print("scipy.linalg" in sys.modules, used)
    import scipy.linalg
    import scipy.linalg.cython_lapack as lapack
    from scipy.linalg import cython_blas
    # the package the user imports afterwards has the very modules numba used
    assert scipy.linalg.cython_lapack is lapack is sys.modules["scipy.linalg.cython_lapack"]
    assert scipy.linalg.cython_blas is cython_blas
    assert "dgesv" in lapack.__pyx_capi__ and "dgemm" in cython_blas.__pyx_capi__
    np.testing.assert_allclose(scipy.linalg.solve([[2.0, 0.0], [0.0, 4.0]], [1.0, 1.0]),
                               [0.5, 0.25])
    print(res.metrics["max_error_m"])
    """
)


def _run(env_extra: dict[str, str]) -> list[str]:
    import os

    drop = ("COOPLIFT_LAPACK_PRELOAD", "COOPLIFT_NUMBA_REFRESH")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    p = subprocess.run(
        [sys.executable, "-c", _SCRIPT],
        env={**env, **env_extra},
        capture_output=True,
        text=True,
        check=True,
    )
    return p.stdout.split()


def test_a_run_loads_lapack_without_scipy_linalg_and_gives_the_same_numbers():
    pre = _run({})
    assert pre[:2] == ["False", "True"]  # LAPACK reached, scipy.linalg not imported
    off = _run({"COOPLIFT_LAPACK_PRELOAD": "0"})
    assert off[:2] == ["True", "True"]  # the ordinary import, through the package
    assert pre[2] == off[2]  # bit-identical result either way
