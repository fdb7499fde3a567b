"""The production linearisation: compiled linearised risk assessment of one mode, of a bank
and of many (parameter set, operating point) pairs, critical speeds and Hopf points.

Every production caller linearises here: the node's risk monitor and the noise matrix
(:class:`BankLinearisation`), the Monte-Carlo study (:func:`assess_grid`, :func:`hopf_points`)
and the speed sweeps and stability boundaries of :mod:`brake_squeal.analysis` and the CLI
(:func:`operating_point`, :func:`critical_speed`, :func:`hopf_point`). The LAPACK and Brent
versions (:func:`brake_squeal.stability.operating_point`,
:func:`~brake_squeal.stability.operating_points`,
:func:`~brake_squeal.stability.critical_speed_exact`,
:func:`brake_squeal.cea.hopf_point_numerical`) are the reference these are tested against.

Owns: :func:`operating_point`, :func:`critical_speed` and :func:`hopf_point` (one mode),
:func:`assess_grid` (max Re(lambda) and its frequency of the steady-sliding
linearisation, :func:`brake_squeal.stability.operating_point`, for every row of a
parameter matrix at every operating point), :func:`hopf_points` (the Hopf point of
:func:`brake_squeal.cea.hopf_point` ``(p, 0, 5)`` of every row), the parameter matrix
helpers :func:`param_matrix` and :func:`set_column`, :func:`check_values` (ranges of
sampled parameters), and :class:`BankLinearisation` (every mode's full operating point,
all four eigenvalues, at one operating point: the node's risk monitor).
May import: ``cea``, ``convergence`` (EPS), ``friction``, ``model``, ``params``, ``stability`` (OperatingPoint),
``transient_kernels`` (the kernels' parameter-vector format), numpy, numba; no ROS, no MCAP.

Method
------
The Jacobian of steady sliding (paper Eq. 7 linearised, plus the friction-slope
term; :func:`brake_squeal.stability.jacobian`) is ``[[0, I], [-Kh, -Ch]]`` with the
2x2 blocks ``Kh = M^-1 K(mu)`` and ``Ch = M^-1 C(mu) + M^-1 (dK/dmu x_s) dmu/dX'``.
Its eigenvalues are the roots of the quartic

``det(lambda^2 I + lambda Ch + Kh) = lambda^4 + a3 lambda^3 + a2 lambda^2 + a1 lambda + a0``,

with ``a3 = tr Ch``, ``a2 = tr Kh + det Ch``,
``a1 = Ch00 Kh11 + Ch11 Kh00 - Ch01 Kh10 - Ch10 Kh01``, ``a0 = det Kh``. The roots
are found by the Aberth-Ehrlich iteration (all four at once, cubic convergence)
on the quartic scaled to unit root size (``lambda = w z``, ``w = |a0|^(1/4)``),
started from the closed-form roots of the undamped biquadratic
``z^4 + b2 z^2 + b0``. The coefficients are real, so the roots come as two
conjugate pairs: the iteration runs on one root of each pair (half the work);
a root that nears the real axis (an overdamped mode) switches to all four. The growth rate is ``w max Re z``; its frequency
``w |Im z| / 2 pi``.

Accuracy: against LAPACK's ``eigvals`` of the 4x4 Jacobian (the per-point path),
growth rates agree to ~1e-9 1/s at simple eigenvalues and to ~sqrt(eps) of the
frequency (~1e-4 1/s at 7 kHz) at an exact coalescence, where the eigenvalues
themselves are that ill-conditioned for either method (``tests/test_assessment.py``).
A pair whose iteration does not converge (never seen) gets NaN, as a non-finite
assessment does in the node (WARN, not squeal).

Cost: ~0.2-0.4 us per assessment on one core (``scripts/bench --only study``),
against ~25-35 us for :func:`~brake_squeal.stability.operating_point`.
"""

import math

import numba
import numpy as np

from brake_squeal import model
from brake_squeal.convergence import EPS
from brake_squeal.cea import RE_TOL, HopfMethod, HopfPoint, hopf_point_closed_form
from brake_squeal.friction import check_inputs
from brake_squeal.params import PARAM_SPECS
from brake_squeal.stability import DEFAULT_GROWTH_THRESHOLD, OperatingPoint
from brake_squeal.transient_kernels import PARAM_VECTOR_COLUMNS, param_vector

__all__ = ["assess_grid", "hopf_points", "hopf_point", "operating_point", "critical_speed",
           "BankLinearisation", "param_matrix", "set_column", "check_values",
           "HOPF_MU_MAX", "SCATTER_FIELDS"]

