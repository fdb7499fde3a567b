"""Complex eigenvalue analysis (CEA): mu sweeps and the Hopf (coalescence) point.

Owns: the mu sweep with branch tracking (:class:`MuSweep`, :func:`mu_sweep`: CEA's eigenvalue
loci), the Hopf point (:class:`HopfPoint`, :func:`hopf_point`; the closed form
:func:`hopf_point_closed_form` from :func:`discriminant_coefficients`; the numerical
:func:`hopf_point_numerical`, the reference of the compiled
:func:`brake_squeal.assessment.hopf_point` production code uses for damped modes).
May import: ``convergence``, ``errors``, ``model``, ``validation``; no ROS, no MCAP.

Undamped case (c1 = c2 = 0): ``det(M s + K(mu)) = 0`` with ``s = lambda^2`` is a
quadratic in ``s`` whose discriminant ``D(mu)`` is itself a quadratic in ``mu``.
Flutter (a pair with Re(lambda) > 0) exists exactly where ``D(mu) < 0``, so the
Hopf point is a root of ``D`` in closed form. Damped case: the first crossing of
``max Re(lambda)`` through zero, bracketed on a grid and refined with Brent's method.
"""

import enum
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from brake_squeal import convergence, model
from brake_squeal.errors import ParameterError
from brake_squeal.validation import check_finite

__all__ = [
    "HopfMethod",
    "HopfPoint",
    "MuSweep",
    "mu_sweep",
    "hopf_point",
    "hopf_point_closed_form",
    "hopf_point_numerical",
    "discriminant_coefficients",
]

#: Threshold on max Re(lambda) [1/s] that counts as "unstable" in the numerical
#: search. Near an undamped coalescence Re grows like sqrt(mu - mu0) with a
#: prefactor ~1e3 1/s, so this moves the root by < 1e-12 in mu.
RE_TOL = 1e-6


class HopfMethod(str, enum.Enum):
    """How the Hopf point is computed."""

    AUTO = "auto"
    CLOSED_FORM = "closed_form"
    NUMERICAL = "numerical"


@dataclass(frozen=True)
class HopfPoint:
    """Hopf (mode-coupling) bifurcation point.

    Attributes
    ----------
    mu : float
        Friction coefficient mu0 where the first mode pair becomes unstable [-].
    freq_hz : float
        Frequency of the coalescing (becoming unstable) mode at mu0 [Hz].
    method : HopfMethod
        How it was computed.
    """

    mu: float
    freq_hz: float
    method: HopfMethod


@dataclass(frozen=True)
class MuSweep:
    """Eigenvalues over a mu grid, tracked by continuity.

    Attributes
    ----------
    mu : ndarray, shape (n,)
        Friction coefficients [-].
    eigenvalues : ndarray of complex, shape (n, 4)
        Column j follows one eigenvalue branch [1/s].
    """

    mu: np.ndarray
    eigenvalues: np.ndarray

    @property
    def real_part(self):
        """ndarray, shape (n, 4): Re(lambda) [1/s]."""
        return self.eigenvalues.real

    @property
    def freq_hz(self):
        """ndarray, shape (n, 4): |Im(lambda)| / 2 pi [Hz]."""
        return model.frequencies_hz(self.eigenvalues)

    @property
    def damping_ratio(self):
        """ndarray, shape (n, 4): zeta (Eq. 14) [-]."""
        return model.damping_ratios(self.eigenvalues)

    @property
    def max_real_part(self):
        """ndarray, shape (n,): largest Re(lambda) per mu [1/s]."""
        return self.eigenvalues.real.max(axis=1)


def mu_sweep(p, mu):
    """Eigenvalues of the state matrix over a grid of friction coefficients.

    Branches are tracked by continuity: the eigenvalues at each mu are assigned
    to the previous ones by minimum total distance (Hungarian assignment), so
    plotted curves do not jump where frequencies cross or coalesce.

    Parameters
    ----------
    p : ModelParams
    mu : array_like, shape (n,)
        Friction coefficients [-], n >= 1, in sweep order.

    Returns
    -------
    MuSweep
    """
    mu = np.asarray(mu, dtype=float).ravel()
    if mu.size == 0:
        raise ParameterError("mu grid is empty")
    if not np.all(np.isfinite(mu)):
        raise ParameterError("mu grid must be finite")
    out = np.empty((mu.size, 4), dtype=complex)
    for i, m in enumerate(mu):
        lam = model.eigenvalues(p, m)
        if i > 0:
            prev = out[i - 1]
            _, col = linear_sum_assignment(np.abs(prev[:, None] - lam[None, :]))
            lam = lam[col]
        out[i] = lam
    return MuSweep(mu=mu, eigenvalues=out)


def discriminant_coefficients(p):
    """Coefficients of the undamped coalescence discriminant ``D(mu)``.

    ``det(M s + K(mu)) = a s^2 + b(mu) s + c(mu)`` with ``s = lambda^2``;
    ``D(mu) = b^2 - 4 a c = d2 mu^2 + d1 mu + d0``. Stiffnesses are scaled by
    ``k1`` to keep the numbers of order one.

    Parameters
    ----------
    p : ModelParams

    Returns
    -------
    tuple of float
        ``(d2, d1, d0)`` in units of ``k1^2 kg^2``.
    """
    t = math.tan(p.theta)
    ma, mb = p.m2 * (1.0 + t * t), p.m1
    k1, k2 = 1.0, p.k2 / p.k1
    a0, a1 = k1 * t * t + k2, t * (k2 - k1)          # K00 = a0 + a1 mu
    b0, b1 = ma * k1 + mb * a0, mb * a1              # b = b0 + b1 mu
    c0, c1 = a0 * k1 - k1 * k1 * t * t, a1 * k1 + k1 * k1 * t   # c = c0 + c1 mu
    return b1 * b1, 2.0 * b0 * b1 - 4.0 * ma * mb * c1, b0 * b0 - 4.0 * ma * mb * c0


