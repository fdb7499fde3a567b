"""What each output message of the engine holds: the one place that builds them.

Owns: the VibrationState field list (:data:`VIBRATION_FIELDS`, message order),
:class:`RiskReport` (a SquealRisk's content, with ``speed_margin`` computed here
and nowhere else) and :class:`TickOutputs` (what one :meth:`Engine.tick
<brake_squeal.sim.engine.Engine.tick>` produced). The CDR packers in
:mod:`brake_squeal.sim.cdr` serialise these; the ROS layer fills message objects
from the same field lists (``brake_squeal.ros.messages``).

May import: the core; nothing of ROS or MCAP.
"""

import math
from dataclasses import dataclass, field

__all__ = ["VIBRATION_FIELDS", "RISK_FLOAT_FIELDS", "RiskReport", "TickOutputs", "finite_or"]

#: The 11 float64 fields of brake_squeal_msgs/VibrationState after the header, in order.
VIBRATION_FIELDS = ("x", "y", "x_dot", "y_dot", "friction_coefficient", "sliding_speed",
                    "brake_force", "window_s", "y_dot_peak", "y_dot_rms", "dominant_freq_hz")
#: The 7 float64 fields of brake_squeal_msgs/SquealRisk after squeal and level, in order.
RISK_FLOAT_FIELDS = ("max_real_part", "min_damping_ratio", "squeal_freq_hz", "hopf_margin",
                     "speed_margin", "sliding_speed", "brake_force")


def finite_or(x, default=0.0):
    """``float(x)`` if finite, else ``default`` (nothing non-finite is published)."""
    x = float(x)
    return x if math.isfinite(x) else default


@dataclass(frozen=True)
class RiskReport:
    """Content of one SquealRisk message (SI units).

    Attributes
    ----------
    stamp_ns : int
        Time of the assessment on the node clock [ns].
    squeal : bool
    level : int
        ``RiskLevel`` value (= ``SquealRisk.LEVEL_*``).
    max_real_part : float
        [1/s] (0 when STALE).
    min_damping_ratio : float
        [-]
    squeal_freq_hz : float
        [Hz]
    hopf_margin : float
        mu0 - mu [-].
    speed_margin : float
        |sliding speed| - critical speed [m/s].
    sliding_speed : float
        [m/s]
    brake_force : float
        [N]
    reason : str
    """

    stamp_ns: int
    squeal: bool
    level: int
    max_real_part: float
    min_damping_ratio: float
    squeal_freq_hz: float
    hopf_margin: float
    speed_margin: float
    sliding_speed: float
    brake_force: float
    reason: str

    @classmethod
    def build(cls, now_ns, assessment, op, speed, force, critical_speed):
        """The report of ``assessment`` at the operating point ``op`` (None when STALE).

        Parameters
        ----------
        now_ns : int
        assessment : RiskAssessment
        op : OperatingPoint or None
        speed, force : float
            Held sliding speed [m/s] and brake force [N].
        critical_speed : float
            [m/s]
        """
        speed, force = finite_or(speed), finite_or(force)
        if op is None:
            margins = (0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            margins = (finite_or(op.max_real_part), finite_or(op.min_damping_ratio),
                       finite_or(op.freq_hz), finite_or(op.hopf_margin),
                       finite_or(abs(speed) - critical_speed))
        return cls(int(now_ns), bool(assessment.squeal), int(assessment.level), *margins,
                   speed, force, assessment.reason)

    def floats(self):
        """tuple of float: the :data:`RISK_FLOAT_FIELDS` values in message order."""
        return (self.max_real_part, self.min_damping_ratio, self.squeal_freq_hz,
                self.hopf_margin, self.speed_margin, self.sliding_speed, self.brake_force)


@dataclass
class TickOutputs:
    """What one tick produced, in order of time.

    Attributes
    ----------
    states : list of (int, tuple)
        ``(stamp_ns, values)``: a VibrationState at simulated time ``stamp_ns``
        [ns], ``values`` the :data:`VIBRATION_FIELDS` (all finite).
    risks : list of RiskReport
    squeal : list of (int, bool)
        ``(stamp_ns, flag)``: changes of the squeal flag (at most one per assessment).
    accepted : int
        Input samples accepted in this tick.
    """

    states: list = field(default_factory=list)
    risks: list = field(default_factory=list)
    squeal: list = field(default_factory=list)
    accepted: int = 0