#: Upper end of the Hopf-point search [-] (as the node's ``cea.hopf_point(p, 0.0, 5.0)``).
HOPF_MU_MAX = 5.0
#: Model parameters a parameter matrix carries (those :func:`set_column` can set).
SCATTER_FIELDS = tuple(k for k in PARAM_VECTOR_COLUMNS)
_MAX_ITER = 80
#: Aberth steps (roots scaled to ~1) below this: one more step, then done (cubic
#: convergence: that step lands at the rounding floor).
_TOL = 1e-9
#: Backward error (|p(z)| over the sum of |coefficient| |z|^k, :func:`_backward_ok`) at
#: which a root is accepted when the step test has not fired within ``_MAX_ITER``: the
#: polynomial's own rounding is ~5 EPS there (Horner, four multiply-adds), so 256 EPS
#: (5.7e-14) is a root of the quartic to its coefficients' rounding. The step test alone
#: reads the iteration's progress, and that stalls at the rounding floor differently on
#: different CPUs (FMA contraction, another numba target) near a double root.
_BACKWARD_TOL = 256.0 * EPS
#: Imaginary parts (scaled) below this leave the conjugate-pair iteration for the full one.
_MIN_IMAG = 1e-4
_TWO_PI = 2.0 * math.pi


def param_matrix(modes):
    """Parameter vectors of the compiled kernels, one row per parameter set.

    Parameters
    ----------
    modes : sequence of ModelParams, length n

    Returns
    -------
    ndarray, shape (n, 14)
        Rows of :func:`brake_squeal.transient.param_vector`.
    """
    return np.stack([param_vector(p) for p in modes])


def set_column(pv, name, values):
    """Set model parameter ``name`` of every row of a parameter matrix, in place.

    Parameters
    ----------
    pv : ndarray, shape (n, 14)
    name : str
        One of :data:`SCATTER_FIELDS` (``theta`` sets its tangent and cosine columns).
    values : float or ndarray, shape (n,)
        SI units of the parameter.

    Returns
    -------
    ndarray
        ``pv``.
    """
    cols = PARAM_VECTOR_COLUMNS[name]
    values = np.asarray(values, dtype=float)
    if name == "theta":
        pv[:, cols[0]] = np.tan(values)
        pv[:, cols[1]] = np.cos(values)
    else:
        pv[:, cols[0]] = values
    return pv


def check_values(name, values):
    """Mask of the values that satisfy model parameter ``name``'s range (its ParamSpec).

    Parameters
    ----------
    name : str
    values : ndarray, shape (n,)

    Returns
    -------
    ndarray of bool, shape (n,)
        True where the value is finite and in range.
    """
    spec = PARAM_SPECS[name]
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    if spec.low is not None:
        ok &= (v > spec.low) if spec.low_open else (v >= spec.low)
    if spec.high is not None:
        ok &= (v < spec.high) if spec.high_open else (v <= spec.high)
    return ok


# --------------------------------------------------------------------------- kernels
@numba.njit(cache=True, inline="always")
def _inv(z):
    """1 / z as conj(z) / |z|^2 (the scaled roots are of order 1: no overflow)."""
    r = 1.0 / (z.real * z.real + z.imag * z.imag)
    return complex(z.real * r, -z.imag * r)


@numba.njit(cache=True, inline="always")
def _newton(zk, b3, b2, b1, b0):
    """p(zk) / p'(zk) of the scaled quartic (0 at an exact root)."""
    p = (((zk + b3) * zk + b2) * zk + b1) * zk + b0
    if p == 0.0:
        return 0j
    return p * _inv(((4.0 * zk + 3.0 * b3) * zk + 2.0 * b2) * zk + b1)


@numba.njit(cache=True, inline="always")
def _aberth(zk, a, b, c, b3, b2, b1, b0):
    """Aberth-Ehrlich correction of root estimate ``zk`` given the other three ``a, b, c``."""
    ratio = _newton(zk, b3, b2, b1, b0)
    return ratio * _inv(1.0 - ratio * (_inv(zk - a) + _inv(zk - b) + _inv(zk - c)))


@numba.njit(cache=True, inline="always")
def _backward_ok(zk, b3, b2, b1, b0):
    """Whether ``zk`` is a root of the scaled quartic to its rounding: ``|p(zk)|`` at most
    ``_BACKWARD_TOL`` times ``|zk|^4 + |b3| |zk|^3 + |b2| |zk|^2 + |b1| |zk| + |b0|``."""
    p = (((zk + b3) * zk + b2) * zk + b1) * zk + b0
    a = abs(zk)
    scale = (((a + abs(b3)) * a + abs(b2)) * a + abs(b1)) * a + abs(b0)
    return abs(p) <= _BACKWARD_TOL * scale


