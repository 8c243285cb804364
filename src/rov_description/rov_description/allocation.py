"""The thruster allocation's compiled kernels: the policy of
``rov_description.thrusters`` (its docstring: the weighted, bounded least
squares, then the polish that makes a feasible wrench exact), as the primal
active-set method ``bvls`` with Householder least squares on the free
thrusters and ``polish``, and ``alloc_kernel``, the two in one call: the one
allocation the simulator's actuators, the allocator node, the envelope checks
and robust_ptnftsmc's output bound run (``thrusters.Allocator.alloc`` wraps
it). ``alloc_scratch`` makes its scratch with room for the factorisations
that do not depend on the wrench, kept between calls.
"""
from __future__ import annotations

import math

import numpy as np

from .kernels import njit, scratch, scratch_bool, scratch_int

#: the thrusters and wrench rows whose temporaries fit the frame's scratch
#: (kernels.scratch); beyond, the heap
_NMAX, _MMAX = 16, 22
_MN, _HV, _RR = _MMAX * _NMAX, 3 * _NMAX, _MMAX * _MMAX   # (literals for scratch)


@njit
def alloc_cache_size(n: int, nr: int = 6) -> int:
    """Floats of the allocation's cache (``alloc_kernel``) for n thrusters and nr
    wrench axes: a flag, the Householder QR of A (m x n, m = nr + n) with each
    column's reflection (v0, |v|^2, applied), a flag and the Cholesky factor of
    B B^T (nr x nr). Compiled, so the compiled callers that place the scratch
    (robust_kernel._alloc_slot) take its length from here too."""
    m = nr + n
    return 1 + m * n + 3 * n + 1 + nr * nr


def alloc_scratch(n: int, nr: int = 6) -> np.ndarray:
    """``alloc_kernel``'s ``b`` for n thrusters with room for its cache (zeros: no
    factorisation kept yet). One per allocation matrix: the cache belongs to the
    A and B it was first used with."""
    return np.zeros(nr + n + alloc_cache_size(n, nr))


@njit(refcounts=False)
def _qr_factor(M, m, k, hv):
    """The Householder QR of M[:, :k] in place (R above the diagonal, each
    reflection's vector below it), each column's reflection in hv (3 k: v0,
    |v|^2, 1.0 if applied, 0.0 if the column needed none)."""
    for c in range(k):
        hv[3 * c + 2] = 0.0
        s = 0.0
        for i in range(c, m):
            s += M[i, c] * M[i, c]
        nrm = math.sqrt(s)
        if nrm == 0.0:
            continue
        alpha = -nrm if M[c, c] > 0.0 else nrm
        v0 = M[c, c] - alpha
        vn2 = v0 * v0 + s - M[c, c] * M[c, c]
        M[c, c] = alpha
        if vn2 <= 0.0:
            continue
        for cc in range(c + 1, k):
            d = v0 * M[c, cc]
            for i in range(c + 1, m):
                d += M[i, c] * M[i, cc]
            f = 2.0 * d / vn2
            M[c, cc] -= f * v0
            for i in range(c + 1, m):
                M[i, cc] -= f * M[i, c]
        hv[3 * c] = v0
        hv[3 * c + 1] = vn2
        hv[3 * c + 2] = 1.0


@njit(refcounts=False)
def _qr_solve(M, y, m, k, hv, z):
    """With M, hv from ``_qr_factor``: the reflections applied to y (overwritten)
    in order, then R z = y by back substitution, z[:k] out. M is only read."""
    for c in range(k):
        if hv[3 * c + 2] == 0.0:
            continue
        v0 = hv[3 * c]
        d = v0 * y[c]
        for i in range(c + 1, m):
            d += M[i, c] * y[i]
        f = 2.0 * d / hv[3 * c + 1]
        y[c] -= f * v0
        for i in range(c + 1, m):
            y[i] -= f * M[i, c]
    for c in range(k - 1, -1, -1):
        s = y[c]
        for cc in range(c + 1, k):
            s -= M[c, cc] * z[cc]
        z[c] = s / M[c, c]


