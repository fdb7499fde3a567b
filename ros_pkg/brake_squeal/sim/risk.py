"""Squeal-risk classification from the eigenvalue margins of steady sliding.

Owns: :class:`RiskClassifier`, :class:`RiskThresholds` (their specs) and the levels.
May import: the core (errors, validation); no ROS, no MCAP.

Pure core (no ROS): the node feeds it :class:`~brake_squeal.stability.OperatingPoint`
objects (the model linearised at the current sliding speed and brake force) and
publishes what it returns.

Where the default thresholds sit, and why
-----------------------------------------
The linearisation about steady sliding has two destabilising mechanisms
(``stability`` module, NOTES.md):

* the negative friction-velocity slope of Eq. 23 adds about 2.5 N s/m of
  *negative* damping at F_brake = 100 N: the largest real part is a weak
  +2 to +4 1/s at every speed above the flutter region (3.5 m/s -> 3.8 1/s,
  5 m/s -> 2.3 1/s, published parameters, c1 = c2 = 0). That is a slow
  drift of the envelope, not squeal;
* mode-coupling flutter, once mu(v) reaches the Hopf point mu0, grows at
  order 100 1/s at ~7.2 kHz (2.5 m/s -> 105 1/s, 0.5 m/s -> 251 1/s): squeal.

The slope term smooths the coalescence, so the growth rate falls continuously
from ~100 1/s to ~4 1/s between 2.5 and 3.5 m/s (2.8 -> 57, 2.9 -> 28,
3.0 -> 9.2, 3.1 -> 6.4, 3.2 -> 5.3 1/s). A threshold between the two
mechanisms separates them: the default ``squeal_on = 6.0`` 1/s (equal to
:data:`brake_squeal.stability.DEFAULT_GROWTH_THRESHOLD`, the critical speed of
the ``stability`` command) is crossed at v = 3.13 m/s for the published
parameters at F_brake = 100 N: close to the paper's "about 3.1 m/s" and above
the pure coupling onset v_c = (mu_s - mu0)/mu_k = 2.92 m/s.

Hysteresis: the flag turns on when the growth rate rises above ``squeal_on``
and off only when it falls below ``squeal_off`` (default 5.3 1/s, crossed at
3.195 m/s), so with falling speed the flag rises at 3.13 m/s and with rising
speed it drops at 3.195 m/s: both inside the required 2.8-3.2 m/s window, and
a speed noise of a few cm/s at the boundary cannot make it chatter. (A wider
band such as squeal_off = 4.5 would release only at ~3.33 m/s.)

``WARN`` (stable or weakly unstable, close to the flutter region): growth above
``warn_on`` (default 4.0 1/s, i.e. below ~3.45 m/s at 100 N) and off below
``warn_off`` (3.6 1/s, ~3.57 m/s).

Note that the slope term scales with the brake force: at F_brake = 200 N the
6 1/s crossing moves to ~4.0 m/s, at 300 N to ~6.1 m/s, so a pressure sweep at
constant speed also crosses the boundary. A stopped disc (v = 0) or a released
brake (F = 0) has no friction and is classified OK.
"""

import enum
import functools
import math
from dataclasses import dataclass

from brake_squeal.errors import ParameterError
from brake_squeal.validation import Specified, spec_field, specs_of

__all__ = ["RiskLevel", "RiskThresholds", "RiskAssessment", "RiskClassifier",
           "THRESHOLD_SPECS"]


class RiskLevel(enum.IntEnum):
    """Risk level; values equal the ``SquealRisk.LEVEL_*`` message constants."""

    OK = 0        #: stable, margins comfortable
    WARN = 1      #: close to the flutter region (or a non-finite assessment)
    SQUEAL = 2    #: mode-coupling instability: squeal expected
    STALE = 3     #: inputs too old to assess


@dataclass(frozen=True)
class RiskThresholds(Specified):
    """Growth-rate thresholds [1/s] with hysteresis (see the module docstring).

    Ordering enforced: ``warn_off < warn_on <= squeal_off < squeal_on``, all > 0.

    Raises
    ------
    ParameterError
        Non-finite, non-positive or mis-ordered thresholds (the message names them).
    """

    squeal_on: float = spec_field("squeal_on", 6.0, "1/s", "growth rate (max real part) above "
                                  "which squeal is flagged", 0.0, None, low_open=True)
    squeal_off: float = spec_field("squeal_off", 5.3, "1/s", "growth rate below which a squeal "
                                   "flag is released (hysteresis, < squeal_on)", 0.0, None,
                                   low_open=True)
    warn_on: float = spec_field("warn_on", 4.0, "1/s", "growth rate above which the level is "
                                "WARN (<= squeal_off)", 0.0, None, low_open=True)
    warn_off: float = spec_field("warn_off", 3.6, "1/s", "growth rate below which WARN is "
                                 "released (< warn_on)", 0.0, None, low_open=True)

    _KIND = "threshold"

    def __post_init__(self):
        super().__post_init__()
        if not self.squeal_off < self.squeal_on:
            raise ParameterError(f"squeal_off must be < squeal_on, got squeal_off = "
                                 f"{self.squeal_off:g} >= squeal_on = {self.squeal_on:g}")
        if not self.warn_on <= self.squeal_off:
            raise ParameterError(f"warn_on must be <= squeal_off, got warn_on = {self.warn_on:g} "
                                 f"> squeal_off = {self.squeal_off:g}")
        if not self.warn_off < self.warn_on:
            raise ParameterError(f"warn_off must be < warn_on, got warn_off = {self.warn_off:g} "
                                 f">= warn_on = {self.warn_on:g}")


