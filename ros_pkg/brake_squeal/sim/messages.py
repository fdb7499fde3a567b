"""What each output message of the engine holds: the one place that builds them.

Owns: the VibrationState field list (:data:`VIBRATION_FIELDS`, message order),
:class:`RiskReport` (a SquealRisk's content, with ``speed_margin`` computed here
and nowhere else) and :class:`TickOutputs` (what one half of an engine step, :meth:`Engine.assess
<brake_squeal.sim.engine.Engine.assess>` or :meth:`Engine.advance
<brake_squeal.sim.engine.Engine.advance>`, or a whole :meth:`Engine.tick
<brake_squeal.sim.engine.Engine.tick>` produced). The CDR packers in
:mod:`brake_squeal.sim.cdr` serialise these (:mod:`brake_squeal.sim.outputs` in one
order); the ROS layer fills message objects from the same field lists
(``brake_squeal.ros.msg_objects``).

May import: no module of the package (the standard library only); nothing of ROS or MCAP.
"""

import math
from dataclasses import dataclass, field

__all__ = ["VIBRATION_FIELDS", "VIBRATION_MODE_FIELDS", "RISK_FLOAT_FIELDS", "RISK_MODE_FIELDS",
           "RiskReport", "ModeRisk", "TickOutputs", "finite_or"]

#: The 11 float64 fields of brake_squeal_msgs/VibrationState after the header, in order.
VIBRATION_FIELDS = ("x", "y", "x_dot", "y_dot", "friction_coefficient", "sliding_speed",
                    "brake_force", "window_s", "y_dot_peak", "y_dot_rms", "dominant_freq_hz")
#: The per-mode arrays of VibrationState after the scalars, in order (float64[] each).
VIBRATION_MODE_FIELDS = ("mode_y_dot", "mode_y_dot_peak", "mode_dominant_freq_hz")
#: The 7 float64 fields of brake_squeal_msgs/SquealRisk after squeal and level, in order.
RISK_FLOAT_FIELDS = ("max_real_part", "min_damping_ratio", "squeal_freq_hz", "hopf_margin",
                     "speed_margin", "sliding_speed", "brake_force")
#: The per-mode arrays of SquealRisk after ``reason``, in order: string[], uint8[], bool[],
#: then float64[].
RISK_MODE_FIELDS = ("mode_names", "mode_level", "mode_squeal", "mode_freq_hz",
                    "mode_max_real_part", "mode_hopf_margin", "mode_critical_speed")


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
    mode_names : tuple of str
        The bank's modes in order; the ``mode_*`` tuples have one entry per mode.
    mode_level : tuple of int
    mode_squeal : tuple of bool
    mode_freq_hz, mode_max_real_part, mode_hopf_margin, mode_critical_speed : tuple of float
        [Hz], [1/s], [-], [m/s].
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
    mode_names: tuple = ()
    mode_level: tuple = ()
    mode_squeal: tuple = ()
    mode_freq_hz: tuple = ()
    mode_max_real_part: tuple = ()
    mode_hopf_margin: tuple = ()
    mode_critical_speed: tuple = ()

    @classmethod
    def build(cls, now_ns, assessment, top, speed, force, modes):
        """The report of the bank's ``assessment``; the scalar margins are those of mode ``top``.

        Parameters
        ----------
        now_ns : int
        assessment : RiskAssessment
            Of the bank (level, squeal flag, reason).
        top : ModeRisk or None
            The most unstable mode (None when STALE: zero margins).
        speed, force : float
            Held sliding speed [m/s] and brake force [N].
        modes : sequence of ModeRisk
            Every mode in bank order.
        """
        speed, force = finite_or(speed), finite_or(force)
        op = None if top is None else top.op
        if op is None:
            margins = (0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            margins = (finite_or(op.max_real_part), finite_or(op.min_damping_ratio),
                       finite_or(op.freq_hz), finite_or(op.hopf_margin),
                       finite_or(abs(speed) - top.critical_speed))
        rows = []                             # each mode's fields, in RISK_MODE_FIELDS order
        for m in modes:
            o, a = m.op, m.assessment
            rows.append((m.name, int(a.level), bool(a.squeal),
                         0.0 if o is None else finite_or(o.freq_hz),
                         0.0 if o is None else finite_or(o.max_real_part),
                         0.0 if o is None else finite_or(o.hopf_margin),
                         finite_or(m.critical_speed)))
        return cls(int(now_ns), bool(assessment.squeal), int(assessment.level), *margins,
                   speed, force, assessment.reason,
                   *(zip(*rows) if rows else ((),) * len(RISK_MODE_FIELDS)))

    def floats(self):
        """tuple of float: the :data:`RISK_FLOAT_FIELDS` values in message order."""
        return (self.max_real_part, self.min_damping_ratio, self.squeal_freq_hz,
                self.hopf_margin, self.speed_margin, self.sliding_speed, self.brake_force)

    def mode_arrays(self):
        """tuple: the :data:`RISK_MODE_FIELDS` values (tuples) in message order."""
        return (self.mode_names, self.mode_level, self.mode_squeal, self.mode_freq_hz,
                self.mode_max_real_part, self.mode_hopf_margin, self.mode_critical_speed)


@dataclass(frozen=True)
class ModeRisk:
    """One mode's latest assessment (see :class:`~brake_squeal.sim.monitor.RiskMonitor`).

    Attributes
    ----------
    name : str
    assessment : RiskAssessment
        With this mode's hysteresis.
    op : OperatingPoint or None
        The mode linearised at the held inputs (None while STALE).
    critical_speed : float
        Where this mode's growth rate crosses ``squeal_on`` at the held force [m/s].
    """

    name: str
    assessment: object
    op: object
    critical_speed: float


@dataclass
class TickOutputs:
    """What one tick produced, in order of time.

    Attributes
    ----------
    states : list of (int, tuple, tuple)
        ``(stamp_ns, values, mode_values)``: a VibrationState at simulated time
        ``stamp_ns`` [ns], ``values`` the :data:`VIBRATION_FIELDS` (all finite),
        ``mode_values`` the :data:`VIBRATION_MODE_FIELDS` (a tuple of floats per
        field, one per mode).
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
