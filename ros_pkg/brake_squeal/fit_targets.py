"""The targets of a parameter determination and its result, shared by every fit.

Owns: the finite-element targets (:class:`FitTargets`: coalescence frequency, Hopf point,
real part at mu = 0.9), the fit methods (:class:`FitMethod`), the result
(:class:`FitResult`), the CEA values a parameter set achieves (:func:`achieved_values`),
the paper's printed final parameters (:data:`PAPER_FINAL`) and theta tuned for a Hopf
point (:func:`tune_theta`, the method of the paper's Figure 7). The paper's RSM pipeline is
:mod:`brake_squeal.rsm`, the direct and curve fits :mod:`brake_squeal.fitting`.
May import: ``cea``, ``convergence``, ``errors``, ``model``, ``params``, ``validation``;
no ROS, no MCAP.
"""

import enum
from dataclasses import dataclass, field

import numpy as np

from brake_squeal import cea, convergence, model
from brake_squeal.errors import ConvergenceError
from brake_squeal.params import ModelParams
from brake_squeal.validation import check_positive, check_range

__all__ = ["FitMethod", "FitTargets", "FitResult", "PAPER_FINAL", "MU_SEARCH_MAX",
           "achieved_values", "hopf_mu", "tune_theta"]

#: Final parameters printed in Sec. 3 and the values the paper states for them.
PAPER_FINAL = {"k1": 2.3658e9, "k2": 2.0858e9, "theta": 0.0018,
               "hopf_mu": 0.4, "coalescence_hz": 7168.6, "re_at_mu_0_9": 711.8}
#: Upper end of the Hopf-point searches of the fits [-].
MU_SEARCH_MAX = 5.0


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
        check_range("target_mu0", self.mu0, 0.0, MU_SEARCH_MAX, low_open=True)
        check_positive("target_re", self.re)
        check_positive("mu_re", self.mu_re)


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
    h = cea.hopf_point(p, 0.0, MU_SEARCH_MAX)
    return {
        "coalescence_hz": None if h is None else h.freq_hz,
        "hopf_mu": None if h is None else h.mu,
        "re_at_mu_0_9": model.max_real_part(p, targets.mu_re),
    }


def hopf_mu(p):
    """The Hopf point mu0 of ``p`` in ``[0, MU_SEARCH_MAX]`` (:data:`MU_SEARCH_MAX` when there
    is none) [-]."""
    h = cea.hopf_point(p, 0.0, MU_SEARCH_MAX)
    return MU_SEARCH_MAX if h is None else h.mu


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
        return hopf_mu(p.replace(theta=th)) - mu0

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
