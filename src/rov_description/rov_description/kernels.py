"""Eq. (2) and eq. (4) on floats, compiled (numba): the per-step model math.

The simulator integrates eq. (2) four times per RK4 step and every controller
evaluates eq. (4) once per control step; written in Python those ~200
float operations cost ~25 us a step, compiled ~1 us. The functions here are
the ones that run, in the sim node, the controller node and the batch engine
alike (so the graph and the batch engine agree to the last bit).

A vehicle's constants travel as one float64 array ``P`` (``model_vector``),
the slots named below, so one compiled function serves every vehicle and
every parametric uncertainty (no recompiling per run of a sweep).

The expressions are those of the textbook matrices of ``rov_description.model``
written out (tests/test_model.py holds them to C_from_M, D, g and eqs. 5-7).
Compiled without fast-math: IEEE operations in the written order, the same
results as the same lines run by CPython (``NUMBA_DISABLE_JIT=1`` runs them so).

``njit`` (``rov_description.jit``) compiles every function here and in the
other packages, with the on-disk cache.
"""
from __future__ import annotations

import math

import numpy as np

from .jit import made_by, njit  # noqa: F401  (every compiled function of the project uses it)


def float_vector(name: str, value, n: int) -> np.ndarray:
    """``value`` as a float64 array of shape (n,), the form the compiled functions
    take (they do not check bounds): ``value`` itself if it is one, else
    converted; ValueError naming ``name`` if it is not n numbers."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (n,):
        return value
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (n,):
        raise ValueError(f"{name}: must be {n} numbers, got {value!r}")
    return a


# ---- slots of the model vector P ---------------------------------------------------
P_M = 0          # M, 6x6 row-major (36)
P_MINV = 36      # M^-1, 6x6 row-major (36)
P_MA_LIN = 72    # M_A[:, :3], 6x3 row-major (18): the columns that multiply a linear velocity
P_MA_ANG = 90    # M_A[:3, 3:], 3x3 row-major (9)
P_DL = 99        # D_lin (6)
P_DQ = 105       # D_quad (6)
P_WB = 111       # W - B
P_RW = 112       # W r_g - B r_b (3)
P_CS = 115       # C_scale
P_SIZE = 116


def model_vector(model) -> np.ndarray:
    """The constants of a ``VehicleModel`` as the float64 array ``P``."""
    P = np.empty(P_SIZE)
    P[P_M:P_M + 36] = model.M.ravel()
    P[P_MINV:P_MINV + 36] = model.M_inv.ravel()
    P[P_MA_LIN:P_MA_LIN + 18] = model.M_A[:, :3].ravel()
    P[P_MA_ANG:P_MA_ANG + 9] = model.M_A[:3, 3:].ravel()
    P[P_DL:P_DL + 6] = model.D_lin
    P[P_DQ:P_DQ + 6] = model.D_quad
    P[P_WB] = model._WB
    P[P_RW:P_RW + 3] = model._rW
    P[P_CS] = model.C_scale
    P.setflags(write=False)
    return P


@njit(inline="always")
def _M_times(P, o, u, v, w, p, q, r):
    """Rows of the 6x6 matrix at P[o:o+36] times [u v w p q r]."""
    return (P[o] * u + P[o + 1] * v + P[o + 2] * w + P[o + 3] * p + P[o + 4] * q + P[o + 5] * r,
            P[o + 6] * u + P[o + 7] * v + P[o + 8] * w + P[o + 9] * p + P[o + 10] * q
            + P[o + 11] * r,
            P[o + 12] * u + P[o + 13] * v + P[o + 14] * w + P[o + 15] * p + P[o + 16] * q
            + P[o + 17] * r,
            P[o + 18] * u + P[o + 19] * v + P[o + 20] * w + P[o + 21] * p + P[o + 22] * q
            + P[o + 23] * r,
            P[o + 24] * u + P[o + 25] * v + P[o + 26] * w + P[o + 27] * p + P[o + 28] * q
            + P[o + 29] * r,
            P[o + 30] * u + P[o + 31] * v + P[o + 32] * w + P[o + 33] * p + P[o + 34] * q
            + P[o + 35] * r)


@njit(inline="always")
def nu_dot(P, e0, e1, e2, u, v, w, p, q, r, X, Y, Z, K, M, N):
    """Eq. (2) solved for nu_dot: M^-1 (tau - C(nu) nu - D(nu) nu - g), where
    (e0, e1, e2) = R^T [0 0 1] is the last row of the rotation body -> NED and
    tau = [X Y Z K M N]. C(nu) nu = [nu2 x a ; nu1 x a + nu2 x b], [a; b] = M nu
    (Fossen 2011, Thm 3.2); g = -[(W-B) e ; (W r_g - B r_b) x e]."""
    a0, a1, a2, b0, b1, b2 = _M_times(P, P_M, u, v, w, p, q, r)
    cs, k = P[P_CS], P[P_WB]
    gx, gy, gz = P[P_RW], P[P_RW + 1], P[P_RW + 2]
    dl, dq = P_DL, P_DQ
    # f = tau - C(nu) nu - D(nu) nu - g
    f0 = X - cs * (q * a2 - r * a1) - (P[dl] + P[dq] * abs(u)) * u + k * e0
    f1 = Y - cs * (r * a0 - p * a2) - (P[dl + 1] + P[dq + 1] * abs(v)) * v + k * e1
    f2 = Z - cs * (p * a1 - q * a0) - (P[dl + 2] + P[dq + 2] * abs(w)) * w + k * e2
    f3 = (K - cs * (v * a2 - w * a1 + q * b2 - r * b1) - (P[dl + 3] + P[dq + 3] * abs(p)) * p
          + (gy * e2 - gz * e1))
    f4 = (M - cs * (w * a0 - u * a2 + r * b0 - p * b2) - (P[dl + 4] + P[dq + 4] * abs(q)) * q
          + (gz * e0 - gx * e2))
    f5 = (N - cs * (u * a1 - v * a0 + p * b1 - q * b0) - (P[dl + 5] + P[dq + 5] * abs(r)) * r
          + (gx * e1 - gy * e0))
    return _M_times(P, P_MINV, f0, f1, f2, f3, f4, f5)


@njit(inline="always")
def nu_dot_current(P, e0, e1, e2, u, v, w, p, q, r, X, Y, Z, K, M, N, uc, vc, wc):
    """``nu_dot`` (eq. 2) with an irrotational water current of body-frame velocity
    nu_c = [uc vc wc 0 0 0] = [R^T v_c; 0] (Fossen 2011, sec. 10.3, constant
    v_c in NED):
        M_RB nu_dot + C_RB(nu) nu + M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r + g = tau,
        nu_r = nu - nu_c, nu_c_dot = [-(omega x R^T v_c); 0],
    solved as M nu_dot = tau - C_RB nu - C_A nu_r - D nu_r - g + M_A nu_c_dot.
    With C from Fossen's Thm 3.2 and c = M_RB nu + M_A nu_r, b = M_A nu_r:
        C_RB(nu) nu + C_A(nu_r) nu_r = [w x c1 ; v1 x c1 - v_c x b1 + w x c2]."""
    ur, vr, wr = u - uc, v - vc, w - wc
    h = P_MA_LIN
    j = P_MA_ANG
    # M_A nu_c (nu_c has no angular part)
    g0 = P[h] * uc + P[h + 1] * vc + P[h + 2] * wc
    g1 = P[h + 3] * uc + P[h + 4] * vc + P[h + 5] * wc
    g2 = P[h + 6] * uc + P[h + 7] * vc + P[h + 8] * wc
    g3 = P[h + 9] * uc + P[h + 10] * vc + P[h + 11] * wc
    g4 = P[h + 12] * uc + P[h + 13] * vc + P[h + 14] * wc
    g5 = P[h + 15] * uc + P[h + 16] * vc + P[h + 17] * wc
    # c = M_RB nu + M_A nu_r = M nu - M_A nu_c
    m0, m1, m2, m3, m4, m5 = _M_times(P, P_M, u, v, w, p, q, r)
    a0, a1, a2, b0, b1, b2 = m0 - g0, m1 - g1, m2 - g2, m3 - g3, m4 - g4, m5 - g5
    # first three rows of M_A nu_r
    c0 = P[h] * ur + P[h + 1] * vr + P[h + 2] * wr + P[j] * p + P[j + 1] * q + P[j + 2] * r
    c1 = (P[h + 3] * ur + P[h + 4] * vr + P[h + 5] * wr + P[j + 3] * p + P[j + 4] * q
          + P[j + 5] * r)
    c2 = (P[h + 6] * ur + P[h + 7] * vr + P[h + 8] * wr + P[j + 6] * p + P[j + 7] * q
          + P[j + 8] * r)
    # M_A nu_c_dot, nu_c_dot = -(omega x nu_c) = nu_c x omega
    z0, z1, z2 = vc * r - wc * q, wc * p - uc * r, uc * q - vc * p
    cs, k = P[P_CS], P[P_WB]
    gx, gy, gz = P[P_RW], P[P_RW + 1], P[P_RW + 2]
    dl, dq = P_DL, P_DQ
    f0 = (X - cs * (q * a2 - r * a1) - (P[dl] + P[dq] * abs(ur)) * ur + k * e0
          + P[h] * z0 + P[h + 1] * z1 + P[h + 2] * z2)
    f1 = (Y - cs * (r * a0 - p * a2) - (P[dl + 1] + P[dq + 1] * abs(vr)) * vr + k * e1
          + P[h + 3] * z0 + P[h + 4] * z1 + P[h + 5] * z2)
    f2 = (Z - cs * (p * a1 - q * a0) - (P[dl + 2] + P[dq + 2] * abs(wr)) * wr + k * e2
          + P[h + 6] * z0 + P[h + 7] * z1 + P[h + 8] * z2)
    f3 = (K - cs * (v * a2 - w * a1 - (vc * c2 - wc * c1) + q * b2 - r * b1)
          - (P[dl + 3] + P[dq + 3] * abs(p)) * p + (gy * e2 - gz * e1)
          + P[h + 9] * z0 + P[h + 10] * z1 + P[h + 11] * z2)
    f4 = (M - cs * (w * a0 - u * a2 - (wc * c0 - uc * c2) + r * b0 - p * b2)
          - (P[dl + 4] + P[dq + 4] * abs(q)) * q + (gz * e0 - gx * e2)
          + P[h + 12] * z0 + P[h + 13] * z1 + P[h + 14] * z2)
    f5 = (N - cs * (u * a1 - v * a0 - (uc * c1 - vc * c0) + p * b1 - q * b0)
          - (P[dl + 5] + P[dq + 5] * abs(r)) * r + (gx * e1 - gy * e0)
          + P[h + 15] * z0 + P[h + 16] * z1 + P[h + 17] * z2)
    return _M_times(P, P_MINV, f0, f1, f2, f3, f4, f5)


@njit
def tau_earth(P, eta, eta_dot, eta_ddot, out):
    """Eq. (4) solved for tau into ``out`` (6): M_T eta_ddot + C_T eta_dot + D_T eta_dot + g.

    Evaluated as M nu_dot + C(nu) nu + D(nu) nu + g with nu = J^-1 eta_dot and
    nu_dot = J^-1 eta_ddot + d(J^-1)/dt eta_dot (eq. 3), which equals eqs.
    (5)-(7) term by term and needs no J."""
    phi, theta, psi = eta[3], eta[4], eta[5]
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    # R(Theta) body -> NED, by rows
    r00, r01, r02 = cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st
    r10, r11, r12 = sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf
    r20, r21, r22 = -st, ct * sf, ct * cf
    xd, yd, zd, dphi, dtheta, dpsi = (eta_dot[0], eta_dot[1], eta_dot[2], eta_dot[3],
                                      eta_dot[4], eta_dot[5])
    ax, ay, az, aphi, atheta, apsi = (eta_ddot[0], eta_ddot[1], eta_ddot[2], eta_ddot[3],
                                      eta_ddot[4], eta_ddot[5])
    # nu = J^-1 eta_dot (eq. 1 inverted): v1 = R^T p_dot
    u = r00 * xd + r10 * yd + r20 * zd
    v = r01 * xd + r11 * yd + r21 * zd
    w = r02 * xd + r12 * yd + r22 * zd
    p = dphi - st * dpsi
    q = cf * dtheta + ct * sf * dpsi
    r = -sf * dtheta + ct * cf * dpsi
    # nu_dot = J^-1 eta_ddot + d(J^-1)/dt eta_dot (eq. 3)
    n0 = (r00 * ax + r10 * ay + r20 * az) + (v * r - w * q)
    n1 = (r01 * ax + r11 * ay + r21 * az) + (w * p - u * r)
    n2 = (r02 * ax + r12 * ay + r22 * az) + (u * q - v * p)
    n3 = aphi - st * apsi - ct * dtheta * dpsi
    n4 = (cf * atheta + ct * sf * apsi - sf * dphi * dtheta
          + (-st * sf * dtheta + ct * cf * dphi) * dpsi)
    n5 = (-sf * atheta + ct * cf * apsi - cf * dphi * dtheta
          + (-st * cf * dtheta - ct * sf * dphi) * dpsi)
    Mnd = _M_times(P, P_M, n0, n1, n2, n3, n4, n5)
    # C(nu) nu = [nu2 x a ; nu1 x a + nu2 x b], [a; b] = M nu
    a0, a1, a2, b0, b1, b2 = _M_times(P, P_M, u, v, w, p, q, r)
    cs, k = P[P_CS], P[P_WB]
    gx, gy, gz = P[P_RW], P[P_RW + 1], P[P_RW + 2]
    dl, dq = P_DL, P_DQ
    out[0] = Mnd[0] + cs * (q * a2 - r * a1) + (P[dl] + P[dq] * abs(u)) * u + -k * r20
    out[1] = Mnd[1] + cs * (r * a0 - p * a2) + (P[dl + 1] + P[dq + 1] * abs(v)) * v + -k * r21
    out[2] = Mnd[2] + cs * (p * a1 - q * a0) + (P[dl + 2] + P[dq + 2] * abs(w)) * w + -k * r22
    out[3] = (Mnd[3] + cs * (v * a2 - w * a1 + q * b2 - r * b1)
              + (P[dl + 3] + P[dq + 3] * abs(p)) * p + -(gy * r22 - gz * r21))
    out[4] = (Mnd[4] + cs * (w * a0 - u * a2 + r * b0 - p * b2)
              + (P[dl + 4] + P[dq + 4] * abs(q)) * q + -(gz * r20 - gx * r22))
    out[5] = (Mnd[5] + cs * (u * a1 - v * a0 + p * b1 - q * b0)
              + (P[dl + 5] + P[dq + 5] * abs(r)) * r + -(gx * r21 - gy * r20))
    return out


def _fma_intrinsic():
    """``fma`` compiled: LLVM's llvm.fma.f64, one rounding (the processor's fused
    multiply-add); under NUMBA_DISABLE_JIT=1 the exact Python function."""
    from numba import config
    if config.DISABLE_JIT:
        return _fma_exact
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def fma(typingctx, a, b, c):
        sig = types.float64(types.float64, types.float64, types.float64)

        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(ir.DoubleType(), [ir.DoubleType()] * 3)
            fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.f64")
            return builder.call(fn, args)
        return sig, codegen
    return fma


def _fma_exact(a, b, c):
    """a b + c rounded once, in Python (exact rationals; IEEE for a non-finite
    operand or an exact zero)."""
    from fractions import Fraction
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        return a * b + c
    exact = Fraction(a) * Fraction(b) + Fraction(c)
    if exact == 0:
        return a * b + c
    try:
        return float(exact)
    except OverflowError:
        return math.copysign(math.inf, exact)


@made_by(_fma_intrinsic)
def fma(a, b, c):
    """a b + c with one rounding (a fused multiply-add), in compiled code. A sum
    of products written as a chain ``s = fma(x_k, y_k, s)`` from s = 0.0 over k
    in order gives the bits of OpenBLAS's x86-64 dgemm kernels (Haswell and
    later: one FMA accumulator per entry, k in order; 0 differences in 40,000
    random 5 x 5 and 6 x 6 products, measured against numba's ``@``), without
    a BLAS call per product (robust_kalman.kf_predict_n)."""
    return _fma_exact(a, b, c)


def _scratch_intrinsic(zero, kind="f8"):
    """``scratch`` (``zero`` False) or ``scratch_zeros`` compiled: an array of n (a
    literal) of float64 (``kind`` f8), int64 (i8) or bool (b1) in the calling
    function's stack frame (LLVM's alloca, in the function's entry block), filled
    with zeros at each call for ``scratch_zeros``; under NUMBA_DISABLE_JIT=1
    np.empty / np.zeros."""
    dt = {"f8": np.float64, "i8": np.int64, "b1": np.bool_}[kind]
    from numba import config
    if config.DISABLE_JIT:
        return (lambda n: np.zeros(n, dt)) if zero else (lambda n: np.empty(n, dt))
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic
    from numba.np.arrayobj import make_array, populate_array

    nbt, item = {"f8": (types.float64, 8), "i8": (types.int64, 8), "b1": (types.boolean, 1)}[kind]

    @intrinsic
    def scratch(typingctx, n):
        if not isinstance(n, types.IntegerLiteral) or n.literal_value < 1:
            return None   # a size known when compiling, or np.empty
        size = n.literal_value
        aryty = types.Array(nbt, 1, "C")

        def codegen(context, builder, signature, args):
            ptr = cgutils.alloca_once(builder, context.get_data_type(nbt), size=size)
            if zero:
                cgutils.memset(builder, ptr, ir.Constant(ir.IntType(64), item * size), 0)
            ary = make_array(aryty)(context, builder)
            ip = types.intp
            populate_array(ary, data=ptr, shape=[context.get_constant(ip, size)],
                           strides=[context.get_constant(ip, item)],
                           itemsize=context.get_constant(ip, item), meminfo=None)
            return ary._getvalue()
        return aryty(n), codegen
    return scratch


@made_by(lambda: _scratch_intrinsic(False))
def scratch(n):
    """An uninitialised float64 array of ``n`` (a literal: a number or a module
    constant) for a compiled function's temporaries: ``np.empty(n)`` without the
    heap. It lives in the calling function's stack frame, so it must not be
    returned nor kept beyond the call (nor held from one pass of a loop to the
    next: every pass gets the same memory). np.empty of a small array costs
    ~34 ns of allocation and release (measured, numba 0.68); robust_ptnftsmc's
    step made ~140 of them. The values written are the same, so the results are
    the same to the last bit (tests/test_compiled_loop.py's digests). A size known
    only when running takes ``scratch(MAX)[:n] if n <= MAX else np.empty(n)``."""
    return np.empty(n)


@made_by(lambda: _scratch_intrinsic(True))
def scratch_zeros(n):
    """``scratch`` filled with zeros: ``np.zeros(n)`` without the heap (the same
    rules)."""
    return np.zeros(n)


@made_by(lambda: _scratch_intrinsic(False, "i8"))
def scratch_int(n):
    """``scratch`` of int64: ``np.empty(n, np.int64)`` (the same rules)."""
    return np.empty(n, np.int64)


@made_by(lambda: _scratch_intrinsic(False, "b1"))
def scratch_bool(n):
    """``scratch`` of bool: ``np.empty(n, np.bool_)`` (the same rules)."""
    return np.empty(n, np.bool_)


@njit(refcounts=False)
def clip_box(tau, tmax, out):
    """out = tau clipped per axis to [-tmax, tmax] (6), max then min as np.clip:
    the one box clip (the plant's saturation, the box actuators, the batch
    engine's compiled loop)."""
    for j in range(6):
        v = tau[j]
        lo = -tmax[j]
        v = v if v > lo else lo
        out[j] = v if v < tmax[j] else tmax[j]


@njit(refcounts=False)
def quat_norm2(q, o):
    """|q|^2 of the quaternion q[o:o+4], the plain left-to-right sum of squares:
    the one place it is computed (the controller's unit-quaternion check, the
    odometry sensor's renormalisation), so the node, the batch loop and a
    process with ``NUMBA_DISABLE_JIT=1`` get the same bits (numpy's ``q @ q``
    goes to BLAS ``ddot``, whose summation order depends on the BLAS build)."""
    a, b, c, d = q[o], q[o + 1], q[o + 2], q[o + 3]
    return a * a + b * b + c * c + d * d
