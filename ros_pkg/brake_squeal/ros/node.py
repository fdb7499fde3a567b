"""ROS 2 node ``brake_squeal_node``: the squeal model integrated in real time.

Owns: :class:`NodeCore` (parameters with descriptors, publishers, subscriptions, the
real-time thread, the run recording and ``/diagnostics``: one implementation), the
plain node :class:`BrakeSquealNode` (set up and running from the start) and the
managed node :class:`BrakeSquealLifecycleNode` (an ``rclpy.lifecycle.LifecycleNode``
whose transitions call the same set-up, start, stop and teardown), and the entry
points :func:`run` / :func:`main` / :func:`main_managed`. It is a thin driver of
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
The hot path therefore runs in one dedicated thread, one tick loop (:meth:`NodeCore._run`):
it waits in an rcl wait set until the next tick, every ``block_period`` (2 ms,
wall-clock paced), takes the queued input samples directly from the two
subscriptions as serialized CDR (no executor callbacks) and hands them to
``Engine.tick`` with ``node.get_clock()`` (wall or /clock with use_sim_time). The
engine assesses the new inputs before it integrates, and the thread publishes the
risk and a squeal-flag change as soon as they are known (``on_risk``), then the
states (raw CDR from the same packers ``resimulate`` uses, when they match this
RMW). With ``--wake-on-input`` the thread also waits on the two subscriptions: it
takes each input as it arrives and ticks at once when it moves the risk
(``Engine.moves``), so the latency loses the wait for the next tick, for a wake-up
per sample (more CPU; a periodic tick due within half a period is taken at such a
wake-up). The regular executor
(main thread) keeps the parameter services, /clock and the diagnostics timer,
so neither side blocks the other. Parameter changes are validated in the
on-set-parameters callback (the same validators as the core; settings fixed at
start are ``read_only``), queued in the post-set callback and applied by the
real-time thread between ticks.

Parameter lock (``--lock-parameters``, parameter ``lock_parameters``; plain and managed
node): once the node is configured (the plain node at the end of its start-up, the managed
node at its first successful configure, and from then on until the process ends: a cleanup
does not lift it) every parameter set is refused with the reason ``parameters are locked``
(:data:`~brake_squeal.sim.health.LOCKED_REASON`) before any other check, except the names
in ``unlocked_parameters``; refusals are counted by name in the "parameter lock" status.
rclpy gives a set no caller identity, so the status cannot name who tried.

Managed node (``brake_squeal_node --managed``, ``brake_squeal_lifecycle_node``,
``brake-squeal node --managed``): the standard lifecycle services
``~/change_state``, ``~/get_state``, ``~/get_available_states``,
``~/get_available_transitions``, ``~/get_transition_graph`` and the topic
``~/transition_event`` (rcl_lifecycle's). Unconfigured it has its parameters and
nothing else; configure sets up what the plain node sets up at start (an error
fails the transition, reason logged); activate starts the thread (outputs are
lifecycle publishers); deactivate stops it, keeps the simulation state, pauses the
recording; cleanup and shutdown tear it down (the recording closed). See
:class:`BrakeSquealLifecycleNode`.
"""

import argparse
import contextlib
import dataclasses
import json
import resource
import signal
import sys
import threading
import time

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool

from brake_squeal_msgs.msg import SquealRisk, VibrationState

from brake_squeal.bank import MODE_FIELDS, bank_from_values, flatten, mode_param_name
from brake_squeal.errors import BrakeSquealError, ParameterError, ParameterFileError
from brake_squeal.params import NODE_NAME, PARAM_SPECS, read_ros_parameters
from brake_squeal.ros import diagnostics
from brake_squeal.ros.msg_objects import MESSAGE_PACKERS, raw_packers_match
from brake_squeal.ros.util import raw_subscription, take_all, to_qos_profile
from brake_squeal.sim import health
from brake_squeal.sim.config import (ALL_PARAM_SPECS, FILE_KEYS, NodeConfig, coerce_value,
                                     load_node_file, run_parameters, spec_of, split_values)
from brake_squeal.sim.engine import Engine
from brake_squeal.sim.outputs import RAW_PACKERS, step
from brake_squeal.sim.topics import INPUT_DEPTH, INPUTS, TOPICS, input_qos
from brake_squeal.transient import default_dt

__all__ = ["BrakeSquealNode", "BrakeSquealLifecycleNode", "NodeCore", "main", "main_managed", "run",
           "NODE_NAME"]

#: The bank's mode names: read at start (the modes' parameter groups are declared from it).
_MODE_NAMES_DESCRIPTOR = ParameterDescriptor(
    name="mode_names", type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
    description="modes of the bank in order; each has the parameters modes.<name>.m1, m2, k1, "
                "k2, theta, c1, c2 (empty: one mode from the top-level m1 ... c2; set at start)")
