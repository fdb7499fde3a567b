"""Stability of steady sliding with velocity-dependent friction (paper Sec. 4): the reference.

Owns: the steady state and its Jacobian (:func:`steady_state`, :func:`jacobian`), the
reference linearisation (:func:`operating_point`, :func:`operating_points`: LAPACK
``eigvals`` of the 4x4 Jacobian), the reference critical speed
(:func:`critical_speed_exact`: Brent's method), :class:`OperatingPoint`, the coupling onset
(:func:`coupling_critical_speed`), the grid interpolation :func:`critical_speed` and
:func:`beat_period_s`. Production code linearises with the compiled
:mod:`brake_squeal.assessment` (the node, the noise matrix, the study, the sweeps); the
LAPACK and Brent versions here are its reference and the tests' oracle.
May import: ``cea``, ``convergence``, ``friction``, ``model``; no ROS, no MCAP.

Steady sliding at disc speed v and brake force F is the static equilibrium
``x_s = K(mu_s(v))^-1 F`` with ``X' = 0``, where ``mu_s(v)`` is the friction
coefficient at zero torsional velocity. Linearising the nonlinear model about
it adds, besides the mode coupling of K(mu), the friction-slope term: mu
depends on X' through ``v_rel = v - X'/cos(theta)``, so

``d(M x'')/d X' += -(dK/dmu x_s) * d mu/d X'``,

which is about ``F mu_k (1 + tan^2) / ((1 + mu tan) cos)`` ~ 2.5 N s/m of
*negative* damping on X at F = 100 N: steady sliding is weakly unstable at
every speed even without coupling. Strong mode-coupling flutter (growth of
order 100 1/s at ~7.2 kHz) starts where mu(v) reaches the Hopf point mu0,
``v_c = (mu_s - mu0) / mu_k`` for the paper law. Because the slope term smooths
the coalescence, a critical speed needs a stated growth-rate threshold.

Backward applications (v < 0): mu is the effective, signed coefficient of
:func:`~brake_squeal.friction.friction_coefficient` (``sign(v) mu(|v_rel|)`` for
the paper law), so K(mu) is evaluated at mu < 0. Its coupling terms
``K01 = k1 (mu - tan theta)`` and ``K10 = -k1 tan theta`` then have the same sign
and the modes cannot coalesce (theta > 0): only the slope term remains
(~1.06 1/s at F = 100 N). The critical-speed searches cover v > 0.
"""

import math
from dataclasses import dataclass

import numpy as np
from brake_squeal import cea, convergence, model
from brake_squeal.friction import check_inputs, contact_factor, friction_coefficient, friction_slope

__all__ = [
    "DEFAULT_GROWTH_THRESHOLD",
    "OperatingPoint",
    "steady_state",
    "jacobian",
    "operating_point",
    "operating_points",
    "coupling_critical_speed",
    "critical_speed",
    "critical_speed_exact",
    "beat_period_s",
]

#: Growth-rate threshold [1/s] separating mode-coupling flutter from the weak
#: negative damping of the friction slope (~2-4 1/s at F = 100 N for the
#: published parameters); it puts the critical speed at ~3.1 m/s.
DEFAULT_GROWTH_THRESHOLD = 6.0


@dataclass(frozen=True)
class OperatingPoint:
    """Linear stability of steady sliding at one operating point.

    Attributes
    ----------
    speed : float
        Disc sliding speed v [m/s].
    force : float
        Brake force [N].
    mu : float
        Effective friction coefficient of steady sliding [-] (negative for a
        backward application with the paper law).
    eigenvalues : ndarray of complex, shape (4,)
        Of the Jacobian [1/s].
    max_real_part : float
        Growth rate of the least stable mode [1/s].
    min_damping_ratio : float
        Smallest damping ratio (Eq. 14) [-].
    freq_hz : float
        Frequency of the least stable mode [Hz].
    hopf_margin : float
        ``mu0 - |mu|`` [-] (positive: below the Hopf point); NaN if no Hopf point.
        Measured against the forward Hopf point: for v < 0 it can be negative
        without coalescence (there is none for mu < 0 when theta > 0).
    """

    speed: float
    force: float
    mu: float
    eigenvalues: np.ndarray
    max_real_part: float
    min_damping_ratio: float
    freq_hz: float
    hopf_margin: float


def steady_state(p, v, force=None):
    """Steady-sliding state (X_s, Y_s, 0, 0) and its friction coefficient.

    Parameters
    ----------
    p : ModelParams
    v : float
        Disc sliding speed [m/s].
    force : float, optional
        Brake force [N] (default ``p.F_brake``).

    Returns
    -------
    (ndarray, float)
        State, shape (4,) [m, m, m/s, m/s], and mu [-].
    """
    force = p.F_brake if force is None else force
    mu = float(friction_coefficient(p, v, 0.0, force))
    x = np.linalg.solve(model.stiffness_matrix(p, mu), [0.0, -force])
    return np.array([x[0], x[1], 0.0, 0.0]), mu


