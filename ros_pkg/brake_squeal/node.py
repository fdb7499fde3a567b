"""ROS 2 node ``brake_squeal_node``: the squeal model integrated in real time.

A thin adapter around the core (:mod:`transient`, :mod:`stability`,
:mod:`risk`, :mod:`signals`): it declares the parameters, converts the input
topics, owns the real-time loop and publishes.

Topics (relative names, so ``--ros-args -r __ns:=/rig1`` moves them):

=============================  ===============================  ==================================
``brake/pressure`` (in)        sensor_msgs/FluidPressure        fluid_pressure [Pa], sensor QoS
``wheel/speed`` (in)           sensor_msgs/JointState           velocity [rad/s] of ``wheel_joint``
``brake_squeal/vibration``     brake_squeal_msgs/VibrationState ``state_rate_hz`` (1000)
``brake_squeal/risk``          brake_squeal_msgs/SquealRisk     ``risk_rate_hz`` (50) + on change
``brake_squeal/squeal``        std_msgs/Bool                    on change, transient-local
``/diagnostics``               diagnostic_msgs/DiagnosticArray  every ``diagnostic_period`` (1 s)
=============================  ===============================  ==================================

Conversions: sliding speed ``v = omega * pad_radius`` (default 0.1 m), brake
force ``F = pressure * force_per_pascal`` (default 1e-4 N/Pa: 1 MPa -> 100 N).
Until the first pressure sample the held force is the ``F_brake`` parameter and
the held speed 0 (disc stopped); the risk is STALE until both inputs arrive.

Real-time design. rclpy's executor costs a few hundred microseconds of Python
per wake-up on small machines (measured: ~400 us on a 2-core VM), far too much
for 2 x 1 kHz input callbacks plus a 1 kHz state stream within 30 % of a core.
The hot path therefore runs in one dedicated thread that ticks every
``block_period`` (2 ms, wall-clock paced): it takes the queued input samples
directly from the two subscriptions (no executor callbacks; serialized CDR
parsed with struct, checked fallback to rclpy), and steps the model against
``node.get_clock()`` (wall or /clock with use_sim_time): each tick integrates
exactly the clock time elapsed since the last (n_steps = elapsed / dt in whole
output samples, the remainder carried), in one kernel call of at most
``4 * block_period`` of simulated time; if the simulation is behind the clock
by more than ``max_lag`` it skips ahead and counts an overrun. States are
published from the decimated samples (8 per period of ~7.2 kHz) at
``state_rate_hz``, stamped with their simulated time on the node clock. The
regular executor (main thread) keeps the parameter services, /clock and the
diagnostics timer, so neither side blocks the other. Parameter changes are
validated in the set-parameters callback (same validators as the core) and
applied by the real-time thread between blocks.

Risk: evaluated at ``risk_rate_hz`` and, immediately, whenever an accepted
input moved by more than ``risk_speed_step`` / ``risk_force_step``; a level
change is published at once. Bad input (NaN/inf/negative/implausible values,
empty JointState, unknown joint, header stamps going backwards) is rejected,
counted by reason and reported in diagnostics; the last good value is held.
Nothing non-finite is ever published.
"""

import argparse
import math
import resource
import struct
import sys
import threading
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rclpy.type_support import check_is_valid_msg_type
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool

from brake_squeal_msgs.msg import SquealRisk, VibrationState

from . import cea, diagnostics, signals, stability
from .errors import BrakeSquealError, DivergenceError, ParameterError
from .node_config import NODE_PARAM_SPECS, NodeConfig, split_values
from .params import NODE_NAME, PARAM_SPECS, ModelParams, read_ros_parameters
from .risk import RiskClassifier, RiskLevel
from .transient import Integrator, default_dt

__all__ = ["BrakeSquealNode", "main", "run", "NODE_NAME"]

#: Output samples per period of the coalescence frequency (resolves ~7.2 kHz).
_SAMPLES_PER_PERIOD = 8
#: Input queue depth (samples kept between two ticks; 1 kHz x 2 ms = 2).
_INPUT_DEPTH = 50
#: Stamps may go back by this much before the clock counts as jumped [ns].
_CLOCK_JUMP_NS = 1_000_000


# ---------------------------------------------------------------- CDR fast paths
# rclpy's Python <-> C message conversion costs 15-25 us per message; at 2 kHz of
# input and 1 kHz of output that alone would eat the CPU budget. The hot topics
# are therefore taken and published as serialized CDR (XCDR1 little endian, the
# RMW default), with a checked fallback to rclpy's (de)serialisation for
# anything unexpected. tests/test_node.py checks both against rclpy.serialization.
_CDR_LE = b"\x00\x01\x00\x00"
_HDR = struct.Struct("<iII")                      # stamp.sec, stamp.nanosec, len(frame_id)
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
#: VibrationState with an empty frame_id: header, 11 float64 (aligned to 8).
_VIB = struct.Struct("<4siII1s3x11d")
#: FluidPressure with an empty frame_id: header, fluid_pressure, variance.
_FP = struct.Struct("<4siII1s3x2d")


def pack_vibration(sec, nanosec, values):
    """Serialized VibrationState (empty frame_id); ``values`` = the 11 float64 fields in order."""
    return _VIB.pack(_CDR_LE, sec, nanosec, 1, b"\x00", *values)


def pack_fluid_pressure(sec, nanosec, pressure, variance=0.0):
    """Serialized sensor_msgs/FluidPressure with an empty frame_id."""
    return _FP.pack(_CDR_LE, sec, nanosec, 1, b"\x00", pressure, variance)


