"""Compiled kernels of the transient analysis: the right-hand side and RK4 loops (numba).

Owns: the kernels' parameter vector (:func:`param_vector`, :data:`PARAM_VECTOR_COLUMNS`), the
right-hand side :func:`rhs` (the kernels' own code), the single-mode kernel
:func:`rk4_segments` (a state over segments of constant inputs; :func:`rk4_blocks` the same
with its step table kept between calls), its step (:func:`_flat_step`: classic RK4 as one
affine map per step, its table per segment; the table of classic RK4 or, :data:`SCHEMES`,
of ETD-RK4, :func:`_step_base_etd`, run by the same step), its parallel ensemble
:func:`rk4_ensemble` (independent members over numba's threads), the vectorised bank kernels
(:func:`bank_segments_kernel`: all modes of a bank as SIMD lanes, over segments of constant
inputs; RK4's, and ETD-RK4's in matrix form with its blocks, :func:`etd_bank_blocks`) and their
loading (:func:`warm_up`, :func:`warm_up_bank`). The integrator objects are :mod:`brake_squeal.integrators`, the drivers
:mod:`brake_squeal.transient`.
May import: ``friction``, numba, numpy; no ROS, no MCAP.

The kernels are numba-compiled (``cache=True``): each advances states in place for a block of
steps with inputs (disc speed v [m/s], brake force F [N]) held constant per segment, writes
every ``decimation``-th state into preallocated arrays, and stops at the first non-finite or
blown-up value (|value| >= 1e6). Callers step in blocks (about 1 ms of simulated time or more),
never per step: a call costs ~0.6 us.

Banks: the modes are lanes of arrays (structure of arrays, padded to a multiple of
:data:`BANK_LANES`) and the loop over lanes has no branches, so LLVM vectorises it (4 doubles
per AVX2 instruction on x86: one RK4 step of 8 modes costs about 1.4 scalar steps with the
'paper' law; the 'signed' law calls libm tanh per lane and does not vectorise). A bank whose
modes are all undamped (c1 = c2 = 0, the paper's and the example bank's) runs a kernel without
the damping terms (:func:`bank_segments_kernel` ``damped=False``): a quarter fewer multiplies.
"""

import math

import numba
import numpy as np

from brake_squeal.friction import FrictionLaw

__all__ = ["SCHEMES", "PARAM_VECTOR_COLUMNS", "param_vector", "rhs", "rk4_segments", "rk4_blocks", "rk4_ensemble",
           "bank_segments_kernel", "warm_up", "warm_up_bank", "BANK_LANES", "LANE_CONSTANTS", "TABLE_ROWS"]

#: |state| above this counts as diverged [m or m/s].
_BLOWUP = 1e6
#: Lanes of the bank kernel are padded to a multiple of this (the vectorised loop body
#: handles 8 lanes per iteration; fewer lanes would run its scalar remainder).
BANK_LANES = 8
#: LLVM fast-math flags for the kernel: contraction (FMA), no reassociation (it would turn the
#: step's balanced sums back into serial chains, a longer critical path), no finite-math
#: assumptions (the blow-up check must still see inf and NaN).
_FASTMATH = {"contract", "arcp", "nsz"}

#: Columns of the kernels' parameter vector (:func:`param_vector`) by model parameter
#: (``theta``: its tangent and its cosine; ``friction_law``: its code).
PARAM_VECTOR_COLUMNS = {"m1": (0,), "m2": (1,), "k1": (2,), "k2": (3,), "theta": (4, 5),
                        "c1": (6,), "c2": (7,), "mu_s": (8,), "mu_k": (9,), "v_reg": (10,),
                        "v_stop": (11,), "f_contact": (12,)}


def param_vector(p):
    """Float64 vector of parameters in the kernels' order, shape (14,) (:data:`PARAM_VECTOR_COLUMNS`)."""
    return np.array([p.m1, p.m2, p.k1, p.k2, math.tan(p.theta), math.cos(p.theta), p.c1, p.c2,
                     p.mu_s, p.mu_k, p.v_reg, p.v_stop, p.f_contact,
                     float(FrictionLaw(p.friction_law).code)])


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _coeffs(pv, v, force):
    """Per-segment constants: M^-1 C(mu) and M^-1 K(mu) split as A0 + mu A1, friction terms.

    Index 17 is the signed-law flag, 18 the direction factor of the paper law
    (``sign(v)``, +1 for v >= 0 and for the signed law), already folded into A1
    (indices 4-7): the step uses the magnitude ``mu(|v_rel|)``."""
    m1, m2, k1, k2, t, c = pv[0], pv[1], pv[2], pv[3], pv[4], pv[5]
    c1, c2, mu_s, mu_k, v_reg, v_stop, f_contact = pv[6], pv[7], pv[8], pv[9], pv[10], pv[11], pv[12]
    im = 1.0 / (m2 * (1.0 + t * t))
    fade = min(1.0, abs(v) / v_stop) * min(1.0, max(force, 0.0) / f_contact)
    signed = pv[13] == 1.0
    # the mu-terms M^-1 (dC/dmu, dK/dmu): for the paper law and v < 0 the friction force
    # follows the sliding direction, mu_eff = -mu(|v_rel|): the sign is folded in here
    # (an exact negation), so the step is the same code for both directions
    a4, a5, a6, a7 = t * (c2 - c1) * im, c1 * im, t * (k2 - k1) * im, k1 * im
    sgn = 1.0
    if v < 0.0 and not signed:
        a4, a5, a6, a7, sgn = -a4, -a5, -a6, -a7, -1.0
    return ((c1 * t * t + c2) * im, -c1 * t * im, (k1 * t * t + k2) * im, -k1 * t * im,
            a4, a5, a6, a7,
            c1 / m1, k1 / m1, t, -force / m1,
            v, 1.0 / c, fade * mu_s, fade * mu_k, 1.0 / v_reg, signed, sgn)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _accel(k, x, y, xd, yd, damped=True):
    """Accelerations (X'', Y'') and the effective mu (signed: ``sign(v) mu`` for the paper law)
    for the constants ``k`` from :func:`_coeffs`. ``damped=False`` (a constant in a caller):
    c1 = c2 = 0, whose damping terms (k0, k1, k4, k5, k8, all exactly 0) are left out."""
    v_rel = k[12] - xd * k[13]
    mu = max(k[14] - k[15] * abs(v_rel), 0.0)
    if k[17]:
        mu *= math.tanh(v_rel * k[16])
    if damped:
        xdd = (-(k[0] * xd + k[1] * yd + k[2] * x + k[3] * y)
               - mu * (k[4] * xd + k[5] * yd + k[6] * x + k[7] * y))
        ydd = k[8] * (k[10] * xd - yd) + k[9] * (k[10] * x - y) + k[11]
    else:
        xdd = -(k[2] * x + k[3] * y) - mu * (k[6] * x + k[7] * y)
        ydd = k[9] * (k[10] * x - y) + k[11]
    return xdd, ydd, mu * k[18]


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _rk4_step(k, h, x, y, xd, yd, damped=True):
    """One classic RK4 step of size ``h``: the bank kernels' step, and the reference of the
    single-mode kernel's :func:`_flat_step` (the same arithmetic regrouped; the two agree to
    rounding, not bit for bit).

    ``h = 0`` leaves a finite state unchanged (the padding steps of a bank)."""
    h2, h6 = 0.5 * h, h / 6.0
    a1x, a1y, _m = _accel(k, x, y, xd, yd, damped)
    vx2, vy2 = xd + h2 * a1x, yd + h2 * a1y
    a2x, a2y, _m = _accel(k, x + h2 * xd, y + h2 * yd, vx2, vy2, damped)
    vx3, vy3 = xd + h2 * a2x, yd + h2 * a2y
    a3x, a3y, _m = _accel(k, x + h2 * vx2, y + h2 * vy2, vx3, vy3, damped)
    vx4, vy4 = xd + h * a3x, yd + h * a3y
    a4x, a4y, _m = _accel(k, x + h * vx3, y + h * vy3, vx4, vy4, damped)
    return (x + h6 * (xd + 2.0 * vx2 + 2.0 * vx3 + vx4),
            y + h6 * (yd + 2.0 * vy2 + 2.0 * vy3 + vy4),
            xd + h6 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
            yd + h6 * (a1y + 2.0 * a2y + 2.0 * a3y + a4y))