_MSG_TYPES = {"pressure": FluidPressure, "wheel": JointState, "vibration": VibrationState,
              "risk": SquealRisk, "squeal": Bool}


#: ROS parameter types of the spec types other than ``double``.
_ROS_TYPES = {"string": ParameterType.PARAMETER_STRING, "bool": ParameterType.PARAMETER_BOOL,
              "string_array": ParameterType.PARAMETER_STRING_ARRAY}


def _descriptor(spec):
    """ParameterDescriptor of a :class:`~brake_squeal.validation.ParamSpec` (type, range, read_only)."""
    unit = f" [{spec.unit}]" if spec.unit else ""
    d = ParameterDescriptor(name=spec.name, description=f"{spec.description}{unit}",
                            read_only=spec.read_only, additional_constraints=spec.constraint_text())
    if spec.type in _ROS_TYPES:
        d.type = _ROS_TYPES[spec.type]
        return d
    d.type = ParameterType.PARAMETER_DOUBLE
    if spec.low is not None and spec.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=float(spec.high), step=0.0)]
    return d


class NodeCore:
    """What the plain and the managed node share: parameters, set-up, thread, outputs.

    A mixin used with :class:`rclpy.node.Node` (:class:`BrakeSquealNode`) or
    :class:`rclpy.lifecycle.LifecycleNode` (:class:`BrakeSquealLifecycleNode`); it uses
    the node it is mixed into (parameters, publishers, timers, clock). The plain node
    calls, at start and in this order, :meth:`_declare_parameters`,
    :meth:`_read_parameters`, :meth:`_setup` and :meth:`start`; the managed node calls
    the same methods from its lifecycle transitions (declare at construction, read and
    set up at configure, start at activate, :meth:`stop` at deactivate,
    :meth:`_teardown` at cleanup and shutdown).
    """

    #: Whether parameter values that fail at declaration are kept as errors (reported by
    #: configure) instead of raised (the plain node refuses to start).
    _LENIENT_DECLARE = False

    #: Wake the real-time thread per input arrival (``--wake-on-input``); default: periodic.
    wake_on_input = False

    def _init_core(self):
        """The bookkeeping every state has (before any parameter is declared)."""
        self._lock = threading.Lock()
        self._pending = None
        self._validated = None
        self.param_accepted = 0
        self.param_rejected = 0
        self.param_last_reject = ""
        #: Parameters whose start value was refused at declaration: name -> reason.
        self.param_errors = {}
        self.bank = self.config = self.engine = None
        self.recorder, self.record_error = None, ""
        self._closed_recorder = None
        self.updater, self._diag_timer = None, None
        self._pubs, self._inputs = {}, []
        self._running = False
        self._thread = None
        self._wake = None               # guard condition that ends the thread's wait
        self._clock_handle = self.get_clock().handle
        self.last_tick_mono = time.monotonic()
        # the parameter lock: armed once configured (see _arm_lock), never lifted
        self._lock_active = False
        self._unlocked = frozenset()
        self.lock_refused = 0
        self.lock_refused_by_name = {}
        self.lock_last_refused = ""

    # ------------------------------------------------------------ parameters at start
    def _declare(self, name, default, descriptor):
        """declare_parameter; with ``_LENIENT_DECLARE`` a refused start value (range, type) is
        kept in :attr:`param_errors` and the parameter declared with its default."""
        try:
            return self.declare_parameter(name, default, descriptor)
        except rclpy.exceptions.ParameterException as exc:
            if not self._LENIENT_DECLARE:
                raise
            self.param_errors[name] = str(exc).splitlines()[0]
            self._parameter_overrides.pop(name, None)
            return self.declare_parameter(name, default, descriptor)

    def _declare_parameters(self):
        """Declare every node parameter (descriptors from the spec table; the bank's
        ``mode_names`` and each mode's group)."""
        # (an empty array default would type the parameter as a byte array: a string array
        # is declared statically typed when a file or --ros-args gives it)
        overrides = getattr(self, "_parameter_overrides", {})
        for name, spec in ALL_PARAM_SPECS.items():
            default = spec.default
            if spec.type == "string_array":
                given = name in overrides and bool(overrides[name].value)
                default = Parameter.Type.STRING_ARRAY if given else list(default)
            self._declare(name, default, _descriptor(spec))
        # the bank: mode names first, then each mode's group (defaults: the top-level fields)
        given = "mode_names" in overrides
        self._declare("mode_names", Parameter.Type.STRING_ARRAY if given else [],
                      _MODE_NAMES_DESCRIPTOR)
        for mode in self.get_parameter("mode_names").value:
            for field in MODE_FIELDS:
                spec = PARAM_SPECS[field]
                name = mode_param_name(mode, field)
                d = _descriptor(dataclasses.replace(spec, name=name,
                                                    description=f"mode {mode}: {spec.description}"))
                self._declare(name, self.get_parameter(field).value, d)

    def _read_parameters(self):
        """(Bank, NodeConfig) of the declared parameters' current values.

        Raises
        ------
        ParameterError
            Invalid values (named), an inconsistent set or a mode without a reference
            frequency.
        """
        values = {n: self.get_parameter(n).value for n in ALL_PARAM_SPECS}
        values["unlocked_parameters"] = list(values["unlocked_parameters"] or ())
        names = list(self.get_parameter("mode_names").value)
        values["mode_names"] = names
        for mode in names:
            for field in MODE_FIELDS:
                name = mode_param_name(mode, field)
                values[name] = self.get_parameter(name).value
        model, node_vals, _ = split_values(values)
        bank = bank_from_values(model)
        config = NodeConfig(**node_vals)
        for p in bank.modes:
            default_dt(p, config.steps_per_period)   # each mode has a reference frequency
        return bank, config

    # ------------------------------------------------------------ set-up and teardown
    def _create_output(self, msg_type, topic, qos):
        """A publisher of an output topic (the managed node: a lifecycle publisher)."""
        return self.create_publisher(msg_type, topic, qos)

    def _destroy_output(self, pub):
        self.destroy_publisher(pub)

    def _setup(self, strict_recorder=False):
        """Publishers, input subscriptions, engine, recording and diagnostics of
        :attr:`bank` and :attr:`config`.

        Parameters
        ----------
        strict_recorder : bool
            A recording that cannot start raises (the managed node's configure fails)
            instead of being reported in the diagnostics.
        """
        # --- publishers and the inputs, from the topic table; inputs are taken by the
        # real-time thread at each tick (not executor callbacks), sensor-data QoS with a
        # queue for many ticks of samples
        self.topics = {k: self.resolve_topic_name(t.name) for k, t in TOPICS.items()}
        self._pubs = {k: self._create_output(_MSG_TYPES[k], t.name, to_qos_profile(t.qos))
                      for k, t in TOPICS.items() if t.direction == "out" and k in _MSG_TYPES}
        self._inputs = []
        for key in INPUTS:
            self._inputs.append((key, raw_subscription(self, _MSG_TYPES[key], TOPICS[key].name,
                                                       to_qos_profile(input_qos(key)))))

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
        self.published = {"vibration": 0, "risk": 0, "squeal": 0}
        self.tick_wall_max_s = 0.0
        self.tick_wall_sum_s = 0.0
        self.last_tick_mono = time.monotonic()
        self._packers = RAW_PACKERS if raw_packers_match() else MESSAGE_PACKERS
        self.recorder, self.record_error, self._closed_recorder = None, "", None
        if self.config.record_path:
            self._start_recorder(strict_recorder)

        # --- diagnostics (executor thread): pure tasks over a window of snapshots
        self._health = health.HealthWindow()
        self.updater = diagnostics.Updater(self, self.config.hardware_id)
        self.updater.add("squeal risk", lambda: health.risk_status(self._health))
        for i, inp in enumerate(self.engine.inputs):
            self.updater.add(f"input {inp.topic}",
                             lambda i=i: health.input_status(self._health, i, self.config))
        self.updater.add("real-time", lambda: health.realtime_status(self._health, self.config))
        self.updater.add("integrator", lambda: health.integrator_status(self._health))
        self.updater.add("recorder", lambda: health.recorder_status(self._recorder_info(),
                                                                    self.config.record_path))
        self.updater.add("parameter lock", lambda: health.lock_status(self._health))
        self._diag_timer = self.create_timer(self.config.diagnostic_period, self._diag_tick)

    def _teardown(self):
        """Undo :meth:`_setup` (idempotent): the thread stopped, the recording closed (with
        its summary), publishers, subscriptions and the diagnostics timer destroyed; the
        final counts logged. The parameters stay."""
        self.stop()
        if self.engine is not None:
            self._close_recorder()
            self.get_logger().info("final counts: " + json.dumps(self.final_counts()))
        if self._diag_timer is not None:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = None
        if self.updater is not None:
            self.updater.destroy()
            self.updater = None
        for pub in self._pubs.values():
            self._destroy_output(pub)
        self._pubs = {}
        self._destroy_inputs()
        self.engine = None

    def _destroy_inputs(self):
        for _key, handle in self._inputs:
            try:
                handle.destroy_when_not_in_use()
            except Exception:  # pragma: no cover - best effort at shutdown
                pass
        self._inputs = []

    # ------------------------------------------------------------ recording
    def _start_recorder(self, strict=False):
        """Open the run recording (record_path); a failure is reported, never fatal (with
        ``strict``: raised)."""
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
            if strict:
                raise
            self.record_error = str(exc)
            self.get_logger().error(f"recording disabled: {exc}")

    def _close_recorder(self):
        """Finish the recording (its summary and metadata), once; logs what it holds."""
        rec, self.recorder = self.recorder, None
        if rec is None:
            return None
        rec.close()
        self.get_logger().info(f"recording closed: {rec.path}, {rec.written} messages"
                               + (f", error: {rec.error}" if rec.error else ""))
        self._closed_recorder = rec
        return rec

    def _recorder_info(self):
        rec = self.recorder
        if rec is None:
            return health.RecorderInfo(error=self.record_error)
        return health.RecorderInfo(rec.path, self.record_error or rec.error or "", True, rec.written,
                                   rec.writer.bytes_written, self.config.record_flush_period,
                                   str(self.config.record_compression))

    # ------------------------------------------------------------ the parameter lock
    def _arm_lock(self):
        """Lock the parameters if ``lock_parameters`` is true (the node is configured now);
        once armed the lock holds until the process ends."""
        if self._lock_active or not self.config.lock_parameters:
            return
        self._unlocked = frozenset(self.config.unlocked_parameters)
        self._lock_active = True
        self.get_logger().info(
            f"parameters locked: every set is refused ('{health.LOCKED_REASON}')"
            + (f" except {', '.join(sorted(self._unlocked))}" if self._unlocked else ""))

    def _lock_refusal(self, params):
        """The lock's refusal of a set of ``params`` (counted per locked name), or None."""
        if not getattr(self, "_lock_active", False):    # (False before _init_core too)
            return None
        names = [p.name for p in params if p.name not in self._unlocked]
        if not names:
            return None
        for name in names:
            self.lock_refused += 1
            self.lock_refused_by_name[name] = self.lock_refused_by_name.get(name, 0) + 1
        self.lock_last_refused = names[-1]
        self.get_logger().warning(f"parameter set refused (locked): {', '.join(names)} "
                                  f"({self.lock_refused} so far)", throttle_duration_sec=5.0)
        return SetParametersResult(successful=False, reason=health.LOCKED_REASON)

    def _lock_stats(self):
        return health.LockStats(
            enabled=bool(self.config.lock_parameters), active=self._lock_active,
            unlocked=tuple(sorted(self._unlocked or self.config.unlocked_parameters)),
            refused=self.lock_refused, refused_by_name=tuple(sorted(self.lock_refused_by_name.items())),
            last_refused=self.lock_last_refused)

    def set_parameters(self, parameter_list):
        """rclpy's ``set_parameters`` (each parameter on its own), the locked ones refused
        first (:meth:`_lock_refusal`)."""
        if not getattr(self, "_lock_active", False):
            return super().set_parameters(parameter_list)
        return [self._lock_refusal([p]) or super(NodeCore, self).set_parameters([p])[0]
                for p in parameter_list]

    def set_parameters_atomically(self, parameter_list):
        """rclpy's ``set_parameters_atomically`` (what the SetParameters and
        SetParametersAtomically services call), refused as a whole when it holds a locked
        name: before rclpy's own checks (read-only, type, range), so a locked node answers
        every such set with the one reason."""
        refusal = self._lock_refusal(parameter_list)
        if refusal is not None:
            return refusal
        return super().set_parameters_atomically(parameter_list)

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
        """post-set callback: queue the accepted change for the real-time thread (applied at
        once while the thread does not run)."""
        for p in params:
            self.param_errors.pop(p.name, None)    # a refused start value was replaced
        change, self._validated = self._validated, None
        if change is None:
            return
        with self._lock:
            self._pending = change
        self.param_accepted += 1
        if self._thread is None and self.engine is not None:
            self._apply_pending()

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
            if self._wake is None:
                with self.context.handle:
                    self._wake = _rclpy.GuardCondition(self.context.handle)
            self._thread = threading.Thread(target=self._run, name="brake_squeal_rt", daemon=True)
            self._thread.start()

    def _on_context_shutdown(self):
        self._running = False
        self._wake_thread()

    def _wake_thread(self):
        """Wake the real-time thread from its wait (to stop)."""
        gc = self._wake
        if gc is not None:
            try:
                with gc:
                    gc.trigger_guard_condition()
            except Exception:  # noqa: BLE001 - the context is going away under it
                pass

    def stop(self):
        """Stop and join the real-time thread."""
        self._running = False
        self._wake_thread()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def final_counts(self):
        """dict: what the run took and published (logged at shutdown as one JSON line;
        after a recording was closed, what it holds)."""
        s = self.engine.stats(0)
        out = {"inputs_received": {i.topic: i.received for i in s.inputs},
               "inputs_accepted": {i.topic: i.accepted for i in s.inputs},
               "states_published": self.published["vibration"],
               "risks_published": self.published["risk"],
               "overruns": s.overruns, "sim_s": s.sim_time_s,
               "integrated_s": s.integrated_s, "skipped_s": s.skipped_s}
        rec = self.recorder or getattr(self, "_closed_recorder", None)
        if rec is not None:
            out["recorded"] = dict(rec.writer.message_counts)
            out["record_error"] = rec.error
        return out

    def _run(self):
        # The one tick loop. The thread waits in an rcl wait set until the next periodic
        # tick (wall-clock pacing every block_period; the simulated time follows the node
        # clock; stop() ends the wait through a guard condition) and ticks: the engine takes
        # the queued inputs, assesses, publishes the risk, integrates. With wake_on_input it
        # also waits on the two input subscriptions: samples are taken as they arrive; when
        # they move the risk (Engine.moves) the thread ticks at once (the risk of the new
        # inputs is published before the integration up to their arrival); otherwise they
        # are held for the periodic tick, which is taken at that wake-up when it is due
        # within half a block period, so that input wake-ups replace timer wake-ups
        # instead of adding to them. A simulated clock that has not started: the inputs
        # are not waited on (they wait for it, as ticks do; checked at each periodic tick).
        handles = [h for _key, h in self._inputs] if self.wake_on_input else []
        gc = self._wake
        ws = _rclpy.WaitSet(len(handles), 1, 0, 0, 0, 0, self.context.handle)
        clock = self._clock_handle.get_now
        held = []                        # taken, not yet ticked: for the next tick
        live = clock().nanoseconds > 0
        next_tick = time.monotonic()
        with contextlib.ExitStack() as keep:     # the handles stay valid while waited on
            for h in (*handles, gc, self.context.handle):
                keep.enter_context(h)
            while self._running:      # cleared by stop() and on context shutdown
                try:
                    mono = time.monotonic()
                    if next_tick > mono:
                        ws.clear_entities()
                        if live:
                            for h in handles:
                                ws.add_subscription(h)
                        ws.add_guard_condition(gc)
                        ws.wait(int((next_tick - mono) * 1e9))
                        if not self._running:
                            break
                        # (no get_ready_entities: taking costs less than asking which is ready)
                        new = self._take() if handles and live else None
                        if not new:
                            continue          # the timeout: the periodic tick
                        held.extend(new)
                        mono = time.monotonic()
                        due = mono >= next_tick - 0.5 * self.config.block_period
                        if not (due or self.engine.moves(new)):
                            continue          # held for the periodic tick
                        samples, held = held, []
                        self._tick(mono, samples, take=False)        # an input tick
                        if not due:
                            continue
                    else:
                        samples, held = held, []
                        self._tick(mono, samples)                    # the periodic tick
                    live = clock().nanoseconds > 0
                    next_tick += self.config.block_period
                    if next_tick < mono:
                        next_tick = mono + self.config.block_period
                except Exception as exc:  # the loop must survive anything
                    if not self._loop_error(exc):
                        break
                    next_tick = time.monotonic()

    def _loop_error(self, exc):
        """Count and log an error of the real-time loop; False when shutting down."""
        if not (self._running and self.context.ok()):
            return False   # shutting down: the context went away under a publish
        self.loop_errors += 1
        self.last_loop_error = f"{type(exc).__name__}: {exc}"
        if self.loop_errors < 5 or self.loop_errors % 1000 == 0:
            self.get_logger().error(f"real-time loop: {self.last_loop_error}")
        time.sleep(self.config.block_period)
        return True

    # ------------------------------------------------------------ real-time tick
    def _take(self):
        """The input payloads queued since the last take, as ``(key, raw)`` (the loop of
        :func:`~brake_squeal.ros.util.take_all`, inlined: it runs per input arrival)."""
        samples = []
        append = samples.append
        for key, handle in self._inputs:
            typ, k = _MSG_TYPES[key], 0
            while k < 4 * INPUT_DEPTH:
                with handle:
                    r = handle.take_message(typ, True)
                if r is None:
                    break
                append((key, r[0]))
                k += 1
            if k >= INPUT_DEPTH:
                self.engine.count_queue_full(key)
        return samples

    def _tick(self, mono, held=(), take=True):
        """One engine tick with the samples ``held`` (taken earlier) and, with ``take``, those
        queued now."""
        t0 = time.perf_counter()
        self._apply_pending()
        clock = self._clock_handle.get_now        # node clock [ns] (sim time aware), no Time object
        if clock().nanoseconds > 0:
            samples = self._take() if take else []
            if held:
                samples = held + samples
            # the tick's time is read after the queues are drained, so no sample counts as
            # accepted (its age, the input timeout) before it arrived
            now = clock().nanoseconds
            rec = self.recorder
            if rec is not None:
                for key, raw in samples:
                    rec.write(self.topics[key], raw, now)
            self._record(step(self.engine, now, samples, self._emit, self._packers))
        dtw = time.perf_counter() - t0
        self.ticks += 1
        self.tick_wall_sum_s += dtw
        if dtw > self.tick_wall_max_s:
            self.tick_wall_max_s = dtw
        self.last_tick_mono = mono

    # ------------------------------------------------------------ outputs
    def _emit(self, message):
        """Publish one :class:`~brake_squeal.sim.outputs.OutputMessage` of a step (its CDR:
        from the raw packers when they match this RMW, else rclpy's serialisation of a
        message object, see :meth:`_packers`)."""
        self._pubs[message.key].publish(message.data)
        self.published[message.key] += 1

    def _record(self, messages):
        """Record a step's messages in the file order :func:`~brake_squeal.sim.outputs.step`
        gives."""
        rec = self.recorder
        if rec is not None:
            topics = self.topics
            for message in messages:
                rec.write(topics[message.key], message.data, message.stamp_ns)

    # ------------------------------------------------------------ diagnostics
    def _diag_tick(self):
        now = self.get_clock().now().nanoseconds
        ru = resource.getrusage(resource.RUSAGE_SELF)
        loop = health.LoopStats(
            mono_s=time.monotonic(), cpu_s=ru.ru_utime + ru.ru_stime, ticks=self.ticks,
            tick_wall_sum_s=self.tick_wall_sum_s, tick_wall_max_s=self.tick_wall_max_s,
            silent_s=time.monotonic() - self.last_tick_mono, loop_errors=self.loop_errors,
            last_loop_error=self.last_loop_error, param_accepted=self.param_accepted,
            param_rejected=self.param_rejected, param_last_reject=self.param_last_reject,
            lock=self._lock_stats())
        self.tick_wall_max_s = 0.0
        self._health.advance(health.Snapshot(self.engine.stats(now), loop))
        arr = self.updater.update(now)
        if self.recorder is not None:
            self.recorder.write(self.topics["diagnostics"], serialize_message(arr), now)


