"""Parameter determination of the minimal model (paper Sec. 2.3 and 3).

May import: ``cea``, ``convergence``, ``model``, ``params``, ``errors``, ``validation``; no ROS, no MCAP.

Two methods:

``rsm``
    The paper's pipeline: initialisation scans (Figures 6 and 7), the
    steepest-ascent design (Table 2), a central composite design around
    k1 = 2.37e9, k2 = 2.1e9 N/m with delta = 0.03e9 N/m and theta tuned per
    point so that mu0 = 0.4 (Table 3), quadratic response surfaces (Eq. 15-18)
    fitted by least squares in scaled variables ``(k - k_center) / delta``
    (the raw normal equations are ill-conditioned; Eq. 18 as printed is also
    wrong, the solution is ``(Mk^T Mk)^-1 Mk^T R``), and Eq. 22 solved for
    (k1, k2) with theta from the surface of Eq. 21.
``direct``
    Solve the three targets (coalescence frequency, mu0, max real part at
    mu = 0.9) for (k1, k2, theta) directly, to a relative 1e-6 or better.

And the curve fit (:func:`fit_curve`): (k1, k2, theta) fitted to whole CEA
curves, frequency and real part versus mu, by least squares over every data
row matched to the nearest model eigenvalue, starting from the direct fit of
the three targets read off the curves. Its eigenvalues come in closed form for
all mu at once (:func:`upper_eigenvalues`). Reading FE exports is
:mod:`brake_squeal.fe_cea`'s job.
"""

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares, root

from brake_squeal import cea, convergence, model
from brake_squeal.errors import ConvergenceError, ParameterError
from brake_squeal.params import ModelParams
from brake_squeal.validation import check_positive, check_range

__all__ = [
    "FitMethod",
    "FitTargets",
    "DesignPoint",
    "ResponseSurface",
    "FitResult",
    "PAPER_TABLE2",
    "PAPER_TABLE3",
    "PAPER_EQ_COEFFS",
    "PAPER_FINAL",
    "achieved_values",
    "tune_theta",
    "design_point",
    "frequency_scan",
    "theta_scan",
    "steepest_ascent",
    "central_composite",
    "fit_response_surface",
    "fit_rsm",
    "fit_direct",
    "fit",
    "FitComparison",
    "compare_methods",
    "STABLE_TOL",
    "upper_eigenvalues",
    "curve_scales",
    "curve_residuals",
    "curve_targets",
    "direct_start",
    "report_mu",
    "CurveFit",
    "fit_curve",
]

#: Table 2 of the paper: (k1 [N/m], k2 [N/m], real part at mu = 0.9 [1/s]).
PAPER_TABLE2 = (
    (2.27e9, 2.20e9, 1963.3),
    (2.32e9, 2.15e9, 1369.0),
    (2.37e9, 2.10e9, 777.4),
    (2.42e9, 2.05e9, 205.1),
    (2.47e9, 2.00e9, 357.8),
)
#: Table 3 of the paper: (level k1, level k2, theta [rad], real part [1/s], frequency [Hz]).
PAPER_TABLE3 = (
    (-1, -1, 0.00200, 757.2, 7135.4),
    (-1, 0, 0.00312, 941.5, 7161.9),
    (-1, 1, 0.00449, 1122.7, 7188.4),
    (0, -1, 0.00122, 596.6, 7157.6),
    (0, 0, 0.00210, 777.4, 7184.2),
    (0, 1, 0.00322, 958.3, 7210.9),
    (1, -1, 0.00064, 431.4, 7181.7),
    (1, 0, 0.00132, 623.6, 7206.1),
    (1, 1, 0.00225, 813.2, 7232.3),
)
#: Printed coefficients (c0..c5 on 1, k1, k2, k1^2, k2^2, k1 k2; raw N/m) of Eq. 19-21.
PAPER_EQ_COEFFS = {
    "real_part": (4.42e4, -3.66e-5, -2.38e-7, 4.60e-15, -1.03e-15, 4.53e-15),
    "freq_hz": (2.45e3, 1.70e-6, 8.75e-7, 8.54e-17, 3.64e-17, -6.46e-16),
    "theta": (0.1471, -1.60e-10, 4.28e-11, 1.36e-19, 1.36e-19, -2.44e-19),
}
#: Final parameters printed in Sec. 3 and the values the paper states for them.
PAPER_FINAL = {"k1": 2.3658e9, "k2": 2.0858e9, "theta": 0.0018,
               "hopf_mu": 0.4, "coalescence_hz": 7168.6, "re_at_mu_0_9": 711.8}
#: Paper Sec. 2.3.1 results of the initialisation scans.
PAPER_SCANS = {"k1_best": 2.27e9, "freq_error_pct": 0.01, "theta_mu0": 0.0065}

_MU_SEARCH_MAX = 5.0


class FitMethod(str, enum.Enum):
    """Parameter determination method."""

    RSM = "rsm"
    DIRECT = "direct"


@dataclass(frozen=True)
class FitTargets:
    """Optimisation objectives from the finite-element mode (paper Sec. 2.1).

    Attributes
    ----------
    freq_hz : float
        Coalescence frequency at the Hopf point [Hz].
    mu0 : float
        Hopf bifurcation point [-].
    re : float
        Maximum real part at ``mu_re`` [1/s].
    mu_re : float
        Friction coefficient where ``re`` is taken [-].
    """

    freq_hz: float = 7168.6
    mu0: float = 0.4
    re: float = 713.41
    mu_re: float = 0.9

    def __post_init__(self):
        check_positive("target_freq", self.freq_hz)
        check_range("target_mu0", self.mu0, 0.0, _MU_SEARCH_MAX, low_open=True)
        check_positive("target_re", self.re)
        check_positive("mu_re", self.mu_re)


