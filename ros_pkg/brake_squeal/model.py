"""Linear 2-DoF mode-coupling model of disc-brake squeal (paper Sec. 2.2).

May import: ``errors``, ``validation``; no ROS, no MCAP.

Coordinates ``x = (X, Y)``: X is the disc torsional displacement [m], Y the pad
normal displacement [m]. The equations of motion are
``M x'' + C(mu) x' + K(mu) x = F`` (paper Eq. 4-8) with the erratum of Eq. 7
applied: the second row of K is ``[-k1 tan(theta), +k1]`` (Eq. 1 gives +k1; only
+k1 reproduces the paper's Table 3).

State-space convention: ``phi' = A phi`` with ``phi = (X, Y, X', Y')`` and
``A = [[0, I], [-M^-1 K, -M^-1 C]]``. This is the negative of the paper's Eq. 12
matrix (which is written ``phi' + A phi = 0``), so eigenvalues are reported as
the paper reports them: ``lambda = a + i omega`` with ``a > 0`` unstable.
``a`` is in 1/s; ``omega`` in rad/s; frequencies in Hz are ``omega / (2 pi)``.
"""

import math

import numpy as np

__all__ = [
    "mass_matrix",
    "damping_matrix",
    "stiffness_matrix",
    "force_vector",
    "static_equilibrium",
    "state_matrix",
    "eigenvalues",
    "frequencies_hz",
    "damping_ratios",
    "max_real_part",
    "omega_scale",
]


def mass_matrix(p):
    """Mass matrix M (Eq. 5).

    Parameters
    ----------
    p : ModelParams

    Returns
    -------
    ndarray, shape (2, 2)
        [kg].
    """
    t = np.tan(p.theta)
    return np.array([[p.m2 * (t * t + 1.0), 0.0], [0.0, p.m1]])


def damping_matrix(p, mu):
    """Damping matrix C(mu) (Eq. 6).

    Parameters
    ----------
    p : ModelParams
    mu : float
        Friction coefficient [-].

    Returns
    -------
    ndarray, shape (2, 2)
        [N s/m].
    """
    return _contact_matrix(p.c1, p.c2, np.tan(p.theta), mu)


def stiffness_matrix(p, mu):
    """Stiffness matrix K(mu) (Eq. 7 with the erratum K[1][1] = +k1).

    Parameters
    ----------
    p : ModelParams
    mu : float
        Friction coefficient [-].

    Returns
    -------
    ndarray, shape (2, 2)
        [N/m].
    """
    return _contact_matrix(p.k1, p.k2, np.tan(p.theta), mu)


def _contact_matrix(a1, a2, t, mu):
    """The shape C(mu) and K(mu) share (Eq. 6, 7): pad element ``a1`` (c1 or k1) through the
    contact of tangent ``t``, disc element ``a2`` (c2 or k2), shape (2, 2)."""
    return np.array([
        [a1 * (t * t - mu * t) + a2 * (1.0 + mu * t), a1 * (mu - t)],
        [-a1 * t, a1],
    ])


def force_vector(p):
    """Brake force vector F (Eq. 8).

    Parameters
    ----------
    p : ModelParams

    Returns
    -------
    ndarray, shape (2,)
        [N].
    """
    return np.array([0.0, -p.F_brake])


def static_equilibrium(p, mu):
    """Static equilibrium ``x0`` solving ``K(mu) x0 = F`` (Eq. 9).

    Parameters
    ----------
    p : ModelParams
    mu : float
        Friction coefficient [-].

    Returns
    -------
    ndarray, shape (2,)
        ``(X0, Y0)`` [m].
    """
    return np.linalg.solve(stiffness_matrix(p, mu), force_vector(p))


def state_matrix(p, mu):
    """State matrix ``A`` of ``phi' = A phi``, ``phi = (X, Y, X', Y')``.

    Parameters
    ----------
    p : ModelParams
    mu : float
        Friction coefficient [-].

    Returns
    -------
    ndarray, shape (4, 4)
        [1/s] and [1/s^2] blocks.
    """
    minv = np.diag(1.0 / np.diag(mass_matrix(p)))
    a = np.zeros((4, 4))
    a[0:2, 2:4] = np.eye(2)
    a[2:4, 0:2] = -minv @ stiffness_matrix(p, mu)
    a[2:4, 2:4] = -minv @ damping_matrix(p, mu)
    return a


def eigenvalues(p, mu):
    """Eigenvalues of the state matrix, sorted by descending imaginary part.

    Parameters
    ----------
    p : ModelParams
    mu : float
        Friction coefficient [-].

    Returns
    -------
    ndarray of complex, shape (4,)
        ``a + i omega``: real part [1/s], imaginary part [rad/s].
    """
    lam = np.linalg.eigvals(state_matrix(p, mu))
    return lam[np.argsort(-lam.imag, kind="stable")]


def frequencies_hz(lam):
    """Modal frequencies ``|Im(lambda)| / (2 pi)``.

    Parameters
    ----------
    lam : array_like of complex, shape (...)
        Eigenvalues [1/s].

    Returns
    -------
    ndarray, shape (...)
        [Hz].
    """
    return np.abs(np.imag(lam)) / (2.0 * np.pi)


def damping_ratios(lam):
    """Damping ratios ``zeta = -a / sqrt(a^2 + omega^2)`` (Eq. 14).

    Parameters
    ----------
    lam : array_like of complex, shape (...)
        Eigenvalues [1/s].

    Returns
    -------
    ndarray, shape (...)
        [-]; negative for unstable modes.
    """
    lam = np.asarray(lam)
    mag = np.abs(lam)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(mag > 0, -lam.real / np.where(mag > 0, mag, 1.0), 0.0)


def max_real_part(p, mu):
    """Largest real part of the eigenvalues at ``mu``.

    Parameters
    ----------
    p : ModelParams
    mu : float
        Friction coefficient [-].

    Returns
    -------
    float
        [1/s]; > 0 means unstable (squeal).
    """
    return float(np.max(np.linalg.eigvals(state_matrix(p, mu)).real))


def omega_scale(p):
    """The largest uncoupled natural frequency ``sqrt(max(k1, k2) / min(m1, m2))`` [rad/s]
    of ``p`` (a ModelParams): the magnitude of the model's eigenvalues. An eigenvalue from
    the state matrix is rounded to ``~EPS`` times this (more near a coalescence), so it
    scales the residual tolerance of a root of the real part
    (:func:`brake_squeal.convergence.bracketed_root`)."""
    return math.sqrt(max(p.k1, p.k2) / min(p.m1, p.m2))