class BrakeSquealNode(NodeCore, Node):
    """The simulation node (see the module docstring): set up and running from construction.

    Parameters
    ----------
    overrides : mapping of str to object, optional
        Initial parameter values (e.g. from ``--params-file``); ``--ros-args``
        values take effect as usual.
    start : bool
        Start the real-time thread.
    wake_on_input : bool
        Wake the real-time thread per input arrival and tick at once when an input moves
        the risk (lower input-to-risk latency, more CPU); default: a tick per block_period.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``namespace``, ...).

    Raises
    ------
    ParameterError
        Invalid initial parameters.
    """

    def __init__(self, overrides=None, start=True, wake_on_input=False, **kwargs):
        over = [Parameter(k, value=coerce_value(k, v)) for k, v in (overrides or {}).items()]
        Node.__init__(self, NODE_NAME, parameter_overrides=over, **kwargs)
        self._init_core()
        self.wake_on_input = bool(wake_on_input)
        self._declare_parameters()
        self.bank, self.config = self._read_parameters()
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._queue_parameters)
        self._setup()
        self._arm_lock()
        self.context.on_shutdown(self._on_context_shutdown)
        if start:
            self.start()

    def destroy_node(self):
        self.stop()
        self._close_recorder()
        self.get_logger().info("final counts: " + json.dumps(self.final_counts()))
        self._destroy_inputs()
        return super().destroy_node()