@dataclass(frozen=True)
class DesignPoint:
    """One computation of a design table.

    Attributes
    ----------
    k1, k2 : float
        Stiffnesses [N/m].
    theta : float
        Angle tuned so that mu0 meets the target [rad].
    re : float
        Max real part at the target's mu_re [1/s].
    freq_hz : float
        Coalescence frequency [Hz].
    """

    k1: float
    k2: float
    theta: float
    re: float
    freq_hz: float


@dataclass(frozen=True)
class ResponseSurface:
    """Quadratic response surface (Eq. 15) in scaled variables.

    ``R = b0 + b1 u + b2 w + b3 u^2 + b4 w^2 + b5 u w`` with
    ``u = (k1 - k1_center) / delta``, ``w = (k2 - k2_center) / delta``.

    Attributes
    ----------
    coeffs : ndarray, shape (6,)
        ``b0..b5`` in the response's unit.
    k1_center, k2_center, delta : float
        Scaling [N/m].
    rms_residual : float
        RMS fit residual over the design points, response unit.
    """

    coeffs: np.ndarray
    k1_center: float
    k2_center: float
    delta: float
    rms_residual: float = 0.0

    def __call__(self, k1, k2):
        """Evaluate at stiffnesses ``k1, k2`` [N/m] (scalars or arrays)."""
        u = (np.asarray(k1) - self.k1_center) / self.delta
        w = (np.asarray(k2) - self.k2_center) / self.delta
        return _design_matrix(u, w) @ self.coeffs

    def raw_coefficients(self):
        """Coefficients ``c0..c5`` on (1, k1, k2, k1^2, k2^2, k1 k2) in raw N/m, as Eq. 19-21.

        Returns
        -------
        ndarray, shape (6,)
        """
        b0, b1, b2, b3, b4, b5 = self.coeffs
        d, a, c = self.delta, self.k1_center, self.k2_center
        c3, c4, c5 = b3 / d**2, b4 / d**2, b5 / d**2
        c1 = b1 / d - 2 * c3 * a - c5 * c
        c2 = b2 / d - 2 * c4 * c - c5 * a
        c0 = b0 - b1 * a / d - b2 * c / d + c3 * a * a + c4 * c * c + c5 * a * c
        return np.array([c0, c1, c2, c3, c4, c5])


@dataclass
class FitResult:
    """Result of :func:`fit`.

    Attributes
    ----------
    method : FitMethod
    params : ModelParams
        Fitted parameters.
    achieved : dict
        ``coalescence_hz`` [Hz], ``hopf_mu`` [-], ``re_at_mu_0_9`` [1/s] of ``params``
        computed by CEA (not from the surfaces).
    targets : FitTargets
    tables : dict
        Method-specific tables (design tables, surfaces, scans), JSON-ready.
    """

    method: FitMethod
    params: ModelParams
    achieved: dict
    targets: FitTargets
    tables: dict = field(default_factory=dict)


def achieved_values(p, targets=FitTargets()):
    """Coalescence frequency, Hopf point and real part of ``p`` by CEA.

    Parameters
    ----------
    p : ModelParams
    targets : FitTargets
        Supplies ``mu_re``.

    Returns
    -------
    dict
        ``coalescence_hz`` [Hz] (None without a Hopf point), ``hopf_mu`` [-]
        (None), ``re_at_mu_0_9`` [1/s] (max real part at ``targets.mu_re``).
    """
    h = cea.hopf_point(p, 0.0, _MU_SEARCH_MAX)
    return {
        "coalescence_hz": None if h is None else h.freq_hz,
        "hopf_mu": None if h is None else h.mu,
        "re_at_mu_0_9": model.max_real_part(p, targets.mu_re),
    }


def _hopf_mu(p):
    h = cea.hopf_point(p, 0.0, _MU_SEARCH_MAX)
    return _MU_SEARCH_MAX if h is None else h.mu


def tune_theta(p, mu0=0.4, theta_min=1e-6, theta_max=0.5):
    """Angle theta that puts the Hopf point at ``mu0`` (the method of Figure 7).

    mu0 decreases monotonically with theta, so a log-spaced scan brackets the
    root and Brent's method refines it.

    Parameters
    ----------
    p : ModelParams
        Other parameters (its theta is ignored).
    mu0 : float
        Required Hopf point [-].
    theta_min, theta_max : float
        Search interval [rad].

    Returns
    -------
    float
        theta [rad].

    Raises
    ------
    ConvergenceError
        No theta in the interval gives ``mu0``.
    """
    def f(th):
        return _hopf_mu(p.replace(theta=th)) - mu0

    grid = np.geomspace(theta_min, theta_max, 40)
    prev_t, prev_f = grid[0], f(grid[0])
    for th in grid[1:]:
        val = f(th)
        if prev_f > 0.0 >= val:
            # f is a closed-form Hopf point (a root of the discriminant, whose ~k^2 terms
            # cancel) minus the target, both of order one: rounding ~100 EPS seen at the
            # root, so the residual test's scale is 16 (1024 EPS)
            return convergence.bracketed_root(f, prev_t, th, xtol=1e-15, rtol=1e-13, f_scale=16.0,
                                              what=f"mu0(theta) - {mu0:g}")
        prev_t, prev_f = th, val
    raise ConvergenceError(f"no theta in [{theta_min:g}, {theta_max:g}] rad gives mu0 = {mu0:g}")