@numba.njit(cache=True, inline="always")
def _big(s):
    return max(abs(s.real), abs(s.imag))


@numba.njit(cache=True)
def _roots_pairs(u, v, b3, b2, b1, b0, max_iter=_MAX_ITER):
    """Two complex-conjugate pairs (u, conj u), (v, conj v): Aberth on u and v only (the
    quartic's coefficients are real). Returns (u, v, converged): converged when the step
    test fired, or at the end of the budget when both are roots to rounding
    (:func:`_backward_ok`); not when an imaginary part collapses (real roots)."""
    last = False
    for _ in range(max_iter):
        su = _aberth(u, u.conjugate(), v, v.conjugate(), b3, b2, b1, b0)
        u -= su
        sv = _aberth(v, v.conjugate(), u, u.conjugate(), b3, b2, b1, b0)
        v -= sv
        if last:
            return u, v, True
        if max(_big(su), _big(sv)) <= _TOL:
            last = True
        if not (u.imag > _MIN_IMAG and v.imag > _MIN_IMAG):
            return u, v, False
    # the step test did not fire: accepted by the residual
    return u, v, _backward_ok(u, b3, b2, b1, b0) and _backward_ok(v, b3, b2, b1, b0)


@numba.njit(cache=True)
def _roots_four(z0, z1, z2, z3, b3, b2, b1, b0, max_iter=_MAX_ITER):
    """All four roots by Aberth (any configuration, e.g. real roots of an overdamped mode).
    Returns (z0, z1, z2, z3, converged): the step test fired, or all four are roots to
    rounding at the end of the budget."""
    last = False
    for _ in range(max_iter):
        s0 = _aberth(z0, z1, z2, z3, b3, b2, b1, b0)
        z0 -= s0
        s1 = _aberth(z1, z0, z2, z3, b3, b2, b1, b0)
        z1 -= s1
        s2 = _aberth(z2, z0, z1, z3, b3, b2, b1, b0)
        z2 -= s2
        s3 = _aberth(z3, z0, z1, z2, b3, b2, b1, b0)
        z3 -= s3
        if last:
            return z0, z1, z2, z3, True
        if max(max(_big(s0), _big(s1)), max(_big(s2), _big(s3))) <= _TOL:
            last = True
    # the step test did not fire: accepted by the residual
    ok = (_backward_ok(z0, b3, b2, b1, b0) and _backward_ok(z1, b3, b2, b1, b0)
          and _backward_ok(z2, b3, b2, b1, b0) and _backward_ok(z3, b3, b2, b1, b0))
    return z0, z1, z2, z3, ok


@numba.njit(cache=True)
def _quartic_roots(a3, a2, a1, a0):
    """The four roots of ``l^4 + a3 l^3 + a2 l^2 + a1 l + a0`` (real coefficients), scaled:
    ``(w, z0, z1, z2, z3, converged)`` with the roots ``w * z_k``. Two conjugate pairs come
    as ``(u, conj u, v, conj v)``."""
    w = math.sqrt(math.sqrt(abs(a0))) if a0 != 0.0 else math.sqrt(abs(a2)) + abs(a3) + 1.0
    if not (w > 0.0 and math.isfinite(w)):
        return math.nan, 0j, 0j, 0j, 0j, False
    b3, b2, b1, b0 = a3 / w, a2 / (w * w), a1 / (w * w * w), a0 / (w * w * w * w)
    # start: the undamped biquadratic z^4 + b2 z^2 + b0 (s = z^2), nudged apart so that
    # equal starting points (an exact coalescence) do not stall the iteration
    d = complex(b2 * b2 - 4.0 * b0, 0.0) ** 0.5
    r1 = (0.5 * (-b2 + d)) ** 0.5
    r2 = (0.5 * (-b2 - d)) ** 0.5
    # the upper half-plane representative of each pair (flutter: r1 = a + iw, r2 = a - iw)
    u = (r1 if r1.imag >= 0.0 else -r1) + complex(1e-3, 1e-3)
    v = (r2 if r2.imag >= 0.0 else -r2) + complex(-1e-3, -5e-4)
    ok = False
    if u.imag > _MIN_IMAG and v.imag > _MIN_IMAG:
        u, v, ok = _roots_pairs(u, v, b3, b2, b1, b0)
    if ok and u.imag > _MIN_IMAG and v.imag > _MIN_IMAG:
        return w, u, u.conjugate(), v, v.conjugate(), True
    z0, z1, z2, z3, ok = _roots_four(r1 + complex(1e-3, 2e-3), -r1 + complex(-2e-3, 1e-3),
                                     r2 + complex(1.5e-3, -1e-3), -r2 + complex(-1e-3, -1.5e-3),
                                     b3, b2, b1, b0)
    return w, z0, z1, z2, z3, ok


