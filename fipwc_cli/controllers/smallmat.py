"""Small dense linear algebra on per-run matrices, for numba kernels that loop over runs.

Each routine works on the leading block of preallocated arrays, in a fixed summation order (no BLAS, no
reductions whose order depends on the chunk size), so a run's result has the same bits whatever the batch.

numba's ``cache=True`` keys a cached kernel on its own file only: the kernels of
:mod:`fipwc_cli.controllers.adaptive` compile this module's code into theirs, so after editing it clear their
cache (``fipwc_cli/controllers/__pycache__/adaptive.*.nbi``/``.nbc``) or touch ``adaptive.py``.
"""

from __future__ import annotations

from numba.extending import register_jitable


@register_jitable
def solve(W, Rhs, n, m):
    """Solve W X = Rhs in place (Gaussian elimination with partial pivoting); W (n, n), Rhs (n, m).

    On return Rhs holds X and W is destroyed. Returns False if W is singular (a zero pivot).
    """
    for c in range(n):
        piv = c
        best = abs(W[c, c])
        for r in range(c + 1, n):
            if abs(W[r, c]) > best:
                best = abs(W[r, c])
                piv = r
        if not best > 0.0:
            return False
        if piv != c:
            for j in range(n):
                W[c, j], W[piv, j] = W[piv, j], W[c, j]
            for j in range(m):
                Rhs[c, j], Rhs[piv, j] = Rhs[piv, j], Rhs[c, j]
        inv = 1.0 / W[c, c]
        for r in range(c + 1, n):
            f = W[r, c] * inv
            if f != 0.0:
                for j in range(c, n):
                    W[r, j] -= f * W[c, j]
                for j in range(m):
                    Rhs[r, j] -= f * Rhs[c, j]
    for c in range(n - 1, -1, -1):
        inv = 1.0 / W[c, c]
        for j in range(m):
            acc = Rhs[c, j]
            for k in range(c + 1, n):
                acc -= W[c, k] * Rhs[k, j]
            Rhs[c, j] = acc * inv
    return True


@register_jitable
def matmul(A, B, C, n, k, m):
    """C[:n, :m] = A[:n, :k] @ B[:k, :m], each entry summed over t = 0 … k−1 in order."""
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for t in range(k):
                acc += A[i, t] * B[t, j]
            C[i, j] = acc
