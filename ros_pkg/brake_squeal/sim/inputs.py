"""The node's scalar inputs: decoding, gating and the held values.

Owns: :class:`InputTrack` (counters, rejections by reason, stamp order, the last
good value and when it came) and its kinds: the engine's two, :class:`PressureInput`
(FluidPressure [Pa] -> brake force [N]) and :class:`WheelInput` (JointState
[rad/s] -> sliding speed [m/s]), and the brake temperature, :class:`TemperatureInput`
(sensor_msgs/Temperature [degC] -> ``mu_s`` of the temperature table). Each takes a serialized CDR payload through the
struct fast path of :mod:`brake_squeal.sim.cdr`, with a full decoder handed in
for anything else (the node passes rclpy's, ``resimulate`` the MCAP one). The public
read-only view of a payload, :meth:`InputTrack.parse` (fast path) and
:meth:`InputTrack.peek` (the value it would hold), is what both the take and the
engine's wake-on-input check (``Engine.moves``) use (a payload peeked is decoded once: its
take reuses the decoding). For a driver with many samples at once
(``resimulate``), :meth:`InputTrack.all_accepted` tells in one pass whether taking them in
turn would accept every one, and :meth:`InputTrack.hold_run` then counts and holds a run of
them as :meth:`InputTrack.take` would one by one.

May import: ``sim.cdr``, the core (``temperature``); no ROS, no MCAP.
"""

import math
from collections import deque

import numpy as np

from brake_squeal.sim.cdr import (CdrError, fluid_pressure_offset, joint_state_layout, parse_fluid_pressure,
                                  parse_joint_state, parse_temperature, uniform_f64)
from brake_squeal.temperature import TEMPERATURE_RANGE_C

__all__ = ["InputTrack", "PressureInput", "WheelInput", "TemperatureInput", "STAMP_RESYNC_NS",
           "stamp_ns"]

#: Stamps this far ahead of a clock that jumped back are stale; a stamp this close
#: to the new clock re-synchronises the input's stamp order [ns].
STAMP_RESYNC_NS = 500_000_000
#: Payloads :meth:`InputTrack.peek` keeps decoded for :meth:`InputTrack.take` (per input).
PEEKED_KEPT = 8