def design_point(p, k1, k2, targets=FitTargets()):
    """Tune theta for ``targets.mu0`` at (k1, k2) and compute the responses.

    Parameters
    ----------
    p : ModelParams
        Base parameters (masses, damping).
    k1, k2 : float
        Stiffnesses [N/m].
    targets : FitTargets

    Returns
    -------
    DesignPoint
    """
    q = p.replace(k1=k1, k2=k2)
    th = tune_theta(q, targets.mu0)
    q = q.replace(theta=th)
    h = cea.hopf_point(q, 0.0, _MU_SEARCH_MAX)
    return DesignPoint(k1=k1, k2=k2, theta=th, re=model.max_real_part(q, targets.mu_re),
                       freq_hz=h.freq_hz)


def frequency_scan(p, k1_grid, target_freq_hz=7168.6):
    """Figure 6: relative error of the coalescence frequency versus k1.

    Parameters
    ----------
    p : ModelParams
        Paper Sec. 2.3.1 uses m1 = 1.2, m2 = 1, theta = 0.15, k2 = 2.1e9.
    k1_grid : array_like, shape (n,)
        Contact stiffnesses [N/m].
    target_freq_hz : float
        Target frequency [Hz].

    Returns
    -------
    dict
        ``k1`` (n,) [N/m], ``freq_hz`` (n,) [Hz], ``error_pct`` (n,) [%],
        ``k1_best`` [N/m]: the zero of the error (linear interpolation between
        grid points).
    """
    k1_grid = np.asarray(k1_grid, dtype=float)
    freq = np.array([_coalescence_any(p.replace(k1=k)) for k in k1_grid])
    err = (freq - target_freq_hz) / target_freq_hz * 100.0
    best = k1_grid[np.nanargmin(np.abs(err))]
    sign = np.flatnonzero(np.diff(np.sign(err)) != 0)
    if sign.size:
        i = sign[0]
        best = k1_grid[i] - err[i] * (k1_grid[i + 1] - k1_grid[i]) / (err[i + 1] - err[i])
    return {"k1": k1_grid, "freq_hz": freq, "error_pct": err, "k1_best": float(best)}


def _coalescence_any(p):
    h = cea.hopf_point(p, 0.0, _MU_SEARCH_MAX)
    return math.nan if h is None else h.freq_hz


def theta_scan(p, theta_grid, target_mu0=0.4):
    """Figure 7: Hopf point mu0 versus theta.

    Parameters
    ----------
    p : ModelParams
    theta_grid : array_like, shape (n,)
        Angles [rad].
    target_mu0 : float
        Hopf point to locate [-].

    Returns
    -------
    dict
        ``theta`` (n,) [rad], ``hopf_mu`` (n,) [-] (NaN where none),
        ``theta_at_target`` [rad].
    """
    theta_grid = np.asarray(theta_grid, dtype=float)
    mus = []
    for th in theta_grid:
        h = cea.hopf_point(p.replace(theta=th), 0.0, _MU_SEARCH_MAX)
        mus.append(math.nan if h is None else h.mu)
    return {"theta": theta_grid, "hopf_mu": np.array(mus),
            "theta_at_target": tune_theta(p, target_mu0)}


def steepest_ascent(p, points=None, targets=FitTargets()):
    """Table 2: responses along the steepest-ascent path.

    Parameters
    ----------
    p : ModelParams
    points : sequence of (k1, k2), optional
        Default: the paper's five points.
    targets : FitTargets

    Returns
    -------
    list of DesignPoint
    """
    points = [(k1, k2) for k1, k2, _ in PAPER_TABLE2] if points is None else points
    return [design_point(p, k1, k2, targets) for k1, k2 in points]


def central_composite(p, k1_center=2.37e9, k2_center=2.1e9, delta=0.03e9, targets=FitTargets()):
    """Table 3: the 3x3 design (levels -1, 0, 1) with theta tuned per point.

    Parameters
    ----------
    p : ModelParams
    k1_center, k2_center, delta : float
        Level 0 and step [N/m].
    targets : FitTargets

    Returns
    -------
    list of DesignPoint
        In the paper's order (k1 level outer, k2 level inner).
    """
    return [design_point(p, k1_center + i * delta, k2_center + j * delta, targets)
            for i, j, *_ in PAPER_TABLE3]


def _design_matrix(u, w):
    u, w = np.asarray(u, dtype=float), np.asarray(w, dtype=float)
    return np.stack([np.ones_like(u), u, w, u * u, w * w, u * w], axis=-1)


def fit_response_surface(k1, k2, response, k1_center, k2_center, delta):
    """Least-squares quadratic response surface (Eq. 15-18) in scaled variables.

    Parameters
    ----------
    k1, k2 : array_like, shape (n,)
        Design stiffnesses [N/m], n >= 6.
    response : array_like, shape (n,)
        Responses (any unit).
    k1_center, k2_center, delta : float
        Scaling [N/m].

    Returns
    -------
    ResponseSurface
    """
    k1, k2, r = (np.asarray(a, dtype=float) for a in (k1, k2, response))
    if r.size < 6:
        raise ParameterError(f"a quadratic response surface needs >= 6 points, got {r.size}")
    mk = _design_matrix((k1 - k1_center) / delta, (k2 - k2_center) / delta)
    coeffs, *_ = np.linalg.lstsq(mk, r, rcond=None)
    rms = float(np.sqrt(np.mean((mk @ coeffs - r) ** 2)))
    return ResponseSurface(coeffs=coeffs, k1_center=k1_center, k2_center=k2_center,
                           delta=delta, rms_residual=rms)


