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
import json
import math
import resource
import sys
import threading
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool

from brake_squeal_msgs.msg import SquealRisk, VibrationState

from brake_squeal.ros import diagnostics
from brake_squeal.sim.cdr import pack_vibration
from brake_squeal.sim.engine import Engine, _fin
from brake_squeal.errors import BrakeSquealError, ParameterError
from brake_squeal.sim.config import ALL_PARAM_SPECS, NODE_PARAM_SPECS, NodeConfig, load_node_file, split_values
from brake_squeal.params import NODE_NAME, PARAM_SPECS, ModelParams, read_ros_parameters
from brake_squeal.sim.risk import RiskLevel
from brake_squeal.ros.util import raw_subscription, take_all
from brake_squeal.transient import default_dt

__all__ = ["BrakeSquealNode", "main", "run", "NODE_NAME"]

#: Input queue depth: samples kept between two ticks (1 kHz x 2 ms = 2), with room for
#: 200 ms of 1 kHz input while the real-time thread is held up (a busy machine).
_INPUT_DEPTH = 200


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


def _stamp(ns):
    ns = int(ns)
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _descriptor(spec):
    """ParameterDescriptor of a :class:`~brake_squeal.validation.ParamSpec` (type, range, read_only)."""
    unit = f" [{spec.unit}]" if spec.unit else ""
    d = ParameterDescriptor(name=spec.name, description=f"{spec.description}{unit}",
                            read_only=spec.read_only, additional_constraints=spec.constraint_text())
    if spec.type == "string":
        d.type = ParameterType.PARAMETER_STRING
        return d
    d.type = ParameterType.PARAMETER_DOUBLE
    if spec.low is not None and spec.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=float(spec.high), step=0.0)]
    return d