#: Threshold specs (:class:`~brake_squeal.validation.ParamSpec`) by name; node parameters use these names.
THRESHOLD_SPECS = specs_of(RiskThresholds)


@dataclass(frozen=True)
class RiskAssessment:
    """Result of one classification.

    Attributes
    ----------
    level : RiskLevel
    squeal : bool
        ``level == SQUEAL``.
    reason : str
        Short human-readable explanation.
    """

    level: RiskLevel
    squeal: bool
    reason: str


@functools.lru_cache(maxsize=8)
def _where(speed, force, _sign_v, _sign_f):
    """The operating point of a reason, ``v = .. m/s, F = .. N`` (formatted once for every
    mode of a bank: they share it; the signs are part of the key, as -0.0 == 0.0 prints
    "-0")."""
    return f"v = {speed:.3g} m/s, F = {force:.4g} N"


class RiskClassifier:
    """Classify operating points with hysteresis so the flag does not chatter.

    Parameters
    ----------
    thresholds : RiskThresholds, optional
        Default thresholds when omitted.

    Attributes
    ----------
    level : RiskLevel
        Level of the last classification (OK initially).
    """

    def __init__(self, thresholds=None):
        self.thresholds = RiskThresholds() if thresholds is None else thresholds
        self.level = RiskLevel.OK
        self._fresh = True

    def reset(self):
        """Forget the hysteresis state (the next point is classified from scratch)."""
        self.level = RiskLevel.OK
        self._fresh = True

    def set_thresholds(self, thresholds):
        """Use new thresholds from the next classification on (state kept)."""
        self.thresholds = thresholds

    def stale(self, reason="inputs stale"):
        """Mark the assessment stale (no recent input); hysteresis restarts afterwards.

        Returns
        -------
        RiskAssessment
        """
        self.level = RiskLevel.STALE
        self._fresh = True
        return RiskAssessment(RiskLevel.STALE, False, str(reason))

    def classify(self, op):
        """Classify one operating point.

        Parameters
        ----------
        op : OperatingPoint
            From :func:`brake_squeal.stability.operating_point` (any object with
            ``max_real_part`` [1/s], ``speed`` [m/s], ``force`` [N], ``freq_hz``
            [Hz] and ``hopf_margin`` attributes).

        Returns
        -------
        RiskAssessment
        """
        g = float(op.max_real_part)
        th = self.thresholds
        if not math.isfinite(g):
            self.level, self._fresh = RiskLevel.WARN, True
            return RiskAssessment(RiskLevel.WARN, False, "non-finite eigenvalues: cannot assess")
        prev = None if self._fresh else self.level
        self._fresh = False
        if prev is RiskLevel.SQUEAL:
            squeal = g > th.squeal_off
        else:
            squeal = g > th.squeal_on
        if squeal:
            level = RiskLevel.SQUEAL
        elif prev in (RiskLevel.SQUEAL, RiskLevel.WARN):
            level = RiskLevel.WARN if g > th.warn_off else RiskLevel.OK
        else:
            level = RiskLevel.WARN if g > th.warn_on else RiskLevel.OK
        self.level = level
        v, f = op.speed, op.force
        where = _where(v, f, math.copysign(1.0, v), math.copysign(1.0, f))
        if level is RiskLevel.SQUEAL:
            reason = (f"mode-coupling flutter: growth {g:.3g} 1/s > "
                      f"{th.squeal_off if prev is RiskLevel.SQUEAL else th.squeal_on:g} 1/s "
                      f"at {op.freq_hz:.0f} Hz ({where})")
        elif level is RiskLevel.WARN:
            reason = f"near the flutter region: growth {g:.3g} 1/s ({where})"
        elif g > 0.0:
            reason = f"weak friction-slope growth {g:.3g} 1/s only ({where})"
        else:
            reason = f"stable: growth {g:.3g} 1/s ({where})"
        return RiskAssessment(level, level is RiskLevel.SQUEAL, reason)