def _rel(ours, paper):
    return None if ours is None or paper == 0 else (ours - paper) / paper


def fit_rsm(base=None, targets=FitTargets(), k1_center=2.37e9, k2_center=2.1e9, delta=0.03e9,
            progress=None):
    """The paper's response-surface pipeline (Sec. 2.3-3).

    Parameters
    ----------
    base : ModelParams, optional
        Masses and damping (default: the paper's).
    targets : FitTargets
    k1_center, k2_center, delta : float
        Central composite design [N/m].
    progress : callable, optional
        Called with a short stage name as the pipeline advances.

    Returns
    -------
    FitResult
        ``tables`` holds ``scans``, ``table2``, ``table3`` (each row with the
        paper's printed values and relative differences), ``surfaces`` (scaled
        and raw coefficients beside Eq. 19-21) and ``solution``.
    """
    base = ModelParams() if base is None else base
    say = progress or (lambda stage: None)
    say("initialisation scans")
    p_init = base.replace(theta=0.15, k2=2.1e9, k1=PAPER_SCANS["k1_best"])
    fscan = frequency_scan(p_init, np.linspace(2.20e9, 2.45e9, 26), targets.freq_hz)
    tscan = theta_scan(p_init, np.geomspace(1e-3, 0.03, 30), targets.mu0)
    say("steepest ascent (Table 2)")
    t2 = steepest_ascent(base, targets=targets)
    say("central composite design (Table 3)")
    t3 = central_composite(base, k1_center, k2_center, delta, targets)
    say("response surfaces")
    k1s = np.array([d.k1 for d in t3])
    k2s = np.array([d.k2 for d in t3])
    surfaces = {name: fit_response_surface(k1s, k2s, [getattr(d, attr) for d in t3],
                                           k1_center, k2_center, delta)
                for name, attr in (("real_part", "re"), ("freq_hz", "freq_hz"), ("theta", "theta"))}
    say("solve Eq. 22")

    def eqs(uw):
        k1 = k1_center + uw[0] * delta
        k2 = k2_center + uw[1] * delta
        return [(surfaces["real_part"](k1, k2) - targets.re) / targets.re,
                (surfaces["freq_hz"](k1, k2) - targets.freq_hz) / targets.freq_hz]

    # Accepted by the residual, not by MINPACK's progress flag (ier = 5 at a residual of
    # 1e-16 on some CPUs). Each relative residual is a six-term quadratic surface minus its
    # target: its rounding is a few tens of EPS; 1000 EPS (2.2e-13) leaves a margin and
    # still pins (k1, k2) to ~1e-11 relative (a residual moves by ~0.1 per unit of u, w).
    uw, _ = convergence.solve(eqs, [0.0, 0.0], residual_tol=1e3 * convergence.EPS, xtol=1e-13,
                              what="Eq. 22 (around the design centre)")
    k1 = float(k1_center + uw[0] * delta)
    k2 = float(k2_center + uw[1] * delta)
    theta = float(surfaces["theta"](k1, k2))
    params = base.replace(k1=k1, k2=k2, theta=theta)
    achieved = achieved_values(params, targets)

    tables = {
        "scans": {
            "frequency_vs_k1": {"k1": fscan["k1"].tolist(), "freq_hz": fscan["freq_hz"].tolist(),
                                "error_pct": fscan["error_pct"].tolist(),
                                "k1_best": fscan["k1_best"], "paper_k1_best": PAPER_SCANS["k1_best"]},
            "hopf_vs_theta": {"theta": tscan["theta"].tolist(),
                              "hopf_mu": [None if math.isnan(m) else m for m in tscan["hopf_mu"]],
                              "theta_at_target": tscan["theta_at_target"],
                              "paper_theta_at_target": PAPER_SCANS["theta_mu0"]},
        },
        "table2": [
            {"k1": d.k1, "k2": d.k2, "theta": d.theta, "real_part": d.re,
             "paper_real_part": pr, "rel_diff": _rel(d.re, pr)}
            for d, (_, _, pr) in zip(t2, PAPER_TABLE2)
        ],
        "table3": [
            {"level_k1": lk1, "level_k2": lk2, "k1": d.k1, "k2": d.k2,
             "theta": d.theta, "paper_theta": pth, "rel_diff_theta": _rel(d.theta, pth),
             "real_part": d.re, "paper_real_part": pre, "rel_diff_real_part": _rel(d.re, pre),
             "freq_hz": d.freq_hz, "paper_freq_hz": pf, "rel_diff_freq": _rel(d.freq_hz, pf),
             "real_part_at_paper_theta": model.max_real_part(base.replace(k1=d.k1, k2=d.k2, theta=pth),
                                                             targets.mu_re),
             "freq_hz_at_paper_theta": _coalescence_any(base.replace(k1=d.k1, k2=d.k2, theta=pth))}
            for d, (lk1, lk2, pth, pre, pf) in zip(t3, PAPER_TABLE3)
        ],
        "surfaces": {
            name: {"scaled_coeffs": s.coeffs.tolist(), "raw_coeffs": s.raw_coefficients().tolist(),
                   "paper_raw_coeffs": list(PAPER_EQ_COEFFS[name]), "rms_residual": s.rms_residual,
                   "k1_center": k1_center, "k2_center": k2_center, "delta": delta}
            for name, s in surfaces.items()
        },
        "solution": {
            "k1": k1, "k2": k2, "theta": theta,
            "paper": {k: PAPER_FINAL[k] for k in ("k1", "k2", "theta")},
            "surface_predicted": {"real_part": float(surfaces["real_part"](k1, k2)),
                                  "freq_hz": float(surfaces["freq_hz"](k1, k2))},
        },
    }
    return FitResult(method=FitMethod.RSM, params=params, achieved=achieved,
                     targets=targets, tables=tables)


