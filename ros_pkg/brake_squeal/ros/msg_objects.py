"""Message objects of the node's outputs, filled from the engine's field lists.

Owns: building ``VibrationState`` / ``SquealRisk`` / ``Bool`` objects from
:data:`brake_squeal.sim.messages.VIBRATION_FIELDS` and
:class:`~brake_squeal.sim.messages.RiskReport` (the fallback when the raw CDR
packers of :mod:`brake_squeal.sim.cdr` do not match this RMW's serialisation),
the check that they do (:func:`raw_packers_match`) and the output packers of that
fallback (:data:`MESSAGE_PACKERS`: rclpy's serialisation of these objects, for
:func:`brake_squeal.sim.outputs.step`).

May import: rclpy, the generated messages, ``sim.cdr``, ``sim.messages``,
``sim.outputs``.
"""

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Bool

from brake_squeal_msgs.msg import SquealRisk, VibrationState
from brake_squeal.sim.cdr import pack_risk, pack_state
from brake_squeal.sim.outputs import Packers
from brake_squeal.sim.messages import (RISK_FLOAT_FIELDS, RISK_MODE_FIELDS, VIBRATION_FIELDS,
                                       VIBRATION_MODE_FIELDS, RiskReport)

__all__ = ["stamp", "vibration_msg", "risk_msg", "bool_msg", "raw_packers_match",
           "MESSAGE_PACKERS"]


def stamp(ns):
    """builtin_interfaces/Time of ``ns`` [ns]."""
    ns = int(ns)
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def vibration_msg(stamp_ns, values, mode_values=((), (), ())):
    """VibrationState at ``stamp_ns`` with the :data:`VIBRATION_FIELDS` ``values`` and the
    :data:`VIBRATION_MODE_FIELDS` ``mode_values``."""
    m = VibrationState()
    m.header.stamp = stamp(stamp_ns)
    for name, v in zip(VIBRATION_FIELDS, values):
        setattr(m, name, v)
    for name, v in zip(VIBRATION_MODE_FIELDS, mode_values):
        setattr(m, name, list(v))
    return m


def risk_msg(report):
    """SquealRisk of a :class:`RiskReport`."""
    m = SquealRisk()
    m.header.stamp = stamp(report.stamp_ns)
    m.squeal = report.squeal
    m.level = report.level
    for name, v in zip(RISK_FLOAT_FIELDS, report.floats()):
        setattr(m, name, v)
    m.reason = report.reason
    for name, v in zip(RISK_MODE_FIELDS, report.mode_arrays()):
        setattr(m, name, list(v))
    return m


def bool_msg(flag):
    """std_msgs/Bool."""
    return Bool(data=bool(flag))


def raw_packers_match():
    """True if the CDR packers give what rclpy deserialises to the same messages."""
    vals = tuple(float(i) + 0.5 for i in range(len(VIBRATION_FIELDS)))
    modes = ((0.25, -1.5), (2.0, 3.0), (7000.0, 4000.0))
    rep = RiskReport(12_000_000_345, True, 2, *(float(i) - 2.5 for i in range(7)), "why",
                     ("a", "mode_b"), (2, 0), (True, False), (7.0e3, 4.0e3), (9.5, -1.0),
                     (-0.1, 0.2), (3.0, 1.0))
    try:
        return (deserialize_message(pack_state(12_000_000_345, vals, modes), VibrationState)
                == vibration_msg(12_000_000_345, vals, modes)
                and deserialize_message(pack_risk(rep), SquealRisk) == risk_msg(rep))
    except Exception:  # pragma: no cover - depends on the RMW
        return False


#: The output packers when the raw ones do not match this RMW: message objects serialized
#: by rclpy (published as those bytes, recorded as they are).
MESSAGE_PACKERS = Packers(lambda ns, values, mode_values: serialize_message(
                              vibration_msg(ns, values, mode_values)),
                          lambda report: serialize_message(risk_msg(report)),
                          lambda flag: serialize_message(bool_msg(flag)))