@njit(refcounts=False)
def _qr_lsq(M, y, m, k, z, hv):
    """min ||M[:, :k] z - y|| by Householder QR (M and y overwritten), z[:k] out;
    hv (3 k) the reflections' scratch. M[:, :k] must have full column rank (the
    regularisation rows give it). The factorisation touches only M, so it is
    done first and the reflections applied to y after, the same operations on
    the same numbers as interleaving them column by column."""
    _qr_factor(M, m, k, hv)
    _qr_solve(M, y, m, k, hv, z)


@njit(refcounts=False)
def bvls(A, b, lo, hi, x, state, tol, maxit):
    """``_bvls`` without a cache."""
    return _bvls(A, b, lo, hi, x, state, tol, maxit, x[:0])


@njit(refcounts=False)
def _bvls(A, b, lo, hi, x, state, tol, maxit, fac):
    """min ||A x - b||^2 subject to lo <= x <= hi (A m x n of full column rank,
    lo <= 0 <= hi), primal active-set method: from x = 0, solve the least
    squares on the free variables with the others at their bounds; step to the
    first bound crossed and fix it, or, at the subproblem's optimum, free the
    fixed variable whose multiplier (gradient A^T (A x - b)) is most wrong,
    until none is (KKT within ``tol``). ``x``, ``state`` (0 free, -1 at lo,
    +1 at hi) out. Returns the iterations, or -iterations if ``maxit`` ran out
    (x is then feasible but not optimal). b: its first m entries are read.

    ``fac`` (1 + m n + 3 n floats, or empty: none) keeps the QR of A itself,
    the subproblem whenever every variable is free (the first iteration, and
    for a feasible wrench the only one): fac[0] = 1 once it holds it. Then only
    the reflections are applied to y = b: the same numbers as factoring again
    (``_qr_lsq``), as the factorisation does not depend on b."""
    m, n = A.shape
    if n <= _NMAX and m <= _MMAX:   # the temporaries in the frame (kernels.scratch)
        return _bvls_in(A, b, lo, hi, x, state, tol, maxit, fac,
                        scratch(_MN)[:m * n].reshape((m, n)), scratch(_MMAX)[:m],
                        scratch(_MMAX)[:m], scratch(_NMAX)[:n], scratch(_HV)[:3 * n],
                        scratch_int(_NMAX)[:n])
    return _bvls_heap(A, b, lo, hi, x, state, tol, maxit, fac)


@njit
def _bvls_heap(A, b, lo, hi, x, state, tol, maxit, fac):
    """``_bvls`` with its temporaries on the heap (more than 16 thrusters or 22 rows)."""
    m, n = A.shape
    return _bvls_in(A, b, lo, hi, x, state, tol, maxit, fac, np.empty((m, n)), np.empty(m),
                    np.empty(m), np.empty(n), np.empty(3 * n), np.empty(n, np.int64))


@njit(refcounts=False)
def _bvls_in(A, b, lo, hi, x, state, tol, maxit, fac, M, y, r, z, hv, idx):
    """``_bvls``'s method on the temporaries it is given: M (m x n), y, r (m), z (n),
    hv (3 n), idx (n, int64)."""
    m, n = A.shape
    for j in range(n):
        x[j] = min(max(0.0, lo[j]), hi[j])
        state[j] = 0
    it = 0
    while it < maxit:
        it += 1
        k = 0
        for j in range(n):
            if state[j] == 0:
                idx[k] = j
                k += 1
        if k == n and fac.shape[0] > 0:   # every variable free: y = b, A's QR kept
            Mc = fac[1:1 + m * n].reshape((m, n))
            hc = fac[1 + m * n:1 + m * n + 3 * n]
            if fac[0] == 0.0:
                for i in range(m):
                    for c in range(n):
                        Mc[i, c] = A[i, c]
                _qr_factor(Mc, m, n, hc)
                fac[0] = 1.0
            for i in range(m):
                y[i] = b[i]
            _qr_solve(Mc, y, m, n, hc, z)
        else:
            for i in range(m):
                s = b[i]
                for j in range(n):
                    if state[j] != 0:
                        s -= A[i, j] * x[j]
                y[i] = s
                for c in range(k):
                    M[i, c] = A[i, idx[c]]
            if k > 0:
                _qr_lsq(M, y, m, k, z, hv)
        alpha = 1.0
        block = -1
        side = 0
        for c in range(k):
            j = idx[c]
            if z[c] < lo[j]:
                a = (lo[j] - x[j]) / (z[c] - x[j])
                if a < alpha:
                    alpha, block, side = max(a, 0.0), j, -1
            elif z[c] > hi[j]:
                a = (hi[j] - x[j]) / (z[c] - x[j])
                if a < alpha:
                    alpha, block, side = max(a, 0.0), j, 1
        for c in range(k):
            j = idx[c]
            x[j] = min(max(x[j] + alpha * (z[c] - x[j]), lo[j]), hi[j])
        if block >= 0:
            x[block] = lo[block] if side < 0 else hi[block]
            state[block] = side
            continue
        for i in range(m):
            s = -b[i]
            for j in range(n):
                s += A[i, j] * x[j]
            r[i] = s
        worst = -1
        wv = tol
        for j in range(n):
            if state[j] == 0:
                continue
            g = 0.0
            for i in range(m):
                g += A[i, j] * r[i]
            v = -g if state[j] < 0 else g
            if v > wv:
                wv, worst = v, j
        if worst < 0:
            return it
        state[worst] = 0
    return -it