def _coalescence_freq_hz(p, mu):
    """Frequency of the double root s = -b / 2a at a zero of D [Hz]."""
    t = math.tan(p.theta)
    ma, mb = p.m2 * (1.0 + t * t), p.m1
    k00 = p.k1 * (t * t - mu * t) + p.k2 * (1.0 + mu * t)
    s = -(ma * p.k1 + mb * k00) / (2.0 * ma * mb)
    return math.sqrt(max(-s, 0.0)) / (2.0 * math.pi)


def hopf_point_closed_form(p, mu_min=0.0, mu_max=math.inf):
    """Undamped Hopf point from the roots of the discriminant ``D(mu)``.

    Parameters
    ----------
    p : ModelParams
        Must be undamped (c1 = c2 = 0); damping is ignored otherwise.
    mu_min, mu_max : float
        Search interval [-]; the point is the first mu in it where D turns
        from positive (stable) to negative (flutter).

    Returns
    -------
    HopfPoint or None
        None when the system does not lose stability inside the interval
        (including when it is already unstable at ``mu_min``).
    """
    d2, d1, d0 = discriminant_coefficients(p)

    def disc(m):
        return (d2 * m + d1) * m + d0

    roots = []
    if d2 == 0.0:
        if d1 != 0.0:
            roots = [-d0 / d1]
    else:
        q = d1 * d1 - 4.0 * d2 * d0
        if q >= 0.0:
            sq = math.sqrt(q)
            qq = -0.5 * (d1 + math.copysign(sq, d1))   # numerically stable form
            roots = [qq / d2] + ([d0 / qq] if qq != 0.0 else [])
    if disc(mu_min) < 0.0:
        return None
    for r in sorted(roots):
        if mu_min <= r <= mu_max:
            slope = 2.0 * d2 * r + d1
            if slope < 0.0 or disc(min(r + 1e-9, mu_max)) < 0.0:
                return HopfPoint(mu=float(r), freq_hz=_coalescence_freq_hz(p, r),
                                 method=HopfMethod.CLOSED_FORM)
    return None


def hopf_point_numerical(p, mu_min=0.0, mu_max=1.0, n_grid=101, xtol=1e-14):
    """Hopf point as the first crossing of ``max Re(lambda)`` above :data:`RE_TOL`: the reference.

    LAPACK eigenvalues and Brent's method: CEA's own (``brake-squeal cea``, the fits) and the
    oracle of :func:`brake_squeal.assessment.hopf_points` / :func:`~brake_squeal.assessment.hopf_point`
    (compiled, bisection to 1e-12), which production linearisation uses.

    Works with and without damping: a grid scan brackets the first crossing,
    Brent's method refines it.

    Parameters
    ----------
    p : ModelParams
    mu_min, mu_max : float
        Finite search interval [-], ``mu_min < mu_max``.
    n_grid : int
        Number of grid points of the bracketing scan.
    xtol : float
        Absolute tolerance on mu.

    Returns
    -------
    HopfPoint or None
        None when there is no crossing in the interval (or the system is
        already unstable at ``mu_min``).
    """
    mu_min = check_finite("mu_min", mu_min)
    mu_max = check_finite("mu_max", mu_max)
    if not mu_max > mu_min:
        raise ParameterError(f"mu_max must be > mu_min, got {mu_min:g}..{mu_max:g}")

    def g(m):
        return model.max_real_part(p, m) - RE_TOL

    grid = np.linspace(mu_min, mu_max, int(n_grid))
    values = [g(grid[0])]
    if values[0] > 0.0:
        return None
    for i in range(1, grid.size):
        values.append(g(grid[i]))
        if values[-1] > 0.0:
            root = convergence.bracketed_root(g, grid[i - 1], grid[i], xtol=xtol,
                                              f_scale=model.omega_scale(p), what="max Re(lambda)")
            lam = model.eigenvalues(p, root + xtol)
            freq = float(model.frequencies_hz(lam[np.argmax(lam.real)]))
            return HopfPoint(mu=float(root), freq_hz=freq, method=HopfMethod.NUMERICAL)
    return None


def hopf_point(p, mu_min=0.0, mu_max=1.0, method=HopfMethod.AUTO):
    """Hopf (coalescence) point mu0 and its frequency.

    Parameters
    ----------
    p : ModelParams
    mu_min, mu_max : float
        Search interval [-].
    method : HopfMethod or str
        ``auto`` (closed form when undamped, numerical otherwise),
        ``closed_form`` or ``numerical``.

    Returns
    -------
    HopfPoint or None
        None when the interval holds no Hopf point.
    """
    try:
        method = HopfMethod(method)
    except ValueError:
        choices = ", ".join(m.value for m in HopfMethod)
        raise ParameterError(f"method must be one of {choices}, got {method!r}") from None
    if method is HopfMethod.AUTO:
        method = HopfMethod.CLOSED_FORM if p.undamped else HopfMethod.NUMERICAL
    if method is HopfMethod.CLOSED_FORM:
        if not p.undamped:
            raise ParameterError("closed_form Hopf point needs c1 = c2 = 0")
        return hopf_point_closed_form(p, mu_min, mu_max)
    return hopf_point_numerical(p, mu_min, mu_max)
