"""ROS 2 node ``brake_squeal_node``: the squeal model integrated in real time.

Owns: :class:`BrakeSquealNode` (parameters with descriptors, publishers,
subscriptions, the real-time thread, the run recording and ``/diagnostics``)
and the entry points :func:`run` / :func:`main`. It is a thin driver of
:meth:`brake_squeal.sim.engine.Engine.tick`: all simulation, input checking and
risk logic lives in ``sim/``, all statuses in :mod:`brake_squeal.sim.health`.

May import: rclpy and the generated messages, the core, ``sim.*``, ``bag.*``, ``ros.*``.

Topics (relative names, so ``--ros-args -r __ns:=/rig1`` moves them; the table is
:data:`brake_squeal.sim.topics.TOPICS`):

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
directly from the two subscriptions as serialized CDR (no executor callbacks),
hands them to ``Engine.tick`` with ``node.get_clock()`` (wall or /clock with
use_sim_time) and publishes what the tick returns (raw CDR from the same
packers ``resimulate`` uses, when they match this RMW). The regular executor
(main thread) keeps the parameter services, /clock and the diagnostics timer,
so neither side blocks the other. Parameter changes are validated in the
on-set-parameters callback (the same validators as the core; settings fixed at
start are ``read_only``), queued in the post-set callback and applied by the
real-time thread between ticks.
"""

import argparse
import dataclasses
import json
import resource
import sys
import threading
import time

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool

from brake_squeal_msgs.msg import SquealRisk, VibrationState

from brake_squeal.bank import MODE_FIELDS, bank_from_values, mode_param_name
from brake_squeal.errors import BrakeSquealError, ParameterError
from brake_squeal.params import NODE_NAME, PARAM_SPECS
from brake_squeal.ros import diagnostics
from brake_squeal.ros.messages import bool_msg, raw_packers_match, risk_msg, vibration_msg
from brake_squeal.ros.util import raw_subscription, take_all, to_qos_profile
from brake_squeal.sim import health
from brake_squeal.sim.cdr import pack_bool, pack_risk, pack_state
from brake_squeal.sim.config import (ALL_PARAM_SPECS, NodeConfig, coerce_value, load_node_file,
                                     run_parameters, split_values)
from brake_squeal.sim.engine import Engine
from brake_squeal.sim.topics import INPUT_DEPTH, INPUTS, TOPICS
from brake_squeal.transient import default_dt

__all__ = ["BrakeSquealNode", "main", "run", "NODE_NAME"]

#: Raw packers and message builders of the outputs, by topic key: ``f(stamp_ns, content)``.
_PACK = {"vibration": lambda ns, vals: pack_state(ns, *vals),
         "risk": lambda _ns, report: pack_risk(report)}
_BUILD = {"vibration": lambda ns, vals: vibration_msg(ns, *vals),
          "risk": lambda _ns, report: risk_msg(report)}
#: The bank's mode names: read at start (the modes' parameter groups are declared from it).
_MODE_NAMES_DESCRIPTOR = ParameterDescriptor(
    name="mode_names", type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
    description="modes of the bank in order; each has the parameters modes.<name>.m1, m2, k1, "
                "k2, theta, c1, c2 (empty: one mode from the top-level m1 ... c2; set at start)")
_MSG_TYPES = {"pressure": FluidPressure, "wheel": JointState, "vibration": VibrationState,
              "risk": SquealRisk, "squeal": Bool}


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