@njit(refcounts=False)
def _chol_free(B, free, G, L):
    """G = B_F B_F^T (the columns with ``free``) and its Cholesky factor L ->
    False if G is not positive definite to 1e-12 of its trace."""
    nr, n = B.shape
    tr = 0.0
    for i in range(nr):
        for c in range(nr):
            s = 0.0
            for j in range(n):
                if free[j]:
                    s += B[i, j] * B[c, j]
            G[i, c] = s
        tr += G[i, i]
    for i in range(nr):
        for c in range(i + 1):
            s = G[i, c]
            for q in range(c):
                s -= L[i, q] * L[c, q]
            if i == c:
                if s <= 1e-12 * tr:
                    return False
                L[i, i] = math.sqrt(s)
            else:
                L[i, c] = s / L[c, c]
    return True


@njit(refcounts=False)
def _chol_solve(L, e, w):
    """w = (L L^T)^-1 e."""
    nr = L.shape[0]
    for i in range(nr):            # L w = e
        s = e[i]
        for q in range(i):
            s -= L[i, q] * w[q]
        w[i] = s / L[i, i]
    for i in range(nr - 1, -1, -1):  # L^T w = w
        s = w[i]
        for q in range(i + 1, nr):
            s -= L[q, i] * w[q]
        w[i] = s / L[i, i]


@njit(refcounts=False)
def polish(B, tau, lo, hi, x, state):
    """``_polish`` without a cache."""
    return _polish(B, tau, lo, hi, x, state, x[:0])


@njit(refcounts=False)
def _polish(B, tau, lo, hi, x, state, fac):
    """The smallest change of the free thrusters (state 0, strictly inside
    their limits) that makes B x = tau, keeping every limit: min-norm solution
    B_F d = tau - B x; a thruster it would push past a limit is fixed at that
    limit and the rest solved again. x is changed only on success (True);
    False if the free thrusters cannot span the six axes.

    ``fac`` (1 + nr^2 floats, or empty: none) keeps the Cholesky factor of
    B B^T, the system whenever every thruster is free (fac[0]: 1 kept, -1 not
    positive definite): the same numbers as forming it again."""
    nr, n = B.shape
    if n <= _NMAX and nr <= _MMAX:   # the temporaries in the frame (kernels.scratch)
        return _polish_in(B, tau, lo, hi, x, state, fac, scratch_bool(_NMAX)[:n],
                          scratch(_NMAX)[:n], scratch(_MMAX)[:nr],
                          scratch(_RR)[:nr * nr].reshape((nr, nr)),
                          scratch(_RR)[:nr * nr].reshape((nr, nr)), scratch(_MMAX)[:nr])
    return _polish_heap(B, tau, lo, hi, x, state, fac)


@njit
def _polish_heap(B, tau, lo, hi, x, state, fac):
    """``_polish`` with its temporaries on the heap (more than 16 thrusters or 22 rows)."""
    nr, n = B.shape
    return _polish_in(B, tau, lo, hi, x, state, fac, np.empty(n, np.bool_), np.empty(n),
                      np.empty(nr), np.empty((nr, nr)), np.empty((nr, nr)), np.empty(nr))