# ---------------------------------------------------------------- the flattened RK4 step
# Between the friction law's kinks the model is s' = A s + b - q e_u with one scalar
# nonlinearity q = mu(v_rel) N(s) (N: the mu-coupling force per unit mu, e_u: the X''
# row). One classic RK4 step of size h is then exactly affine in the state s = (x, y, u, w)
# and the stages' q_1..q_4: every stage's v_rel and N, and the new state, are dot products
# with constants that depend only on (A, b, h), computed once per segment
# (:func:`_step_table`). The step (:func:`_flat_step`) is the same arithmetic as
# :func:`_rk4_step` regrouped (results equal to rounding), with a short dependency chain:
# each stage's mu is one FMA after the previous stage's (v_rel = P + mu_prev * (e N_prev)),
# and the next step's stage-1/2 forms are carried across steps instead of recomputed from
# the new state. The v_rel forms are pre-scaled by fade*mu_k (paper law: k15 |v_rel| =
# |k15 v_rel|, k15 >= 0), by 1 for the signed law (its tanh needs v_rel).
#: Table rows (forms over (x, y, u, w), then the constant, then q_1, q_2, ...): V1 (u, 1);
#: N1 (x, y, u, w); V2, N2 (+ 1, q1); V3, N3 (+ 1, q1, q2); V4, N4 (+ 1, q1..q3);
#: the new state's increment, 4 rows of (x, y, u, w, 1, q1..q4); the stage factor's constants
#: (:func:`_mag`: c0, k15, k16, the floor, the reference); the q4 coefficients of the carried
#: forms V1, N1, V2, N2.
_V1, _N1, _V2, _N2, _V3, _N3, _V4, _N4, _SN, _MU, _D4 = 0, 2, 6, 12, 18, 25, 32, 40, 48, 84, 89
#: Rows of the step table; below it the unit table (:func:`_step_base`, :func:`_step_base_etd`)
#: from ``_BASE``, then its key (the parameter vector, h, the scheme, the ETD coupling) from ``_KEY``.
_BASE = 93
_KEY = 2 * _BASE
#: Rows of a table (:func:`_step_table`): the step table, the unit table, its key.
TABLE_ROWS = _KEY + 17
#: Schemes of the single-mode kernel (:func:`rk4_blocks`' ``scheme``): classic RK4, and ETD-RK4
#: (Cox & Matthews 2002: exponential time differencing, the linear part exact).
SCHEMES = {"rk4": 0, "etd4": 1}


# Double-double arithmetic (a value is hi + lo, |lo| <= ulp(hi)/2) for the step table: its
# entries are products and sums of the model's constants and h, and a table entry off by an
# ulp perturbs every step the same way (a drift ~N eps over N steps; the per-step rounding of
# the step itself is not systematic). Computed to ~1e-32 and rounded once, each entry is the
# double nearest to the exact RK4 coefficient. Compiled without fast-math (no contraction:
# the error-free transformations need exactly rounded products and sums).
@numba.njit(cache=True, inline="always")
def _two_sum(a, b):
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


@numba.njit(cache=True, inline="always")
def _split(a):
    t = 134217729.0 * a            # 2^27 + 1 (Dekker)
    hi = t - (t - a)
    return hi, a - hi


@numba.njit(cache=True, inline="always")
def _dd_mul(ah, al, bh, bl):
    """(ah + al) (bh + bl) as a double-double."""
    p = ah * bh
    a1, a2 = _split(ah)
    b1, b2 = _split(bh)
    e = ((a1 * b1 - p) + a1 * b2 + a2 * b1) + a2 * b2
    e += ah * bl + al * bh
    hi = p + e
    return hi, e - (hi - p)


@numba.njit(cache=True, inline="always")
def _dd_add(ah, al, bh, bl):
    """(ah + al) + (bh + bl) as a double-double."""
    s, e = _two_sum(ah, bh)
    e += al + bl
    hi = s + e
    return hi, e - (hi - s)


@numba.njit(cache=True)
def _dd_axpy(ch, cl, xh, xl, yh, yl):
    """y += c x in place for double-double arrays of forms (..., 9); c a double-double."""
    xh, xl, yh, yl = xh.ravel(), xl.ravel(), yh.ravel(), yl.ravel()
    for m in range(xh.size):
        ph, pl = _dd_mul(ch, cl, xh[m], xl[m])
        yh[m], yl[m] = _dd_add(yh[m], yl[m], ph, pl)


@numba.njit(cache=True)
def _step_base(pv, h, c, b, st):
    """Fill rows ``_BASE`` onwards of the table at ``c[b + row * st]`` with the unit step table of the
    parameter vector ``pv`` and the step ``h`` [s] (``h = 0``: the identity): the classic RK4
    step carried out on affine forms in double-double, for forward sliding, a unit constant
    force term (k11 = 1), v = 0 and unscaled v_rel forms. :func:`_step_combine` makes the
    step table of any (v, F) from it: the inputs enter only through k11 (the constant
    column, linearly), v (the v_rel forms' constant), the fade (mu's constants, the scale of
    the v_rel forms) and the direction (the sign of the N forms)."""
    k = _coeffs(pv, 1.0, 1.0)
    sch = 1.0
    b = b + _BASE * st
    # A (4x4, double-double; its products k9 k10, k8 k10 are the only inexact entries)
    ah, al = np.zeros((4, 4)), np.zeros((4, 4))
    ah[0, 2], ah[1, 3] = 1.0, 1.0
    ah[2, 0], ah[2, 1], ah[2, 2], ah[2, 3] = -k[2], -k[3], -k[0], -k[1]
    ah[3, 0], al[3, 0] = _dd_mul(k[9], 0.0, k[10], 0.0)
    ah[3, 1] = -k[9]
    ah[3, 2], al[3, 2] = _dd_mul(k[8], 0.0, k[10], 0.0)
    ah[3, 3] = -k[8]
    # stage states and slopes as affine forms over (x, y, u, w, 1, q1, q2, q3, q4)
    sh, sl = np.zeros((4, 4, 9)), np.zeros((4, 4, 9))
    fh, fl = np.zeros((4, 4, 9)), np.zeros((4, 4, 9))
    for r in range(4):
        sh[0, r, r] = 1.0
    for j in range(4):
        for r in range(4):
            for col in range(4):
                _dd_axpy(ah[r, col], al[r, col], sh[j, col], sl[j, col], fh[j, r], fl[j, r])
        fh[j, 3, 4], fl[j, 3, 4] = _dd_add(fh[j, 3, 4], fl[j, 3, 4], 1.0, 0.0)
        fh[j, 2, 5 + j], fl[j, 2, 5 + j] = _dd_add(fh[j, 2, 5 + j], fl[j, 2, 5 + j], -1.0, 0.0)
        if j < 3:
            sh[j + 1], sl[j + 1] = sh[0], sl[0]
            _dd_axpy(h if j == 2 else 0.5 * h, 0.0, fh[j], fl[j], sh[j + 1], sl[j + 1])
    # the increment of the state, h/6 (f1 + 2 f2 + 2 f3 + f4)
    h6h = h / 6.0
    p, e = _dd_mul(h6h, 0.0, 6.0, 0.0)
    h6l = ((h - p) - e) / 6.0
    inch, incl = np.zeros((4, 9)), np.zeros((4, 9))
    for j, wgt in ((0, 1.0), (1, 2.0), (2, 2.0), (3, 1.0)):
        _dd_axpy(wgt * h6h, wgt * h6l, fh[j], fl[j], inch, incl)
    # the stages' v_rel forms (scaled) and N forms
    vh, vl = np.zeros((4, 9)), np.zeros((4, 9))
    nh, nl = np.zeros((4, 9)), np.zeros((4, 9))
    svh, svl = _dd_mul(-sch, 0.0, k[13], 0.0)
    for j in range(4):
        _dd_axpy(svh, svl, sh[j, 2], sl[j, 2], vh[j], vl[j])
        for comp, kk in ((0, k[6]), (1, k[7]), (2, k[4]), (3, k[5])):
            _dd_axpy(kk, 0.0, sh[j, comp], sl[j, comp], nh[j], nl[j])
    # the q4 terms of the carried forms: form . (the increment's q4 column)
    d4 = np.zeros(4)
    for j, fh_, fl_ in ((0, vh[0], vl[0]), (1, nh[0], nl[0]), (2, vh[1], vl[1]), (3, nh[1], nl[1])):
        th, tl = 0.0, 0.0
        for r in range(4):
            ph, pl = _dd_mul(fh_[r], fl_[r], inch[r, 8], incl[r, 8])
            th, tl = _dd_add(th, tl, ph, pl)
        d4[j] = th
    _store_unit(c, b, st, vh, nh, inch, d4)


@numba.njit(cache=True, inline="always")
def _store_unit(c, b, st, vh, nh, inc, d4):
    """Write a unit table at ``c[b + row * st]`` (``b`` at its first row) from the stages'
    v_rel forms ``vh`` and N forms ``nh`` (4, 9), the state's increment ``inc`` (4, 9) and the
    q4 coefficients of the carried forms ``d4`` (4,): the rows of :func:`_flat_step`."""
    c[b + (_V1) * st], c[b + (_V1 + 1) * st] = vh[0, 2], vh[0, 4]
    for j in range(4):
        c[b + (_N1 + j) * st] = nh[0, j]
    for j, ov, on in ((1, _V2, _N2), (2, _V3, _N3), (3, _V4, _N4)):
        for m in range(5 + j):
            c[b + (ov + m) * st], c[b + (on + m) * st] = vh[j, m], nh[j, m]
    for r in range(4):
        for m in range(9):
            c[b + (_SN + 9 * r + m) * st] = inc[r, m]
    for j in range(4):
        c[b + (_D4 + j) * st] = d4[j]


@numba.njit(cache=True)
def _phis(z):
    """(phi_0(Z) - I, phi_1(Z), phi_2(Z), phi_3(Z)) of a 4x4 ``z``: the Taylor series
    phi_k(Z) = sum_j Z^j / (j + k)!, summed until its terms no longer change any entry (at
    most 80 terms; the callers keep the spectral radius of Z at or below pi/2, where 30
    terms reach 1e-20 of the sum)."""
    e, p1, p2, p3 = np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4))
    pw = np.eye(4)                        # Z^j / j!
    for r in range(4):
        p1[r, r], p2[r, r], p3[r, r] = 1.0, 0.5, 1.0 / 6.0
    for j in range(1, 80):
        pw = (pw @ z) / j
        changed = False
        f1, f2, f3 = 1.0 / (j + 1), 1.0 / ((j + 1) * (j + 2)), 1.0 / ((j + 1) * (j + 2) * (j + 3))
        for r in range(4):
            for q in range(4):
                t = pw[r, q]
                ne = e[r, q] + t
                changed = changed or ne != e[r, q] or p1[r, q] + t * f1 != p1[r, q]
                e[r, q], p1[r, q] = ne, p1[r, q] + t * f1
                p2[r, q] += t * f2
                p3[r, q] += t * f3
        if not changed:
            break
    return e, p1, p2, p3


