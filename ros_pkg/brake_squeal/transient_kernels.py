"""Compiled kernels of the transient analysis: the right-hand side and RK4 loops (numba).

Owns: the kernels' parameter vector (:func:`param_vector`, :data:`PARAM_VECTOR_COLUMNS`), the
right-hand side :func:`rhs` (the kernels' own code), the single-mode kernel
:func:`rk4_segments` (a state over segments of constant inputs), its parallel ensemble
:func:`rk4_ensemble` (independent members over numba's threads), the vectorised bank kernels
(:func:`bank_kernel`: all modes of a bank as SIMD lanes) and their loading (:func:`warm_up`,
:func:`warm_up_bank`). The integrator objects are :mod:`brake_squeal.integrators`, the drivers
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
'paper' law; the 'signed' law calls libm tanh per lane and does not vectorise).
"""

import math

import numba
import numpy as np

from brake_squeal.friction import FrictionLaw

__all__ = ["PARAM_VECTOR_COLUMNS", "param_vector", "rhs", "rk4_segments", "rk4_ensemble",
           "bank_kernel", "warm_up", "warm_up_bank", "BANK_LANES", "LANE_CONSTANTS"]

#: |state| above this counts as diverged [m or m/s].
_BLOWUP = 1e6
#: Lanes of the bank kernel are padded to a multiple of this (the vectorised loop body
#: handles 8 lanes per iteration; fewer lanes would run its scalar remainder).
BANK_LANES = 8
#: Number of per-lane constants of the bank kernel (``_coeffs`` without the law flag).
LANE_CONSTANTS = 18
#: LLVM fast-math flags for the kernel: contraction (FMA) and reassociation, no
#: finite-math assumptions (the blow-up check must still see inf and NaN).
_FASTMATH = {"contract", "reassoc", "arcp", "nsz"}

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
def _accel(k, x, y, xd, yd):
    """Accelerations (X'', Y'') and the effective mu (signed: ``sign(v) mu`` for the paper law)
    for the constants ``k`` from :func:`_coeffs`."""
    v_rel = k[12] - xd * k[13]
    mu = max(k[14] - k[15] * abs(v_rel), 0.0)
    if k[17]:
        mu *= math.tanh(v_rel * k[16])
    xdd = -(k[0] * xd + k[1] * yd + k[2] * x + k[3] * y) - mu * (k[4] * xd + k[5] * yd + k[6] * x + k[7] * y)
    ydd = k[8] * (k[10] * xd - yd) + k[9] * (k[10] * x - y) + k[11]
    return xdd, ydd, mu * k[18]


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _rk4_step(k, h, x, y, xd, yd):
    """One classic RK4 step of size ``h`` (the step of every kernel; compiled into the bank's
    vector loop the results agree with :func:`rk4_segments`'s to rounding, not bit for bit).

    ``h = 0`` leaves a finite state unchanged (the padding steps of a bank)."""
    h2, h6 = 0.5 * h, h / 6.0
    a1x, a1y, _m = _accel(k, x, y, xd, yd)
    vx2, vy2 = xd + h2 * a1x, yd + h2 * a1y
    a2x, a2y, _m = _accel(k, x + h2 * xd, y + h2 * yd, vx2, vy2)
    vx3, vy3 = xd + h2 * a2x, yd + h2 * a2y
    a3x, a3y, _m = _accel(k, x + h2 * vx2, y + h2 * vy2, vx3, vy3)
    vx4, vy4 = xd + h * a3x, yd + h * a3y
    a4x, a4y, _m = _accel(k, x + h * vx3, y + h * vy3, vx4, vy4)
    return (x + h6 * (xd + 2.0 * vx2 + 2.0 * vx3 + vx4),
            y + h6 * (yd + 2.0 * vy2 + 2.0 * vy3 + vy4),
            xd + h6 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
            yd + h6 * (a1y + 2.0 * a2y + 2.0 * a3y + a4y))