def pack_joint_state(sec, nanosec, name, velocity):
    """Serialized sensor_msgs/JointState: one joint ``name`` with one velocity [rad/s],
    empty position and effort, empty frame_id."""
    nb = name.encode() + b"\x00"
    out = bytearray(_CDR_LE + _HDR.pack(sec, nanosec, 1) + b"\x00")
    out += b"\x00" * ((-(len(out) - 4)) % 4) + _U32.pack(1) + _U32.pack(len(nb)) + nb
    out += b"\x00" * ((-(len(out) - 4)) % 4) + _U32.pack(0)          # position: empty
    out += _U32.pack(1)                                                 # velocity: 1 entry
    out += b"\x00" * ((-(len(out) - 4)) % 8) + _F64.pack(velocity)
    out += _U32.pack(0)                                                 # effort: empty
    return bytes(out)


def _align(off, n):
    # CDR alignment is relative to the payload after the 4-byte encapsulation header
    return 4 + ((off - 4 + n - 1) & ~(n - 1))


def _parse_header(b):
    if len(b) < 16 or b[0] != 0 or b[1] != 1:
        raise ValueError("not CDR little endian")
    sec, nsec, slen = _HDR.unpack_from(b, 4)
    return sec * 1_000_000_000 + nsec, 16 + slen


def parse_fluid_pressure(b):
    """(stamp [ns], fluid_pressure [Pa]) from serialized sensor_msgs/FluidPressure."""
    stamp, off = _parse_header(b)
    off = _align(off, 8)
    if off + 16 > len(b):
        raise ValueError("truncated FluidPressure")
    return stamp, _F64.unpack_from(b, off)[0]


def _f64_seq(b, off):
    off = _align(off, 4)
    n = _U32.unpack_from(b, off)[0]
    off += 4
    if n:
        off = _align(off, 8)
    end = off + 8 * n
    if end > len(b):
        raise ValueError("truncated sequence")
    return off, n, end


def parse_joint_state(b, want_names):
    """(stamp [ns], names or None, velocity list) from serialized sensor_msgs/JointState."""
    stamp, off = _parse_header(b)
    off = _align(off, 4)
    n = _U32.unpack_from(b, off)[0]
    off += 4
    names = [] if want_names else None
    for _ in range(n):
        off = _align(off, 4)
        ln = _U32.unpack_from(b, off)[0]
        off += 4
        if want_names:
            names.append(b[off:off + ln - 1].decode("utf-8", "replace"))
        off += ln
        if off > len(b):
            raise ValueError("truncated name")
    _o, _n, off = _f64_seq(b, off)                      # position
    vo, nv, off = _f64_seq(b, off)                      # velocity
    _o, _n, off = _f64_seq(b, off)                      # effort
    if off > len(b):   # rclpy/RMW buffers may carry trailing padding
        raise ValueError("truncated JointState")
    vel = struct.unpack_from(f"<{nv}d", b, vo) if nv else ()
    return stamp, (names if want_names else n), vel


def _check_vibration_packer():
    """True if :func:`pack_vibration` matches rclpy's serialisation (else publish messages)."""
    vals = tuple(float(i) + 0.5 for i in range(11))
    m = VibrationState()
    m.header.stamp = TimeMsg(sec=12, nanosec=345)
    (m.x, m.y, m.x_dot, m.y_dot, m.friction_coefficient, m.sliding_speed, m.brake_force,
     m.window_s, m.y_dot_peak, m.y_dot_rms, m.dominant_freq_hz) = vals
    try:
        return deserialize_message(pack_vibration(12, 345, vals), VibrationState) == m
    except Exception:  # pragma: no cover - depends on the RMW
        return False


def _fin(x, default=0.0):
    x = float(x)
    return x if math.isfinite(x) else default


def _stamp(ns):
    ns = int(ns)
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class _Input:
    """Counters and held value of one input topic (owned by the real-time thread)."""

    def __init__(self, topic, msg_type, handle, depth):
        self.topic, self.msg_type, self.handle, self.depth = topic, msg_type, handle, depth
        self.received = 0
        self.accepted = 0
        self.rejected = {}
        self.queue_full = 0
        self.value = None            # last good value (Pa or rad/s)
        self.last_accept_ns = None   # node clock at the last accepted sample
        self.last_stamp_ns = None    # header stamp of the last accepted sample
        self.last_reject = ""

    @property
    def rejected_total(self):
        return sum(self.rejected.values())

    def reject(self, reason, detail=""):
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.last_reject = f"{reason}{': ' + detail if detail else ''}"

    def check_stamp(self, st):
        """False (and counted) if the header stamp ``st`` [ns] goes backwards; 0 = unstamped."""
        if st and self.last_stamp_ns is not None and st < self.last_stamp_ns:
            self.reject("stamp_backwards", f"{(self.last_stamp_ns - st) * 1e-9:.3g} s back")
            return False
        if st:
            self.last_stamp_ns = st
        return True

    def age_s(self, now_ns):
        return math.inf if self.last_accept_ns is None else (now_ns - self.last_accept_ns) * 1e-9


def _descriptor(name, spec):
    unit = f" [{spec['unit']}]" if spec.get("unit") else ""
    d = ParameterDescriptor(name=name, description=f"{spec['description']}{unit}")
    if "choices" in spec or spec.get("type") == "string":
        d.type = ParameterType.PARAMETER_STRING
        if "choices" in spec:
            d.additional_constraints = "one of: " + ", ".join(spec["choices"])
        return d
    d.type = ParameterType.PARAMETER_DOUBLE
    lo, hi = spec.get("low"), spec.get("high")
    if lo is not None and hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
    cons = []
    if lo is not None:
        cons.append(f"{'>' if spec.get('low_open') else '>='} {lo:g}")
    if hi is not None:
        cons.append(f"{'<' if spec.get('high_open') else '<='} {hi:g}")
    d.additional_constraints = " and ".join(cons)
    return d