@numba.njit(cache=True)
def _etd_matrices(k, h, coupling):
    """ETD-RK4's matrices for the :func:`_coeffs` constants ``k``, the step ``h`` [s] and the
    linear part's mu ``coupling``: (N (4,), phi_0(hL) - I, phi_0(hL/2) - I, phi_1(hL/2), f1,
    f2, f3 of hL), with L = A - coupling e_u N^T (see :func:`_step_base_etd`)."""
    lm = np.zeros((4, 4))
    lm[0, 2], lm[1, 3] = 1.0, 1.0
    lm[2, 0], lm[2, 1], lm[2, 2], lm[2, 3] = -k[2], -k[3], -k[0], -k[1]
    lm[3, 0], lm[3, 1], lm[3, 2], lm[3, 3] = k[9] * k[10], -k[9], k[8] * k[10], -k[8]
    nv = np.array([k[6], k[7], k[4], k[5]])           # N (x, y, u, w), the kernel's sign
    for q in range(4):
        lm[2, q] -= coupling * nv[q]
    e1, p1f, p2f, p3f = _phis(h * lm)
    e2, ph, _p2, _p3 = _phis(0.5 * h * lm)
    f1 = p1f - 3.0 * p2f + 4.0 * p3f
    f2 = p2f - 2.0 * p3f
    f3 = 4.0 * p3f - p2f
    return nv, e1, e2, ph, f1, f2, f3


@numba.njit(cache=True)
def _step_base_etd(pv, h, sgnv, mu_static, c, b, st):
    """:func:`_step_base` for ETD-RK4 (Cox & Matthews 2002; the scheme 'etd4'): the unit table
    at the disc speed's sign ``sgnv`` (+1 or -1) and the segment's static mu with its fade
    ``mu_static`` (k14 of :func:`_coeffs`: the linear part's mu).

    The model is s' = L s + b - r e_u with the linear part L = A - kappa e_u N^T (mu held at
    its static value kappa = fade mu_s: the paper law's N signed by the direction, the
    signed law's kappa by it) and the remainder r = (mu(v_rel) - kappa) N(s) (:func:`_mag`).
    The scheme's stages, with E = phi_0, P = phi_1 of hL/2:
    a = E s + h/2 P G(s), b' = E s + h/2 P G(a), c' = E a + h/2 P (2 G(b') - G(s)),
    s+ = phi_0(hL) s + h (f1 G(s) + 2 f2 (G(a) + G(b')) + f3 G(c')), with
    G(.) = b - r e_u, f1 = phi_1 - 3 phi_2 + 4 phi_3, f2 = phi_2 - 2 phi_3, f3 = 4 phi_3 - phi_2
    (of hL). Every stage is affine in (s, 1, r_1..r_4), so the step is the same table form as
    RK4's and :func:`_flat_step` runs it unchanged. Exact for the linear model (mu_k = 0);
    in double (the phi series), not double-double."""
    k = _coeffs(pv, sgnv, 1.0)
    # the paper law: its N forms are signed by the direction; the signed law: mu is (tanh)
    coupling = mu_static * sgnv if k[17] else mu_static
    b = b + _BASE * st
    nv, e1, e2, ph, f1, f2, f3 = _etd_matrices(k, h, coupling)
    # forms over (x, y, u, w, 1, r1..r4): G_j = b - r_j e_u (b: the unit force term, w row)
    g = np.zeros((4, 4, 9))
    for j in range(4):
        g[j, 3, 4], g[j, 2, 5 + j] = 1.0, -1.0
    s1 = np.zeros((4, 9))
    for r in range(4):
        s1[r, r] = 1.0
    e2s = np.zeros((4, 9))                # E s (the state part only)
    e2s[:, :4] = e2 + np.eye(4)
    s2 = e2s + (0.5 * h) * (ph @ g[0])
    s3 = e2s + (0.5 * h) * (ph @ g[1])
    s4 = (e2 + np.eye(4)) @ s2 + (0.5 * h) * (ph @ (2.0 * g[2] - g[0]))
    inc = h * (f1 @ g[0] + 2.0 * (f2 @ (g[1] + g[2])) + f3 @ g[3])
    inc[:, :4] += e1                      # phi_0(hL) - I: the increment of the state part
    stages = (s1, s2, s3, s4)
    vh, nh = np.zeros((4, 9)), np.zeros((4, 9))
    for j in range(4):
        vh[j] = -k[13] * stages[j][2]
        nh[j] = nv[0] * stages[j][0] + nv[1] * stages[j][1] + nv[2] * stages[j][2] + nv[3] * stages[j][3]
    d4 = np.zeros(4)
    for j, fv in ((0, vh[0]), (1, nh[0]), (2, vh[1]), (3, nh[1])):
        for r in range(4):
            d4[j] += fv[r] * inc[r, 8]
    _store_unit(c, b, st, vh, nh, inc, d4)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _step_combine(c, b, st, k, etd):
    """Rows 0.._BASE of the table at (b, st): the step table at the :func:`_coeffs`
    constants ``k`` from the unit table (:func:`_step_base`, ``etd``:
    :func:`_step_base_etd`) below them."""
    sv = 1.0 if k[17] else k[15]          # the v_rel forms' scale
    # the N forms' sign (the paper law backwards: -1; ETD: already in its unit table)
    sn = 1.0 if etd else k[18]
    bs = _BASE
    svk, snk, sv12 = sv * k[11], sn * k[11], sv * k[12]
    c[b + (_V1) * st], c[b + (_V1 + 1) * st] = sv * c[b + (bs + _V1) * st], sv12 + svk * c[b + (bs + _V1 + 1) * st]
    for j in range(4):
        c[b + (_N1 + j) * st] = sn * c[b + (bs + _N1 + j) * st]
    for ov, on, n in ((_V2, _N2, 6), (_V3, _N3, 7), (_V4, _N4, 8)):
        for m in range(n):
            c[b + (ov + m) * st] = sv * c[b + (bs + ov + m) * st]
            c[b + (on + m) * st] = sn * c[b + (bs + on + m) * st]
        c[b + (ov + 4) * st] = sv12 + svk * c[b + (bs + ov + 4) * st]
        c[b + (on + 4) * st] = snk * c[b + (bs + on + 4) * st]
    for m in range(36):
        c[b + (_SN + m) * st] = c[b + (bs + _SN + m) * st]
    for r in range(4):
        c[b + (_SN + 9 * r + 4) * st] = k[11] * c[b + (bs + _SN + 9 * r + 4) * st]
    c[b + (_MU) * st], c[b + (_MU + 1) * st], c[b + (_MU + 2) * st] = k[14], k[15], k[16]
    c[b + (_MU + 3) * st], c[b + (_MU + 4) * st] = 0.0, 0.0
    if etd:                               # the stage factor is mu - kappa (the remainder's)
        if k[17]:
            c[b + (_MU + 4) * st] = c[b + (_KEY + 16) * st]
        else:
            c[b + (_MU) * st], c[b + (_MU + 3) * st] = 0.0, -k[14]
    c[b + (_D4) * st], c[b + (_D4 + 1) * st] = sv * c[b + (bs + _D4) * st], sn * c[b + (bs + _D4 + 1) * st]
    c[b + (_D4 + 2) * st], c[b + (_D4 + 3) * st] = sv * c[b + (bs + _D4 + 2) * st], sn * c[b + (bs + _D4 + 3) * st]


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _step_table(c, b, st, pv, h, k, scheme):
    """The table at ``c[b + row * st]`` (:data:`TABLE_ROWS` rows): the step table for the
    parameter vector ``pv``, the step ``h`` [s], the :func:`_coeffs` constants ``k`` and the
    scheme (:data:`SCHEMES`); the unit table below it is rebuilt only when its key, stored
    after it, changed: (pv, h, scheme), and for ETD its coupling (the static mu with the
    fade, signed by the direction: :func:`_step_base_etd`)."""
    o = _KEY
    sgnv = -1.0 if k[12] < 0.0 else 1.0
    kappa = k[14] * sgnv if scheme == 1 else 0.0
    same = c[b + (o + 14) * st] == h and c[b + (o + 15) * st] == scheme and c[b + (o + 16) * st] == kappa
    for j in range(14):
        same = same and c[b + (o + j) * st] == pv[j]
    if not same:
        if scheme == 1:
            _step_base_etd(pv, h, sgnv, k[14], c, b, st)
        else:
            _step_base(pv, h, c, b, st)
        for j in range(14):
            c[b + (o + j) * st] = pv[j]
        c[b + (o + 14) * st], c[b + (o + 15) * st], c[b + (o + 16) * st] = h, scheme, kappa
    _step_combine(c, b, st, k, scheme == 1)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _mag(c, b, st, v, signed):
    """The stage factor from its (scaled) v_rel form ``v``: mu (the signed law: times its
    tanh); for ETD the remainder's mu - kappa (the table's constants, :func:`_step_combine`).

    Tables are addressed as ``c[b + row * st]`` (a single mode: b = 0, st = 1; a bank's
    lane: its block's offset and ``st`` = :data:`BANK_LANES`, a compile-time stride)."""
    if signed:
        return (max(c[b + (_MU) * st] - c[b + (_MU + 1) * st] * abs(v), 0.0) * math.tanh(v * c[b + (_MU + 2) * st])
                - c[b + (_MU + 4) * st])
    return max(c[b + (_MU) * st] - abs(v), c[b + (_MU + 3) * st])


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _form(c, b, st, o, x, y, u, w):
    """The state part of the table form at row ``o``, summed as a balanced tree."""
    return (c[b + (o) * st] * x + c[b + (o + 1) * st] * y) + (c[b + (o + 2) * st] * u + c[b + (o + 3) * st] * w)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _carried(c, b, st, x, y, u, w):
    """The forms a step carries to the next: V1, N1 and V2, N2 without their q1 terms."""
    return (c[b + (_V1) * st] * u + c[b + (_V1 + 1) * st], _form(c, b, st, _N1, x, y, u, w),
            _form(c, b, st, _V2, x, y, u, w) + c[b + (_V2 + 4) * st],
            _form(c, b, st, _N2, x, y, u, w) + c[b + (_N2 + 4) * st])


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _flat_step(c, b, st, x, y, u, w, f1, f2, f3, f4, signed):
    """One RK4 step with the table at (b, st) (:func:`_step_table`) from the state and
    its carried forms (:func:`_carried`); returns the new state and its carried forms."""
    m1 = _mag(c, b, st, f1, signed)
    q1 = m1 * f2
    v2 = f3 + m1 * (c[b + (_V2 + 5) * st] * f2)
    n2 = f4 + m1 * (c[b + (_N2 + 5) * st] * f2)
    m2 = _mag(c, b, st, v2, signed)
    q2 = m2 * n2
    v3 = (_form(c, b, st, _V3, x, y, u, w) + c[b + (_V3 + 4) * st] + c[b + (_V3 + 5) * st] * q1) + m2 * (c[b + (_V3 + 6) * st] * n2)
    n3 = (_form(c, b, st, _N3, x, y, u, w) + c[b + (_N3 + 4) * st] + c[b + (_N3 + 5) * st] * q1) + m2 * (c[b + (_N3 + 6) * st] * n2)
    m3 = _mag(c, b, st, v3, signed)
    q3 = m3 * n3
    v4 = ((_form(c, b, st, _V4, x, y, u, w) + c[b + (_V4 + 4) * st] + c[b + (_V4 + 5) * st] * q1 + c[b + (_V4 + 6) * st] * q2)
          + m3 * (c[b + (_V4 + 7) * st] * n3))
    n4 = ((_form(c, b, st, _N4, x, y, u, w) + c[b + (_N4 + 4) * st] + c[b + (_N4 + 5) * st] * q1 + c[b + (_N4 + 6) * st] * q2)
          + m3 * (c[b + (_N4 + 7) * st] * n3))
    m4 = _mag(c, b, st, v4, signed)
    # the new state without its q4 terms: the state plus its increment (the increment's
    # rounding is relative to the increment, as in RK4: ~10x less drift than one affine map)
    o = _SN
    px = x + (_form(c, b, st, o, x, y, u, w) + c[b + (o + 4) * st] + c[b + (o + 5) * st] * q1 + c[b + (o + 6) * st] * q2
              + c[b + (o + 7) * st] * q3)
    o = _SN + 9
    py = y + (_form(c, b, st, o, x, y, u, w) + c[b + (o + 4) * st] + c[b + (o + 5) * st] * q1 + c[b + (o + 6) * st] * q2
              + c[b + (o + 7) * st] * q3)
    o = _SN + 18
    pu = u + (_form(c, b, st, o, x, y, u, w) + c[b + (o + 4) * st] + c[b + (o + 5) * st] * q1 + c[b + (o + 6) * st] * q2
              + c[b + (o + 7) * st] * q3)
    o = _SN + 27
    pw = w + (_form(c, b, st, o, x, y, u, w) + c[b + (o + 4) * st] + c[b + (o + 5) * st] * q1 + c[b + (o + 6) * st] * q2
              + c[b + (o + 7) * st] * q3)
    a1, b1, a2, b2 = _carried(c, b, st, px, py, pu, pw)
    q4 = m4 * n4
    return (px + c[b + (_SN + 8) * st] * q4, py + c[b + (_SN + 17) * st] * q4, pu + c[b + (_SN + 26) * st] * q4,
            pw + c[b + (_SN + 35) * st] * q4,
            a1 + m4 * (c[b + (_D4) * st] * n4), b1 + m4 * (c[b + (_D4 + 1) * st] * n4),
            a2 + m4 * (c[b + (_D4 + 2) * st] * n4), b2 + m4 * (c[b + (_D4 + 3) * st] * n4))


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _segments_run(state, pv, dt, seg_v, seg_f, seg_steps, decim, phase, out, out_mu, c, signed, scheme):
    """Body of :func:`rk4_segments` (``signed``: a constant, the friction law; ``c`` the
    table (:data:`TABLE_ROWS`,), kept between calls by :func:`rk4_blocks`; ``scheme`` of
    :data:`SCHEMES`: the table's, the step is the same)."""
    x, y, xd, yd = state[0], state[1], state[2], state[3]
    n_out, done = 0, 0
    cap = out.shape[0]
    for s in range(seg_v.shape[0]):
        k = _coeffs(pv, seg_v[s], seg_f[s])
        _step_table(c, 0, 1, pv, dt, k, scheme)
        f1, f2, f3, f4 = _carried(c, 0, 1, x, y, xd, yd)
        for _ in range(seg_steps[s]):
            nx, ny, nxd, nyd, f1, f2, f3, f4 = _flat_step(c, 0, 1, x, y, xd, yd, f1, f2, f3, f4,
                                                          signed)
            if not (abs(nx) < _BLOWUP and abs(ny) < _BLOWUP and abs(nxd) < _BLOWUP
                    and abs(nyd) < _BLOWUP):
                state[0], state[1], state[2], state[3] = x, y, xd, yd
                return n_out, done, phase, 1
            x, y, xd, yd = nx, ny, nxd, nyd
            done += 1
            phase += 1
            if phase >= decim:
                phase = 0
                if n_out < cap:
                    out[n_out, 0], out[n_out, 1], out[n_out, 2], out[n_out, 3] = x, y, xd, yd
                    out_mu[n_out] = _accel(k, x, y, xd, yd)[2]
                    n_out += 1
    state[0], state[1], state[2], state[3] = x, y, xd, yd
    return n_out, done, phase, 0