#: What the diagnostics say while the managed node is inactive.
INACTIVE_TEXT = "node inactive (lifecycle): outputs stopped, simulation state held"


class BrakeSquealLifecycleNode(NodeCore, LifecycleNode):
    """The simulation node as a managed (lifecycle) node: the same implementation driven
    by the lifecycle transitions (``~/change_state``; ``~/transition_event``).

    * unconfigured: the parameters declared, nothing else (start values refused at
      declaration are kept in :attr:`param_errors` and fail configure until replaced);
    * configure: bank, settings, engine, publishers (lifecycle publishers), inputs,
      diagnostics and the recording set up; any error fails the transition with the
      reason logged and leaves the node unconfigured; with ``lock_parameters`` the first
      successful configure locks the parameters for the rest of the process;
    * activate: the queued input samples dropped, the engine resumed from its held state,
      the recording resumed, the publishers enabled, the real-time thread started;
    * deactivate: the thread stopped (no output, nothing taken), the publishers
      disabled, the recording paused (nothing written), the simulation state kept;
      /diagnostics go on, every status STALE "inactive";
    * cleanup, shutdown (from any state), error processing: everything set up is torn
      down, the recording closed with its summary.

    rclpy runs no shutdown transition when the node is destroyed: :func:`run` triggers
    it on Ctrl-C / SIGTERM; :meth:`destroy_node` tears down whatever is left.

    Parameters
    ----------
    overrides : mapping of str to object, optional
        Initial parameter values.
    param_errors : mapping of str to str, optional
        Start values already refused (e.g. an unknown name in the parameter file): they
        fail configure.
    wake_on_input : bool
        As for :class:`BrakeSquealNode`.
    **kwargs
        Passed to :class:`rclpy.lifecycle.LifecycleNode`.
    """

    _LENIENT_DECLARE = True

    def __init__(self, overrides=None, param_errors=None, wake_on_input=False, **kwargs):
        over = []
        errors = dict(param_errors or {})
        for k, v in (overrides or {}).items():
            try:
                over.append(Parameter(k, value=coerce_value(k, v)))
            except (BrakeSquealError, ValueError, TypeError) as exc:
                errors[k] = str(exc)
        LifecycleNode.__init__(self, NODE_NAME, parameter_overrides=over, **kwargs)
        self._init_core()
        self.wake_on_input = bool(wake_on_input)
        self.param_errors.update(errors)
        self._declare_parameters()
        self.configure_error = ""
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._queue_parameters)
        self.context.on_shutdown(self._on_context_shutdown)

    def lifecycle_state(self):
        """str: the current lifecycle state's label (``unconfigured``, ``inactive``, ...)."""
        return self._state_machine.current_state[1]

    # ------------------------------------------------------------ parameters
    def _validate_parameters(self, params):
        if self.engine is None:        # unconfigured: configure validates the whole set
            self._validated = None
            return SetParametersResult(successful=True)
        return super()._validate_parameters(params)

    # ------------------------------------------------------------ outputs
    def _create_output(self, msg_type, topic, qos):
        return self.create_lifecycle_publisher(msg_type, topic, qos)

    def _destroy_output(self, pub):
        self.destroy_lifecycle_publisher(pub)

    # ------------------------------------------------------------ transitions
    def on_configure(self, state):
        try:
            if self.param_errors:
                raise ParameterError("invalid parameter(s): " + "; ".join(
                    f"{k}: {v}" for k, v in sorted(self.param_errors.items())))
            self.bank, self.config = self._read_parameters()
            self._setup(strict_recorder=True)
        except Exception as exc:  # noqa: BLE001 - any error fails the transition, with its reason
            self.configure_error = str(exc) if isinstance(exc, BrakeSquealError) \
                else f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"configure failed: {self.configure_error}")
            self._teardown()
            return TransitionCallbackReturn.FAILURE
        self.configure_error = ""
        self._arm_lock()
        if self.recorder is not None:
            self.recorder.pause()            # inactive: nothing recorded until activate
        self.updater.inactive = INACTIVE_TEXT
        self.updater.add("lifecycle", self._lifecycle_status, live=False)
        self.get_logger().info(
            f"configured: dt = {self.engine.integrator.dt * 1e6:.3f} us, state "
            f"{self.config.state_rate_hz:g} Hz, risk {self.config.risk_rate_hz:g} Hz, inputs "
            f"{self.in_pressure.topic}, {self.in_wheel.topic}"
            + (f", recording to {self.recorder.path}" if self.recorder else ""))
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        self._drain_inputs()                 # what came while inactive is not taken
        self.engine.hold()                   # resume from the held state at the first tick
        self._health = health.HealthWindow()
        self.last_tick_mono = time.monotonic()
        if self.recorder is not None:
            self.recorder.resume()
        self.updater.inactive = None
        ret = super().on_activate(state)     # enables the lifecycle publishers
        self.start()
        self.get_logger().info("activated")
        return ret

    def on_deactivate(self, state):
        self.stop()                          # no tick, no output from here on
        ret = super().on_deactivate(state)   # disables the lifecycle publishers
        if self.recorder is not None:
            self.recorder.pause()
        self.updater.inactive = INACTIVE_TEXT
        self.get_logger().info("deactivated")
        return ret

    def on_cleanup(self, state):
        self._teardown()
        self.get_logger().info("cleaned up")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        self._teardown()
        self.get_logger().info(f"shut down (from {state.label})")
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state):
        self._teardown()
        self.get_logger().error(f"error processing (from {state.label}): torn down")
        return TransitionCallbackReturn.SUCCESS

    def _drain_inputs(self):
        for key, handle in self._inputs:
            for _ in take_all(handle, _MSG_TYPES[key]):
                pass

    def _lifecycle_status(self):
        st = health.Status()
        label = self.lifecycle_state()
        st.summary(health.OK, label if self.updater.inactive is None
                   else f"{label}: {self.updater.inactive}")
        st.add("state", label)
        return st

    def destroy_node(self):
        self._teardown()
        return super().destroy_node()