def fit_direct(base=None, targets=FitTargets(), x0=None, tol=1e-12):
    """Solve (k1, k2, theta) so that the three targets are met exactly.

    Unknowns are scaled as ``(k1 - 2.37e9) / 0.03e9``, ``(k2 - 2.1e9) / 0.03e9``
    and ``theta / 0.002``; residuals are relative. Newton-type (MINPACK hybrd).

    Parameters
    ----------
    base : ModelParams, optional
        Masses and damping (default: the paper's).
    targets : FitTargets
    x0 : tuple of float, optional
        Start (k1 [N/m], k2 [N/m], theta [rad]); default the paper's final values.
    tol : float
        Solver tolerance on the scaled unknowns.

    Returns
    -------
    FitResult
        ``tables["residuals"]`` holds the relative residuals.
    """
    base = ModelParams() if base is None else base
    x0 = (PAPER_FINAL["k1"], PAPER_FINAL["k2"], PAPER_FINAL["theta"]) if x0 is None else x0
    kc1, kc2, dk, th_s = 2.37e9, 2.1e9, 0.03e9, 0.002

    def unpack(z):
        return base.replace(k1=kc1 + z[0] * dk, k2=kc2 + z[1] * dk, theta=z[2] * th_s)

    def residuals(z):
        try:
            a = achieved_values(unpack(z), targets)
        except ParameterError:
            return [1e3, 1e3, 1e3]
        if a["hopf_mu"] is None:
            return [1e3, 1e3, 1e3]
        return [(a["coalescence_hz"] - targets.freq_hz) / targets.freq_hz,
                (a["hopf_mu"] - targets.mu0) / targets.mu0,
                (a["re_at_mu_0_9"] - targets.re) / targets.re]

    z0 = [(x0[0] - kc1) / dk, (x0[1] - kc2) / dk, x0[2] / th_s]
    sol = root(residuals, z0, method="hybr", tol=tol)
    res = np.asarray(residuals(sol.x))
    if not np.all(np.abs(res) < 1e-6):
        raise ConvergenceError(f"direct fit did not meet the targets: relative residuals {res.tolist()}")
    params = unpack(sol.x)
    return FitResult(method=FitMethod.DIRECT, params=params, achieved=achieved_values(params, targets),
                     targets=targets, tables={"residuals": {"coalescence_hz": res[0], "hopf_mu": res[1],
                                                            "re_at_mu_0_9": res[2]},
                                              "evaluations": int(sol.nfev)})


def fit(method=FitMethod.DIRECT, base=None, targets=FitTargets(), progress=None):
    """Determine (k1, k2, theta) by ``method``.

    Parameters
    ----------
    method : FitMethod or str
        ``rsm`` or ``direct``.
    base : ModelParams, optional
    targets : FitTargets
    progress : callable, optional
        Stage callback (rsm only).

    Returns
    -------
    FitResult
    """
    try:
        method = FitMethod(method)
    except ValueError:
        raise ParameterError(f"method must be 'rsm' or 'direct', got {method!r}") from None
    if method is FitMethod.RSM:
        return fit_rsm(base, targets, progress=progress)
    return fit_direct(base, targets)


@dataclass
class FitComparison:
    """Result of :func:`compare_methods`.

    Attributes
    ----------
    result : FitResult
        The fit by the requested method.
    other : FitResult
        The fit by the other method.
    paper_params : ModelParams
        The base parameters with the paper's printed final k1, k2 and theta.
    table : dict
        JSON-ready comparison, in this order: ``targets`` (``coalescence_hz``,
        ``hopf_mu``, ``re_at_mu_0_9``), the achieved values of ``result`` and
        of ``other`` under their method names (``"direct"``, ``"rsm"``),
        ``paper_printed_params`` (the achieved values of ``paper_params``) and
        ``paper_stated`` (the values the paper states for them).
    """

    result: FitResult
    other: FitResult
    paper_params: ModelParams
    table: dict

    @property
    def rsm(self):
        """FitResult: whichever of the two fits is the rsm one."""
        return self.result if self.result.method is FitMethod.RSM else self.other


