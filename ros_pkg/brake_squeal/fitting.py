"""Parameter determination of the minimal model (paper Sec. 2.3 and 3): the direct and the
curve fits, and the public face of both methods.

Owns: the direct fit (:func:`fit_direct`), the choice of method (:func:`fit`), the
comparison of both methods with the paper (:class:`FitComparison`, :func:`compare_methods`)
and the curve fit (:func:`fit_curve`, :class:`CurveFit` and its pieces). Re-exports the
shared targets and result (:mod:`brake_squeal.fit_targets`) and the paper's RSM pipeline
(:mod:`brake_squeal.rsm`), so ``fitting.fit_rsm``, ``fitting.FitTargets``, ... are here too.
May import: ``convergence``, ``errors``, ``fit_targets``, ``model``, ``params``, ``rsm``;
no ROS, no MCAP.

Two methods:

``rsm``
    The paper's pipeline (:mod:`brake_squeal.rsm`): initialisation scans (Figures 6 and 7),
    the steepest-ascent design (Table 2), a central composite design around
    k1 = 2.37e9, k2 = 2.1e9 N/m with delta = 0.03e9 N/m and theta tuned per
    point so that mu0 = 0.4 (Table 3), quadratic response surfaces (Eq. 15-18)
    and Eq. 22 solved for (k1, k2) with theta from the surface of Eq. 21.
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

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, root

from brake_squeal import convergence, model
from brake_squeal.errors import ConvergenceError, ParameterError
from brake_squeal.fit_targets import (PAPER_FINAL, FitMethod, FitResult, FitTargets, achieved_values,
                                      tune_theta)
from brake_squeal.params import ModelParams
from brake_squeal.rsm import (PAPER_EQ_COEFFS, PAPER_TABLE2, PAPER_TABLE3, DesignPoint,
                              ResponseSurface, central_composite, design_point, fit_response_surface,
                              fit_rsm, frequency_scan, steepest_ascent, theta_scan)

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
        k_scaled = k / scale
        a = ma * mb
        b = ma * k_scaled[:, 1, 1] + mb * k_scaled[:, 0, 0]
        c = k_scaled[:, 0, 0] * k_scaled[:, 1, 1] - k_scaled[:, 0, 1] * k_scaled[:, 1, 0]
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