@numba.njit(cache=True, fastmath=_FASTMATH)
def rk4_segments(state, pv, dt, seg_v, seg_f, seg_steps, decim, phase, out, out_mu, scheme=0):
    """Advance ``state`` (4,) in place over segments of constant inputs.

    Returns (samples written, steps done, new phase, status); status 0 ok,
    1 non-finite or blown-up state (the state is left at the last good step).
    A sample is written after every ``decim``-th step (global count, ``phase``
    carries the count across calls); ``out`` (n, 4) and ``out_mu`` (n,).
    ``scheme``: of :data:`SCHEMES`, 0 classic RK4, 1 ETD-RK4 (:func:`_step_base_etd`).
    """
    return rk4_blocks(state, pv, dt, seg_v, seg_f, seg_steps, decim, phase, out, out_mu,
                      np.full(TABLE_ROWS, np.nan), scheme)


@numba.njit(cache=True, fastmath=_FASTMATH)
def rk4_blocks(state, pv, dt, seg_v, seg_f, seg_steps, decim, phase, out, out_mu, table, scheme=0):
    """:func:`rk4_segments` with its step table kept in ``table`` (:data:`TABLE_ROWS`,)
    between calls (initially NaN): a caller that steps in blocks builds it once per
    (parameters, step; ETD: and per static mu, i.e. fade and direction), not once per call
    (~20 us)."""
    if pv[13] == 1.0:
        return _segments_run(state, pv, dt, seg_v, seg_f, seg_steps, decim, phase, out, out_mu,
                             table, True, scheme)
    return _segments_run(state, pv, dt, seg_v, seg_f, seg_steps, decim, phase, out, out_mu,
                         table, False, scheme)


@numba.njit(cache=True, parallel=True)
def rk4_ensemble(states, pvs, dts, seg_v, seg_f, seg_steps, decim, out, out_mu, status):
    """Independent members in parallel: states (n, 4), pvs (n, 14), dts (n,),
    seg_* (n, n_seg), out (n, m, 4), out_mu (n, m), status (n,)."""
    for i in numba.prange(states.shape[0]):
        _n, _d, _p, st = rk4_segments(states[i], pvs[i], dts[i], seg_v[i], seg_f[i], seg_steps[i],
                                       decim, 0, out[i], out_mu[i])
        status[i] = st