@numba.njit(cache=True)
def _quartic_top(a3, a2, a1, a0):
    """(max real part, |imag part| of that root, converged) of the roots of
    ``l^4 + a3 l^3 + a2 l^2 + a1 l + a0``."""
    w, z0, z1, z2, z3, ok = _quartic_roots(a3, a2, a1, a0)
    top = z0
    if z1.real > top.real:
        top = z1
    if z2.real > top.real:
        top = z2
    if z3.real > top.real:
        top = z3
    if not ok or not (math.isfinite(top.real) and math.isfinite(top.imag)):
        return math.nan, math.nan, False
    return w * top.real, w * abs(top.imag), True


@numba.njit(cache=True)
def _quartic(m1, m2, k1, k2, t, c1, c2, mu, sx):
    """Coefficients ``(a3, a2, a1, a0)`` of the characteristic quartic of the Jacobian of
    steady sliding at friction coefficient ``mu`` with the slope term ``sx`` =
    (dK/dmu x_s)_0 dmu/dX' added to the X' damping (0: the plain CEA state matrix)."""
    kk00 = k1 * (t * t - mu * t) + k2 * (1.0 + mu * t)
    kk01 = k1 * (mu - t)
    kk10 = -k1 * t
    kk11 = k1
    cc00 = c1 * (t * t - mu * t) + c2 * (1.0 + mu * t)
    cc01 = c1 * (mu - t)
    cc10 = -c1 * t
    cc11 = c1
    i0 = 1.0 / (m2 * (t * t + 1.0))
    i1 = 1.0 / m1
    kh00, kh01, kh10, kh11 = i0 * kk00, i0 * kk01, i1 * kk10, i1 * kk11
    ch00, ch01, ch10, ch11 = i0 * cc00 + i0 * sx, i0 * cc01, i1 * cc10, i1 * cc11
    a3 = ch00 + ch11
    a2 = kh00 + kh11 + (ch00 * ch11 - ch01 * ch10)
    a1 = ch00 * kh11 + ch11 * kh00 - ch01 * kh10 - ch10 * kh01
    a0 = kh00 * kh11 - kh01 * kh10
    return a3, a2, a1, a0


@numba.njit(cache=True)
def _growth(m1, m2, k1, k2, t, c1, c2, mu, sx):
    """Top eigenvalue (growth [1/s], frequency [Hz], converged) of the Jacobian of
    :func:`_quartic`."""
    a3, a2, a1, a0 = _quartic(m1, m2, k1, k2, t, c1, c2, mu, sx)
    g, im, ok = _quartic_top(a3, a2, a1, a0)
    return g, im / _TWO_PI, ok


@numba.njit(cache=True)
def _steady(pv, v, force):
    """(mu, quartic coefficients a3, a2, a1, a0) of one parameter vector at (v [m/s], F [N]):
    friction coefficient of steady sliding (X' = 0) and its linearisation."""
    m1, m2, k1, k2, t, c = pv[0], pv[1], pv[2], pv[3], pv[4], pv[5]
    c1, c2, mu_s, mu_k, v_reg, v_stop, f_contact = pv[6], pv[7], pv[8], pv[9], pv[10], pv[11], pv[12]
    signed = pv[13] == 1.0
    fade = min(1.0, abs(v) / v_stop) * min(1.0, max(force, 0.0) / f_contact)
    mag = max(mu_s - mu_k * abs(v), 0.0)
    # friction_coefficient at X' = 0 and friction_slope (stability's conventions)
    if signed:
        th = math.tanh(v / v_reg)
        mu = mag * th * fade
        if mu_s - mu_k * abs(v) <= 0.0:
            slope = 0.0
        else:
            sg = 0.0 if v == 0.0 else (1.0 if v > 0.0 else -1.0)
            dg = -mu_k * sg * th + (mu_s - mu_k * abs(v)) * (1.0 - th * th) / v_reg
            slope = -dg / c * fade
    else:
        mu = mag * (-1.0 if v < 0.0 else 1.0) * fade
        if mu_s - mu_k * abs(v) <= 0.0 or v == 0.0:
            slope = 0.0
        else:
            slope = mu_k / c * fade
    # steady state x_s = K(mu)^-1 (0, -F)
    kk00 = k1 * (t * t - mu * t) + k2 * (1.0 + mu * t)
    kk01 = k1 * (mu - t)
    kk10 = -k1 * t
    kk11 = k1
    det = kk00 * kk11 - kk01 * kk10
    x0 = kk01 * force / det
    x1 = -kk00 * force / det
    dk_x = t * (k2 - k1) * x0 + k1 * x1
    a3, a2, a1, a0 = _quartic(m1, m2, k1, k2, t, c1, c2, mu, dk_x * slope)
    return mu, a3, a2, a1, a0