@njit(refcounts=False)
def _polish_in(B, tau, lo, hi, x, state, fac, free, xt, e, G, L, w):
    """``_polish``'s method on the temporaries it is given: free (n, bool), xt (n),
    e (nr), G, L (nr x nr), w (nr)."""
    nr, n = B.shape
    for j in range(n):
        xt[j] = x[j]
    scale = 0.0
    for j in range(n):
        free[j] = state[j] == 0 and lo[j] < x[j] < hi[j]
        scale = max(scale, abs(lo[j]), abs(hi[j]))
    for _ in range(n + 1):
        emax = 0.0
        for i in range(nr):
            s = tau[i]
            for j in range(n):
                s -= B[i, j] * xt[j]
            e[i] = s
            emax = max(emax, abs(s))
        if emax == 0.0:
            break
        nfree = 0
        for j in range(n):
            if free[j]:
                nfree += 1
        if nfree == n and fac.shape[0] > 0:   # every thruster free: B B^T's factor kept
            Lc = fac[1:1 + nr * nr].reshape((nr, nr))
            if fac[0] == 0.0:
                fac[0] = 1.0 if _chol_free(B, free, G, Lc) else -1.0
            if fac[0] < 0.0:
                return False
            _chol_solve(Lc, e, w)
        else:
            if not _chol_free(B, free, G, L):
                return False
            _chol_solve(L, e, w)
        worst = -1
        wv = 0.0
        for j in range(n):
            if not free[j]:
                continue
            d = 0.0
            for i in range(nr):
                d += B[i, j] * w[i]
            v = xt[j] + d
            over = max(lo[j] - v, v - hi[j])
            if over > wv:
                wv, worst = over, j
        if worst < 0:
            for j in range(n):
                if free[j]:
                    d = 0.0
                    for i in range(nr):
                        d += B[i, j] * w[i]
                    xt[j] += d
            for j in range(n):
                x[j] = xt[j]
            return True
        d = 0.0
        for i in range(nr):
            d += B[i, worst] * w[i]
        xt[worst] = lo[worst] if xt[worst] + d < lo[worst] else hi[worst]
        free[worst] = False
    for j in range(n):
        x[j] = xt[j]
    return True


@njit(refcounts=False)
def alloc_kernel(A, B, wts, tau, lo, hi, x, state, b, tol, maxit):
    """The allocation policy (module docstring) into ``x``: b = [W tau; 0],
    ``bvls`` on A = [W B; sqrt(lam) I], then ``polish``. Returns bvls's count.

    ``b`` is the scratch of [W tau; 0] (m = 6 + n floats); made by
    ``alloc_scratch`` it has room after those for the cache of the
    factorisations that do not depend on tau (``_bvls``, ``_polish``): with it
    a feasible wrench costs about half as much (4.0 -> 2.2 us in a compiled
    loop; benchmarks/bench_allocation.py prints both), the same numbers to the
    last bit (tests/test_thrusters.py). The cache is tied to the A and B of
    its first use."""
    nr = B.shape[0]
    m, n = A.shape
    for i in range(nr):
        b[i] = wts[i] * tau[i]
    for i in range(nr, m):
        b[i] = 0.0
    cs = 1 + m * n + 3 * n + 1 + nr * nr   # alloc_cache_size
    if b.shape[0] >= m + cs:
        qf = m + 1 + m * n + 3 * n
        it = _bvls(A, b, lo, hi, x, state, tol, maxit, b[m:qf])
        _polish(B, tau, lo, hi, x, state, b[qf:m + cs])
    else:
        it = _bvls(A, b, lo, hi, x, state, tol, maxit, b[:0])
        _polish(B, tau, lo, hi, x, state, b[:0])
    return it


@njit(refcounts=False)
def alloc_rows_kernel(A, B, wts, taus, lo, hi, F, state, b, tol, maxit):
    """``alloc_kernel`` for every row of ``taus`` (R, 6) into ``F`` (R, n): the
    same allocation, row by row (each call starts from every thruster free), in
    one compiled loop instead of R Python calls."""
    for r in range(taus.shape[0]):
        alloc_kernel(A, B, wts, taus[r], lo, hi, F[r], state, b, tol, maxit)
