"""Acceptance of solver results by their residual, not by the solver's progress flag.

Owns: :data:`EPS`, :func:`solve` (a system of equations, MINPACK ``hybrd`` through
``fsolve``), :func:`bracketed_root` (Brent's method on a sign change) and
:func:`least_squares_accepted` (a least-squares fit's first-order optimality), each
returning a result only when its residual (or its bracket, or its gradient) is within a
tolerance derived from the problem's scale and machine epsilon, and raising
:class:`~brake_squeal.errors.ConvergenceError` with the residual reached otherwise.
May import: numpy, scipy.optimize, ``errors``.

Why: a solver's flag says whether *its* stopping test fired, and that test sits at the
rounding floor of the machine's arithmetic. MINPACK's ``fsolve`` returns ``ier = 5``
("not making good progress") on one CPU and ``ier = 1`` on another for the same
equations, at a residual of 1e-16 on both (an AMD EPYC, OpenBLAS's Haswell kernel). What
is portable is the residual: a root is a root when the equations vanish to their
rounding, whatever path the iteration took to get there.
"""

import math

import numpy as np
from scipy import optimize

from brake_squeal.errors import ConvergenceError

__all__ = ["EPS", "solve", "bracketed_root", "least_squares_accepted"]

#: Machine epsilon of float64.
EPS = float(np.finfo(float).eps)


def solve(fun, x0, *, residual_tol, xtol=1e-13, what="the system"):
    """Root of ``fun`` (``fsolve``, MINPACK ``hybrd``), accepted by its residual.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> array_like, shape (n,)``: the residuals, scaled so that they are
        dimensionless and of order one (relative errors).
    x0 : array_like, shape (n,)
        Start.
    residual_tol : float
        Largest accepted ``max |fun(x)|``. Derive it from the residuals' rounding
        (a few tens of ``EPS`` times the number of terms in each) with a margin, not
        from the solver's own tolerance.
    xtol : float
        The solver's step tolerance (when it stops; acceptance does not depend on it).
    what : str
        Names the equations in the error message.

    Returns
    -------
    x : ndarray, shape (n,)
    residual : ndarray, shape (n,)
        ``fun(x)``.

    Raises
    ------
    ConvergenceError
        ``max |fun(x)| > residual_tol``; the message states the residual reached and the
        solver's own message.
    """
    x, _info, _ier, msg = optimize.fsolve(fun, x0, full_output=True, xtol=xtol)
    res = np.asarray(fun(x), dtype=float)
    worst = float(np.max(np.abs(res))) if res.size else 0.0
    if not worst <= residual_tol:
        raise ConvergenceError(f"{what} has no solution near the start: residual {worst:.3g} "
                               f"> {residual_tol:.3g} ({' '.join(msg.split())})")
    return np.asarray(x, dtype=float), res


def bracketed_root(f, a, b, *, xtol, rtol=4 * EPS, f_scale=1.0, what="f"):
    """Root of a continuous ``f`` on ``[a, b]`` where ``f(a)`` and ``f(b)`` differ in sign
    (Brent's method), accepted by its bracket or its residual.

    Brent's method keeps a bracket of the sign change; its ``converged`` flag says
    whether the bracket shrank below ``xtol + rtol |x|`` within its iteration budget.
    When it did not, the root is still accepted if ``|f(x)|`` is at the rounding floor
    of ``f``: ``<= 64 EPS f_scale``.

    Parameters
    ----------
    f : callable
        ``f(x) -> float``.
    a, b : float
        Bracket.
    xtol, rtol : float
        Absolute and relative tolerance on the root.
    f_scale : float
        Magnitude of the terms ``f`` is computed from (its rounding is ``~EPS f_scale``).
    what : str
        Names ``f`` in the error message.

    Returns
    -------
    float

    Raises
    ------
    ConvergenceError
        Neither the bracket nor the residual is within tolerance; the message states both.
    """
    x, r = optimize.brentq(f, a, b, xtol=xtol, rtol=rtol, full_output=True, disp=False)
    if r.converged:
        return float(x)
    fx = abs(float(f(x)))
    if fx <= 64.0 * EPS * abs(f_scale):
        return float(x)
    raise ConvergenceError(f"no root of {what} in [{a:.6g}, {b:.6g}]: |f| = {fx:.3g} at {x:.9g} "
                           f"after {r.iterations} iterations ({r.flag})")


def least_squares_accepted(sol, *, gtol_rel=1e-8):
    """Whether a ``scipy.optimize.least_squares`` result is a minimum, by its gradient.

    Accepted when the solver's own test fired (``status > 0``) or when the first-order
    optimality (``max |J^T r|``, ``sol.optimality``) is within ``gtol_rel`` of the scale
    ``max(1, |r|^2)``: the gradient of a converged fit is at the rounding floor of its
    residuals, whatever its step or budget test said (``status 0``, budget spent).

    Parameters
    ----------
    sol : scipy.optimize.OptimizeResult
        From ``least_squares``.
    gtol_rel : float
        Relative gradient tolerance.

    Returns
    -------
    accepted : bool
    message : str
        The solver's message and, when not accepted, the optimality reached.
    """
    scale = max(1.0, 2.0 * float(sol.cost))
    opt = float(sol.optimality)
    ok = bool(sol.status > 0) or (math.isfinite(opt) and opt <= gtol_rel * scale)
    msg = str(sol.message)
    if not ok:
        msg += f" (first-order optimality {opt:.3g} > {gtol_rel * scale:.3g})"
    return ok, msg