# ---------------------------------------------------------------- entry points
def _overrides_from_file(path):
    """Parameter values of ``brake_squeal_node`` in ``path`` (validated, one-line errors)."""
    return load_node_file(path)[2]


def _values_from_file(path):
    """The managed node's start values from ``path``: ``(values, errors)``.

    Only an unreadable file is fatal (:class:`~brake_squeal.errors.ParameterFileError`).
    A file whose values do not validate is handed to the node as it is (its known names)
    with the validation's message as an error under the file's name: the node starts
    unconfigured and every configure fails with that reason (the file is read at start:
    fix it and restart the node).
    """
    try:
        return load_node_file(path)[2], {}
    except ParameterFileError:
        raise
    except ParameterError as exc:
        values = flatten(read_ros_parameters(path))
        known = {k: v for k, v in values.items() if spec_of(k) is not None or k in FILE_KEYS}
        return known, {str(path): str(exc)}


def run(params_file=None, ros_args=None, record=None, managed=False, wake_on_input=False,
        lock_parameters=False):
    """Run the node until shutdown (Ctrl-C, SIGTERM).

    Parameters
    ----------
    params_file : str, optional
        ROS parameter YAML (e.g. written by ``brake-squeal fit``).
    ros_args : list of str, optional
        Arguments after ``--ros-args`` (remapping, ``-p name:=value``, ...).
    record : str, optional
        Record the run to this MCAP file or bag directory (parameter ``record_path``).
    managed : bool
        Run the managed (lifecycle) node :class:`BrakeSquealLifecycleNode`: it starts
        unconfigured and waits for transitions; Ctrl-C / SIGTERM runs the shutdown
        transition (recording closed) before it exits.
    wake_on_input : bool
        Wake the real-time thread per input arrival (see :class:`BrakeSquealNode`).
    lock_parameters : bool
        Lock the parameters once configured (parameter ``lock_parameters``; true here wins
        over a file or ``-p lock_parameters:=false``).

    Returns
    -------
    int
        Exit code.
    """
    errors = {}
    if not params_file:
        overrides = {}
    elif managed:
        overrides, errors = _values_from_file(params_file)
    else:
        overrides = _overrides_from_file(params_file)
    if record:
        from pathlib import Path
        if Path(record).exists():
            raise ParameterError(f"recording {record} exists; refusing to overwrite")
        overrides["record_path"] = str(record)
    if lock_parameters:
        overrides["lock_parameters"] = True
    args = [NODE_NAME] + (["--ros-args"] + list(ros_args) if ros_args else [])
    if managed:
        return _run_managed(args, overrides, errors, wake_on_input)
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = BrakeSquealNode(overrides, wake_on_input=wake_on_input)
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