def jacobian(p, v, force=None):
    """Jacobian of the nonlinear right-hand side at steady sliding.

    Parameters
    ----------
    p, v, force
        As :func:`steady_state`.

    Returns
    -------
    ndarray, shape (4, 4)
        ``d s'/d s`` at the steady state [1/s, 1/s^2].
    """
    force = p.F_brake if force is None else force
    return _jacobian_at(p, v, force, *steady_state(p, v, force))


def _jacobian_at(p, v, force, s, mu):
    """:func:`jacobian` at the steady state ``s`` (4,) with friction coefficient ``mu``."""
    a = model.state_matrix(p, mu)
    t = math.tan(p.theta)
    dk_x = np.array([t * (p.k2 - p.k1) * s[0] + p.k1 * s[1], 0.0])   # (dK/dmu) x_s
    minv = 1.0 / np.diag(model.mass_matrix(p))
    a[2:4, 2] -= minv * dk_x * friction_slope(p, v, force)
    return a


def operating_point(p, v, force=None, hopf=None):
    """Eigenvalue margins of steady sliding at (v, F): the reference (LAPACK ``eigvals``).

    Production code uses :func:`brake_squeal.assessment.operating_point` (compiled; growth
    rates equal to ~1e-9 1/s, ``tests/test_assessment.py``).

    Parameters
    ----------
    p, v, force
        As :func:`steady_state`.
    hopf : HopfPoint, optional
        Precomputed Hopf point of ``p`` (saves ~5 us undamped, ~5 ms damped).

    Returns
    -------
    OperatingPoint
    """
    v, force = check_inputs(v, p.F_brake if force is None else force)
    hopf = cea.hopf_point(p, 0.0, 5.0) if hopf is None else hopf
    s, mu = steady_state(p, v, force)
    lam = np.linalg.eigvals(_jacobian_at(p, v, force, s, mu))
    i = int(np.argmax(lam.real))
    return OperatingPoint(
        speed=v, force=force, mu=mu, eigenvalues=lam, max_real_part=float(lam.real[i]),
        min_damping_ratio=float(model.damping_ratios(lam).min()),
        freq_hz=float(model.frequencies_hz(lam[i])),
        hopf_margin=math.nan if hopf is None else hopf.mu - abs(mu))


def operating_points(modes, v, force=None, hopfs=None):
    """:func:`operating_point` of several modes sharing the friction law, in one pass: the
    reference of :class:`brake_squeal.assessment.BankLinearisation`.

    The steady states, Jacobians and eigenvalues of all modes are computed as stacked
    arrays (one ``solve`` and one ``eigvals`` call); each entry equals
    :func:`operating_point` of that mode alone bit for bit (the same element-wise
    arithmetic and the same LAPACK routines, matrix by matrix).

    Parameters
    ----------
    modes : sequence of ModelParams, length n
        The modes of a bank (shared friction law and fades).
    v : float
        Disc sliding speed [m/s].
    force : float, optional
        Brake force [N] (default the first mode's ``F_brake``).
    hopfs : sequence of HopfPoint or None, optional
        Precomputed Hopf points.

    Returns
    -------
    list of OperatingPoint
    """
    p0 = modes[0]
    v, force = check_inputs(v, p0.F_brake if force is None else force)
    hopfs = [cea.hopf_point(p, 0.0, 5.0) for p in modes] if hopfs is None else hopfs
    mu = float(friction_coefficient(p0, v, 0.0, force))     # X' = 0: the same for every mode
    m1, m2, k1, k2, c1, c2 = (np.array([getattr(p, f) for p in modes])
                              for f in ("m1", "m2", "k1", "k2", "c1", "c2"))
    t = np.tan(np.array([p.theta for p in modes]))
    n = len(modes)
    stiff = np.empty((n, 2, 2))
    stiff[:, 0, 0] = k1 * (t * t - mu * t) + k2 * (1.0 + mu * t)
    stiff[:, 0, 1] = k1 * (mu - t)
    stiff[:, 1, 0] = -k1 * t
    stiff[:, 1, 1] = k1
    damp = np.empty((n, 2, 2))
    damp[:, 0, 0] = c1 * (t * t - mu * t) + c2 * (1.0 + mu * t)
    damp[:, 0, 1] = c1 * (mu - t)
    damp[:, 1, 0] = -c1 * t
    damp[:, 1, 1] = c1
    rhs = np.zeros((n, 2, 1))
    rhs[:, 1, 0] = -force
    xs = np.linalg.solve(stiff, rhs)[:, :, 0]
    minv = np.empty((n, 2))
    minv[:, 0] = 1.0 / (m2 * (t * t + 1.0))
    minv[:, 1] = 1.0 / m1
    a = np.zeros((n, 4, 4))
    a[:, 0, 2] = a[:, 1, 3] = 1.0
    a[:, 2:4, 0:2] = -minv[:, :, None] * stiff
    a[:, 2:4, 2:4] = -minv[:, :, None] * damp
    slope = np.array([friction_slope(p, v, force) for p in modes])
    dk_x = t * (k2 - k1) * xs[:, 0] + k1 * xs[:, 1]
    a[:, 2, 2] -= minv[:, 0] * dk_x * slope
    a[:, 3, 2] -= minv[:, 1] * 0.0 * slope
    lams = np.linalg.eigvals(a)
    top = np.argmax(lams.real, axis=1)
    lam_top = lams[np.arange(n), top]
    growth = lam_top.real.tolist()
    zeta = model.damping_ratios(lams).min(axis=1).tolist()
    freq = model.frequencies_hz(lam_top).tolist()
    return [OperatingPoint(speed=v, force=force, mu=mu, eigenvalues=lams[k], max_real_part=growth[k],
                           min_damping_ratio=zeta[k], freq_hz=freq[k],
                           hopf_margin=math.nan if hopfs[k] is None else hopfs[k].mu - abs(mu))
            for k in range(n)]


