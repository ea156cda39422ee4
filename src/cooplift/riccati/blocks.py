"""Block structure of a CARE: detection from sparsity patterns and validation.

A CARE whose data are block diagonal (after a permutation of states and of
inputs) splits into independent CAREs, one per block, and its stabilising
solution is the block-diagonal assembly of theirs (zero off-block).  A
*block* is a pair ``(state_indices, input_indices)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from cooplift.errors import RiccatiError

__all__ = ["Block", "block_layout", "detect_blocks", "normalise_blocks"]

Block = tuple[tuple[int, ...], tuple[int, ...]]


def _pattern(x: ArrayLike, name: str) -> np.ndarray:
    arr = np.asarray(x)
    if arr.ndim == 3:  # a stack of samples: take the union of their patterns
        arr = np.any(arr != 0, axis=0)
    if arr.ndim != 2:
        raise RiccatiError("dimension", f"{name} pattern must be 2-D (or a 3-D stack)")
    with np.errstate(invalid="ignore"):
        return np.asarray(arr != 0) | ~np.isfinite(arr.astype(float))


def detect_blocks(
    A_pattern: ArrayLike,
    B_pattern: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
) -> list[Block]:
    """Find the independent blocks of a CARE from sparsity patterns.

    States ``i`` and ``j`` are coupled when ``A[i, j]``, ``A[j, i]`` or
    ``Q[i, j]`` is structurally non-zero; state ``i`` and input ``k`` when
    ``B[i, k]`` is; inputs ``k`` and ``l`` when ``R[k, l]`` is.  The blocks
    are the connected components of that graph.

    Parameters
    ----------
    A_pattern : array_like, shape (n, n) or (s, n, n)
        Sparsity pattern of A (any non-zero / non-finite entry counts).  For an
        SDC model pass the union of the patterns over the operating range, or
        a stack of sample matrices (their union is taken).
    B_pattern : array_like, shape (n, m) or (s, n, m)
        Sparsity pattern of B, as ``A_pattern``.
    Q, R : array_like
        Weights (or their patterns).

    Returns
    -------
    list of (state_indices, input_indices)
        Sorted by smallest state index; indices ascending.  Components that
        contain inputs but no state (inputs with an all-zero column of B) are
        dropped: such inputs do not affect P and get a zero gain row.

    Raises
    ------
    RiccatiError
        ``"dimension"`` on inconsistent shapes.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.kron(np.eye(2), np.array([[0.0, 1.0], [0.0, -1.0]]))
    >>> B = np.kron(np.eye(2), np.array([[0.0], [1.0]]))
    >>> detect_blocks(A, B, np.eye(4), np.eye(2))
    [((0, 1), (0,)), ((2, 3), (1,))]
    """
    Ap = _pattern(A_pattern, "A")
    Bp = _pattern(B_pattern, "B")
    Qp = _pattern(Q, "Q")
    Rp = _pattern(R, "R")
    n = Ap.shape[0]
    m = Bp.shape[1]
    if Ap.shape != (n, n) or Bp.shape[0] != n or Qp.shape != (n, n) or Rp.shape != (m, m):
        raise RiccatiError(
            "dimension",
            f"inconsistent patterns A{Ap.shape} B{Bp.shape} Q{Qp.shape} R{Rp.shape}",
        )
    parent = list(range(n + m))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    def union(a: int, b: int) -> None:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)

    for i, j in zip(*np.nonzero(Ap | Ap.T | Qp | Qp.T)):
        union(int(i), int(j))
    for i, k in zip(*np.nonzero(Bp)):
        union(int(i), n + int(k))
    for k, j in zip(*np.nonzero(Rp | Rp.T)):
        union(n + int(k), n + int(j))
    comps: dict[int, tuple[list[int], list[int]]] = {}
    for v in range(n + m):
        st, inp = comps.setdefault(find(v), ([], []))
        (st if v < n else inp).append(v if v < n else v - n)
    blocks = [(tuple(s), tuple(i)) for s, i in comps.values() if s]
    blocks.sort(key=lambda b: b[0][0])
    return blocks


def normalise_blocks(
    blocks: Sequence[tuple[Sequence[int], Sequence[int]]] | None, n: int, m: int
) -> list[Block]:
    """Validate a block list for an n-state, m-input CARE.

    Every state must belong to exactly one block, every input to at most one
    (an input in no block must have a zero B column and gets a zero gain).

    Raises
    ------
    RiccatiError
        ``"dimension"`` when the blocks are not a valid partition.
    """
    if blocks is None:
        return [(tuple(range(n)), tuple(range(m)))]
    out: list[Block] = []
    seen_s = np.zeros(n, dtype=int)
    seen_i = np.zeros(m, dtype=int)
    for blk in blocks:
        try:
            s_idx, i_idx = blk
            s = tuple(int(v) for v in s_idx)
            i = tuple(int(v) for v in i_idx)
        except (TypeError, ValueError):
            raise RiccatiError(
                "dimension", f"a block must be (state_indices, input_indices), got {blk!r}"
            ) from None
        if not s or any(v < 0 or v >= n for v in s) or any(v < 0 or v >= m for v in i):
            raise RiccatiError("dimension", f"block {blk!r} has no state or an index out of range")
        seen_s[list(s)] += 1
        if i:
            seen_i[list(i)] += 1
        out.append((s, i))
    if np.any(seen_s != 1):
        raise RiccatiError("dimension", "every state must belong to exactly one block")
    if np.any(seen_i > 1):
        raise RiccatiError("dimension", "an input belongs to more than one block")
    return out


def block_layout(blocks: Sequence[Block], n: int, m: int) -> np.ndarray:
    """Pack blocks into the int64 layout read by the numba kernels.

    Layout ``[sptr[nb+1], sidx[n], iptr[nb+1], iidx[mi], sblk[n], iblk[m]]``
    (it follows the header in ``meta``), with ``sblk[i]`` the block of state i
    and ``iblk[k]`` that of input k (``-1`` for none).
    """
    nb = len(blocks)
    sptr = np.zeros(nb + 1, dtype=np.int64)
    iptr = np.zeros(nb + 1, dtype=np.int64)
    sidx: list[int] = []
    iidx: list[int] = []
    sblk = np.full(n, -1, dtype=np.int64)
    iblk = np.full(m, -1, dtype=np.int64)
    for b, (s, i) in enumerate(blocks):
        sidx.extend(s)
        iidx.extend(i)
        sptr[b + 1] = len(sidx)
        iptr[b + 1] = len(iidx)
        sblk[list(s)] = b
        if i:
            iblk[list(i)] = b
    return np.concatenate(
        [
            sptr,
            np.array(sidx, dtype=np.int64),
            iptr,
            np.array(iidx, dtype=np.int64),
            sblk,
            iblk,
        ]
    )
