"""The paper's parameter determination: the response-surface method (paper Sec. 2.3-3).

Owns: the paper's printed tables (:data:`PAPER_TABLE2`, :data:`PAPER_TABLE3`,
:data:`PAPER_EQ_COEFFS`, :data:`PAPER_SCANS`), the initialisation scans
(:func:`frequency_scan`, :func:`theta_scan`: Figures 6 and 7), the design tables
(:class:`DesignPoint`, :func:`design_point`, :func:`steepest_ascent`: Table 2,
:func:`central_composite`: Table 3), the quadratic response surfaces
(:class:`ResponseSurface`, :func:`fit_response_surface`: Eq. 15-18) and the pipeline
:func:`fit_rsm` (Eq. 22 solved for (k1, k2), theta from the surface of Eq. 21).
May import: ``cea``, ``convergence``, ``errors``, ``fit_targets``, ``model``, ``params``;
no ROS, no MCAP.

The surfaces are fitted by least squares in scaled variables ``(k - k_center) / delta``
(the raw normal equations are ill-conditioned; Eq. 18 as printed is also wrong, the
solution is ``(Mk^T Mk)^-1 Mk^T R``).
"""

import math
from dataclasses import dataclass

import numpy as np

from brake_squeal import cea, convergence, model
from brake_squeal.errors import ParameterError
from brake_squeal.fit_targets import (MU_SEARCH_MAX, PAPER_FINAL, FitMethod, FitResult, FitTargets,
                                      achieved_values, tune_theta)
from brake_squeal.params import ModelParams

__all__ = ["PAPER_TABLE2", "PAPER_TABLE3", "PAPER_EQ_COEFFS", "PAPER_SCANS", "DesignPoint",
           "ResponseSurface", "design_point", "frequency_scan", "theta_scan", "steepest_ascent",
           "central_composite", "fit_response_surface", "fit_rsm"]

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
#: Paper Sec. 2.3.1 results of the initialisation scans.
PAPER_SCANS = {"k1_best": 2.27e9, "freq_error_pct": 0.01, "theta_mu0": 0.0065}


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
    h = cea.hopf_point(q, 0.0, MU_SEARCH_MAX)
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
    h = cea.hopf_point(p, 0.0, MU_SEARCH_MAX)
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
        h = cea.hopf_point(p.replace(theta=th), 0.0, MU_SEARCH_MAX)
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

    tables = {"scans": _scan_tables(fscan, tscan), "table2": _table2(t2),
              "table3": _table3(base, t3, targets),
              "surfaces": _surface_tables(surfaces, k1_center, k2_center, delta),
              "solution": {"k1": k1, "k2": k2, "theta": theta,
                           "paper": {k: PAPER_FINAL[k] for k in ("k1", "k2", "theta")},
                           "surface_predicted": {"real_part": float(surfaces["real_part"](k1, k2)),
                                                 "freq_hz": float(surfaces["freq_hz"](k1, k2))}}}
    return FitResult(method=FitMethod.RSM, params=params, achieved=achieved,
                     targets=targets, tables=tables)


def _scan_tables(fscan, tscan):
    """The initialisation scans beside the paper's results (JSON-ready)."""
    return {
        "frequency_vs_k1": {"k1": fscan["k1"].tolist(), "freq_hz": fscan["freq_hz"].tolist(),
                            "error_pct": fscan["error_pct"].tolist(),
                            "k1_best": fscan["k1_best"], "paper_k1_best": PAPER_SCANS["k1_best"]},
        "hopf_vs_theta": {"theta": tscan["theta"].tolist(),
                          "hopf_mu": [None if math.isnan(m) else m for m in tscan["hopf_mu"]],
                          "theta_at_target": tscan["theta_at_target"],
                          "paper_theta_at_target": PAPER_SCANS["theta_mu0"]},
    }


def _table2(t2):
    """Table 2 rows (DesignPoint) beside the paper's printed real parts."""
    return [{"k1": d.k1, "k2": d.k2, "theta": d.theta, "real_part": d.re,
             "paper_real_part": pr, "rel_diff": _rel(d.re, pr)}
            for d, (_, _, pr) in zip(t2, PAPER_TABLE2)]


def _table3(base, t3, targets):
    """Table 3 rows (DesignPoint) beside the paper's, and evaluated at its printed theta."""
    return [{"level_k1": lk1, "level_k2": lk2, "k1": d.k1, "k2": d.k2,
             "theta": d.theta, "paper_theta": pth, "rel_diff_theta": _rel(d.theta, pth),
             "real_part": d.re, "paper_real_part": pre, "rel_diff_real_part": _rel(d.re, pre),
             "freq_hz": d.freq_hz, "paper_freq_hz": pf, "rel_diff_freq": _rel(d.freq_hz, pf),
             "real_part_at_paper_theta": model.max_real_part(base.replace(k1=d.k1, k2=d.k2, theta=pth),
                                                             targets.mu_re),
             "freq_hz_at_paper_theta": _coalescence_any(base.replace(k1=d.k1, k2=d.k2, theta=pth))}
            for d, (lk1, lk2, pth, pre, pf) in zip(t3, PAPER_TABLE3)]


def _surface_tables(surfaces, k1_center, k2_center, delta):
    """The response surfaces: scaled and raw coefficients beside Eq. 19-21."""
    return {name: {"scaled_coeffs": s.coeffs.tolist(), "raw_coeffs": s.raw_coefficients().tolist(),
                   "paper_raw_coeffs": list(PAPER_EQ_COEFFS[name]), "rms_residual": s.rms_residual,
                   "k1_center": k1_center, "k2_center": k2_center, "delta": delta}
            for name, s in surfaces.items()}