@numba.njit(cache=True)
def _assess_one(pv, v, force):
    """Growth [1/s] and frequency [Hz] of one parameter vector at (v [m/s], F [N])."""
    _mu, a3, a2, a1, a0 = _steady(pv, v, force)
    g, im, ok = _quartic_top(a3, a2, a1, a0)
    return g, im / _TWO_PI, ok


@numba.njit(cache=True)
def _linearise_rows(pv, v, force, mu, lam, growth, zeta, freq):
    """Every row at one operating point: mu (n,), the four eigenvalues (n, 4), the growth
    rate max Re (n,) [1/s], the smallest damping ratio (Eq. 14) (n,) and the top
    eigenvalue's frequency (n,) [Hz] (NaN where the iteration did not converge)."""
    for i in range(pv.shape[0]):
        m, a3, a2, a1, a0 = _steady(pv[i], v, force)
        w, z0, z1, z2, z3, ok = _quartic_roots(a3, a2, a1, a0)
        mu[i] = m
        if not ok:
            lam[i, :] = complex(math.nan, math.nan)
            growth[i] = zeta[i] = freq[i] = math.nan
            continue
        lam[i, 0], lam[i, 1], lam[i, 2], lam[i, 3] = w * z0, w * z1, w * z2, w * z3
        top, zmin = 0, math.inf
        for k in range(4):
            lk = lam[i, k]
            if lk.real > lam[i, top].real:
                top = k
            mag = abs(lk)
            zk = -lk.real / mag if mag > 0.0 else 0.0
            if zk < zmin:
                zmin = zk
        growth[i] = lam[i, top].real
        zeta[i] = zmin
        freq[i] = abs(lam[i, top].imag) / _TWO_PI


@numba.njit(cache=True)
def _critical_one(pv, force, threshold, v_lo, v_max, n_grid, xtol):
    """The highest speed on ``linspace(v_lo, v_max, n_grid)`` above which the growth rate of
    one row falls below ``threshold``, refined by bisection to ``xtol`` (as the reference
    :func:`brake_squeal.stability.critical_speed_exact`), and whether there is one; without
    a crossing ``v_max`` when the growth is above ``threshold`` at ``v_max`` (the node's
    fallback), else 0."""
    step = (v_max - v_lo) / (n_grid - 1)
    hi_v = v_max
    hi_g = _assess_one(pv, v_max, force)[0] - threshold
    top_g = hi_g
    for k in range(n_grid - 2, -1, -1):
        lo_v = v_lo + k * step
        lo_g = _assess_one(pv, lo_v, force)[0] - threshold
        if lo_g > 0.0 >= hi_g:
            a, b = lo_v, hi_v
            while b - a > xtol:
                mid = 0.5 * (a + b)
                if not a < mid < b:          # the bracket is one ulp wide: done
                    break
                if _assess_one(pv, mid, force)[0] - threshold > 0.0:
                    a = mid
                else:
                    b = mid
            return 0.5 * (a + b), True
        hi_v, hi_g = lo_v, lo_g
    return (v_max if top_g > 0.0 else 0.0), False


@numba.njit(cache=True)
def _critical_rows(pv, force, threshold, v_max, n_grid, xtol, out):
    for i in range(pv.shape[0]):
        out[i] = _critical_one(pv[i], force, threshold, max(pv[i, 11], 1e-3), v_max, n_grid, xtol)[0]


