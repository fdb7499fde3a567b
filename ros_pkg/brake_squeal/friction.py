"""Velocity-dependent friction laws (paper Sec. 4, Eq. 23) and their slope.

Owns: the friction laws (:class:`FrictionLaw`), the friction coefficient and its slope at
steady sliding, and the check of an operating point's inputs (:func:`check_inputs`).
May import: ``validation``; no ROS, no MCAP.

``v_rel = v - X'/cos(theta)`` is the relative sliding velocity [m/s].

``paper``
    ``mu = sign(v) (mu_s - mu_k |v_rel|)`` (Eq. 23, direction-aware): the friction
    force follows the direction of the disc's rotation, ``sign(v)``, and keeps it
    even when the disc's torsional velocity X'/cos(theta) exceeds |v| and the
    contact momentarily slides the other way. For v > 0 this is the paper's law
    exactly (the factor is 1.0: results are bit for bit those of the one-direction
    law); a backward application (v < 0) is its mirror image, and v = 0 is passed
    continuously (the fade below ``v_stop``). The magnitude reaches zero at
    ``|v_rel| = mu_s / mu_k`` (18.5 m/s for the defaults); it is clipped there
    (friction never changes sign within one direction). The paper's limit cycles
    stay below ~12 m/s of relative velocity, where the clip has no effect.
``signed``
    ``mu = (mu_s - mu_k |v_rel|) tanh(v_rel / v_reg)``: the force follows the
    sign of v_rel, smoothed over the regularisation speed ``v_reg``.

Both are multiplied by the contact factor ``min(1, |v|/v_stop) min(1, F/f_contact)``
so that a stopped disc (v = 0) or a released brake (F = 0) has no friction.
"""

import enum

import numpy as np

from brake_squeal.validation import check_range

__all__ = ["FrictionLaw", "MAX_SPEED", "MAX_FORCE", "check_inputs", "contact_factor", "direction",
           "friction_coefficient", "friction_slope"]

#: Largest accepted |disc sliding speed| [m/s] (a wheel at ~1000 km/h).
MAX_SPEED = 300.0
#: Largest accepted brake force [N].
MAX_FORCE = 1e6


def check_inputs(speed, force):
    """Validate operating inputs; returns ``(speed, force)`` as floats.

    Parameters
    ----------
    speed : float
        Disc sliding speed [m/s], ``|speed| <= MAX_SPEED``.
    force : float
        Brake force [N], ``0 <= force <= MAX_FORCE``.

    Returns
    -------
    (float, float)

    Raises
    ------
    ParameterError
        Non-finite or out-of-range value (the message names it).
    """
    return (check_range("speed", speed, -MAX_SPEED, MAX_SPEED),
            check_range("force", force, 0.0, MAX_FORCE))


class FrictionLaw(str, enum.Enum):
    """Friction law selector (ModelParams.friction_law)."""

    PAPER = "paper"
    SIGNED = "signed"

    @property
    def code(self):
        """int: code used by the compiled kernels (0 paper, 1 signed)."""
        return 0 if self is FrictionLaw.PAPER else 1


def contact_factor(p, v, force):
    """Fade factor of friction for a stopped disc or released brake.

    Parameters
    ----------
    p : ModelParams
    v : float or ndarray
        Disc sliding speed [m/s].
    force : float or ndarray
        Brake force [N].

    Returns
    -------
    float or ndarray
        In [0, 1].
    """
    return np.minimum(1.0, np.abs(v) / p.v_stop) * np.minimum(1.0, np.maximum(force, 0.0) / p.f_contact)


def friction_coefficient(p, v, x_dot, force=None):
    """Friction coefficient of the selected law.

    Parameters
    ----------
    p : ModelParams
    v : float or ndarray
        Disc sliding speed [m/s] (negative: a backward application).
    x_dot : float or ndarray
        Disc torsional velocity X' [m/s].
    force : float or ndarray, optional
        Brake force [N] (default ``p.F_brake``).

    Returns
    -------
    float or ndarray
        The effective (signed) mu [-] that enters the equations of motion:
        ``sign(v) mu(|v_rel|)`` for the paper law (v = 0 counts as forward; the
        fade makes it 0 there), ``mu(|v_rel|) tanh(v_rel / v_reg)`` for the signed law.
    """
    force = p.F_brake if force is None else force
    v_rel = v - x_dot / np.cos(p.theta)
    mag = np.maximum(p.mu_s - p.mu_k * np.abs(v_rel), 0.0)
    if FrictionLaw(p.friction_law) is FrictionLaw.SIGNED:
        mag = mag * np.tanh(v_rel / p.v_reg)
    else:
        mag = mag * direction(v)          # exactly 1.0 for v >= 0: the one-direction law
    return mag * contact_factor(p, v, force)


def direction(v):
    """Direction factor of the paper law: -1.0 for v < 0, else +1.0.

    Parameters
    ----------
    v : float or ndarray
        Disc sliding speed [m/s].

    Returns
    -------
    float or ndarray
    """
    if np.ndim(v) == 0:
        return -1.0 if v < 0.0 else 1.0
    return np.where(np.asarray(v) < 0.0, -1.0, 1.0)


def friction_slope(p, v, force=None):
    """Derivative d mu / d X' at steady sliding (X' = 0) [s/m].

    Parameters
    ----------
    p : ModelParams
    v, force : float
        Disc sliding speed [m/s] and brake force [N] (None: ``p.F_brake``).

    Returns
    -------
    float
        Slope of the effective (signed) mu of :func:`friction_coefficient`.
        For the paper law ``+mu_k / cos(theta)`` (times the contact factor) in
        both directions: with ``mu_eff = s mu_s - s mu_k |v - X'/c|``, ``s = sign(v)``,
        ``d|v_rel|/dX' = -s / c`` at X' = 0, so ``d mu_eff / dX' = s^2 mu_k / c``
        (the friction force grows with X' in the direction it acts: negative
        damping both ways). At v = 0 the law is not differentiable and the
        contact factor is 0, so the slope is 0.
    """
    force = p.F_brake if force is None else force
    c = np.cos(p.theta)
    if p.mu_s - p.mu_k * abs(v) <= 0.0:
        return 0.0                       # clipped: friction is zero and flat
    if FrictionLaw(p.friction_law) is FrictionLaw.SIGNED:
        th = np.tanh(v / p.v_reg)
        dg = -p.mu_k * np.sign(v) * th + (p.mu_s - p.mu_k * abs(v)) * (1.0 - th * th) / p.v_reg
    else:
        dg = -p.mu_k * np.sign(v)        # d mu(|u|) / du at u = v
        if v < 0.0:
            dg = -dg                     # mirrored for a backward application: mu_eff = -mu(|u|)
    return float(-dg / c * contact_factor(p, v, force))