def compare_methods(method=FitMethod.DIRECT, base=None, targets=FitTargets()):
    """Fit by ``method`` and by the other method; compare both with the paper.

    Parameters
    ----------
    method : FitMethod or str
        ``rsm`` or ``direct``: the fit of interest.
    base : ModelParams, optional
        Masses and damping (default: the paper's).
    targets : FitTargets

    Returns
    -------
    FitComparison

    Raises
    ------
    ParameterError
        Unknown ``method``.
    ConvergenceError
        A fit did not converge.
    """
    base = ModelParams() if base is None else base
    result = fit(method, base=base, targets=targets)
    paper_params = base.replace(**{k: PAPER_FINAL[k] for k in ("k1", "k2", "theta")})
    other_method = FitMethod.DIRECT if result.method is FitMethod.RSM else FitMethod.RSM
    other = fit(other_method, base=base, targets=targets)
    table = {
        "targets": {"coalescence_hz": targets.freq_hz, "hopf_mu": targets.mu0,
                    "re_at_mu_0_9": targets.re},
        result.method.value: result.achieved,
        other.method.value: other.achieved,
        "paper_printed_params": achieved_values(paper_params, targets),
        "paper_stated": {k: PAPER_FINAL[k] for k in ("coalescence_hz", "hopf_mu", "re_at_mu_0_9")},
    }
    return FitComparison(result, other, paper_params, table)


# ------------------------------------------------------------------ curve fit
#: Real parts up to this fraction of the angular frequency count as stable in
#: data (a damping ratio down to -1e-7) [-].
STABLE_TOL = 1e-7
#: Reference mode for start guesses: the direct fit of the paper's 7-ND mode
#: (``ros_pkg/params/fitted.yaml``) and its coalescence frequency [Hz].
_REF_MODE = {"k1": 2365785127.8287535, "k2": 2086208002.352519, "theta": 0.0017653237684450566,
             "m1": 1.2, "m2": 1.0, "freq_hz": 7168.6}


def upper_eigenvalues(p, mu):
    """The two eigenvalues with Im(lambda) >= 0 at every mu, vectorised.

    Undamped (c1 = c2 = 0): ``det(M s + K(mu)) = a s^2 + b(mu) s + c(mu)`` with
    ``s = lambda^2`` is solved in closed form for all mu at once (see
    :func:`brake_squeal.cea.discriminant_coefficients`) and ``lambda = i sqrt(-s)``.
    Damped: batched eigenvalues of the state matrices, the two with the largest
    imaginary part. M, K and C come from :mod:`brake_squeal.model` (K and C are
    affine in mu).

    Parameters
    ----------
    p : ModelParams
    mu : array_like, shape (n,)
        Friction coefficients [-].

    Returns
    -------
    ndarray of complex, shape (n, 2)
        Real part [1/s], imaginary part [rad/s]; column 0 has the lower frequency
        (after coalescence, equal frequencies: column 0 the stable one).
    """
    mu = np.asarray(mu, dtype=float).ravel()
    m = model.mass_matrix(p)
    k0 = model.stiffness_matrix(p, 0.0)
    k = k0[None] + mu[:, None, None] * (model.stiffness_matrix(p, 1.0) - k0)[None]
    if p.undamped:
        ma, mb = m[0, 0], m[1, 1]
        scale = p.k1                                       # numbers of order one
        kk = k / scale
        a = ma * mb
        b = ma * kk[:, 1, 1] + mb * kk[:, 0, 0]
        c = kk[:, 0, 0] * kk[:, 1, 1] - kk[:, 0, 1] * kk[:, 1, 0]
        sq = np.sqrt((b * b - 4.0 * a * c).astype(complex))
        s = np.stack([(-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)], axis=1) * scale
        lam = 1j * np.sqrt(-s)
    else:
        c0 = model.damping_matrix(p, 0.0)
        cm = c0[None] + mu[:, None, None] * (model.damping_matrix(p, 1.0) - c0)[None]
        minv = 1.0 / np.diag(m)
        a = np.zeros((mu.size, 4, 4))
        a[:, 0:2, 2:4] = np.eye(2)
        a[:, 2:4, 0:2] = -minv[None, :, None] * k
        a[:, 2:4, 2:4] = -minv[None, :, None] * cm
        ev = np.linalg.eigvals(a)
        ev = np.take_along_axis(ev, np.argsort(-ev.imag, axis=1, kind="stable"), axis=1)[:, :2]
        lam = ev
    swap = np.where(lam[:, 0].imag == lam[:, 1].imag, lam[:, 0].real > lam[:, 1].real,
                    lam[:, 0].imag > lam[:, 1].imag)
    return np.where(swap[:, None], lam[:, ::-1], lam)


def curve_scales(freq_hz, real_part):
    """Scales that make the frequency and real-part residuals comparable.

    Each curve is weighed by its data range, with floors for near-constant data:
    frequency ``max(ptp(freq_hz), 1e-3 * max(freq_hz), 1 Hz)``, real part
    ``max(ptp(real_part), 1 1/s)``.

    Parameters
    ----------
    freq_hz : array_like, shape (n,)
        [Hz].
    real_part : array_like, shape (n,)
        [1/s].

    Returns
    -------
    tuple of float
        ``(s_freq [Hz], s_re [1/s])``.
    """
    f = np.asarray(freq_hz, dtype=float)
    r = np.asarray(real_part, dtype=float)
    return (float(max(np.ptp(f), 1e-3 * np.max(f), 1.0)), float(max(np.ptp(r), 1.0)))