def _run_managed(args, overrides, errors, wake_on_input=False):
    """:func:`run` of the managed node: spin until SIGINT/SIGTERM, then the shutdown
    transition (rclpy's own signal handlers are off, so the context is still up for it and
    its transition event)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    old = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = ex = None
    try:
        node = BrakeSquealLifecycleNode(overrides, errors, wake_on_input=wake_on_input)
        node.get_logger().info(
            "running (managed): state unconfigured; transitions on "
            f"{node.get_fully_qualified_name()}/change_state"
            + (f"; invalid start values (configure will fail): {', '.join(sorted(node.param_errors))}"
               if node.param_errors else ""))
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        while not stop.is_set() and rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    finally:
        try:
            if node is not None:
                if rclpy.ok() and node.lifecycle_state() in ("unconfigured", "inactive", "active"):
                    node.trigger_shutdown()
                node.destroy_node()
        finally:
            for sig, h in old.items():
                signal.signal(sig, h)
            try:
                rclpy.try_shutdown()
            except Exception:  # noqa: BLE001
                pass
    return 0


def _build_parser(managed=False):
    ap = argparse.ArgumentParser(prog="brake_squeal_lifecycle_node" if managed else "brake_squeal_node",
                                 description="brake_squeal real-time simulation node"
                                 + (" (managed: a lifecycle node)" if managed else ""))
    ap.add_argument("--params-file", metavar="YAML", help="ROS parameter YAML (e.g. from fit)")
    ap.add_argument("--record", metavar="FILE|DIR", help="record the run to MCAP (or a bag directory)")
    if not managed:
        ap.add_argument("--managed", action="store_true",
                        help="a lifecycle node: starts unconfigured, driven by ~/change_state")
    ap.add_argument("--wake-on-input", action="store_true",
                    help="wake per input arrival: lower input-to-risk latency, more CPU")
    ap.add_argument("--lock-parameters", action="store_true",
                    help="once configured, refuse every parameter set ('parameters are locked') "
                         "except the names in the parameter unlocked_parameters")
    ap.add_argument("--ros-args", nargs=argparse.REMAINDER, dest="ros_args",
                    help="ROS arguments (remapping, -p NAME:=VALUE, --params-file, ...)")
    return ap


def main(argv=None, managed=False):
    """Console script ``brake_squeal_node [--managed] [--lock-parameters] [--params-file YAML]
    [--ros-args ...]``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _build_parser(managed).parse_args(argv)
    try:
        return run(args.params_file, args.ros_args, args.record,
                   managed or getattr(args, "managed", False), args.wake_on_input,
                   args.lock_parameters)
    except (BrakeSquealError, ValueError, OSError) as exc:
        print(f"{'brake_squeal_lifecycle_node' if managed else 'brake_squeal_node'}: error: {exc}",
              file=sys.stderr)
        return 2


def main_managed(argv=None):
    """Console script ``brake_squeal_lifecycle_node [--params-file YAML] [--ros-args ...]``
    (``brake_squeal_node --managed``)."""
    return main(argv, managed=True)


if __name__ == "__main__":
    sys.exit(main())