def stamp_ns(stamp):
    """Nanoseconds of a ``builtin_interfaces/Time``-like object (``sec``, ``nanosec``)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class InputTrack:
    """Counters and held value of one input topic.

    Parameters
    ----------
    topic : str
        Resolved topic name (diagnostics, reasons).
    fallback : callable, optional
        ``fallback(raw) -> message`` for payloads the fast path does not take
        (any exception there counts the sample as undecodable).

    Attributes
    ----------
    topic : str
    received, accepted : int
    rejected : dict of str to int
        Rejections by reason (``non_finite``, ``negative``, ``out_of_range``,
        ``empty``, ``no_velocity``, ``joint_not_found``, ``stamp_backwards``,
        ``undecodable``).
    value : float or None
        Last good value (Pa or rad/s).
    last_accept_ns : int or None
        Node-clock time of the last accepted sample [ns].
    queue_full : int
        Steps at which the driver found the subscription queue full (counted through
        ``Engine.count_queue_full``).
    """

    def __init__(self, topic, fallback=None):
        self.topic = topic
        self.fallback = fallback
        self.received = 0
        self.accepted = 0
        self.rejected = {}
        self.queue_full = 0
        self.value = None
        self.last_accept_ns = None
        self.last_stamp_ns = None
        self.last_reject = ""
        self.stamp_resyncs = 0
        #: ``(raw, config, decoded)`` of the payloads :meth:`peek` decoded, newest last, for
        #: :meth:`take` to use instead of decoding them again (a driver that wakes per input
        #: peeks each sample on arrival and takes it at its next step).
        self._peeked = deque(maxlen=PEEKED_KEPT)

    @property
    def rejected_total(self):
        """int: all rejections."""
        return sum(self.rejected.values())

    def reject(self, reason, detail=""):
        """Count a rejected sample; returns False (so gates can ``return self.reject(...)``)."""
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.last_reject = f"{reason}{': ' + detail if detail else ''}"
        return False

    def check_stamp(self, st, now=None):
        """False (and counted) if the header stamp ``st`` [ns] goes backwards; 0 = unstamped.

        After the node clock jumped back (``now`` [ns] far behind the last stamp), a
        stamp close to the new clock re-synchronises instead: the source's clock
        jumped too (simulated time, a replayed recording started over).
        """
        if st and self.last_stamp_ns is not None and st < self.last_stamp_ns:
            if now is not None and self.last_stamp_ns - now > STAMP_RESYNC_NS \
                    and abs(st - now) <= STAMP_RESYNC_NS:
                self.stamp_resyncs += 1
            else:
                return self.reject("stamp_backwards",
                                   f"{(self.last_stamp_ns - st) * 1e-9:.3g} s back")
        if st:
            self.last_stamp_ns = st
        return True

    def _hold(self, value, now):
        self.value, self.last_accept_ns = value, now
        self.accepted += 1
        return True

    def take(self, raw, now, config):
        """Count, decode and check one serialized sample; True if accepted.

        The CDR fast path (:meth:`parse`) first; anything it does not take goes
        to the full decoder (:meth:`_from_message`); a sample neither decodes is
        counted ``undecodable``.
        """
        self.received += 1
        try:
            decoded = self._peeked_parse(raw, config) if self._peeked else self.parse(raw, config)
        except CdrError:
            try:
                decoded = self._from_message(self.fallback(raw), config)
            except Exception:  # noqa: BLE001 - whatever the decoder raises (or no decoder)
                return self.reject("undecodable")
        return self.accept(*decoded, now, config)

    def all_accepted(self, raws, config):
        """Whether :meth:`take` of ``raws`` in turn, from now on, would accept every one; and
        what each would hold. Read-only (nothing is counted or held).

        It answers only for the common case, in one pass: payloads laid out byte for byte
        as the first apart from their stamps and values (:func:`~brake_squeal.sim.cdr.uniform_f64`),
        every value good, the stamps positive and never going back (nor behind the last
        one taken). Anything else is None, and the caller takes the samples one by one.

        Parameters
        ----------
        raws : sequence of bytes
            Serialized samples, in arrival order.
        config : NodeConfig

        Returns
        -------
        (ndarray of int64, shape (m,), ndarray of float64, shape (m,)) or None
            Each sample's stamp [ns] and the value :meth:`take` would hold (Pa, rad/s, degC).
        """
        if not raws:
            return None
        try:
            got = self._uniform(raws, config)
        except CdrError:
            return None
        if got is None:
            return None
        stamps, values = got
        if not (np.isfinite(values).all() and self._good(values, config).all()):
            return None
        if stamps[0] <= 0 or (len(stamps) > 1 and (np.diff(stamps) < 0).any()):
            return None
        if self.last_stamp_ns is not None and stamps[0] < self.last_stamp_ns:
            return None
        return stamps, values

    @staticmethod
    def _uniform(raws, config):
        """(stamps [ns], held values) of payloads laid out as the first, else None (a kind
        without the one-pass path answers None)."""
        return None

    @staticmethod
    def _good(values, config):
        """bool array: which finite held values :meth:`accept` takes."""
        raise NotImplementedError

    def hold_run(self, count, value, stamp, now):
        """Count and hold ``count`` samples that :meth:`all_accepted` passed, the last of them
        with ``value`` and ``stamp`` [ns], taken at ``now`` [ns]: what :meth:`take` of each
        in turn does."""
        self.received += count
        self.accepted += count
        self.value, self.last_accept_ns, self.last_stamp_ns = value, now, stamp

    def peek(self, raw, config):
        """The value a serialized sample carries, before any check; nothing is counted.

        The decoded payload is kept (the last :data:`PEEKED_KEPT`): :meth:`take` of the same
        payload object uses it instead of decoding it again.

        Parameters
        ----------
        raw : bytes
            Serialized CDR payload.
        config : NodeConfig

        Returns
        -------
        float or None
            Pressure [Pa] or wheel speed [rad/s]; None when the sample carries none
            (the wheel joint missing or without a velocity).

        Raises
        ------
        CdrError
            The fast path does not take the payload.
        """
        decoded = self.parse(raw, config)
        self._peeked.append((raw, config, decoded))
        return self.select(*decoded[1:], config)

    def _peeked_parse(self, raw, config):
        """:meth:`parse` of ``raw``: what :meth:`peek` decoded of this very payload (the same
        object, with the same ``config``; its entry and the older ones are dropped), else
        decoded now."""
        peeked = self._peeked
        for i, (r, c, decoded) in enumerate(peeked):
            if r is raw and c is config:
                for _ in range(i + 1):
                    peeked.popleft()
                return decoded
        return self.parse(raw, config)

    @staticmethod
    def parse(raw, config):
        """Decode a serialized sample with the CDR fast path (no fallback).

        Returns
        -------
        tuple
            ``(stamp_ns, ...)``: the arguments of :meth:`accept` before ``now``.

        Raises
        ------
        CdrError
            The fast path does not take the payload.
        """
        raise NotImplementedError

    def age_s(self, now_ns):
        """Seconds since the last accepted sample (inf if none)."""
        return math.inf if self.last_accept_ns is None else (now_ns - self.last_accept_ns) * 1e-9

    def clock_jumped_back(self, now):
        """The node clock jumped back to ``now`` [ns]: no acceptance lies in the future."""
        if self.last_accept_ns is not None and self.last_accept_ns > now:
            self.last_accept_ns = now


class PressureInput(InputTrack):
    """Brake pressure (sensor_msgs/FluidPressure, Pa); the held value sets the brake force."""

    def accept(self, stamp, pa, now, config):
        """Check a pressure sample [Pa]; hold it if good.

        Parameters
        ----------
        stamp : int
            Header stamp [ns] (0 = unstamped).
        pa : float
            Brake pressure [Pa].
        now : int
            Node clock [ns].
        config : NodeConfig

        Returns
        -------
        bool
            True if accepted.
        """
        if not math.isfinite(pa):
            return self.reject("non_finite", repr(pa))
        if pa < 0.0:
            return self.reject("negative", f"{pa:g} Pa")
        if pa > config.max_pressure:
            return self.reject("out_of_range", f"{pa:g} Pa > max_pressure")
        if not self.check_stamp(stamp, now):
            return False
        return self._hold(pa, now)

    @staticmethod
    def parse(raw, config):
        """``(stamp_ns, pressure [Pa])`` of a serialized FluidPressure (see
        :meth:`InputTrack.parse`)."""
        return parse_fluid_pressure(raw)

    @staticmethod
    def _uniform(raws, config):
        off = fluid_pressure_offset(raws[0])
        return uniform_f64(raws, [(off, 2)], off)          # fluid_pressure, variance

    @staticmethod
    def _good(pa, config):
        """Which pressures [Pa] :meth:`accept` takes (finite ones)."""
        return (pa >= 0.0) & (pa <= config.max_pressure)

    @staticmethod
    def select(pa, config):
        """The pressure [Pa] of a decoded sample (it always carries one)."""
        return pa

    @staticmethod
    def model_value(pa, config):
        """The brake force [N] of a pressure ``pa`` [Pa]."""
        return pa * config.force_per_pascal

    @staticmethod
    def _from_message(msg, config):
        return stamp_ns(msg.header.stamp), float(msg.fluid_pressure)


class WheelInput(InputTrack):
    """Wheel speed (sensor_msgs/JointState, rad/s of ``wheel_joint``); sets the sliding speed."""

    def accept(self, stamp, names, vel, now, config):
        """Check a JointState sample; hold its wheel speed if good.

        ``names`` are the joint names (or just their count when ``wheel_joint`` is
        empty), ``vel`` the velocities [rad/s]; ``stamp``, ``now``, ``config`` and
        the result as for :meth:`PressureInput.accept`.
        """
        i, reason, detail = self.joint_index(names, vel, config)
        if i is None:
            return self.reject(reason, detail)
        w = vel[i]
        if not math.isfinite(w):
            return self.reject("non_finite", repr(w))
        v = self.model_value(w, config)
        if abs(v) > config.max_sliding_speed:
            return self.reject("out_of_range", f"|v| = {abs(v):g} m/s > max_sliding_speed")
        if not self.check_stamp(stamp, now):
            return False
        return self._hold(w, now)

    @staticmethod
    def joint_index(names, vel, config):
        """Where the wheel speed of a decoded JointState is: the one joint selection.

        Parameters
        ----------
        names : list of str or int
            Joint names (or their count when ``wheel_joint`` is empty).
        vel : sequence of float
            Velocities [rad/s].
        config : NodeConfig

        Returns
        -------
        (int or None, str, str)
            The index into ``vel`` (``wheel_joint``'s, else 0) with ``""``, ``""``; or
            None with the rejection reason and its detail.
        """
        joint = config.wheel_joint
        if len(vel) == 0:
            n_names = len(names) if joint else names
            return None, ("empty" if n_names == 0 else "no_velocity"), ""
        if not joint:
            return 0, "", ""
        try:
            i = names.index(joint)
        except ValueError:
            return None, "joint_not_found", repr(joint)
        if i >= len(vel):
            return None, "no_velocity", f"{joint!r} has no velocity entry"
        return i, "", ""

    @classmethod
    def select(cls, names, vel, config):
        """The wheel speed [rad/s] of a decoded sample, or None (:meth:`joint_index`)."""
        i = cls.joint_index(names, vel, config)[0]
        return None if i is None else vel[i]

    @staticmethod
    def parse(raw, config):
        """``(stamp_ns, names, velocities [rad/s])`` of a serialized JointState (see
        :meth:`InputTrack.parse`; ``names`` is the count when ``wheel_joint`` is empty)."""
        return parse_joint_state(raw, bool(config.wheel_joint))

    @classmethod
    def _uniform(cls, raws, config):
        _stamp, names, arrays = joint_state_layout(raws[0], bool(config.wheel_joint))
        vo, nv = arrays[1]
        i = cls.joint_index(names, range(nv), config)[0]
        if i is None:
            return None
        return uniform_f64(raws, arrays, vo + 8 * i)

    @classmethod
    def _good(cls, w, config):
        """Which wheel speeds [rad/s] :meth:`accept` takes (finite ones)."""
        return np.abs(cls.model_value(w, config)) <= config.max_sliding_speed

    @staticmethod
    def model_value(w, config):
        """The sliding speed [m/s] of a wheel speed ``w`` [rad/s]."""
        return w * config.pad_radius

    @staticmethod
    def _from_message(msg, config):
        names = list(msg.name) if config.wheel_joint else len(msg.name)
        return stamp_ns(msg.header.stamp), names, [float(x) for x in msg.velocity]


class TemperatureInput(InputTrack):
    """Brake temperature (sensor_msgs/Temperature, degC); the held value picks ``mu_s`` from
    the temperature table (:meth:`temperature_c`: the ``temperature_c`` parameter until the
    first sample, the last sample's value after, also when it is old: STALE is a WARN)."""

    def accept(self, stamp, temperature_c, now, config):
        """Check a temperature sample [degC]; hold it if good (see :meth:`PressureInput.accept`)."""
        if not math.isfinite(temperature_c):
            return self.reject("non_finite", repr(temperature_c))
        lo, hi = TEMPERATURE_RANGE_C
        if not lo <= temperature_c <= hi:
            return self.reject("out_of_range", f"{temperature_c:g} degC")
        if not self.check_stamp(stamp, now):
            return False
        return self._hold(temperature_c, now)

    @staticmethod
    def parse(raw, config):
        """``(stamp_ns, temperature [degC])`` of a serialized Temperature."""
        return parse_temperature(raw)

    @staticmethod
    def select(temperature_c, config):
        """The temperature [degC] of a decoded sample."""
        return temperature_c

    def temperature_c(self, config):
        """The brake temperature in force [degC]: the last sample's, else ``temperature_c``."""
        return config.temperature_c if self.value is None else self.value

    @staticmethod
    def _from_message(msg, config):
        return stamp_ns(msg.header.stamp), float(msg.temperature)