def _coerce(name, value):
    """Parameter values from YAML: ints become floats for double parameters."""
    spec = PARAM_SPECS.get(name) or NODE_PARAM_SPECS.get(name)
    if spec is not None and "choices" not in spec and spec.get("type", "double") == "double" \
            and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


class BrakeSquealNode(Node):
    """The simulation node (see the module docstring).

    Parameters
    ----------
    overrides : mapping of str to object, optional
        Initial parameter values (e.g. from ``--params-file``); ``--ros-args``
        values take effect as usual.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``namespace``, ...).

    Raises
    ------
    ParameterError
        Invalid initial parameters.
    """

    def __init__(self, overrides=None, start=True, **kwargs):
        over = [Parameter(k, value=_coerce(k, v)) for k, v in (overrides or {}).items()]
        super().__init__(NODE_NAME, parameter_overrides=over, **kwargs)
        self._lock = threading.Lock()
        self._pending = None
        self.param_accepted = 0
        self.param_rejected = 0
        self.param_last_reject = ""

        for name, spec in PARAM_SPECS.items():
            self.declare_parameter(name, spec["default"], _descriptor(name, spec))
        for name, spec in NODE_PARAM_SPECS.items():
            self.declare_parameter(name, spec["default"], _descriptor(name, spec))
        values = {n: self.get_parameter(n).value for n in list(PARAM_SPECS) + list(NODE_PARAM_SPECS)}
        model, node_vals, _ = split_values(values)
        self.params = ModelParams.from_dict(model)
        self.config = NodeConfig(**node_vals)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # --- publishers
        self._pub_state = self.create_publisher(VibrationState, "brake_squeal/vibration", 10)
        self._pub_risk = self.create_publisher(SquealRisk, "brake_squeal/risk", 10)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        self._pub_squeal = self.create_publisher(Bool, "brake_squeal/squeal", latched)

        # --- inputs: taken by the real-time thread at each tick (not executor callbacks);
        # sensor-data QoS (best effort, volatile) with a queue for a few ticks of samples
        qos = QoSProfile(depth=_INPUT_DEPTH, reliability=qos_profile_sensor_data.reliability,
                         durability=qos_profile_sensor_data.durability,
                         history=qos_profile_sensor_data.history)
        check_is_valid_msg_type(FluidPressure)   # imports the type support
        check_is_valid_msg_type(JointState)
        with self.handle:
            hp = _rclpy.Subscription(self.handle, FluidPressure, "brake/pressure",
                                     qos.get_c_qos_profile())
            hw = _rclpy.Subscription(self.handle, JointState, "wheel/speed",
                                     qos.get_c_qos_profile())
        self.in_pressure = _Input(self.resolve_topic_name("brake/pressure"), FluidPressure, hp,
                                  qos.depth)
        self.in_wheel = _Input(self.resolve_topic_name("wheel/speed"), JointState, hw, qos.depth)
        self._inputs = (self.in_pressure, self.in_wheel)

        # --- model state
        self.speed = 0.0
        self.force = self.params.F_brake
        self.classifier = RiskClassifier(self.config.thresholds)
        self.assessment = self.classifier.stale("no input yet")
        self.op = None
        self.level_changes = 0
        self._last_squeal = None
        self._v_eval = self._f_eval = None
        self._crit = None          # (force, threshold, critical speed)
        self.critical_speed = 0.0
        self._setup_model(self.params, self.config, first=True)
        self.integrator.advance(10, 2.5, 100.0, self._dec, self._out, self._out_mu)  # compile/load
        self.integrator.state[:] = 0.0
        stability.operating_point(self.params, 2.5, 100.0, self.hopf)

        # --- real-time bookkeeping (written by the RT thread, read by diagnostics)
        self._origin_ns = None
        self._steps = 0
        self._next_state_step = 0.0
        self._next_risk_ns = None
        self.sim_ns = 0
        self.overruns = 0
        self.capped_ticks = 0
        self.skipped_s = 0.0
        self.clock_jumps = 0
        self.divergences = 0
        self.last_divergence = ""
        self.nonfinite_skipped = 0
        self.loop_errors = 0
        self.last_loop_error = ""
        self.ticks = 0
        self.step_wall_s = 0.0
        self.tick_wall_max_s = 0.0
        self.tick_wall_sum_s = 0.0
        self.last_tick_mono = time.monotonic()
        self.published_states = 0
        self.published_risks = 0
        self.summary = (0.0, 0.0, 0.0)
        self._next_summary_ns = 0
        self._hann = None
        self._raw_ok = _check_vibration_packer()

        # --- diagnostics (executor thread)
        self.updater = diagnostics.Updater(self, self.config.hardware_id)
        self.updater.add("squeal risk", self._diag_risk)
        for inp in self._inputs:
            self.updater.add(f"input {inp.topic}", lambda st, inp=inp: self._diag_input(st, inp))
        self.updater.add("real-time", self._diag_realtime)
        self.updater.add("integrator", self._diag_integrator)
        self._diag_prev = None
        self._diag_timer = self.create_timer(self.config.diagnostic_period, self._diag_tick)

        self._running = False
        self._thread = None
        self._clock_handle = self.get_clock().handle
        self.context.on_shutdown(self._on_context_shutdown)
        if start:
            self.start()

    # ------------------------------------------------------------ set-up
    def _setup_model(self, p, c, first=False):
        """(Re)build everything derived from parameters; RT thread or constructor only."""
        model_changed = first or p != self.params
        dt_new = default_dt(p, c.steps_per_period)
        if first:
            self.integrator = Integrator(p, dt=dt_new)
        elif model_changed:
            self.integrator.set_params(p)
        if model_changed:
            self.hopf = cea.hopf_point(p, 0.0, 5.0)
            self._crit = None
        if first or dt_new != self.integrator.dt:
            if not first and self._origin_ns is not None:
                self._origin_ns = self.sim_ns        # re-base the step count on the new dt
                self._steps = 0
                self._next_state_step = 0.0
            self.integrator.dt = dt_new
        if first or c.thresholds != self.config.thresholds:
            self.classifier.set_thresholds(c.thresholds)
            self._crit = None
        self.params, self.config = p, c
        dt = self.integrator.dt
        self._dec = max(1, int(round(c.steps_per_period / _SAMPLES_PER_PERIOD)))
        self.sample_rate_hz = 1.0 / (self._dec * dt)
        self._cap_steps = max(1, int(4 * c.block_period / dt))
        self._block_steps = max(1, int(c.block_period / dt))
        self._state_steps = 1.0 / (c.state_rate_hz * dt)
        self._risk_period_ns = int(1e9 / c.risk_rate_hz)
        m = self._cap_steps // self._dec + 2
        if first or self._out.shape[0] < m:
            self._out, self._out_mu = np.empty((m, 4)), np.empty(m)
        w = max(8, int(round(c.summary_window * self.sample_rate_hz)))
        if first or w != self._ring.size:
            self._ring = np.zeros(w)
            self._ring_i = 0
            self._ring_n = 0
        if not first and hasattr(self, "updater"):
            self.updater.hardware_id = c.hardware_id

    # ------------------------------------------------------------ parameters
    def _on_set_parameters(self, params):
        model_ch, node_ch = {}, {}
        for prm in params:
            if prm.name in PARAM_SPECS:
                model_ch[prm.name] = prm.value
            elif prm.name in NODE_PARAM_SPECS:
                node_ch[prm.name] = prm.value
        if not model_ch and not node_ch:
            return SetParametersResult(successful=True)
        with self._lock:
            base_p, base_c = self._pending or (self.params, self.config)
        try:
            new_p = base_p.replace(**model_ch) if model_ch else base_p
            new_c = base_c.replace(**node_ch) if node_ch else base_c
            default_dt(new_p, new_c.steps_per_period)   # has a reference frequency
        except (BrakeSquealError, ValueError, TypeError) as exc:
            self.param_rejected += 1
            self.param_last_reject = str(exc)
            return SetParametersResult(successful=False, reason=str(exc))
        with self._lock:
            self._pending = (new_p, new_c)
        self.param_accepted += 1
        return SetParametersResult(successful=True)

    def _apply_pending(self):
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is None:
            return
        p, c = pending
        self._setup_model(p, c)
        if self._diag_timer.timer_period_ns != int(c.diagnostic_period * 1e9):
            self._diag_timer.timer_period_ns = int(c.diagnostic_period * 1e9)
            self._diag_timer.reset()
        self._v_eval = None   # re-evaluate the risk with the new parameters

    # ------------------------------------------------------------ thread
    def start(self):
        """Start the real-time thread."""
        if self._thread is None:
            self._running = True
            self._thread = threading.Thread(target=self._run, name="brake_squeal_rt", daemon=True)
            self._thread.start()

    def _on_context_shutdown(self):
        self._running = False

    def stop(self):
        """Stop and join the real-time thread."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def destroy_node(self):
        self.stop()
        for inp in self._inputs:
            try:
                inp.handle.destroy_when_not_in_use()
            except Exception:  # pragma: no cover - best effort at shutdown
                pass
        return super().destroy_node()

    def _run(self):
        # One tick per block_period (wall clock pacing; the simulated time follows the
        # node clock). Inputs are drained at each tick: waking up per input sample costs
        # more CPU than the work itself on small machines, and a tick of 2 ms keeps the
        # input-to-risk latency within a few ms.
        next_tick = time.monotonic()
        while self._running:      # cleared by stop() and on context shutdown
            try:
                delay = next_tick - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                mono = time.monotonic()
                self._tick(mono)
                next_tick += self.config.block_period
                if next_tick < mono:
                    next_tick = mono + self.config.block_period
            except Exception as exc:  # the loop must survive anything
                if not (self._running and self.context.ok()):
                    break   # shutting down: the context went away under a publish
                self.loop_errors += 1
                self.last_loop_error = f"{type(exc).__name__}: {exc}"
                if self.loop_errors < 5 or self.loop_errors % 1000 == 0:
                    self.get_logger().error(f"real-time loop: {self.last_loop_error}")
                time.sleep(self.config.block_period)
                next_tick = time.monotonic()

    # ------------------------------------------------------------ inputs
    def _drain(self, now):
        moved = False
        for inp in self._inputs:
            k = 0
            while k < 4 * inp.depth:
                with inp.handle:
                    r = inp.handle.take_message(inp.msg_type, True)
                if r is None:
                    break
                k += 1
                inp.received += 1
                if inp is self.in_pressure:
                    moved |= self._on_pressure(r[0], now)
                else:
                    moved |= self._on_wheel(r[0], now)
            if k >= inp.depth:
                inp.queue_full += 1
        if moved:
            self._maybe_assess(now)

    def _on_pressure(self, raw, now):
        inp, c = self.in_pressure, self.config
        try:
            st, pa = parse_fluid_pressure(raw)
        except (ValueError, struct.error):
            try:
                msg = deserialize_message(raw, FluidPressure)
            except Exception:
                inp.reject("undecodable")
                return False
            st = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            pa = msg.fluid_pressure
        if not math.isfinite(pa):
            inp.reject("non_finite", repr(pa))
            return False
        if pa < 0.0:
            inp.reject("negative", f"{pa:g} Pa")
            return False
        if pa > c.max_pressure:
            inp.reject("out_of_range", f"{pa:g} Pa > max_pressure")
            return False
        if not inp.check_stamp(st):
            return False
        inp.value, inp.last_accept_ns, inp.accepted = pa, now, inp.accepted + 1
        self.force = pa * c.force_per_pascal
        return True

    def _on_wheel(self, raw, now):
        inp, c = self.in_wheel, self.config
        want = bool(c.wheel_joint)
        try:
            st, names, vel = parse_joint_state(raw, want)
        except (ValueError, struct.error, UnicodeError):
            try:
                msg = deserialize_message(raw, JointState)
            except Exception:
                inp.reject("undecodable")
                return False
            st = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            names = list(msg.name) if want else len(msg.name)
            vel = list(msg.velocity)
        if len(vel) == 0:
            n_names = len(names) if want else names
            inp.reject("empty" if n_names == 0 else "no_velocity")
            return False
        if want:
            try:
                i = names.index(c.wheel_joint)
            except ValueError:
                inp.reject("joint_not_found", repr(c.wheel_joint))
                return False
            if i >= len(vel):
                inp.reject("no_velocity", f"{c.wheel_joint!r} has no velocity entry")
                return False
        else:
            i = 0
        w = vel[i]
        if not math.isfinite(w):
            inp.reject("non_finite", repr(w))
            return False
        v = w * c.pad_radius
        if abs(v) > c.max_sliding_speed:
            inp.reject("out_of_range", f"|v| = {abs(v):g} m/s > max_sliding_speed")
            return False
        if not inp.check_stamp(st):
            return False
        inp.value, inp.last_accept_ns, inp.accepted = w, now, inp.accepted + 1
        self.speed = v
        return True

    # ------------------------------------------------------------ real-time tick
    def _tick(self, mono):
        t0 = time.perf_counter()
        self._apply_pending()
        now = self._clock_handle.get_now().nanoseconds   # node clock [ns] (sim time aware), no Time object
        if now > 0:
            self._integrate_to(now)
            self._drain(now)
            if self._next_risk_ns is None or now < self._next_risk_ns - 10 * self._risk_period_ns:
                self._next_risk_ns = now
            if now >= self._next_risk_ns:
                self._assess(now, periodic=True)
                self._next_risk_ns += self._risk_period_ns
                if self._next_risk_ns <= now:
                    self._next_risk_ns = now + self._risk_period_ns
        dtw = time.perf_counter() - t0
        self.ticks += 1
        self.tick_wall_sum_s += dtw
        if dtw > self.tick_wall_max_s:
            self.tick_wall_max_s = dtw
        self.last_tick_mono = mono

    def _integrate_to(self, now):
        dt = self.integrator.dt
        if self._origin_ns is None or now < self.sim_ns - _CLOCK_JUMP_NS:
            if self._origin_ns is not None:
                self.clock_jumps += 1
                for inp in self._inputs:
                    if inp.last_accept_ns is not None and inp.last_accept_ns > now:
                        inp.last_accept_ns = now
            self._origin_ns, self._steps, self._next_state_step = now, 0, 0.0
            self.sim_ns = now
            return
        target = int((now - self._origin_ns) * 1e-9 / dt)
        behind = target - self._steps
        if behind <= 0:
            return
        if behind * dt > self.config.max_lag:
            skip = behind - self._block_steps
            self._steps += skip
            self.skipped_s += skip * dt
            self.overruns += 1
            behind = self._block_steps
            if self._next_state_step < self._steps:
                self._next_state_step = float(self._steps)
        n = behind
        if n > self._cap_steps:
            n = self._cap_steps
            self.capped_ticks += 1
        self._advance(n)

    def _advance(self, n):
        """Integrate ``n`` steps (rounded down to whole output samples) in one kernel call
        and publish the states that fall due, from the decimated samples."""
        dec = self._dec
        n -= n % dec        # whole samples: the kernel's decimation phase stays 0 at call ends
        if n <= 0:
            return
        integ, dt = self.integrator, self.integrator.dt
        t0 = time.perf_counter()
        steps0 = self._steps
        try:
            states, mus = integ.advance(n, self.speed, self.force, dec, self._out, self._out_mu)
        except DivergenceError as exc:
            self.divergences += 1
            self.last_divergence = str(exc)
            integ.state[:] = 0.0   # restart from rest; the state is never published non-finite
            states = self._out[:0]
        k = states.shape[0]
        if k:
            self._push(states[:, 3])
        self._steps = steps0 + n
        self.sim_ns = self._origin_ns + int(round(self._steps * dt * 1e9))
        while self._next_state_step <= self._steps:
            j = max(0, math.ceil((self._next_state_step - steps0) / dec) - 1)
            if j < k:
                ns = self._origin_ns + int(round((steps0 + (j + 1) * dec) * dt * 1e9))
                self._publish_state(states[j], float(mus[j]), ns)
            self._next_state_step += self._state_steps
        self.step_wall_s += time.perf_counter() - t0

    def _push(self, y):
        ring, w = self._ring, self._ring.size
        k = y.size
        if k >= w:
            ring[:] = y[-w:]
            self._ring_i, self._ring_n = 0, w
            return
        i = self._ring_i
        first = min(k, w - i)
        ring[i:i + first] = y[:first]
        if k > first:
            ring[:k - first] = y[first:]
        self._ring_i = (i + k) % w
        self._ring_n = min(w, self._ring_n + k)

    def window(self):
        """Ydot samples of the summary window, oldest first [m/s]."""
        if self._ring_n < self._ring.size:
            return self._ring[:self._ring_n]
        i = self._ring_i
        return np.concatenate((self._ring[i:], self._ring[:i]))

    def _publish_state(self, s, mu, ns):
        x, y, xd, yd = float(s[0]), float(s[1]), float(s[2]), float(s[3])
        if ns >= self._next_summary_ns:
            # the window summary is refreshed once per window, not per message
            self.summary = self._window_summary()
            self._next_summary_ns = ns + int(1e9 * self.config.summary_window)
        peak, rms, freq = self.summary
        vals = (x, y, xd, yd, mu, self.speed, self.force, self._ring_n / self.sample_rate_hz,
                peak, rms, freq)
        if not math.isfinite(math.fsum(vals)):
            self.nonfinite_skipped += 1
            return
        if self._raw_ok:
            self._pub_state.publish(pack_vibration(ns // 1_000_000_000, ns % 1_000_000_000, vals))
        else:
            m = VibrationState()
            m.header.stamp = _stamp(ns)
            (m.x, m.y, m.x_dot, m.y_dot, m.friction_coefficient, m.sliding_speed, m.brake_force,
             m.window_s, m.y_dot_peak, m.y_dot_rms, m.dominant_freq_hz) = vals
            self._pub_state.publish(m)
        self.published_states += 1

    def _window_summary(self):
        """:func:`brake_squeal.signals.window_summary` of the window, with a cached Hann
        window (tests check the two agree)."""
        y = self.window()
        if y.size < 4:
            return signals.window_summary(y, self.sample_rate_hz)
        if self._hann is None or self._hann.size != y.size:
            self._hann = np.hanning(y.size)
        peak = float(np.max(np.abs(y)))
        rms = math.sqrt(float(np.dot(y, y)) / y.size)
        x = y - y.mean()
        if not np.any(x):
            return peak, rms, 0.0
        spec = np.abs(np.fft.rfft(x * self._hann))
        k = int(np.argmax(spec[1:])) + 1
        delta = 0.0
        if 1 <= k < spec.size - 1:
            a, b, c = (math.log(spec[k - 1] + 1e-300), math.log(spec[k] + 1e-300),
                       math.log(spec[k + 1] + 1e-300))
            den = a - 2 * b + c
            delta = 0.5 * (a - c) / den if den != 0 else 0.0
        return peak, rms, float((k + delta) * self.sample_rate_hz / y.size)

    # ------------------------------------------------------------ risk
    def _stale_reason(self, now):
        timeout = self.config.input_timeout
        for inp in self._inputs:
            age = inp.age_s(now)
            if age == math.inf:
                return f"no valid sample on {inp.topic} yet"
            if age > timeout:
                return f"{inp.topic} silent for {age:.2f} s (> input_timeout {timeout:g} s)"
        return ""

    def _maybe_assess(self, now):
        c = self.config
        if self.assessment.level is RiskLevel.STALE or self._v_eval is None:
            self._assess(now, periodic=False)
            return
        if (abs(self.speed - self._v_eval) > c.risk_speed_step
                or abs(self.force - self._f_eval) > c.risk_force_step * max(self._f_eval,
                                                                           self.params.f_contact)):
            self._assess(now, periodic=False)

    def _critical_speed(self, force, refresh):
        th = self.classifier.thresholds.squeal_on
        cached = self._crit
        if cached is not None and cached[1] == th and (
                not refresh or abs(force - cached[0]) <= 0.02 * max(force, 1.0) + 0.5):
            return cached[2]
        if cached is not None and not refresh:
            return cached[2]
        try:
            vc = stability.critical_speed_exact(self.params, force, threshold=th)
            if vc is None:
                g = stability.operating_point(self.params, 20.0, force, self.hopf).max_real_part
                vc = 20.0 if g > th else 0.0
        except (BrakeSquealError, ValueError, ArithmeticError):
            vc = 0.0
        self._crit = (force, th, float(vc))
        return float(vc)

    def _assess(self, now, periodic):
        prev = self.assessment
        reason = self._stale_reason(now)
        op = None
        if reason:
            a = prev if prev.level is RiskLevel.STALE and prev.reason == reason \
                else self.classifier.stale(reason)
        else:
            v, f = self.speed, self.force
            try:
                op = stability.operating_point(self.params, v, f, self.hopf)
                a = self.classifier.classify(op)
            except (BrakeSquealError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                self.classifier.reset()
                from .risk import RiskAssessment
                a = RiskAssessment(RiskLevel.WARN, False, f"cannot assess: {exc}")
            self._v_eval, self._f_eval = v, f
            self.critical_speed = self._critical_speed(f, refresh=periodic)
        self.assessment, self.op = a, op
        changed = a.level != prev.level
        if changed:
            self.level_changes += 1
        if periodic or changed:
            self._publish_risk(now, a, op)
        if a.squeal != self._last_squeal:
            self._last_squeal = a.squeal
            self._pub_squeal.publish(Bool(data=bool(a.squeal)))

    def _publish_risk(self, now, a, op):
        m = SquealRisk()
        m.header.stamp = _stamp(now)
        m.squeal = bool(a.squeal)
        m.level = int(a.level)
        m.sliding_speed = _fin(self.speed)
        m.brake_force = _fin(self.force)
        if op is not None:
            m.max_real_part = _fin(op.max_real_part)
            m.min_damping_ratio = _fin(op.min_damping_ratio)
            m.squeal_freq_hz = _fin(op.freq_hz)
            m.hopf_margin = _fin(op.hopf_margin)
            m.speed_margin = _fin(abs(self.speed) - self.critical_speed)
        m.reason = a.reason
        self._pub_risk.publish(m)
        self.published_risks += 1

    # ------------------------------------------------------------ diagnostics
    def _diag_tick(self):
        now = self.get_clock().now().nanoseconds
        ru = resource.getrusage(resource.RUSAGE_SELF)
        snap = dict(now=now, mono=time.monotonic(), cpu=ru.ru_utime + ru.ru_stime,
                    sim_ns=self.sim_ns, overruns=self.overruns, ticks=self.ticks,
                    tick_sum=self.tick_wall_sum_s, step_wall=self.step_wall_s,
                    steps=self.integrator.steps, divergences=self.divergences,
                    accepted={inp.topic: inp.accepted for inp in self._inputs},
                    rejected={inp.topic: inp.rejected_total for inp in self._inputs},
                    states=self.published_states, risks=self.published_risks)
        prev = self._diag_prev or snap
        span = max(1e-9, (snap["now"] - prev["now"]) * 1e-9)
        self._diag_window = (prev, snap, span)
        self._diag_prev = snap
        self.tick_wall_max_s_window, self.tick_wall_max_s = self.tick_wall_max_s, 0.0
        self.updater.update()

    def _window_delta(self, key, sub=None):
        prev, snap, span = self._diag_window
        a, b = (prev[key], snap[key]) if sub is None else (prev[key][sub], snap[key][sub])
        return b - a, span

    def _diag_risk(self, st):
        a, op = self.assessment, self.op
        level = {RiskLevel.OK: diagnostics.OK, RiskLevel.WARN: diagnostics.WARN,
                 RiskLevel.SQUEAL: diagnostics.WARN, RiskLevel.STALE: diagnostics.STALE}[a.level]
        st.summary(level, f"{a.level.name}: {a.reason}")
        st.add("level", a.level.name)
        st.add("squeal", str(bool(a.squeal)).lower())
        st.add("sliding_speed [m/s]", self.speed)
        st.add("brake_force [N]", self.force)
        if op is not None:
            st.add("max_real_part [1/s]", op.max_real_part)
            st.add("squeal_freq [Hz]", op.freq_hz)
            st.add("min_damping_ratio", op.min_damping_ratio)
            st.add("hopf_margin (mu0 - mu)", _fin(op.hopf_margin))
        st.add("critical_speed [m/s]", self.critical_speed)
        st.add("speed_margin [m/s]", abs(self.speed) - self.critical_speed)
        th = self.classifier.thresholds
        st.add("thresholds [1/s]", f"squeal_on {th.squeal_on:g}, squeal_off {th.squeal_off:g}, "
                                   f"warn_on {th.warn_on:g}, warn_off {th.warn_off:g}")
        st.add("level_changes", self.level_changes)

    def _diag_input(self, st, inp):
        c = self.config
        now = self._diag_window[1]["now"]
        acc, span = self._window_delta("accepted", inp.topic)
        rej, _ = self._window_delta("rejected", inp.topic)
        rate = acc / span
        age = inp.age_s(now)
        if inp.last_accept_ns is None:
            st.summary(diagnostics.STALE, "no valid sample received yet"
                       + (f" ({inp.rejected_total} rejected, last: {inp.last_reject})"
                          if inp.rejected_total else ""))
        elif age > c.input_timeout:
            st.summary(diagnostics.STALE, f"no valid sample for {age:.2f} s "
                       f"(input_timeout {c.input_timeout:g} s); holding the last value")
        elif rej and not acc:
            st.summary(diagnostics.ERROR, f"all {rej} samples rejected ({inp.last_reject})")
        elif rej:
            st.summary(diagnostics.WARN, f"{rej} samples rejected ({inp.last_reject})")
        elif not c.input_rate_min_hz <= rate <= c.input_rate_max_hz:
            st.summary(diagnostics.WARN, f"rate {rate:.1f} Hz outside "
                       f"[{c.input_rate_min_hz:g}, {c.input_rate_max_hz:g}] Hz")
        else:
            st.summary(diagnostics.OK, f"{rate:.1f} Hz")
        st.add("topic", inp.topic)
        st.add("rate [Hz]", rate)
        st.add("expected rate [Hz]", f"{c.input_rate_min_hz:g} .. {c.input_rate_max_hz:g}")
        st.add("age [s]", age if math.isfinite(age) else "never")
        st.add("received", inp.received)
        st.add("accepted", inp.accepted)
        st.add("rejected", inp.rejected_total)
        st.add("rejected in window", rej)
        for reason, n in sorted(inp.rejected.items()):
            st.add(f"rejected.{reason}", n)
        st.add("last_rejection", inp.last_reject or "none")
        st.add("queue_full_events", inp.queue_full)
        if inp is self.in_pressure:
            st.add("pressure [Pa]", inp.value if inp.value is not None else "none")
            st.add("brake_force [N]", self.force)
        else:
            st.add("wheel_speed [rad/s]", inp.value if inp.value is not None else "none")
            st.add("sliding_speed [m/s]", self.speed)

    def _diag_realtime(self, st):
        prev, snap, span = self._diag_window
        c = self.config
        sim_adv = (snap["sim_ns"] - prev["sim_ns"]) * 1e-9
        rtf = sim_adv / span if prev is not snap else 1.0
        lag = max(0.0, (snap["now"] - self.sim_ns) * 1e-9)
        over = snap["overruns"] - prev["overruns"]
        ticks = snap["ticks"] - prev["ticks"]
        steps = snap["steps"] - prev["steps"]
        step_ns = (snap["step_wall"] - prev["step_wall"]) / steps * 1e9 if steps else 0.0
        cpu = (snap["cpu"] - prev["cpu"]) / max(1e-9, snap["mono"] - prev["mono"]) * 100.0
        silent = time.monotonic() - self.last_tick_mono
        if silent > max(0.5, 20 * c.block_period):
            st.summary(diagnostics.ERROR, f"real-time loop not ticking for {silent:.2f} s")
        elif over:
            st.summary(diagnostics.WARN, f"{over} overrun(s): fell behind by > max_lag "
                       f"{c.max_lag:g} s and skipped ahead")
        elif self.loop_errors:
            st.summary(diagnostics.WARN, f"{self.loop_errors} loop error(s): {self.last_loop_error}")
        elif lag > 0.5 * c.max_lag:
            st.summary(diagnostics.WARN, f"lagging {lag * 1e3:.1f} ms behind the clock")
        else:
            st.summary(diagnostics.OK, f"real-time factor {rtf:.3f}, lag {lag * 1e3:.2f} ms")
        st.add("realtime_factor", rtf)
        st.add("lag [ms]", lag * 1e3)
        st.add("overruns", self.overruns)
        st.add("overruns in window", over)
        st.add("skipped [s]", self.skipped_s)
        st.add("capped_ticks", self.capped_ticks)
        st.add("clock_jumps", self.clock_jumps)
        st.add("tick_rate [Hz]", ticks / span)
        st.add("tick_time_mean [us]", (snap["tick_sum"] - prev["tick_sum"]) / ticks * 1e6
               if ticks else 0.0)
        st.add("tick_time_max [us]", getattr(self, "tick_wall_max_s_window", 0.0) * 1e6)
        st.add("step_time [ns]", step_ns)
        st.add("dt [us]", self.integrator.dt * 1e6)
        st.add("sample_rate [Hz]", self.sample_rate_hz)
        st.add("process_cpu [% of one core]", cpu)
        st.add("vibration_rate [Hz]", (snap["states"] - prev["states"]) / span)
        st.add("risk_rate [Hz]", (snap["risks"] - prev["risks"]) / span)
        st.add("loop_errors", self.loop_errors)
        st.add("parameter_changes accepted", self.param_accepted)
        st.add("parameter_changes rejected", self.param_rejected)
        st.add("last_parameter_rejection", self.param_last_reject or "none")

    def _diag_integrator(self, st):
        s = self.integrator.state.copy()
        finite = bool(np.all(np.isfinite(s)))
        div, _ = self._window_delta("divergences")
        peak, rms, freq = self.summary
        if not finite:
            st.summary(diagnostics.ERROR, "non-finite state")
        elif div:
            st.summary(diagnostics.ERROR, f"diverged {div} time(s), restarted from rest: "
                       f"{self.last_divergence}")
        elif self.nonfinite_skipped:
            st.summary(diagnostics.WARN, f"{self.nonfinite_skipped} non-finite sample(s) not published")
        else:
            st.summary(diagnostics.OK, f"finite; |Ydot| peak {peak:.3g} m/s at {freq:.0f} Hz")
        st.add("finite", str(finite).lower())
        st.add("X [m]", float(s[0]))
        st.add("Y [m]", float(s[1]))
        st.add("Xdot [m/s]", float(s[2]))
        st.add("Ydot [m/s]", float(s[3]))
        st.add("Ydot_peak [m/s]", peak)
        st.add("Ydot_rms [m/s]", rms)
        st.add("dominant_freq [Hz]", freq)
        st.add("divergences", self.divergences)
        st.add("steps", self.integrator.steps)
        st.add("simulated_time [s]", self.integrator.time_s)


# ---------------------------------------------------------------- entry points
def _overrides_from_file(path):
    """Parameter values of ``brake_squeal_node`` in ``path`` (validated, one-line errors)."""
    values = read_ros_parameters(path)
    model, node_vals, other = split_values(values)
    other = [k for k in other if k != "use_sim_time"]
    if other:
        raise ParameterError(f"unknown parameter(s) in {path}: {', '.join(sorted(other))}")
    ModelParams.from_dict(model)
    NodeConfig().replace(**{k: _coerce(k, v) for k, v in node_vals.items()})
    return {k: _coerce(k, v) for k, v in values.items()}


def run(params_file=None, ros_args=None):
    """Run the node until shutdown (Ctrl-C).

    Parameters
    ----------
    params_file : str, optional
        ROS parameter YAML (e.g. written by ``brake-squeal fit``).
    ros_args : list of str, optional
        Arguments after ``--ros-args`` (remapping, ``-p name:=value``, ...).

    Returns
    -------
    int
        Exit code.
    """
    overrides = _overrides_from_file(params_file) if params_file else {}
    args = [NODE_NAME] + (["--ros-args"] + list(ros_args) if ros_args else [])
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = BrakeSquealNode(overrides)
        except (rclpy.exceptions.ParameterException, TypeError) as exc:
            raise ParameterError(str(exc).splitlines()[0]) from None
        node.get_logger().info(
            f"running: dt = {node.integrator.dt * 1e6:.3f} us, state {node.config.state_rate_hz:g} Hz, "
            f"risk {node.config.risk_rate_hz:g} Hz, inputs {node.in_pressure.topic}, "
            f"{node.in_wheel.topic}")
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        try:
            ex.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return 0


def _build_parser():
    ap = argparse.ArgumentParser(prog="brake_squeal_node",
                                 description="brake_squeal real-time simulation node")
    ap.add_argument("--params-file", metavar="YAML", help="ROS parameter YAML (e.g. from fit)")
    ap.add_argument("--ros-args", nargs=argparse.REMAINDER, dest="ros_args",
                    help="ROS arguments (remapping, -p NAME:=VALUE, --params-file, ...)")
    return ap


def main(argv=None):
    """Console script ``brake_squeal_node [--params-file YAML] [--ros-args ...]``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _build_parser().parse_args(argv)
    try:
        return run(args.params_file, args.ros_args)
    except (BrakeSquealError, ValueError, OSError) as exc:
        print(f"brake_squeal_node: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