def curve_residuals(p, mu, freq_hz, real_part, scales=None):
    """Residuals of data rows against the nearest model eigenvalue.

    Each row ``(mu_i, f_i, re_i)`` is matched to whichever of the two model
    eigenvalues with Im >= 0 at ``mu_i`` (:func:`upper_eigenvalues`) is nearest
    in the scaled metric ``((f - f_model) / s_freq)^2 + ((re - re_model) / s_re)^2``.

    Parameters
    ----------
    p : ModelParams
    mu, freq_hz, real_part : array_like, shape (n,)
        Data rows: friction coefficient [-], frequency [Hz], real part [1/s].
    scales : tuple of float, optional
        ``(s_freq [Hz], s_re [1/s])``; default :func:`curve_scales` of the data.

    Returns
    -------
    tuple of ndarray, shape (n,) each
        ``(model - data)`` frequency [Hz] and real part [1/s].
    """
    mu = np.asarray(mu, dtype=float)
    f = np.asarray(freq_hz, dtype=float)
    r = np.asarray(real_part, dtype=float)
    sf, sr = curve_scales(f, r) if scales is None else scales
    lam = upper_eigenvalues(p, mu)
    fm = lam.imag / (2.0 * np.pi)
    df = fm - f[:, None]
    dr = lam.real - r[:, None]
    j = np.argmin((df / sf) ** 2 + (dr / sr) ** 2, axis=1)[:, None]
    return (np.take_along_axis(df, j, axis=1)[:, 0], np.take_along_axis(dr, j, axis=1)[:, 0])


def curve_targets(mu, freq_hz, real_part):
    """The three targets read off CEA curves (the start of :func:`fit_curve`).

    Per distinct mu the largest real part counts; it is "positive" (unstable)
    above :data:`STABLE_TOL` times the angular frequency (so solver noise of order
    1e-9 omega in a stable export is not an instability). The Hopf point mu0 is the first
    crossing of that maximum from <= 0 to > 0, interpolated linearly between the
    bracketing mu (so a row with real part exactly 0 followed by a positive one
    puts mu0 at that row's mu); when the smallest mu is already unstable, mu0 is
    extrapolated from the squared real parts of the first two mu (which grow
    about linearly from mu0). The coalescence frequency is the frequency at mu0,
    interpolated between the mean frequency of the rows at the stable bracket and
    the unstable row's frequency at the unstable bracket. The real-part target
    is the largest real part at the largest unstable mu (normally the largest mu).

    Parameters
    ----------
    mu, freq_hz, real_part : array_like, shape (n,)
        Data rows [-], [Hz], [1/s], any order, one or two rows per mu.

    Returns
    -------
    FitTargets
        ``mu_re`` is the mu of the real-part target.

    Raises
    ------
    ParameterError
        No positive real part (no instability), or unstable already at mu = 0.
    """
    mu = np.asarray(mu, dtype=float)
    f = np.asarray(freq_hz, dtype=float)
    r = np.asarray(real_part, dtype=float)
    grid = np.unique(mu)
    best = [np.flatnonzero(mu == m)[np.argmax(r[mu == m])] for m in grid]
    re_max = r[best]
    unstable = np.flatnonzero(re_max > STABLE_TOL * 2.0 * np.pi * f[best])
    if unstable.size == 0:
        raise ParameterError(f"no positive real part: the data is stable over mu "
                             f"[{grid[0]:g}, {grid[-1]:g}] (max real part {re_max.max():g} 1/s)")
    i = int(unstable[0])
    if i == 0:
        if grid[0] <= 0.0:
            raise ParameterError("unstable already at mu = 0: not a friction-induced "
                                 "(mode-coupling) instability")
        if grid.size > 1 and re_max[1] > re_max[0]:
            q0, q1 = re_max[0] ** 2, re_max[1] ** 2
            mu0 = grid[0] - q0 * (grid[1] - grid[0]) / (q1 - q0)
        else:
            mu0 = 0.5 * grid[0]
        mu0 = float(min(max(mu0, 0.05 * grid[0]), grid[0]))
        fc = float(f[best[0]])
    else:
        ma, mb, ra, rb = grid[i - 1], grid[i], re_max[i - 1], re_max[i]
        mu0 = float(ma + (mb - ma) * (-ra) / (rb - ra))
        fa = float(np.mean(f[mu == ma]))
        fb = float(f[best[i]])
        fc = float(fa + (fb - fa) * (mu0 - ma) / (mb - ma))
    j = int(unstable[-1])
    return FitTargets(freq_hz=fc, mu0=mu0, re=float(re_max[j]), mu_re=float(grid[j]))


def direct_start(targets, base=None):
    """A start (k1, k2, theta) for :func:`fit_direct` from the three targets.

    The paper's 7-ND mode as fitted (``fitted.yaml``) scaled to the target
    frequency (frequencies go with sqrt(k / m): k1, k2 scaled by
    ``(f / 7168.6 Hz)^2 * m / m_ref``), then theta tuned for the target mu0.

    Parameters
    ----------
    targets : FitTargets
    base : ModelParams, optional
        Masses and damping (default: the paper's).

    Returns
    -------
    tuple of float
        ``(k1 [N/m], k2 [N/m], theta [rad])``.
    """
    base = ModelParams() if base is None else base
    ref = _REF_MODE
    mass = math.sqrt(base.m1 * base.m2 / (ref["m1"] * ref["m2"]))
    alpha = (targets.freq_hz / ref["freq_hz"]) ** 2 * mass
    k1, k2 = ref["k1"] * alpha, ref["k2"] * alpha
    try:
        theta = tune_theta(base.replace(k1=k1, k2=k2), targets.mu0)
    except ConvergenceError:
        theta = ref["theta"]
    return k1, k2, theta


