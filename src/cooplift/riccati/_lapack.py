"""LAPACK's real Schur form, called from compiled kernels through SciPy's C entry points.

The cold CARE solve needs one ordered real Schur form per problem.  Calling
SciPy's f2py wrapper of ``dgees`` from Python costs a few microseconds of
argument handling per call on top of the factorisation, and a ``select``
callback per eigenvalue; a 12-state problem's whole solve is about 40 us, so
that overhead, and the numba dispatches around it, are a large part of it.
Here the kernel calls LAPACK itself: ``scipy.linalg.cython_lapack`` exports
every routine as a C function pointer (a ``PyCapsule`` in its
``__pyx_capi__``), and :func:`lapack_call` is a numba intrinsic that calls a
function pointer given as an integer.  The addresses are arguments of the
kernel, never constants in its code, so ``cache=True`` works: the compiled
kernel is reused by every process, which looks the addresses up again
(:func:`addresses`, about 7 ms: only the ``cython_lapack`` extension is
loaded, not ``scipy.linalg``).

The ordering is not done by a ``select`` callback: ``dgees`` runs unsorted and
``dtrsen`` then moves the eigenvalues with negative real part to the leading
block, which is what ``dgees`` itself does after its QR iteration when asked to
sort (the same ``dtrsen`` call, with the selection computed here).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["LAPACK_ROUTINES", "addresses", "lapack_call", "schur_stable_first", "schur_work_size"]

#: The routines the cold kernels call, in the order of :func:`addresses`.
LAPACK_ROUTINES = ("dgees", "dtrsen")

_ADDRESSES: np.ndarray | None = None


def addresses() -> np.ndarray:
    """Addresses of :data:`LAPACK_ROUTINES` (int64), looked up once per process.

    ``scipy.linalg.cython_lapack`` is loaded from its file under its own name
    (as :func:`cooplift.riccati.care._lapack` loads ``_flapack``), so that
    ``scipy/linalg/__init__`` and everything it imports are not run; where the
    file is not found, the module is imported normally.
    """
    global _ADDRESSES
    if _ADDRESSES is None:
        import ctypes

        mod = _cython_lapack()
        get_name = ctypes.pythonapi.PyCapsule_GetName
        get_name.restype = ctypes.c_char_p
        get_name.argtypes = [ctypes.py_object]
        get_pointer = ctypes.pythonapi.PyCapsule_GetPointer
        get_pointer.restype = ctypes.c_void_p
        get_pointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
        out = np.empty(len(LAPACK_ROUTINES), np.int64)
        for k, name in enumerate(LAPACK_ROUTINES):
            cap = mod.__pyx_capi__[name]
            out[k] = get_pointer(cap, get_name(cap))
        _ADDRESSES = out
    return _ADDRESSES


def _cython_lapack():
    from cooplift._kernelcache import load_linalg_extension

    mod = load_linalg_extension("cython_lapack")
    if mod is None:
        import scipy.linalg.cython_lapack as mod  # other SciPy layouts
    return mod


@intrinsic
def lapack_call(typingctx, addr, ptrs):
    """Call ``void f(void *, ...)`` at address ``addr`` with the pointers in the tuple ``ptrs``.

    Every argument of a ``cython_lapack`` routine is a pointer (scalars are
    passed by reference, as to Fortran), so the tuple holds integer addresses
    (``array.ctypes.data`` plus a byte offset); a ``select`` argument that is
    not referenced may be 0.
    """
    if not isinstance(addr, types.Integer) or not isinstance(ptrs, types.BaseTuple):
        return None
    if not all(isinstance(t, types.Integer) for t in ptrs.types):
        return None
    count = len(ptrs.types)

    def codegen(context, builder, signature, args):
        byte_ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [byte_ptr] * count)
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        vals = [builder.inttoptr(builder.extract_value(args[1], i), byte_ptr) for i in range(count)]
        builder.call(fn, vals)
        return context.get_dummy_value()

    return types.void(addr, ptrs), codegen


@njit(cache=True)
def schur_work_size(N):  # pragma: no cover - compiled
    """``(float, int32)`` work lengths of :func:`schur_stable_first` for an N×N matrix."""
    return 8 * N + 2, N + 12


@njit(cache=True)
def schur_stable_first(H, Z, wr, wi, work, iwork, lp):  # pragma: no cover - compiled
    """Real Schur form ``H = Z T Z'`` with the eigenvalues of negative real part leading.

    ``H`` (N×N, Fortran order) is overwritten by ``T``; ``Z`` (N×N, Fortran
    order) receives the Schur vectors, ``wr``, ``wi`` the eigenvalues in the
    order of ``T``; ``work`` (float64) and ``iwork`` (int32) hold at least
    :func:`schur_work_size` entries (every scratch LAPACK is given lives in
    them: arguments stay alive for the whole call); ``lp`` the addresses of
    ``dgees`` and ``dtrsen`` (:func:`addresses`).  Returns ``(info, sdim)``:
    ``info`` 0 on success (else the QR iteration failed, or ``dtrsen`` could not
    swap two ill-conditioned blocks), ``sdim`` the number of leading
    eigenvalues with negative real part.
    """
    N = H.shape[0]
    lwork = work.shape[0] - 2
    ints = iwork[N:]
    ints[0] = N
    ints[1] = N  # lda = ldvs
    ints[2] = 0  # sdim (dgees), m (dtrsen)
    ints[3] = lwork
    ints[4] = 0  # info
    ints[5] = 1  # liwork (not referenced with job = 'N')
    # characters: the same byte four times, so that the first is right on any endianness
    ints[6] = 0x56565656  # 'V': compute the Schur vectors
    ints[7] = 0x4E4E4E4E  # 'N': no sorting (dgees), no condition numbers (dtrsen)
    ip = ints.ctypes.data
    v = ip + 24
    nc = ip + 28
    sel = iwork.ctypes.data  # LAPACK logicals (dgees's bwork: not referenced unsorted)
    wp = work.ctypes.data
    lapack_call(
        lp[0],
        (
            v,
            nc,
            0,
            ip,
            H.ctypes.data,
            ip + 4,
            ip + 8,
            wr.ctypes.data,
            wi.ctypes.data,
            Z.ctypes.data,
            ip + 4,
            wp,
            ip + 12,
            sel,
            ip + 16,
        ),
    )
    if ints[4] != 0:
        return int(ints[4]), 0
    count = 0
    for i in range(N):
        if wr[i] < 0.0:
            iwork[i] = 1
            count += 1
        else:
            iwork[i] = 0
    if count == 0 or count == N:
        return 0, count
    # dtrsen(job, compq, select, n, t, ldt, q, ldq, wr, wi, m, s, sep, work, lwork,
    #        iwork, liwork, info); s and sep (not computed) in the last two floats of work
    dp = wp + 8 * lwork
    lapack_call(
        lp[1],
        (
            nc,
            v,
            sel,
            ip,
            H.ctypes.data,
            ip + 4,
            Z.ctypes.data,
            ip + 4,
            wr.ctypes.data,
            wi.ctypes.data,
            ip + 8,
            dp,
            dp + 8,
            wp,
            ip + 12,
            ip + 40,
            ip + 20,
            ip + 16,
        ),
    )
    if ints[4] != 0:
        return int(N + ints[4]), 0
    count = 0
    while count < N and wr[count] < 0.0:
        count += 1
    return 0, count