class BrakeSquealNode(Node):
    """The simulation node (see the module docstring).

    Parameters
    ----------
    overrides : mapping of str to object, optional
        Initial parameter values (e.g. from ``--params-file``); ``--ros-args``
        values take effect as usual.
    start : bool
        Start the real-time thread.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``namespace``, ...).

    Raises
    ------
    ParameterError
        Invalid initial parameters.
    """

    def __init__(self, overrides=None, start=True, **kwargs):
        over = [Parameter(k, value=coerce_value(k, v)) for k, v in (overrides or {}).items()]
        super().__init__(NODE_NAME, parameter_overrides=over, **kwargs)
        self._lock = threading.Lock()
        self._pending = None
        self._validated = None
        self.param_accepted = 0
        self.param_rejected = 0
        self.param_last_reject = ""

        for name, spec in ALL_PARAM_SPECS.items():
            self.declare_parameter(name, spec.default, _descriptor(spec))
        values = {n: self.get_parameter(n).value for n in ALL_PARAM_SPECS}
        # the bank: mode names first, then each mode's group (defaults: the top-level fields)
        # (an empty default would type the parameter as a byte array: declare it statically
        # typed when a file or --ros-args gives it)
        given = "mode_names" in getattr(self, "_parameter_overrides", {})
        self.declare_parameter("mode_names", Parameter.Type.STRING_ARRAY if given else [],
                               _MODE_NAMES_DESCRIPTOR)
        names = list(self.get_parameter("mode_names").value)
        values["mode_names"] = names
        for mode in names:
            for field in MODE_FIELDS:
                spec = PARAM_SPECS[field]
                name = mode_param_name(mode, field)
                d = _descriptor(dataclasses.replace(spec, name=name,
                                                    description=f"mode {mode}: {spec.description}"))
                self.declare_parameter(name, values[field], d)
                values[name] = self.get_parameter(name).value
        model, node_vals, _ = split_values(values)
        self.bank = bank_from_values(model)
        self.config = NodeConfig(**node_vals)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._queue_parameters)

        # --- publishers and the inputs, from the topic table; inputs are taken by the
        # real-time thread at each tick (not executor callbacks), sensor-data QoS with a
        # queue for many ticks of samples
        self.topics = {k: self.resolve_topic_name(t.name) for k, t in TOPICS.items()}
        self._pubs = {k: self.create_publisher(_MSG_TYPES[k], t.name, to_qos_profile(t.qos))
                      for k, t in TOPICS.items() if t.direction == "out" and k in _MSG_TYPES}
        self._inputs = []
        for key in INPUTS:
            qos = to_qos_profile(dataclasses.replace(TOPICS[key].qos, depth=INPUT_DEPTH))
            self._inputs.append((key, raw_subscription(self, _MSG_TYPES[key], TOPICS[key].name, qos)))

        # --- the simulation engine (no ROS): full decoders for what the fast path skips
        self.engine = Engine(self.bank, self.config, self.topics["pressure"], self.topics["wheel"],
                             decoders={k: (lambda b, t=_MSG_TYPES[k]: deserialize_message(b, t))
                                       for k in INPUTS})
        self.engine.warm_up()
        self.in_pressure, self.in_wheel = self.engine.in_pressure, self.engine.in_wheel

        # --- real-time bookkeeping of the thread (read by diagnostics)
        self.loop_errors = 0
        self.last_loop_error = ""
        self.ticks = 0
        self.published = dict.fromkeys(_PACK, 0) | {"squeal": 0}
        self.tick_wall_max_s = 0.0
        self.tick_wall_sum_s = 0.0
        self.last_tick_mono = time.monotonic()
        self._raw_ok = raw_packers_match()
        self.recorder, self.record_error = None, ""
        if self.config.record_path:
            self._start_recorder()

        # --- diagnostics (executor thread): pure tasks over a window of snapshots
        self._health = health.HealthWindow()
        self.updater = diagnostics.Updater(self, self.config.hardware_id)
        w = self._health
        self.updater.add("squeal risk", lambda: health.risk_status(w))
        for i, inp in enumerate(self.engine.inputs):
            self.updater.add(f"input {inp.topic}", lambda i=i: health.input_status(w, i, self.config))
        self.updater.add("real-time", lambda: health.realtime_status(w, self.config))
        self.updater.add("integrator", lambda: health.integrator_status(w))
        self.updater.add("recorder", lambda: health.recorder_status(self._recorder_info(),
                                                                    self.config.record_path))
        self._diag_timer = self.create_timer(self.config.diagnostic_period, self._diag_tick)

        self._running = False
        self._thread = None
        self._clock_handle = self.get_clock().handle
        self.context.on_shutdown(self._on_context_shutdown)
        if start:
            self.start()

    # ------------------------------------------------------------ recording
    def _start_recorder(self):
        """Open the run recording (record_path); a failure is reported, never fatal."""
        from brake_squeal import __version__
        from brake_squeal.bag.recorder import RunRecorder
        topics = {self.topics[k]: (t.type_name, t.qos) for k, t in TOPICS.items()}
        meta = {"brake_squeal_params": run_parameters(self.bank, self.config),
                "brake_squeal_version": {"version": __version__, "ros_distro": "jazzy",
                                         "node": self.get_fully_qualified_name(),
                                         "python": sys.version.split()[0]}}
        try:
            self.recorder = RunRecorder(self.config.record_path, topics, meta,
                                        self.config.record_compression, self.config.record_flush_period)
        except (BrakeSquealError, OSError) as exc:
            self.record_error = str(exc)
            self.get_logger().error(f"recording disabled: {exc}")

    def _recorder_info(self):
        rec = self.recorder
        if rec is None:
            return health.RecorderInfo(error=self.record_error)
        return health.RecorderInfo(rec.path, self.record_error or rec.error or "", True, rec.written,
                                   rec.writer.bytes_written, self.config.record_flush_period,
                                   str(self.config.record_compression))

    # ------------------------------------------------------------ parameters
    def _changes(self, params):
        """(new Bank, new NodeConfig) with ``params`` applied on top of the pending set.

        Shared model parameters change every mode; ``modes.<mode>.<field>`` one mode;
        with a bank of several modes a top-level mode field (``k1``) is refused.
        """
        model_ch, node_ch, _ = split_values({p.name: p.value for p in params})
        if not model_ch and not node_ch:
            return None
        with self._lock:
            base_b, base_c = self._pending or (self.bank, self.config)
        new_b = base_b.with_values(model_ch) if model_ch else base_b
        new_c = base_c.replace(**node_ch) if node_ch else base_c
        for p in new_b.modes:
            default_dt(p, new_c.steps_per_period)   # each mode has a reference frequency
        return new_b, new_c

    def _validate_parameters(self, params):
        """on-set callback: validate (the same validators as the core), change nothing yet.

        The validated change is kept for the post-set callback, which rclpy calls next
        (executor thread) once every on-set callback accepted the same parameters.
        """
        self._validated = None
        try:
            self._validated = self._changes(params)
        except (BrakeSquealError, ValueError, TypeError) as exc:
            self.param_rejected += 1
            self.param_last_reject = str(exc)
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _queue_parameters(self, params):
        """post-set callback: queue the accepted change for the real-time thread."""
        change, self._validated = self._validated, None
        if change is None:
            return
        with self._lock:
            self._pending = change
        self.param_accepted += 1

    def _apply_pending(self):
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is None:
            return
        b, c = pending
        self.engine.configure(b, c)
        self.bank, self.config = b, c
        self.updater.hardware_id = c.hardware_id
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
        s = self.engine.stats(0)
        out = {"inputs_received": {i.topic: i.received for i in s.inputs},
               "inputs_accepted": {i.topic: i.accepted for i in s.inputs},
               "states_published": self.published["vibration"],
               "risks_published": self.published["risk"],
               "overruns": s.overruns, "sim_s": s.sim_time_s,
               "integrated_s": s.integrated_s, "skipped_s": s.skipped_s}
        if self.recorder is not None:
            out["recorded"] = dict(self.recorder.writer.message_counts)
            out["record_error"] = self.recorder.error
        return out

    def destroy_node(self):
        self.stop()
        if self.recorder is not None:
            self.recorder.close()
        self.get_logger().info("final counts: " + json.dumps(self.final_counts()))
        for _key, handle in self._inputs:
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

    # ------------------------------------------------------------ real-time tick
    def _take(self):
        """The input payloads queued since the last tick, as ``(key, raw)``."""
        samples = []
        for key, handle in self._inputs:
            k = 0
            for raw, _info in take_all(handle, _MSG_TYPES[key], 4 * INPUT_DEPTH):
                k += 1
                samples.append((key, raw))
            if k >= INPUT_DEPTH:
                self.engine.tracks[key].queue_full += 1
        return samples

    def _tick(self, mono):
        t0 = time.perf_counter()
        self._apply_pending()
        clock = self._clock_handle.get_now        # node clock [ns] (sim time aware), no Time object
        if clock().nanoseconds > 0:
            samples = self._take()
            # the tick's time is read after the queues are drained, so no sample counts as
            # accepted (its age, the input timeout) before it arrived
            now = clock().nanoseconds
            rec = self.recorder
            if rec is not None:
                for key, raw in samples:
                    rec.write(self.topics[key], raw, now)
            self._publish(self.engine.tick(now, samples))
        dtw = time.perf_counter() - t0
        self.ticks += 1
        self.tick_wall_sum_s += dtw
        if dtw > self.tick_wall_max_s:
            self.tick_wall_max_s = dtw
        self.last_tick_mono = mono

    # ------------------------------------------------------------ outputs
    def _publish(self, out):
        """Publish (and record) what one tick produced: raw CDR from the packers that
        ``resimulate`` uses when they match this RMW, else message objects."""
        for ns, vals, mode_vals in out.states:
            self._publish_one("vibration", ns, (vals, mode_vals))
        for report in out.risks:
            self._publish_one("risk", report.stamp_ns, report)
        rec, topics = self.recorder, self.topics
        for ns, flag in out.squeal:
            self._pubs["squeal"].publish(bool_msg(flag))
            if rec is not None:
                rec.write(topics["squeal"], pack_bool(flag), ns)
            self.published["squeal"] += 1

    def _publish_one(self, key, ns, content):
        rec = self.recorder
        if self._raw_ok:
            data = _PACK[key](ns, content)
            self._pubs[key].publish(data)
        else:
            m = _BUILD[key](ns, content)
            self._pubs[key].publish(m)
            data = serialize_message(m) if rec is not None else None
        if rec is not None:
            rec.write(self.topics[key], data, ns)
        self.published[key] += 1     # counted once published (and recorded)

    # ------------------------------------------------------------ diagnostics
    def _diag_tick(self):
        now = self.get_clock().now().nanoseconds
        ru = resource.getrusage(resource.RUSAGE_SELF)
        loop = health.LoopStats(
            mono_s=time.monotonic(), cpu_s=ru.ru_utime + ru.ru_stime, ticks=self.ticks,
            tick_wall_sum_s=self.tick_wall_sum_s, tick_wall_max_s=self.tick_wall_max_s,
            silent_s=time.monotonic() - self.last_tick_mono, loop_errors=self.loop_errors,
            last_loop_error=self.last_loop_error, param_accepted=self.param_accepted,
            param_rejected=self.param_rejected, param_last_reject=self.param_last_reject)
        self.tick_wall_max_s = 0.0
        self._health.advance(health.Snapshot(self.engine.stats(now), loop))
        arr = self.updater.update(now)
        if self.recorder is not None:
            self.recorder.write(self.topics["diagnostics"], serialize_message(arr), now)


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