class BankLinearisation:
    """Compiled :func:`brake_squeal.stability.operating_points` of a fixed set of modes:
    every mode's linearisation at one operating point in one kernel call, with
    preallocated buffers (the node's risk monitor and the noise matrix use it). One mode
    costs ~5 us in a tight loop (LAPACK's path ~90 us); in the node, cold after a wake-up,
    ~70 us instead of 0.5-0.7 ms.

    The eigenvalues are the quartic's roots (module docstring), not LAPACK's: growth
    rates agree with :func:`~brake_squeal.stability.operating_point` to ~1e-9 1/s, the
    friction coefficient and the Hopf margin to rounding, the classification exactly
    (``tests/test_assessment.py``); eigenvalues come in conjugate pairs in no particular
    order.

    Parameters
    ----------
    modes : sequence of ModelParams, length n
        Sharing the friction law and fades (a bank's modes).
    hopfs : sequence of HopfPoint or None, length n
        Each mode's Hopf point (``cea.hopf_point(p, 0, 5)``): the Hopf margin.
    """

    def __init__(self, modes, hopfs):
        self.pv = param_matrix(modes)
        n = self.pv.shape[0]
        self._hopf_mu = [math.nan if h is None else float(h.mu) for h in hopfs]
        if len(self._hopf_mu) != n:
            raise ValueError(f"hopfs: {len(self._hopf_mu)} Hopf points for {n} modes")
        self._mu, self._growth, self._zeta, self._freq = (np.empty(n) for _ in range(4))
        self._lam = np.empty((n, 4), dtype=complex)

    def critical_speeds(self, force, threshold, v_max=20.0):
        """Every mode's critical speed at ``force``: where its growth rate crosses
        ``threshold`` [1/s] going down with speed (squeal below it), as
        :func:`brake_squeal.stability.critical_speed_exact` (the same 60-point grid from
        ``max(v_stop, 1e-3)``, then bisection to 1e-9 m/s instead of Brent's method: equal
        to ~1e-9 m/s), with the risk monitor's fallback when there is no crossing:
        ``v_max`` when the growth rate is above the threshold at ``v_max``, else 0.

        Parameters
        ----------
        force : float
            Brake force [N].
        threshold : float
            Growth rate [1/s] (the node's ``squeal_on``).
        v_max : float
            Upper end of the search [m/s].

        Returns
        -------
        ndarray, shape (n,)
            [m/s].
        """
        _v, force = check_inputs(1.0, force)
        out = np.empty(self.pv.shape[0])
        _critical_rows(self.pv, force, float(threshold), float(v_max), 60, 1e-9, out)
        return out

    def operating_points(self, v, force):
        """Every mode's :class:`~brake_squeal.stability.OperatingPoint` at ``(v, force)``.

        Parameters
        ----------
        v : float
            Disc sliding speed [m/s].
        force : float
            Brake force [N].

        Returns
        -------
        list of OperatingPoint, length n
            NaN growth, damping and frequency where the iteration did not converge
            (the classifier says WARN: cannot assess).

        Raises
        ------
        ValueError
            Non-finite or out-of-range inputs (:func:`brake_squeal.friction.check_inputs`).
        """
        v, force = check_inputs(v, force)
        _linearise_rows(self.pv, v, force, self._mu, self._lam, self._growth, self._zeta, self._freq)
        mu, g, z, f = (a.tolist() for a in (self._mu, self._growth, self._zeta, self._freq))
        lam, hm = self._lam.copy(), self._hopf_mu     # (each point's eigenvalues: a row of its own)
        return [OperatingPoint(speed=v, force=force, mu=mu[k], eigenvalues=lam[k],
                               max_real_part=g[k], min_damping_ratio=z[k], freq_hz=f[k],
                               hopf_margin=hm[k] - abs(mu[k]))
                for k in range(len(mu))]


@numba.njit(cache=True)
def _assess_grid(pv, speeds, forces, growth, freq):
    for i in range(pv.shape[0]):
        for j in range(speeds.shape[0]):
            g, f, ok = _assess_one(pv[i], speeds[j], forces[j])
            growth[i, j] = g
            freq[i, j] = f


@numba.njit(cache=True)
def _assess_grid_mu(pv, speeds, forces, mu_s, growth, freq):
    row = np.empty(pv.shape[1])
    for i in range(pv.shape[0]):
        row[:] = pv[i]
        for j in range(speeds.shape[0]):
            row[8] = mu_s[i, j]
            g, f, ok = _assess_one(row, speeds[j], forces[j])
            growth[i, j] = g
            freq[i, j] = f