#: Members of :func:`rk4_lanes` per group of SIMD lanes (a compile-time constant: every member,
#: padded or not, runs in the loop's vector body; a multiple of the widest vector, 8 doubles).
ENSEMBLE_LANES = 16
__all__ += ["rk4_lanes", "ENSEMBLE_LANES"]


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _lanes_run(g0, members, seg, out_y, status, signed):
    """Members ``g0 .. g0 + ENSEMBLE_LANES - 1`` of :func:`rk4_lanes` (those past ``n``: padding
    lanes with ``h = 0``), advanced together, each lane one member. ``members`` = (states,
    pvs, dts), ``seg`` = (seg_v, seg_f, seg_samples, decim); ``signed`` a constant in each
    caller (the lane loop then has no branch on the law and vectorises)."""
    states, pvs, dts = members
    seg_v, seg_f, seg_samples, decim = seg
    n, n_seg = states.shape[0], seg_v.shape[1]
    L = ENSEMBLE_LANES
    s = np.zeros((4, L))
    lane_k = np.empty((LANE_CONSTANTS, L))
    hs = np.zeros(L)
    bad = np.zeros(L)
    cnt = np.zeros(L, dtype=np.int64)
    for i in range(L):
        m = g0 + i
        if m < n:
            s[0, i], s[1, i], s[2, i], s[3, i] = states[m, 0], states[m, 1], states[m, 2], states[m, 3]
    pos = 0
    for sg in range(n_seg):
        m_max = 0
        for i in range(L):
            m = min(g0 + i, n - 1)       # padding lanes: the last member's constants, no steps
            _bank_lane_constants(pvs[m:m + 1], seg_v[m, sg], seg_f[m, sg], lane_k[:, i:i + 1])
            cnt[i] = seg_samples[g0 + i, sg] if g0 + i < n and status[g0 + i] == 0 else 0
            m_max = max(m_max, cnt[i])
        for smp in range(m_max):
            for i in range(L):
                hs[i] = dts[min(g0 + i, n - 1)] if smp < cnt[i] else 0.0
            for _j in range(decim):
                for i in range(L):
                    nx, ny, nxd, nyd = _rk4_step(_lane(lane_k, i, signed), hs[i],
                                                 s[0, i], s[1, i], s[2, i], s[3, i])
                    s[0, i], s[1, i], s[2, i], s[3, i] = nx, ny, nxd, nyd
                    ok = ((abs(nx) < _BLOWUP) & (abs(ny) < _BLOWUP) & (abs(nxd) < _BLOWUP)
                          & (abs(nyd) < _BLOWUP))
                    bad[i] += 0.0 if ok else 1.0
            for i in range(L):
                m = g0 + i
                if m < n and smp < cnt[i]:
                    out_y[m, pos + smp] = s[3, i]
                    if bad[i] != 0.0:
                        status[m] = 1     # stopped: its samples from here on are not written
                        cnt[i] = 0
        pos += m_max
    for i in range(L):
        m = g0 + i
        if m < n:
            states[m, 0], states[m, 1], states[m, 2], states[m, 3] = s[0, i], s[1, i], s[2, i], s[3, i]