@numba.njit(cache=True, fastmath=_FASTMATH)
def rk4_segments(state, pv, dt, seg_v, seg_f, seg_steps, decim, phase, out, out_mu):
    """Advance ``state`` (4,) in place over segments of constant inputs.

    Returns (samples written, steps done, new phase, status); status 0 ok,
    1 non-finite or blown-up state (the state is left at the last good step).
    A sample is written after every ``decim``-th step (global count, ``phase``
    carries the count across calls); ``out`` (n, 4) and ``out_mu`` (n,).
    """
    x, y, xd, yd = state[0], state[1], state[2], state[3]
    n_out, done = 0, 0
    cap = out.shape[0]
    for s in range(seg_v.shape[0]):
        k = _coeffs(pv, seg_v[s], seg_f[s])
        for _ in range(seg_steps[s]):
            nx, ny, nxd, nyd = _rk4_step(k, dt, x, y, xd, yd)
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
                  np.zeros(1, dtype=np.int64), 1, 0, np.empty((1, 4)), np.empty(1))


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
@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _lane(lane_k, i, signed):
    """The :func:`_coeffs` tuple of lane ``i`` from the per-lane constants ``lane_k`` (18, L)."""
    return (lane_k[0, i], lane_k[1, i], lane_k[2, i], lane_k[3, i], lane_k[4, i], lane_k[5, i],
            lane_k[6, i], lane_k[7, i], lane_k[8, i], lane_k[9, i], lane_k[10, i], lane_k[11, i],
            lane_k[12, i], lane_k[13, i], lane_k[14, i], lane_k[15, i], lane_k[16, i], signed,
            lane_k[17, i])


@numba.njit(cache=True, fastmath=_FASTMATH)
def _bank_replay(s, s0, lane_k, hs, ns, n_modes, signed):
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
            nx, ny, nxd, nyd = _rk4_step(k, h, x, y, xd, yd)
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


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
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


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
def _rk4_bank_run(lanes, inputs, out, out_mu, signed):
    """Body of the bank kernels (``signed`` is a constant in each of them).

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
                                             s[0, i], s[1, i], s[2, i], s[3, i])
                s[0, i], s[1, i], s[2, i], s[3, i] = nx, ny, nxd, nyd
                flag += 0.0 if abs(nx) + abs(ny) + abs(nxd) + abs(nyd) < _BLOWUP else 1.0
        if flag != 0.0:
            mode = _bank_replay(s, s0, lane_k, hs, ns, n_modes, signed)
            if mode >= 0:
                return n_out, smp, 1, mode
        if n_out < cap:
            for i in range(n_modes):
                x, y, xd, yd = s[0, i], s[1, i], s[2, i], s[3, i]
                out[n_out, i, 0], out[n_out, i, 1], out[n_out, i, 2], out[n_out, i, 3] = x, y, xd, yd
                out_mu[n_out, i] = _accel(_lane(lane_k, i, signed), x, y, xd, yd)[2]
            n_out += 1
    return n_out, n_samples, 0, -1


@numba.njit(cache=True, fastmath=_FASTMATH)
def _rk4_bank_paper(s, s0, lane_k, pvs, hs, ns, v, force, n_samples, out, out_mu):
    """Bank kernel for the 'paper' friction law (no tanh: the lane loop vectorises)."""
    return _rk4_bank_run((s, s0, lane_k, pvs, hs, ns), (v, force, n_samples), out, out_mu, False)


@numba.njit(cache=True, fastmath=_FASTMATH)
def _rk4_bank_signed(s, s0, lane_k, pvs, hs, ns, v, force, n_samples, out, out_mu):
    """Bank kernel for the 'signed' friction law (libm tanh per lane: not vectorised)."""
    return _rk4_bank_run((s, s0, lane_k, pvs, hs, ns), (v, force, n_samples), out, out_mu, True)


def bank_kernel(law):
    """The bank kernel of a friction law.

    Parameters
    ----------
    law : FrictionLaw or str

    Returns
    -------
    callable
        ``kernel(s, s0, lane_k, pvs, hs, ns, v, force, n_samples, out, out_mu)
        -> (samples written, samples done, status, mode)``: lanes' states ``s`` (4, L)
        advanced in place, scratch ``s0`` (4, L) and ``lane_k`` (:data:`LANE_CONSTANTS`, L),
        parameter vectors ``pvs`` (L, 14), per lane ``hs`` (L,) steps [s] and ``ns`` (L,)
        steps per output sample (0: a padding lane), inputs v [m/s] and F [N],
        ``n_samples`` output samples into ``out`` (m, n_modes, 4) and ``out_mu``
        (m, n_modes); status 1 and ``mode`` the first mode that diverged.
    """
    return _rk4_bank_signed if FrictionLaw(law) is FrictionLaw.SIGNED else _rk4_bank_paper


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
        ns = np.zeros(n, dtype=np.int64)
        bank_kernel(law)(np.zeros((4, n)), np.empty((4, n)), np.empty((LANE_CONSTANTS, n)),
                         np.ones((n, 14)), np.zeros(n), ns, 0.0, 0.0, 0,
                         np.empty((1, 2, 4)), np.empty((1, 2)))