def assess_grid(pv, speeds, forces, mu_s=None):
    """Growth rate and frequency of the least stable mode for every row at every operating point.

    The batched form of :func:`brake_squeal.stability.operating_point`'s
    ``max_real_part`` and ``freq_hz`` (see the module docstring for the method and
    its accuracy); one compiled call, one core.

    Parameters
    ----------
    pv : ndarray, shape (n, 14)
        Parameter matrix (:func:`param_matrix`).
    speeds : array_like, shape (m,)
        Disc sliding speeds [m/s].
    forces : array_like, shape (m,)
        Brake forces [N], paired with ``speeds``.
    mu_s : ndarray, shape (n, m), optional
        Static friction coefficient of every (row, operating point) pair, in place of
        the rows' ``mu_s`` (a temperature table: each operating point at its temperature).

    Returns
    -------
    growth : ndarray, shape (n, m)
        max Re(lambda) [1/s]; NaN where the iteration did not converge.
    freq_hz : ndarray, shape (n, m)
        Frequency of that eigenvalue [Hz].
    """
    pv = np.ascontiguousarray(pv, dtype=float)
    speeds = np.ascontiguousarray(np.atleast_1d(speeds), dtype=float)
    forces = np.ascontiguousarray(np.broadcast_to(np.asarray(forces, dtype=float), speeds.shape))
    growth = np.empty((pv.shape[0], speeds.size))
    freq = np.empty_like(growth)
    if mu_s is None:
        _assess_grid(pv, speeds, forces, growth, freq)
    else:
        mu_s = np.ascontiguousarray(np.broadcast_to(np.asarray(mu_s, dtype=float), growth.shape))
        _assess_grid_mu(pv, speeds, forces, mu_s, growth, freq)
    return growth, freq


# --------------------------------------------------------------------------- Hopf points
@numba.njit(cache=True)
def _cea_growth(pv, mu):
    """max Re(lambda) of the CEA state matrix (no slope term) at ``mu``."""
    return _growth(pv[0], pv[1], pv[2], pv[3], pv[4], pv[6], pv[7], mu, 0.0)[0]


@numba.njit(cache=True)
def _hopf_closed(pv, mu_max):
    """:func:`brake_squeal.cea.hopf_point_closed_form` ``(p, 0, mu_max)``'s mu (NaN: none)."""
    m1, m2, k1p, k2p, t = pv[0], pv[1], pv[2], pv[3], pv[4]
    ma, mb = m2 * (1.0 + t * t), m1
    k1, k2 = 1.0, k2p / k1p
    a0, a1 = k1 * t * t + k2, t * (k2 - k1)
    b0, b1 = ma * k1 + mb * a0, mb * a1
    c0, c1 = a0 * k1 - k1 * k1 * t * t, a1 * k1 + k1 * k1 * t
    d2, d1, d0 = b1 * b1, 2.0 * b0 * b1 - 4.0 * ma * mb * c1, b0 * b0 - 4.0 * ma * mb * c0
    if d0 < 0.0:                       # disc(0) < 0: unstable already at mu = 0
        return math.nan
    r1, r2, nr = math.nan, math.nan, 0
    if d2 == 0.0:
        if d1 != 0.0:
            r1, nr = -d0 / d1, 1
    else:
        q = d1 * d1 - 4.0 * d2 * d0
        if q >= 0.0:
            sq = math.sqrt(q)
            qq = -0.5 * (d1 + math.copysign(sq, d1))
            r1, nr = qq / d2, 1
            if qq != 0.0:
                r2, nr = d0 / qq, 2
    if nr == 2 and r2 < r1:
        r1, r2 = r2, r1
    for k in range(nr):
        r = r1 if k == 0 else r2
        if 0.0 <= r <= mu_max:
            slope = 2.0 * d2 * r + d1
            m = min(r + 1e-9, mu_max)
            if slope < 0.0 or (d2 * m + d1) * m + d0 < 0.0:
                return r
    return math.nan


@numba.njit(cache=True)
def _hopf_numerical(pv, mu_max, n_grid, xtol):
    """:func:`brake_squeal.cea.hopf_point_numerical` ``(p, 0, mu_max)``'s mu by grid scan and
    bisection to ``xtol`` (NaN: none)."""
    prev_mu = 0.0
    if _cea_growth(pv, 0.0) - RE_TOL > 0.0:
        return math.nan
    for i in range(1, n_grid):
        mu = mu_max * i / (n_grid - 1)
        if _cea_growth(pv, mu) - RE_TOL > 0.0:
            lo, hi = prev_mu, mu
            while hi - lo > xtol:
                mid = 0.5 * (lo + hi)
                if not lo < mid < hi:        # the bracket is one ulp wide: done
                    break
                if _cea_growth(pv, mid) - RE_TOL > 0.0:
                    hi = mid
                else:
                    lo = mid
            return 0.5 * (lo + hi)
        prev_mu = mu
    return math.nan