def _coerce(name, value):
    """Parameter values from YAML: ints become floats for double parameters."""
    spec = ALL_PARAM_SPECS.get(name)
    return value if spec is None else spec.coerce(value)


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

        for name, spec in ALL_PARAM_SPECS.items():
            self.declare_parameter(name, spec.default, _descriptor(spec))
        values = {n: self.get_parameter(n).value for n in ALL_PARAM_SPECS}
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
        hp = raw_subscription(self, FluidPressure, "brake/pressure", qos)
        hw = raw_subscription(self, JointState, "wheel/speed", qos)
        # --- the simulation engine (pure core) and its output callbacks
        self.engine = Engine(self.params, self.config,
                             self.resolve_topic_name("brake/pressure"),
                             self.resolve_topic_name("wheel/speed"),
                             on_state=self._publish_state, on_risk=self._publish_risk,
                             on_squeal=self._publish_squeal)
        self.engine.warm_up()
        self.in_pressure, self.in_wheel = self.engine.in_pressure, self.engine.in_wheel
        self._inputs = ((hp, FluidPressure, self.in_pressure, self._on_pressure),
                        (hw, JointState, self.in_wheel, self._on_wheel))
        self._input_depth = qos.depth

        # --- real-time bookkeeping of the thread (read by diagnostics)
        self.loop_errors = 0
        self.last_loop_error = ""
        self.ticks = 0
        self.tick_wall_max_s = 0.0
        self.tick_wall_sum_s = 0.0
        self.last_tick_mono = time.monotonic()
        self._raw_ok = _check_vibration_packer()
        self.recorder, self.record_error = None, ""
        if self.config.record_path:
            self._start_recorder()

        # --- diagnostics (executor thread)
        self.updater = diagnostics.Updater(self, self.config.hardware_id)
        self.updater.add("squeal risk", self._diag_risk)
        for inp in self.engine.inputs:
            self.updater.add(f"input {inp.topic}", lambda st, inp=inp: self._diag_input(st, inp))
        self.updater.add("real-time", self._diag_realtime)
        self.updater.add("integrator", self._diag_integrator)
        self.updater.add("recorder", self._diag_recorder)
        self._diag_prev = None
        self._diag_start = None
        self._diag_timer = self.create_timer(self.config.diagnostic_period, self._diag_tick)

        self._running = False
        self._thread = None
        self._clock_handle = self.get_clock().handle
        self.context.on_shutdown(self._on_context_shutdown)
        if start:
            self.start()

    # ------------------------------------------------------------ set-up
    def _setup_model(self, p, c):
        """Apply new parameters between blocks (real-time thread)."""
        self.engine.configure(p, c)
        self.params, self.config = p, c
        self.updater.hardware_id = c.hardware_id

    def _start_recorder(self):
        """Open the run recording (record_path); a failure is reported, never fatal."""
        from brake_squeal import __version__
        from brake_squeal.ros.recorder import RunRecorder
        from brake_squeal.bag.writer import QOS_LATCHED, QOS_RELIABLE, QOS_SENSOR_DATA
        r = self.resolve_topic_name
        topics = {r("brake/pressure"): ("sensor_msgs/msg/FluidPressure", QOS_SENSOR_DATA),
                  r("wheel/speed"): ("sensor_msgs/msg/JointState", QOS_SENSOR_DATA),
                  r("brake_squeal/vibration"): ("brake_squeal_msgs/msg/VibrationState", QOS_RELIABLE),
                  r("brake_squeal/risk"): ("brake_squeal_msgs/msg/SquealRisk", QOS_RELIABLE),
                  r("brake_squeal/squeal"): ("std_msgs/msg/Bool", QOS_LATCHED),
                  "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", QOS_RELIABLE)}
        self._rec_topics = list(topics)
        meta = {"brake_squeal_params": {**self.params.to_dict(), **self.config.to_dict()},
                "brake_squeal_version": {"version": __version__, "ros_distro": "jazzy",
                                         "node": self.get_fully_qualified_name(),
                                         "python": sys.version.split()[0]}}
        try:
            self.recorder = RunRecorder(self.config.record_path, topics, meta,
                                        self.config.record_compression, self.config.record_flush_period)
        except (BrakeSquealError, OSError) as exc:
            self.record_error = str(exc)
            self.get_logger().error(f"recording disabled: {exc}")

    def _record(self, i, data, ns):
        rec = self.recorder
        if rec is not None:
            rec.write(self._rec_topics[i], data, ns)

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

    def final_counts(self):
        """dict: what the run took and published (logged at shutdown as one JSON line)."""
        e = self.engine
        out = {"inputs_received": {i.topic: i.received for i in e.inputs},
               "inputs_accepted": {i.topic: i.accepted for i in e.inputs},
               "states_published": e.published_states, "risks_published": e.published_risks,
               "overruns": e.overruns, "sim_s": e.integrator.time_s,
               "integrated_s": e.integrated_s, "skipped_s": e.skipped_s}
        if self.recorder is not None:
            out["recorded"] = dict(self.recorder.writer.message_counts)
            out["record_error"] = self.recorder.error
        return out

    def destroy_node(self):
        self.stop()
        if self.recorder is not None:
            self.recorder.close()
        self.get_logger().info("final counts: " + json.dumps(self.final_counts()))
        for handle, *_ in self._inputs:
            try:
                handle.destroy_when_not_in_use()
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
        depth = self._input_depth
        for handle, msg_type, track, on_raw in self._inputs:
            k = 0
            for raw, _info in take_all(handle, msg_type, 4 * depth):
                k += 1
                if self.recorder is not None:
                    self._record(0 if track is self.in_pressure else 1, raw, now)
                moved |= on_raw(raw, now)
            if k >= depth:
                track.queue_full += 1
        if moved:
            self.engine.maybe_assess(now)

    def _on_pressure(self, raw, now):
        return self.engine.take_pressure(raw, now, lambda b: deserialize_message(b, FluidPressure))

    def _on_wheel(self, raw, now):
        return self.engine.take_wheel(raw, now, lambda b: deserialize_message(b, JointState))

    # ------------------------------------------------------------ real-time tick
    def _tick(self, mono):
        t0 = time.perf_counter()
        self._apply_pending()
        now = self._clock_handle.get_now().nanoseconds   # node clock [ns] (sim time aware), no Time object
        if now > 0:
            self.engine.integrate_to(now)
            self._drain(now)
            self.engine.periodic_risk(now)
        dtw = time.perf_counter() - t0
        self.ticks += 1
        self.tick_wall_sum_s += dtw
        if dtw > self.tick_wall_max_s:
            self.tick_wall_max_s = dtw
        self.last_tick_mono = mono

    # ------------------------------------------------------------ outputs
    def _publish_state(self, ns, vals):
        if self._raw_ok:
            data = pack_vibration(ns // 1_000_000_000, ns % 1_000_000_000, vals)
            self._pub_state.publish(data)
            self._record(2, data, ns)
            return
        m = VibrationState()
        m.header.stamp = _stamp(ns)
        (m.x, m.y, m.x_dot, m.y_dot, m.friction_coefficient, m.sliding_speed, m.brake_force,
         m.window_s, m.y_dot_peak, m.y_dot_rms, m.dominant_freq_hz) = vals
        self._pub_state.publish(m)
        if self.recorder is not None:
            self._record(2, serialize_message(m), ns)

    def _publish_risk(self, now, a, op, speed, force, critical_speed):
        m = SquealRisk()
        m.header.stamp = _stamp(now)
        m.squeal = bool(a.squeal)
        m.level = int(a.level)
        m.sliding_speed = speed
        m.brake_force = force
        if op is not None:
            m.max_real_part = _fin(op.max_real_part)
            m.min_damping_ratio = _fin(op.min_damping_ratio)
            m.squeal_freq_hz = _fin(op.freq_hz)
            m.hopf_margin = _fin(op.hopf_margin)
            m.speed_margin = _fin(abs(speed) - critical_speed)
        m.reason = a.reason
        self._pub_risk.publish(m)
        if self.recorder is not None:
            self._record(3, serialize_message(m), now)

    def _publish_squeal(self, flag):
        m = Bool(data=flag)
        self._pub_squeal.publish(m)
        if self.recorder is not None:
            self._record(4, serialize_message(m), self._clock_handle.get_now().nanoseconds)

    # ------------------------------------------------------------ diagnostics
    def _diag_tick(self):
        now = self.get_clock().now().nanoseconds
        ru = resource.getrusage(resource.RUSAGE_SELF)
        snap = dict(now=now, mono=time.monotonic(), cpu=ru.ru_utime + ru.ru_stime,
                    sim_ns=self.engine.sim_ns, integrated=self.engine.integrated_s,
                    jumps=self.engine.clock_jumps, overruns=self.engine.overruns, ticks=self.ticks,
                    tick_sum=self.tick_wall_sum_s, step_wall=self.engine.step_wall_s,
                    steps=self.engine.integrator.steps, divergences=self.engine.divergences,
                    accepted={inp.topic: inp.accepted for inp in self.engine.inputs},
                    rejected={inp.topic: inp.rejected_total for inp in self.engine.inputs},
                    states=self.engine.published_states, risks=self.engine.published_risks)
        prev = self._diag_prev or snap
        if self._diag_start is None or snap["jumps"] != prev["jumps"]:
            self._diag_start = snap            # the since-start figures restart on a clock jump
        span = max(1e-9, (snap["now"] - prev["now"]) * 1e-9)
        self._diag_window = (prev, snap, span)
        self._diag_prev = snap
        self.tick_wall_max_s_window, self.tick_wall_max_s = self.tick_wall_max_s, 0.0
        arr = self.updater.update()
        if self.recorder is not None:
            self._record(5, serialize_message(arr), now)

    def _window_delta(self, key, sub=None):
        prev, snap, span = self._diag_window
        a, b = (prev[key], snap[key]) if sub is None else (prev[key][sub], snap[key][sub])
        return b - a, span

    def _diag_risk(self, st):
        a, op = self.engine.assessment, self.engine.op
        level = {RiskLevel.OK: diagnostics.OK, RiskLevel.WARN: diagnostics.WARN,
                 RiskLevel.SQUEAL: diagnostics.WARN, RiskLevel.STALE: diagnostics.STALE}[a.level]
        st.summary(level, f"{a.level.name}: {a.reason}")
        st.add("level", a.level.name)
        st.add("squeal", str(bool(a.squeal)).lower())
        st.add("sliding_speed [m/s]", self.engine.speed)
        st.add("brake_force [N]", self.engine.force)
        if op is not None:
            st.add("max_real_part [1/s]", op.max_real_part)
            st.add("squeal_freq [Hz]", op.freq_hz)
            st.add("min_damping_ratio", op.min_damping_ratio)
            st.add("hopf_margin (mu0 - mu)", _fin(op.hopf_margin))
        st.add("critical_speed [m/s]", self.engine.critical_speed)
        st.add("speed_margin [m/s]", abs(self.engine.speed) - self.engine.critical_speed)
        th = self.engine.classifier.thresholds
        st.add("thresholds [1/s]", f"squeal_on {th.squeal_on:g}, squeal_off {th.squeal_off:g}, "
                                   f"warn_on {th.warn_on:g}, warn_off {th.warn_off:g}")
        st.add("level_changes", self.engine.level_changes)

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
        st.add("stamp_resyncs (clock jumped back)", inp.stamp_resyncs)
        if inp is self.in_pressure:
            st.add("pressure [Pa]", inp.value if inp.value is not None else "none")
            st.add("brake_force [N]", self.engine.force)
        else:
            st.add("wheel_speed [rad/s]", inp.value if inp.value is not None else "none")
            st.add("sliding_speed [m/s]", self.engine.speed)

    def _diag_realtime(self, st):
        prev, snap, span = self._diag_window
        c = self.config
        start = self._diag_start
        rtf = (snap["integrated"] - prev["integrated"]) / span if prev is not snap else 1.0
        run_span = (snap["now"] - start["now"]) * 1e-9
        rtf_run = (snap["integrated"] - start["integrated"]) / run_span if run_span > 0 else 1.0
        lag = max(0.0, (snap["now"] - snap["sim_ns"]) * 1e-9)   # both read at the same instant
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
        st.add("realtime_factor_since_start", rtf_run)
        st.add("since_start [s]", run_span)
        st.add("lag [ms]", lag * 1e3)
        st.add("overruns", self.engine.overruns)
        st.add("overruns in window", over)
        st.add("skipped [s]", self.engine.skipped_s)
        st.add("capped_ticks", self.engine.capped_ticks)
        st.add("clock_jumps", self.engine.clock_jumps)
        st.add("tick_rate [Hz]", ticks / span)
        st.add("tick_time_mean [us]", (snap["tick_sum"] - prev["tick_sum"]) / ticks * 1e6
               if ticks else 0.0)
        st.add("tick_time_max [us]", getattr(self, "tick_wall_max_s_window", 0.0) * 1e6)
        st.add("step_time [ns]", step_ns)
        st.add("dt [us]", self.engine.integrator.dt * 1e6)
        st.add("sample_rate [Hz]", self.engine.sample_rate_hz)
        st.add("process_cpu [% of one core]", cpu)
        st.add("vibration_rate [Hz]", (snap["states"] - prev["states"]) / span)
        st.add("risk_rate [Hz]", (snap["risks"] - prev["risks"]) / span)
        st.add("loop_errors", self.loop_errors)
        st.add("parameter_changes accepted", self.param_accepted)
        st.add("parameter_changes rejected", self.param_rejected)
        st.add("last_parameter_rejection", self.param_last_reject or "none")

    def _diag_integrator(self, st):
        s = self.engine.integrator.state.copy()
        finite = bool(np.all(np.isfinite(s)))
        div, _ = self._window_delta("divergences")
        peak, rms, freq = self.engine.summary
        if not finite:
            st.summary(diagnostics.ERROR, "non-finite state")
        elif div:
            st.summary(diagnostics.ERROR, f"diverged {div} time(s), restarted from rest: "
                       f"{self.engine.last_divergence}")
        elif self.engine.nonfinite_skipped:
            st.summary(diagnostics.WARN, f"{self.engine.nonfinite_skipped} non-finite sample(s) not published")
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
        st.add("divergences", self.engine.divergences)
        st.add("steps", self.engine.integrator.steps)
        st.add("simulated_time [s]", self.engine.integrator.time_s)


    def _diag_recorder(self, st):
        rec = self.recorder
        if rec is None and not self.record_error:
            st.summary(diagnostics.OK, "not recording (record_path is empty)")
            return
        if rec is None or rec.error:
            st.summary(diagnostics.ERROR, f"recording failed, simulation continues: "
                       f"{self.record_error or rec.error}")
        else:
            st.summary(diagnostics.OK, f"recording to {rec.path}")
        st.add("path", self.config.record_path)
        if rec is not None:
            st.add("messages", rec.written)
            st.add("bytes", rec.writer.bytes_written)
            st.add("flush_period [s]", self.config.record_flush_period)
            st.add("compression", self.config.record_compression)


# ---------------------------------------------------------------- entry points
def _overrides_from_file(path):
    """Parameter values of ``brake_squeal_node`` in ``path`` (validated, one-line errors)."""
    return load_node_file(path)[2]


def run(params_file=None, ros_args=None, record=None):
    """Run the node until shutdown (Ctrl-C).

    Parameters
    ----------
    params_file : str, optional
        ROS parameter YAML (e.g. written by ``brake-squeal fit``).
    ros_args : list of str, optional
        Arguments after ``--ros-args`` (remapping, ``-p name:=value``, ...).
    record : str, optional
        Record the run to this MCAP file or bag directory (parameter ``record_path``).

    Returns
    -------
    int
        Exit code.
    """
    overrides = _overrides_from_file(params_file) if params_file else {}
    if record:
        from pathlib import Path
        if Path(record).exists():
            raise ParameterError(f"recording {record} exists; refusing to overwrite")
        overrides["record_path"] = str(record)
    args = [NODE_NAME] + (["--ros-args"] + list(ros_args) if ros_args else [])
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = BrakeSquealNode(overrides)
        except (rclpy.exceptions.ParameterException, TypeError) as exc:
            raise ParameterError(str(exc).splitlines()[0]) from None
        node.get_logger().info(
            f"running: dt = {node.engine.integrator.dt * 1e6:.3f} us, state {node.config.state_rate_hz:g} Hz, "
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
        try:
            rclpy.try_shutdown()
        except Exception:  # noqa: BLE001 - rclpy's SIGINT handler may have shut the context down
            pass
    return 0


def _build_parser():
    ap = argparse.ArgumentParser(prog="brake_squeal_node",
                                 description="brake_squeal real-time simulation node")
    ap.add_argument("--params-file", metavar="YAML", help="ROS parameter YAML (e.g. from fit)")
    ap.add_argument("--record", metavar="FILE|DIR", help="record the run to MCAP (or a bag directory)")
    ap.add_argument("--ros-args", nargs=argparse.REMAINDER, dest="ros_args",
                    help="ROS arguments (remapping, -p NAME:=VALUE, --params-file, ...)")
    return ap


def main(argv=None):
    """Console script ``brake_squeal_node [--params-file YAML] [--ros-args ...]``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _build_parser().parse_args(argv)
    try:
        return run(args.params_file, args.ros_args, args.record)
    except (BrakeSquealError, ValueError, OSError) as exc:
        print(f"brake_squeal_node: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