def coupling_critical_speed(p, force=None, hopf=None):
    """Speed where mu(v) reaches the Hopf point: flutter onset [m/s].

    For the paper law ``v_c = (mu_s - mu0) / mu_k`` (scaled by the contact
    factor when F < f_contact).

    Parameters
    ----------
    p : ModelParams
    force : float, optional
        Brake force [N] (default ``p.F_brake``).
    hopf : HopfPoint, optional

    Returns
    -------
    float or None
        None when mu never reaches mu0 for v > v_stop, or there is no Hopf point.
    """
    force = p.F_brake if force is None else force
    hopf = cea.hopf_point(p, 0.0, 5.0) if hopf is None else hopf
    if hopf is None or p.mu_k <= 0.0:
        return None
    fade = float(contact_factor(p, p.v_stop, force))
    if fade * p.mu_s < hopf.mu:
        return None
    v = (p.mu_s - hopf.mu / fade) / p.mu_k
    return v if v >= p.v_stop else None


def critical_speed(speeds, growth, threshold=DEFAULT_GROWTH_THRESHOLD):
    """Highest speed at which ``growth`` crosses ``threshold`` from above.

    Linear interpolation between grid points of a speed sweep.

    Parameters
    ----------
    speeds : array_like, shape (n,)
        Increasing speeds [m/s].
    growth : array_like, shape (n,)
        Growth rates [1/s].
    threshold : float
        Growth rate that counts as squeal [1/s].

    Returns
    -------
    float or None
        Speed [m/s]; None if the growth never crosses the threshold in the range.
    """
    v = np.asarray(speeds, dtype=float)
    g = np.asarray(growth, dtype=float) - threshold
    above = g > 0
    idx = np.flatnonzero(above[:-1] & ~above[1:])
    if idx.size == 0:
        return None
    i = idx[-1]
    return float(v[i] + g[i] * (v[i + 1] - v[i]) / (g[i] - g[i + 1]))


def critical_speed_exact(p, force=None, threshold=DEFAULT_GROWTH_THRESHOLD, v_max=20.0):
    """Speed where the linearised growth rate equals ``threshold`` (Brent root): the reference.

    Production code uses :func:`brake_squeal.assessment.critical_speed` (the same grid,
    bisection; equal to ~1e-9 m/s).

    Parameters
    ----------
    p : ModelParams
    force : float, optional
        Brake force [N].
    threshold : float
        Growth rate [1/s].
    v_max : float
        Upper end of the search [m/s].

    Returns
    -------
    float or None
        [m/s]; None when the growth rate stays on one side of the threshold.
    """
    hopf = cea.hopf_point(p, 0.0, 5.0)

    def g(v):
        return operating_point(p, v, force, hopf).max_real_part - threshold

    grid = np.linspace(max(p.v_stop, 1e-3), v_max, 60)
    vals = [g(v) for v in grid]
    for i in range(len(grid) - 1, 0, -1):
        if vals[i - 1] > 0.0 >= vals[i]:
            return convergence.bracketed_root(g, grid[i - 1], grid[i], xtol=1e-9,
                                              f_scale=model.omega_scale(p),
                                              what=f"growth - {threshold:g} 1/s")
    return None


def beat_period_s(op, max_s=0.05):
    """Beat period of the two vibration modes at an operating point [s].

    Parameters
    ----------
    op : OperatingPoint
    max_s : float
        Cap [s] (modes with nearly equal frequencies beat very slowly).

    Returns
    -------
    float
        ``1 / |f1 - f2|`` capped at ``max_s``; 0 when the modes have coalesced
        into a flutter pair (same frequency, one growing).
    """
    f = np.unique(np.round(model.frequencies_hz(op.eigenvalues), 3))
    if f.size < 2 or f[-1] - f[0] < 1e-3:
        return 0.0
    return float(min(max_s, 1.0 / (f[-1] - f[0])))