@numba.njit(cache=True, parallel=True)
def _rk4_lanes_paper(states, pvs, dts, seg_v, seg_f, seg_samples, decim, out_y, status):
    """:func:`rk4_lanes` for the 'paper' friction law: the groups over numba's threads."""
    for g in numba.prange((states.shape[0] + ENSEMBLE_LANES - 1) // ENSEMBLE_LANES):
        _lanes_run(g * ENSEMBLE_LANES, (states, pvs, dts), (seg_v, seg_f, seg_samples, decim),
                   out_y, status, False)


@numba.njit(cache=True, parallel=True)
def _rk4_lanes_signed(states, pvs, dts, seg_v, seg_f, seg_samples, decim, out_y, status):
    """:func:`rk4_lanes` for the 'signed' friction law (libm tanh per lane)."""
    for g in numba.prange((states.shape[0] + ENSEMBLE_LANES - 1) // ENSEMBLE_LANES):
        _lanes_run(g * ENSEMBLE_LANES, (states, pvs, dts), (seg_v, seg_f, seg_samples, decim),
                   out_y, status, True)


def rk4_lanes(states, pvs, dts, seg_v, seg_f, seg_samples, decim, out_y, status):
    """Independent single-mode members as SIMD lanes: groups of :data:`ENSEMBLE_LANES` members
    advance together (one vectorised RK4 step of every lane at a time), the groups in parallel
    over numba's threads; one compiled kernel per friction law (each compiled at its first use).
    The block form of :func:`rk4_ensemble` for the noise matrix: every member samples on the
    same grid and has the same decimation.

    Parameters
    ----------
    states : ndarray, shape (n, 4)
        Members' states (X, Y, X', Y') [m, m, m/s, m/s], advanced in place.
    pvs : ndarray, shape (n, 14)
        Parameter vectors (:func:`param_vector`), all of one friction law.
    dts : ndarray, shape (n,)
        Steps [s].
    seg_v, seg_f : ndarray, shape (n, n_seg)
        Disc speed [m/s] and brake force [N] of each segment of constant inputs.
    seg_samples : ndarray of int64, shape (n, n_seg)
        Output samples of each segment (``decim`` steps each); a member's samples are
        the same as every other's up to its end (then 0).
    decim : int
        Steps per output sample.
    out_y : ndarray, shape (n, m)
        Y' [m/s] at each output sample, from column 0 (the segments' samples follow each
        other); columns a member does not reach are left as they were.
    status : ndarray of int64, shape (n,)
        Members with status 1 (in: already stopped; out: a step of this call gave a
        non-finite state or one with a component >= 1e6) take no further steps and
        write no samples after the one where that happened.
    """
    if states.shape[0] == 0:
        return
    kernel = _rk4_lanes_signed if pvs[0, 13] == FrictionLaw.SIGNED.code else _rk4_lanes_paper
    kernel(states, pvs, dts, seg_v, seg_f, seg_samples, decim, out_y, status)


def warm_up():
    """Load (or compile) the single-mode kernel so that timings exclude it (~0.3-2 s once per
    process)."""
    rk4_segments(np.zeros(4), np.ones(14), 1e-6, np.zeros(1), np.zeros(1),
                  np.zeros(1, dtype=np.int64), 1, 0, np.empty((1, 4)), np.empty(1), 0)


def rhs(p, s, v, force=None):
    """Right-hand side ``s' = f(s)`` of the nonlinear model (same code as the kernel).

    Parameters
    ----------
    p : ModelParams
    s : array_like, shape (4,)
        State (X, Y, X', Y') [m, m, m/s, m/s].
    v, force : float
        Disc sliding speed [m/s] and brake force [N] (None: ``p.F_brake``).

    Returns
    -------
    ndarray, shape (4,)
        (X', Y', X'', Y'') [m/s, m/s, m/s^2, m/s^2].
    """
    force = p.F_brake if force is None else force
    k = _coeffs(param_vector(p), float(v), float(force))
    xdd, ydd, _ = _accel(k, *map(float, s))
    return np.array([s[2], s[3], xdd, ydd])

# ---------------------------------------------------------------- banks of modes
#: Number of per-lane constants of the bank kernel (``_coeffs`` without the law flag).
LANE_CONSTANTS = 18
#: Fast-math flags of the bank kernels: also reassociation (their lane loop is vectorised
#: across modes, and its blow-up flag is a floating-point sum). The bank steps with
#: :func:`_rk4_step` (the flattened step's lane loop, ~90 table rows and 8 stored rows per
#: lane, is not vectorised by LLVM; see NOTES_helper-kernel.md).
_FASTMATH_BANK = {"contract", "reassoc", "arcp", "nsz"}
@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _lane(lane_k, i, signed):
    """The :func:`_coeffs` tuple of lane ``i`` from the per-lane constants ``lane_k`` (18, L)."""
    return (lane_k[0, i], lane_k[1, i], lane_k[2, i], lane_k[3, i], lane_k[4, i], lane_k[5, i],
            lane_k[6, i], lane_k[7, i], lane_k[8, i], lane_k[9, i], lane_k[10, i], lane_k[11, i],
            lane_k[12, i], lane_k[13, i], lane_k[14, i], lane_k[15, i], lane_k[16, i], signed,
            lane_k[17, i])


@numba.njit(cache=True, fastmath=_FASTMATH_BANK)
def _bank_replay(s, s0, lane_k, hs, ns, n_modes, signed, damped):
    """Redo a flagged sample lane by lane with the exact blow-up rule of :func:`rk4_segments`.

    From the sample-start states ``s0``. Returns the diverged mode whose first bad
    step ends earliest (ties: the lowest index), or -1 if none diverged (then ``s``
    holds the end of the sample). Diverged modes are left at their last good step,
    the others at the sample start.
    """
    bad = np.zeros(n_modes, dtype=np.bool_)
    first, first_t = -1, math.inf
    for i in range(n_modes):
        k = _lane(lane_k, i, signed)
        x, y, xd, yd = s0[0, i], s0[1, i], s0[2, i], s0[3, i]
        h = hs[i]
        for j in range(ns[i]):
            nx, ny, nxd, nyd = _rk4_step(k, h, x, y, xd, yd, damped)
            if not (abs(nx) < _BLOWUP and abs(ny) < _BLOWUP and abs(nxd) < _BLOWUP
                    and abs(nyd) < _BLOWUP):
                bad[i] = True
                if (j + 1) * h < first_t:
                    first, first_t = i, (j + 1) * h
                break
            x, y, xd, yd = nx, ny, nxd, nyd
        s[0, i], s[1, i], s[2, i], s[3, i] = x, y, xd, yd
    if first >= 0:
        for i in range(n_modes):
            if not bad[i]:
                s[0, i], s[1, i], s[2, i], s[3, i] = s0[0, i], s0[1, i], s0[2, i], s0[3, i]
    return first


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _bank_lane_constants(pvs, v, force, lane_k):
    """Fill ``lane_k`` (18, L) with every lane's :func:`_coeffs` at (v [m/s], F [N])."""
    for i in range(lane_k.shape[1]):
        k = _coeffs(pvs[i], v, force)
        lane_k[0, i], lane_k[1, i], lane_k[2, i], lane_k[3, i] = k[0], k[1], k[2], k[3]
        lane_k[4, i], lane_k[5, i], lane_k[6, i], lane_k[7, i] = k[4], k[5], k[6], k[7]
        lane_k[8, i], lane_k[9, i], lane_k[10, i], lane_k[11, i] = k[8], k[9], k[10], k[11]
        lane_k[12, i], lane_k[13, i], lane_k[14, i] = k[12], k[13], k[14]
        lane_k[15, i], lane_k[16, i] = k[15], k[16]
        lane_k[17, i] = k[18]             # direction factor of the paper law (k[17]: the law flag)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _rk4_bank_run(lanes, inputs, out, out_mu, signed, damped):
    """Body of the bank kernels (``signed`` and ``damped`` are constants in each of them:
    the friction law, and whether any mode has damping, :func:`_accel`).

    ``lanes`` = (s, s0, lane_k, pvs, hs, ns), ``inputs`` = (v [m/s], force [N], n_samples)
    (tuples between compiled functions: unpacked at compile time). Lanes i < L (``s``
    (4, L) structure of arrays, L a multiple of 8; ``s0`` (4, L) the sample-start states,
    ``lane_k`` (18, L) the lanes' constants: scratch): lane i takes
    ``ns[i]`` steps of ``hs[i]`` per output sample and zero-length steps up to ``max(ns)``;
    padding lanes (i >= n_modes = ``out.shape[1]``) have ``ns = 0``. The loop over lanes
    is branch-free (selects only) so that it vectorises; the blow-up test is
    accumulated into one flag per sample (sum of |state| >= _BLOWUP or NaN, a
    superset of the exact rule) and a flagged sample is redone by
    :func:`_bank_replay`. Returns (samples written, samples done, status, mode).
    """
    s, s0, lane_k, pvs, hs, ns = lanes
    v, force, n_samples = inputs
    n_lanes, n_modes = s.shape[1], out.shape[1]
    max_n = 0
    for i in range(n_lanes):
        max_n = max(max_n, ns[i])
    _bank_lane_constants(pvs, v, force, lane_k)
    cap = out.shape[0]
    n_out = 0
    for smp in range(n_samples):
        for i in range(n_lanes):
            s0[0, i], s0[1, i], s0[2, i], s0[3, i] = s[0, i], s[1, i], s[2, i], s[3, i]
        flag = 0.0
        for j in range(max_n):
            for i in range(n_lanes):
                h = hs[i] if j < ns[i] else 0.0
                nx, ny, nxd, nyd = _rk4_step(_lane(lane_k, i, signed), h,
                                             s[0, i], s[1, i], s[2, i], s[3, i], damped)
                s[0, i], s[1, i], s[2, i], s[3, i] = nx, ny, nxd, nyd
                flag += 0.0 if abs(nx) + abs(ny) + abs(nxd) + abs(nyd) < _BLOWUP else 1.0
        if flag != 0.0:
            mode = _bank_replay(s, s0, lane_k, hs, ns, n_modes, signed, damped)
            if mode >= 0:
                return n_out, smp, 1, mode
        if n_out < cap:
            for i in range(n_modes):
                x, y, xd, yd = s[0, i], s[1, i], s[2, i], s[3, i]
                out[n_out, i, 0], out[n_out, i, 1], out[n_out, i, 2], out[n_out, i, 3] = x, y, xd, yd
                out_mu[n_out, i] = _accel(_lane(lane_k, i, signed), x, y, xd, yd)[2]
            n_out += 1
    return n_out, n_samples, 0, -1


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _rk4_bank_segments_run(lanes, segs, out, out_mu, signed, damped):
    """:func:`_rk4_bank_run` over segments one after the other in one call: ``segs`` =
    (seg_v [m/s], seg_f [N], seg_samples), each (n_seg,); the samples of all of them written
    one after the other (the arithmetic of one call per segment). Returns (samples written,
    segments completed, samples done in the segment that stopped, status, mode)."""
    seg_v, seg_f, seg_samples = segs
    k = 0
    for g in range(seg_v.shape[0]):
        n_out, done, status, mode = _rk4_bank_run(lanes, (seg_v[g], seg_f[g], seg_samples[g]),
                                                  out[k:], out_mu[k:], signed, damped)
        k += n_out
        if status:
            return k, g, done, status, mode
    return k, seg_v.shape[0], 0, 0, -1


@numba.njit(cache=True, fastmath=_FASTMATH_BANK)
def _rk4_bank_segments_paper(s, s0, lane_k, pvs, hs, ns, seg_v, seg_f, seg_samples, out, out_mu):
    """Bank segments for the 'paper' friction law."""
    return _rk4_bank_segments_run((s, s0, lane_k, pvs, hs, ns), (seg_v, seg_f, seg_samples), out,
                                  out_mu, False, True)


@numba.njit(cache=True, fastmath=_FASTMATH_BANK)
def _rk4_bank_segments_signed(s, s0, lane_k, pvs, hs, ns, seg_v, seg_f, seg_samples, out, out_mu):
    """Bank segments for the 'signed' friction law."""
    return _rk4_bank_segments_run((s, s0, lane_k, pvs, hs, ns), (seg_v, seg_f, seg_samples), out,
                                  out_mu, True, True)


@numba.njit(cache=True, fastmath=_FASTMATH_BANK)
def _rk4_bank_segments_paper_undamped(s, s0, lane_k, pvs, hs, ns, seg_v, seg_f, seg_samples, out,
                                      out_mu):
    """Bank segments for the 'paper' friction law, every mode undamped (c1 = c2 = 0)."""
    return _rk4_bank_segments_run((s, s0, lane_k, pvs, hs, ns), (seg_v, seg_f, seg_samples), out,
                                  out_mu, False, False)


@numba.njit(cache=True, fastmath=_FASTMATH_BANK)
def _rk4_bank_segments_signed_undamped(s, s0, lane_k, pvs, hs, ns, seg_v, seg_f, seg_samples, out,
                                       out_mu):
    """Bank segments for the 'signed' friction law, every mode undamped (c1 = c2 = 0)."""
    return _rk4_bank_segments_run((s, s0, lane_k, pvs, hs, ns), (seg_v, seg_f, seg_samples), out,
                                  out_mu, True, False)


#: The bank kernels by (friction law is 'signed', any mode damped).
_BANK_KERNELS = {(False, True): _rk4_bank_segments_paper, (True, True): _rk4_bank_segments_signed,
                 (False, False): _rk4_bank_segments_paper_undamped,
                 (True, False): _rk4_bank_segments_signed_undamped}


def bank_segments_kernel(law, damped=True, scheme=0):
    """The bank kernel of a friction law over segments of constant inputs, one call.

    Parameters
    ----------
    law : FrictionLaw or str
    damped : bool
        False when every mode has c1 = c2 = 0: the kernel without the damping terms (a
        quarter of the step's multiplies; results equal to rounding, not bit for bit: the
        fast-math sums may group the remaining terms otherwise). RK4 only (ETD takes the
        damping into its matrices).
    scheme : int
        Of :data:`SCHEMES`: 0 classic RK4, 1 ETD-RK4 (its kernel takes one more argument,
        ``blocks`` from :func:`etd_bank_blocks`, after ``out_mu``).

    Returns
    -------
    callable
        ``kernel(s, s0, lane_k, pvs, hs, ns, seg_v, seg_f, seg_samples, out, out_mu)
        -> (samples written, segments completed, samples done in the segment that stopped,
        status, mode)``: for each segment ``(seg_v[g] [m/s], seg_f[g] [N], seg_samples[g]
        output samples)`` in turn, the lanes' states ``s`` (4, L) advanced in place (scratch
        ``s0`` (4, L) and ``lane_k`` (:data:`LANE_CONSTANTS`, L), parameter vectors ``pvs``
        (L, 14), per lane ``hs`` (L,) steps [s] and ``ns`` (L,) steps per output sample, 0: a
        padding lane) (arrays (n_seg,): float64, float64, int64),
        the samples one after the other in ``out``/``out_mu``; it stops at the first segment
        with status 1 (a mode diverged: ``mode``).
    """
    signed = FrictionLaw(law) is FrictionLaw.SIGNED
    if scheme == SCHEMES["etd4"]:
        return _etd_bank_segments_signed if signed else _etd_bank_segments_paper
    return _BANK_KERNELS[(signed, bool(damped))]


# ---------------------------------------------------------------- ETD-RK4 banks
# A bank's modes under ETD-RK4 as SIMD lanes. The step is ETD-RK4 in its matrix form: the
# stages of :func:`_step_base_etd` applied to the state directly (that function's table of
# affine forms, ~90 rows and four carried forms per lane, does not vectorise), with the
# remainder r(s) = (m(v_rel(s)) - kappa) N(s), E = phi_0(hL/2), P = phi_1(hL/2):
#   a = E s + ca - r(s) pa,   b = E s + ca - r(a) pa,   c = E a + ca - (2 r(b) - r(s)) pa,
#   s+ = Phi s + cs - (r(s) g1 + (r(a) + r(b)) g2 + r(c) g3),
# ca = h/2 P k11 e_w, pa = h/2 P e_u, Phi = phi_0(hL), cs = h (f1 + 4 f2 + f3) k11 e_w,
# g1 = h f1 e_u, g2 = 2 h f2 e_u, g3 = h f3 e_u (f1..f3 of hL as there; k11 the force term).
# A block holds BANK_LANES lanes: every lane's constants, state and steps per sample are
# rows of one array (row r of lane i at r * BANK_LANES + i). One base and constant offsets
# let LLVM prove the lanes independent without runtime checks, so it vectorises the lane
# loop (arrays of their own, with a runtime row stride, need more checks than it makes;
# and the constants are loaded before the step's first max(), after which loads block it).
#: Rows of an ETD block: the step's constants (E 16, Phi 16, ca, pa, cs, g1, g2, g3, N 4
#: each, then k12, k13 of v_rel and k14, k15, k16, kappa of the stage factor), then the
#: unit columns (h/2 P e_w, h (f1 + 4 f2 + f3) e_w: ca and cs per unit force term), their
#: key (the parameter vector, h, kappa, the direction), the state, the steps per sample, the
#: state at the sample's start (for the replay), the signed mu at the sample (the output's)
#: and the direction factor of the paper law (:func:`_coeffs` k18).
_EB_E, _EB_PHI, _EB_CA, _EB_PA, _EB_CS, _EB_G, _EB_N, _EB_V, _EB_MU = 0, 16, 32, 36, 40, 44, 56, 60, 62
_EB_P3, _EB_F3, _EB_KEY, _EB_S, _EB_NS, _EB_S0, _EB_MUO, _EB_DIR = 66, 70, 74, 91, 95, 96, 100, 101
#: Rows of a block of the ETD bank kernel (:func:`bank_segments_kernel` ``scheme=1``).
ETD_BANK_ROWS = 102
__all__ += ["ETD_BANK_ROWS"]


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _etd_lane(c, i):
    """The step constants of lane ``i`` of the block ``c`` (raveled), rows 0..65, loaded
    together before the step (see the section's comment)."""
    B = BANK_LANES
    return (c[0 * B + i], c[1 * B + i], c[2 * B + i], c[3 * B + i], c[4 * B + i], c[5 * B + i],
            c[6 * B + i], c[7 * B + i], c[8 * B + i], c[9 * B + i], c[10 * B + i], c[11 * B + i],
            c[12 * B + i], c[13 * B + i], c[14 * B + i], c[15 * B + i], c[16 * B + i], c[17 * B + i],
            c[18 * B + i], c[19 * B + i], c[20 * B + i], c[21 * B + i], c[22 * B + i], c[23 * B + i],
            c[24 * B + i], c[25 * B + i], c[26 * B + i], c[27 * B + i], c[28 * B + i], c[29 * B + i],
            c[30 * B + i], c[31 * B + i], c[32 * B + i], c[33 * B + i], c[34 * B + i], c[35 * B + i],
            c[36 * B + i], c[37 * B + i], c[38 * B + i], c[39 * B + i], c[40 * B + i], c[41 * B + i],
            c[42 * B + i], c[43 * B + i], c[44 * B + i], c[45 * B + i], c[46 * B + i], c[47 * B + i],
            c[48 * B + i], c[49 * B + i], c[50 * B + i], c[51 * B + i], c[52 * B + i], c[53 * B + i],
            c[54 * B + i], c[55 * B + i], c[56 * B + i], c[57 * B + i], c[58 * B + i], c[59 * B + i],
            c[60 * B + i], c[61 * B + i], c[62 * B + i], c[63 * B + i], c[64 * B + i], c[65 * B + i])


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _etd_remainder(k, x, y, u, w, signed):
    """r = (m(v_rel) - kappa) N of a stage state: the part ETD integrates numerically."""
    vr = k[60] - k[61] * u
    m = max(k[62] - k[63] * abs(vr), 0.0)
    if signed:
        m *= math.tanh(vr * k[64])
    return (m - k[65]) * ((k[56] * x + k[57] * y) + (k[58] * u + k[59] * w))


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _etd_row(k, o, x, y, u, w):
    """Row ``o`` (4 entries from index o) of a 4x4 constant times the state."""
    return (k[o] * x + k[o + 1] * y) + (k[o + 2] * u + k[o + 3] * w)


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _etd_step(k, x, y, u, w, signed):
    """One ETD-RK4 step of a lane with its constants ``k`` (:func:`_etd_lane`); ``h = 0``
    (E = Phi = I, the rest 0) leaves the state unchanged."""
    r1 = _etd_remainder(k, x, y, u, w, signed)
    e0, e1 = _etd_row(k, 0, x, y, u, w) + k[32], _etd_row(k, 4, x, y, u, w) + k[33]
    e2, e3 = _etd_row(k, 8, x, y, u, w) + k[34], _etd_row(k, 12, x, y, u, w) + k[35]
    a0, a1, a2, a3 = e0 - r1 * k[36], e1 - r1 * k[37], e2 - r1 * k[38], e3 - r1 * k[39]
    ra = _etd_remainder(k, a0, a1, a2, a3, signed)
    rb = _etd_remainder(k, e0 - ra * k[36], e1 - ra * k[37], e2 - ra * k[38], e3 - ra * k[39], signed)
    q = 2.0 * rb - r1
    rc = _etd_remainder(k, _etd_row(k, 0, a0, a1, a2, a3) + k[32] - q * k[36],
                        _etd_row(k, 4, a0, a1, a2, a3) + k[33] - q * k[37],
                        _etd_row(k, 8, a0, a1, a2, a3) + k[34] - q * k[38],
                        _etd_row(k, 12, a0, a1, a2, a3) + k[35] - q * k[39], signed)
    rab = ra + rb
    return (_etd_row(k, 16, x, y, u, w) + k[40] - (r1 * k[44] + rab * k[48] + rc * k[52]),
            _etd_row(k, 20, x, y, u, w) + k[41] - (r1 * k[45] + rab * k[49] + rc * k[53]),
            _etd_row(k, 24, x, y, u, w) + k[42] - (r1 * k[46] + rab * k[50] + rc * k[54]),
            _etd_row(k, 28, x, y, u, w) + k[43] - (r1 * k[47] + rab * k[51] + rc * k[55]))


@numba.njit(cache=True)
def _etd_lane_unit(c, i, pv, h, k, coupling):
    """The parts of lane ``i``'s constants that depend on (pv, h, kappa, direction) only:
    E, Phi, pa, g1..g3, N and the unit columns (the series of :func:`_phis`, as
    :func:`_step_base_etd`)."""
    B = BANK_LANES
    nv, e1, e2, ph, f1, f2, f3 = _etd_matrices(k, h, coupling)
    for r in range(4):
        for q in range(4):
            c[(_EB_E + 4 * r + q) * B + i] = e2[r, q] + (1.0 if r == q else 0.0)
            c[(_EB_PHI + 4 * r + q) * B + i] = e1[r, q] + (1.0 if r == q else 0.0)
        c[(_EB_PA + r) * B + i] = 0.5 * h * ph[r, 2]
        c[(_EB_G + r) * B + i] = h * f1[r, 2]
        c[(_EB_G + 4 + r) * B + i] = 2.0 * h * f2[r, 2]
        c[(_EB_G + 8 + r) * B + i] = h * f3[r, 2]
        c[(_EB_N + r) * B + i] = nv[r]
        c[(_EB_P3 + r) * B + i] = 0.5 * h * ph[r, 3]
        c[(_EB_F3 + r) * B + i] = h * (f1[r, 3] + 4.0 * f2[r, 3] + f3[r, 3])


@numba.njit(cache=True, inline="always")
def _etd_lane_setup(c, i, pv, h, v, force):
    """Lane ``i``'s constants at (v [m/s], F [N]) and its step ``h`` [s]: the unit parts
    rebuilt only when their key changed (:func:`_etd_lane_unit`), then the parts the inputs
    enter linearly (the force term, v_rel's constant, the stage factor's constants)."""
    B = BANK_LANES
    k = _coeffs(pv, v, force)
    sgnv = -1.0 if v < 0.0 else 1.0
    coupling = k[14] * sgnv if k[17] else k[14]     # as _step_base_etd (the signed law's kappa)
    o = _EB_KEY
    same = (c[(o + 14) * B + i] == h and c[(o + 15) * B + i] == coupling
            and c[(o + 16) * B + i] == sgnv)
    for j in range(14):
        same = same and c[(o + j) * B + i] == pv[j]
    if not same:
        _etd_lane_unit(c, i, pv, h, k, coupling)
        for j in range(14):
            c[(o + j) * B + i] = pv[j]
        c[(o + 14) * B + i], c[(o + 15) * B + i], c[(o + 16) * B + i] = h, coupling, sgnv
    for r in range(4):
        c[(_EB_CA + r) * B + i] = k[11] * c[(_EB_P3 + r) * B + i]
        c[(_EB_CS + r) * B + i] = k[11] * c[(_EB_F3 + r) * B + i]
    c[(_EB_V) * B + i], c[(_EB_V + 1) * B + i] = k[12], k[13]
    c[(_EB_MU) * B + i], c[(_EB_MU + 1) * B + i], c[(_EB_MU + 2) * B + i] = k[14], k[15], k[16]
    c[(_EB_MU + 3) * B + i] = coupling
    c[(_EB_DIR) * B + i] = k[18]


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _etd_block_sample(c, nl, max_n, signed):
    """One output sample of the block ``c``'s lanes 0..nl-1 (``nl`` = BANK_LANES, not a
    compile-time constant: a loop of a known 8 iterations is unrolled, not vectorised): the
    state saved as the sample's start, ``max_n`` steps (a lane past its steps per sample
    kept as it is: a select), then the signed mu of the new state (as :func:`_accel`'s);
    returns the blow-up flag, as the RK4 bank's (:func:`_rk4_bank_run`)."""
    B = BANK_LANES
    s0, ns, st = _EB_S * B, _EB_NS * B, _EB_S0 * B
    for r in range(4):
        for i in range(nl):
            c[st + r * B + i] = c[s0 + r * B + i]
    flag = 0.0
    for j in range(max_n):
        fj = float(j)
        for i in range(nl):
            x, y, u, w = c[s0 + i], c[s0 + B + i], c[s0 + 2 * B + i], c[s0 + 3 * B + i]
            nx, ny, nu, nw = _etd_step(_etd_lane(c, i), x, y, u, w, signed)
            keep = fj < c[ns + i]
            c[s0 + i], c[s0 + B + i], c[s0 + 2 * B + i], c[s0 + 3 * B + i] = (
                nx if keep else x, ny if keep else y, nu if keep else u, nw if keep else w)
            flag += 0.0 if abs(nx) + abs(ny) + abs(nu) + abs(nw) < _BLOWUP else 1.0
    for i in range(nl):
        u, v0, v1 = c[s0 + 2 * B + i], c[_EB_V * B + i], c[(_EB_V + 1) * B + i]
        ms, mk, sc, dr = c[_EB_MU * B + i], c[(_EB_MU + 1) * B + i], c[(_EB_MU + 2) * B + i], c[_EB_DIR * B + i]
        vr = v0 - v1 * u
        m = max(ms - mk * abs(vr), 0.0)
        if signed:
            m *= math.tanh(vr * sc)
        c[_EB_MUO * B + i] = m * dr
    return flag


@numba.njit(cache=True, fastmath=_FASTMATH_BANK)
def _etd_bank_replay(blocks, ns, n_modes, signed):
    """:func:`_bank_replay` for the ETD blocks: the flagged sample redone lane by lane from
    the sample-start states (the blocks' rows) with the exact blow-up rule; the same returns
    and states left (in the blocks' state rows). Scalar code, compiled once for both laws
    (``signed`` a runtime flag here), not inlined: it runs only for a flagged sample."""
    B = BANK_LANES
    bad = np.zeros(n_modes, dtype=np.bool_)
    first, first_t = -1, math.inf
    for m in range(n_modes):
        c = blocks[m // B]
        i = m % B
        k = _etd_lane(c, i)
        st = _EB_S0 * B + i
        x, y, u, w = c[st], c[st + B], c[st + 2 * B], c[st + 3 * B]
        for j in range(ns[m]):
            nx, ny, nu, nw = _etd_step(k, x, y, u, w, signed)
            if not (abs(nx) < _BLOWUP and abs(ny) < _BLOWUP and abs(nu) < _BLOWUP
                    and abs(nw) < _BLOWUP):
                bad[m] = True
                t = (j + 1) * c[(_EB_KEY + 14) * B + i]          # the lane's h: when it failed
                if t < first_t:
                    first, first_t = m, t
                break
            x, y, u, w = nx, ny, nu, nw
        o = _EB_S * B + i
        c[o], c[o + B], c[o + 2 * B], c[o + 3 * B] = x, y, u, w
    if first >= 0:
        for m in range(n_modes):
            if not bad[m]:
                c = blocks[m // B]
                o, st = _EB_S * B + m % B, _EB_S0 * B + m % B
                c[o], c[o + B], c[o + 2 * B], c[o + 3 * B] = c[st], c[st + B], c[st + 2 * B], c[st + 3 * B]
    return first


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _etd_bank_run(lanes, inputs, out, out_mu, blocks, signed):
    """:func:`_rk4_bank_run` with ETD-RK4 (the same arguments, returns and blow-up rule),
    the lanes' constants, states, sample-start states and output mu in ``blocks``
    (:func:`etd_bank_blocks`) while the call runs (the states copied from and back to ``s``;
    ``s0`` and ``lane_k`` are not used)."""
    s, s0, lane_k, pvs, hs, ns = lanes
    v, force, n_samples = inputs
    B = BANK_LANES
    n_lanes, n_modes = s.shape[1], out.shape[1]
    nl = blocks.shape[1] // ETD_BANK_ROWS         # BANK_LANES, not a compile-time constant
    max_n = np.zeros(blocks.shape[0], dtype=np.int64)
    for m in range(n_lanes):
        c = blocks[m // B]
        i = m % B
        _etd_lane_setup(c, i, pvs[m], hs[m], v, force)
        o = _EB_S * B + i
        c[o], c[o + B], c[o + 2 * B], c[o + 3 * B] = s[0, m], s[1, m], s[2, m], s[3, m]
        c[_EB_NS * B + i] = float(ns[m])
        max_n[m // B] = max(max_n[m // B], ns[m])
    cap = out.shape[0]
    n_out, status, mode, done = 0, 0, -1, n_samples
    for smp in range(n_samples):
        flag = 0.0
        for b in range(blocks.shape[0]):
            flag += _etd_block_sample(blocks[b], nl, max_n[b], signed)
        if flag != 0.0:
            mode = _etd_bank_replay(blocks, ns, n_modes, signed)
            if mode >= 0:
                status, done = 1, smp
                break
            for b in range(blocks.shape[0]):       # the mu row of the replayed states
                _etd_block_sample(blocks[b], nl, 0, signed)
        if n_out < cap:
            for m in range(n_modes):
                c = blocks[m // B]
                o = _EB_S * B + m % B
                out[n_out, m, 0], out[n_out, m, 1] = c[o], c[o + B]
                out[n_out, m, 2], out[n_out, m, 3] = c[o + 2 * B], c[o + 3 * B]
                out_mu[n_out, m] = c[_EB_MUO * B + m % B]
            n_out += 1
    for m in range(n_lanes):
        c = blocks[m // B]
        o = _EB_S * B + m % B
        s[0, m], s[1, m], s[2, m], s[3, m] = c[o], c[o + B], c[o + 2 * B], c[o + 3 * B]
    return n_out, done, status, mode


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH_BANK)
def _etd_bank_segments_run(lanes, segs, out, out_mu, blocks, signed):
    """:func:`_rk4_bank_segments_run` with :func:`_etd_bank_run`."""
    seg_v, seg_f, seg_samples = segs
    k = 0
    for g in range(seg_v.shape[0]):
        n_out, done, status, mode = _etd_bank_run(lanes, (seg_v[g], seg_f[g], seg_samples[g]),
                                                  out[k:], out_mu[k:], blocks, signed)
        k += n_out
        if status:
            return k, g, done, status, mode
    return k, seg_v.shape[0], 0, 0, -1


@numba.njit(cache=True, fastmath=_FASTMATH_BANK)
def _etd_bank_segments_paper(s, s0, lane_k, pvs, hs, ns, seg_v, seg_f, seg_samples, out, out_mu,
                             blocks):
    """ETD bank segments for the 'paper' friction law."""
    return _etd_bank_segments_run((s, s0, lane_k, pvs, hs, ns), (seg_v, seg_f, seg_samples), out,
                                  out_mu, blocks, False)


@numba.njit(cache=True, fastmath=_FASTMATH_BANK)
def _etd_bank_segments_signed(s, s0, lane_k, pvs, hs, ns, seg_v, seg_f, seg_samples, out, out_mu,
                              blocks):
    """ETD bank segments for the 'signed' friction law (libm tanh per lane: not vectorised)."""
    return _etd_bank_segments_run((s, s0, lane_k, pvs, hs, ns), (seg_v, seg_f, seg_samples), out,
                                  out_mu, blocks, True)


def etd_bank_blocks(lanes):
    """Scratch of the ETD bank kernel for ``lanes`` lanes (a multiple of :data:`BANK_LANES`):
    ndarray (lanes / 8, :data:`ETD_BANK_ROWS` * 8), a block per row (row r of its lane i at
    r * 8 + i; a row of a 2-D array, not a ravel of a 3-D one: numba's ravel costs a helper
    call), NaN (no unit constants built yet); kept between calls, so that a lane's unit
    constants are built once per (parameters, step, static mu, direction)."""
    return np.full((lanes // BANK_LANES, ETD_BANK_ROWS * BANK_LANES), np.nan)


__all__ += ["etd_bank_blocks"]


def warm_up_bank(friction_law=None):
    """Load (or compile) the bank kernels so that timings exclude it (once per process).

    Parameters
    ----------
    friction_law : str, optional
        ``paper`` or ``signed``: only that kernel (default both). The single-mode
        kernel (:func:`warm_up`) is loaded too: a bank of one mode uses it.
    """
    warm_up()
    laws = [FrictionLaw.PAPER, FrictionLaw.SIGNED] if friction_law is None else [friction_law]
    n = BANK_LANES
    for law in laws:
        for damped in (True, False):
            ns = np.zeros(n, dtype=np.int64)
            bank_segments_kernel(law, damped)(
                np.zeros((4, n)), np.empty((4, n)), np.empty((LANE_CONSTANTS, n)), np.ones((n, 14)),
                np.zeros(n), ns, np.zeros(1), np.zeros(1), np.zeros(1, dtype=np.int64),
                np.empty((1, 2, 4)), np.empty((1, 2)))
        bank_segments_kernel(law, scheme=SCHEMES["etd4"])(
            np.zeros((4, n)), np.empty((4, n)), np.empty((LANE_CONSTANTS, n)), np.ones((n, 14)),
            np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(1), np.zeros(1),
            np.zeros(1, dtype=np.int64), np.empty((1, 2, 4)), np.empty((1, 2)), etd_bank_blocks(n))