@dataclass
class CurveFit:
    """Result of :func:`fit_curve` (or of the direct fit of three targets).

    Attributes
    ----------
    params : ModelParams
        Fitted parameters (masses and damping of the base).
    achieved : dict
        ``coalescence_hz`` [Hz], ``hopf_mu`` [-] (None without a Hopf point) and
        ``re_at_mu_0_9`` [1/s]: the max real part at ``mu_report``.
    mu_report : float
        mu of ``re_at_mu_0_9`` [-]: 0.9, or the largest mu of the data below 0.9.
    rms_residual : dict
        ``freq_hz`` [Hz], ``real_part`` [1/s]: RMS of model minus data over the rows.
    scales : dict
        ``freq_hz`` [Hz], ``real_part`` [1/s]: the weights (:func:`curve_scales`).
    targets : FitTargets
        The three targets read off the data (:func:`curve_targets`).
    method : str
        ``"curve"`` (least squares over all rows) or ``"direct"`` (three targets).
    start : FitResult or None
        The direct fit the least squares started from (None if it did not converge).
    success : bool
        The fit is a minimum: the optimiser's own test fired or its gradient is at the
        rounding floor (:func:`brake_squeal.convergence.least_squares_accepted`).
    message : str
        Optimiser message (or why the start is not the direct fit).
    nfev : int
        Residual evaluations (least squares plus direct fit).
    """

    params: ModelParams
    achieved: dict
    mu_report: float
    rms_residual: dict
    scales: dict
    targets: FitTargets
    method: str = "curve"
    start: FitResult = None
    success: bool = True
    message: str = ""
    nfev: int = 0

    @property
    def relative_rms(self):
        """dict: ``freq_hz``, ``real_part`` RMS residuals divided by their scales [-]."""
        return {k: self.rms_residual[k] / self.scales[k] for k in ("freq_hz", "real_part")}


def report_mu(mu, mu_re=0.9):
    """mu at which the real part is reported: ``mu_re``, or the data's largest mu below it."""
    top = float(np.max(np.asarray(mu, dtype=float)))
    return float(mu_re) if top >= mu_re - 1e-12 else top


def fit_curve(mu, freq_hz, real_part, base=None, targets=None, mu_report=None,
              ftol=1e-14, xtol=1e-14, max_nfev=400):
    """Fit (k1, k2, theta) to whole CEA curves (frequency and real part versus mu).

    1. The three targets are read off the data (:func:`curve_targets`) and
       solved exactly by :func:`fit_direct` from :func:`direct_start`; if that
       does not converge, the least squares starts from the guess itself.
    2. Least squares (``scipy.optimize.least_squares``, Levenberg-Marquardt) of
       ``(f_model - f_i) / s_freq`` and ``(re_model - re_i) / s_re`` over all rows,
       each row matched to the nearest model eigenvalue
       (:func:`curve_residuals`), in the unknowns ``log(k1), log(k2), log(theta)``
       relative to the start (positive by construction).

    Parameters
    ----------
    mu, freq_hz, real_part : array_like, shape (n,)
        Data rows [-], [Hz], [1/s].
    base : ModelParams, optional
        Masses and damping (default: the paper's).
    targets : FitTargets, optional
        Start targets; default :func:`curve_targets` of the data.
    mu_report : float, optional
        Where ``re_at_mu_0_9`` is taken; default :func:`report_mu` of the data.
    ftol, xtol : float
        Optimiser tolerances.
    max_nfev : int
        Evaluation budget of the least squares.

    Returns
    -------
    CurveFit

    Raises
    ------
    ParameterError
        The data shows no instability (from :func:`curve_targets`).
    """
    base = ModelParams() if base is None else base
    mu = np.asarray(mu, dtype=float)
    f = np.asarray(freq_hz, dtype=float)
    r = np.asarray(real_part, dtype=float)
    targets = curve_targets(mu, f, r) if targets is None else targets
    mu_report = report_mu(mu) if mu_report is None else mu_report
    guess = direct_start(targets, base)
    start, message, nfev = None, "", 0
    try:
        start = fit_direct(base, targets, x0=guess)
        x0 = (start.params.k1, start.params.k2, start.params.theta)
        nfev += int(start.tables.get("evaluations", 0))
    except ConvergenceError as exc:
        x0, message = guess, f"direct start did not converge ({exc}); started from the scaled guess; "
    scales = curve_scales(f, r)
    sf, sr = scales
    w = 1.0 / math.sqrt(mu.size)
    x0 = np.asarray(x0, dtype=float)

    def unpack(z):
        k1, k2, th = x0 * np.exp(np.clip(z, -20.0, 20.0))
        return base.replace(k1=float(k1), k2=float(k2), theta=float(min(th, 1.5)))

    def residuals(z):
        df, dr = curve_residuals(unpack(z), mu, f, r, scales)
        return np.concatenate([df / sf, dr / sr]) * w

    sol = least_squares(residuals, np.zeros(3), method="lm", ftol=ftol, xtol=xtol, gtol=1e-15,
                        max_nfev=max_nfev)
    accepted, lsq_message = convergence.least_squares_accepted(sol)
    params = unpack(sol.x)
    df, dr = curve_residuals(params, mu, f, r, scales)
    return CurveFit(params=params, achieved=achieved_values(params, FitTargets(mu_re=mu_report)),
                    mu_report=mu_report,
                    rms_residual={"freq_hz": float(np.sqrt(np.mean(df ** 2))),
                                  "real_part": float(np.sqrt(np.mean(dr ** 2)))},
                    scales={"freq_hz": sf, "real_part": sr}, targets=targets, method="curve",
                    start=start, success=accepted, message=message + lsq_message,
                    nfev=nfev + int(sol.nfev))