@numba.njit(cache=True)
def _hopf_rows(pv, mu_max, out):
    for i in range(pv.shape[0]):
        if pv[i, 6] == 0.0 and pv[i, 7] == 0.0:
            out[i] = _hopf_closed(pv[i], mu_max)
        else:
            out[i] = _hopf_numerical(pv[i], mu_max, 101, 1e-12)


def hopf_points(pv, mu_max=HOPF_MU_MAX):
    """Hopf point mu0 of every row (as ``cea.hopf_point(p, 0, mu_max)``).

    Undamped rows use the closed form (the same arithmetic as
    :func:`~brake_squeal.cea.hopf_point_closed_form`, equal bit for bit); damped rows
    the first crossing of max Re(lambda) above :data:`~brake_squeal.cea.RE_TOL` on a
    101-point grid, refined by bisection to 1e-12 (Brent's method to 1e-14 in
    :func:`~brake_squeal.cea.hopf_point_numerical`).

    Parameters
    ----------
    pv : ndarray, shape (n, 14)
    mu_max : float
        Upper end of the search [-].

    Returns
    -------
    ndarray, shape (n,)
        mu0 [-]; NaN where there is none in ``[0, mu_max]``.
    """
    pv = np.ascontiguousarray(pv, dtype=float)
    out = np.empty(pv.shape[0])
    _hopf_rows(pv, float(mu_max), out)
    return out


# --------------------------------------------------------------------------- one mode
def hopf_point(p, mu_max=HOPF_MU_MAX):
    """The production Hopf point of one mode (as ``cea.hopf_point(p, 0, mu_max)``).

    Undamped: :func:`~brake_squeal.cea.hopf_point_closed_form` itself. Damped: the compiled
    grid scan and bisection of :func:`hopf_points` (within ~1e-12 of the reference
    :func:`~brake_squeal.cea.hopf_point_numerical`), its frequency that of the least stable
    CEA eigenvalue just above mu0.

    Parameters
    ----------
    p : ModelParams
    mu_max : float
        Upper end of the search [-].

    Returns
    -------
    HopfPoint or None
        None when ``[0, mu_max]`` holds no Hopf point.
    """
    if p.undamped:
        return hopf_point_closed_form(p, 0.0, mu_max)
    mu = float(hopf_points(param_matrix([p]), mu_max)[0])
    if not math.isfinite(mu):
        return None
    lam = model.eigenvalues(p, mu + 1e-12)
    return HopfPoint(mu=mu, freq_hz=float(model.frequencies_hz(lam[np.argmax(lam.real)])),
                     method=HopfMethod.NUMERICAL)


def operating_point(p, v, force=None, hopf=None):
    """The production linearisation of one mode at ``(v, force)``: :class:`BankLinearisation`
    of that mode alone (the reference is :func:`brake_squeal.stability.operating_point`).

    Parameters
    ----------
    p, v, force
        The mode (ModelParams), disc sliding speed [m/s] and brake force [N] (default
        ``p.F_brake``), as the reference takes them.
    hopf : HopfPoint, optional
        Its Hopf point (default :func:`hopf_point`): the Hopf margin.

    Returns
    -------
    OperatingPoint
        Eigenvalues, shape (4,), in conjugate pairs in no particular order.
    """
    hopf = hopf_point(p) if hopf is None else hopf
    return BankLinearisation([p], [hopf]).operating_points(v, p.F_brake if force is None else force)[0]


def critical_speed(p, force=None, threshold=DEFAULT_GROWTH_THRESHOLD, v_max=20.0):
    """The production critical speed of one mode: where its linearised growth rate crosses
    ``threshold`` going down with speed (the 60-point grid from ``max(v_stop, 1e-3)`` and
    bisection to 1e-9 m/s of :meth:`BankLinearisation.critical_speeds`; the reference is
    :func:`brake_squeal.stability.critical_speed_exact`, Brent's method: equal to ~1e-9 m/s).

    Parameters
    ----------
    p, force, threshold, v_max
        The mode (ModelParams), brake force [N] (default ``p.F_brake``), the growth rate
        [1/s] and the upper end of the search [m/s], as the reference takes them.

    Returns
    -------
    float or None
        [m/s]; None when the growth rate does not cross ``threshold`` in the range.
    """
    _v, force = check_inputs(1.0, p.F_brake if force is None else force)
    pv = param_matrix([p])[0]
    v, found = _critical_one(pv, force, float(threshold), max(p.v_stop, 1e-3), float(v_max), 60, 1e-9)
    return float(v) if found else None
