"""What the plain and the managed node share: set-up, teardown, recording, diagnostics.

Owns: :class:`NodeCore`, the one implementation behind
:class:`~brake_squeal.ros.plain_node.BrakeSquealNode` and
:class:`~brake_squeal.ros.lifecycle_node.BrakeSquealLifecycleNode`: publishers and input
subscriptions from the topic table, the engine, the run recording, ``/diagnostics`` and
the final counts, composed with the parameters
(:class:`~brake_squeal.ros.node_parameters.NodeParameters`), the parameter lock
(:class:`~brake_squeal.ros.parameter_lock.ParameterLock`), the real-time thread
(:class:`~brake_squeal.ros.tick_loop.TickLoop`) and the measured side (microphone,
temperature: :class:`~brake_squeal.ros.measured_side.MeasuredSide`). All simulation, input checking and risk
logic lives in ``sim/``, all statuses in :mod:`brake_squeal.sim.health`.

May import: rclpy, the generated messages, the core (``brake_squeal`` for its version,
``errors``), ``bag.recorder``, ``ros.diagnostics``, ``ros.msg_objects``,
``ros.measured_side``, ``ros.node_parameters``, ``ros.parameter_lock``, ``ros.tick_loop``,
``ros.util``,
``sim.config``, ``sim.engine``, ``sim.health``, ``sim.outputs``, ``sim.topics``.
"""

import json
import resource
import sys
import time

from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool

from brake_squeal_msgs.msg import SquealRisk, VibrationState

from brake_squeal.errors import BrakeSquealError
from brake_squeal.ros import diagnostics
from brake_squeal.ros.measured_side import MEASURED_MSG_TYPES, MeasuredSide
from brake_squeal.ros.msg_objects import MESSAGE_PACKERS, raw_packers_match
from brake_squeal.ros.node_parameters import NodeParameters
from brake_squeal.ros.parameter_lock import ParameterLock
from brake_squeal.ros.tick_loop import TickLoop
from brake_squeal.ros.util import raw_subscription, take_all, to_qos_profile
from brake_squeal.sim import health
from brake_squeal.sim.config import run_parameters
from brake_squeal.sim.engine import Engine
from brake_squeal.sim.outputs import RAW_PACKERS
from brake_squeal.sim.topics import INPUTS, TOPICS, input_qos

__all__ = ["NodeCore", "MSG_TYPES"]

#: Message classes by topic key.
MSG_TYPES = {"pressure": FluidPressure, "wheel": JointState, "vibration": VibrationState,
             "risk": SquealRisk, "squeal": Bool, **MEASURED_MSG_TYPES}


class NodeCore(NodeParameters, ParameterLock, TickLoop, MeasuredSide):
    """What the plain and the managed node share: parameters, set-up, thread, outputs.

    A mixin used with :class:`rclpy.node.Node` (``BrakeSquealNode``) or
    :class:`rclpy.lifecycle.LifecycleNode` (``BrakeSquealLifecycleNode``); it uses the node
    it is mixed into (parameters, publishers, timers, clock). The plain node calls, at
    start and in this order, :meth:`_declare_parameters`, :meth:`_read_parameters`,
    :meth:`_setup` and :meth:`start`; the managed node calls the same methods from its
    lifecycle transitions (declare at construction, read and set up at configure, start
    at activate, :meth:`stop` at deactivate, :meth:`_teardown` at cleanup and shutdown).
    Destroying either node is :meth:`_teardown`, then rclpy's ``destroy_node``.
    """

    _msg_types = MSG_TYPES

    def _init_core(self):
        """The bookkeeping every state has (before any parameter is declared)."""
        self._init_parameters()
        self._init_lock()
        self._init_loop()
        self._init_measured()
        self.bank = self.config = self.engine = None
        self.recorder, self.record_error = None, ""
        self._closed_recorder = None
        self.updater, self._diag_timer = None, None
        self._pubs, self._inputs = {}, []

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
        self._setup_topics()
        # --- the simulation engine (no ROS): full decoders for what the fast path skips
        self.engine = Engine(self.bank, self.config, self.topics["pressure"], self.topics["wheel"],
                             decoders={k: (lambda b, t=MSG_TYPES[k]: deserialize_message(b, t))
                                       for k in INPUTS})
        self.engine.warm_up()
        self.in_pressure, self.in_wheel = self.engine.in_pressure, self.engine.in_wheel
        self._reset_loop_counters()
        self._packers = RAW_PACKERS if raw_packers_match() else MESSAGE_PACKERS
        self._setup_measured()
        self.recorder, self.record_error, self._closed_recorder = None, "", None
        if self.config.record_path:
            self._start_recorder(strict_recorder)
        self._setup_diagnostics()

    def _setup_topics(self):
        """Publishers and the inputs, from the topic table; inputs are taken by the
        real-time thread at each step (not executor callbacks), sensor-data QoS with a
        queue for many steps of samples."""
        self.topics = {k: self.resolve_topic_name(t.name) for k, t in TOPICS.items()}
        self._pubs = {k: self._create_output(MSG_TYPES[k], t.name, to_qos_profile(t.qos))
                      for k, t in TOPICS.items()
                      if t.direction == "out" and k in MSG_TYPES and k not in MEASURED_MSG_TYPES}
        self._inputs = [(key, raw_subscription(self, MSG_TYPES[key], TOPICS[key].name,
                                               to_qos_profile(input_qos(key))))
                        for key in INPUTS]

    def _setup_diagnostics(self):
        """Diagnostics (executor thread): pure tasks over a window of snapshots."""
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
        self._add_measured_diagnostics()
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
        self._teardown_measured()
        self._destroy_inputs()
        self.engine = None

    def _destroy_inputs(self):
        for _key, handle in self._inputs:
            try:
                handle.destroy_when_not_in_use()
            except Exception:  # pragma: no cover - best effort at shutdown
                pass
        self._inputs = []

    def start(self):
        """Start the real-time thread, then the measured side's."""
        TickLoop.start(self)
        self._start_measured()

    def stop(self):
        """Stop the measured side's thread, then the real-time thread."""
        self._stop_measured()
        TickLoop.stop(self)

    def _on_context_shutdown(self):
        TickLoop._on_context_shutdown(self)
        self._measured_running = False

    def _apply_pending(self):
        """The queued parameter change, then the brake temperature's ``mu_s`` (between steps)."""
        NodeParameters._apply_pending(self)
        self._apply_temperature()

    def _drain_inputs(self):
        """Drop the queued input samples (not taken)."""
        for key, handle in self._inputs:
            for _ in take_all(handle, MSG_TYPES[key]):
                pass

    def destroy_node(self):
        """:meth:`_teardown`, then rclpy's ``destroy_node``."""
        self._teardown()
        return super().destroy_node()

    # ------------------------------------------------------------ recording
    def _start_recorder(self, strict=False):
        """Open the run recording (record_path); a failure is reported, never fatal (with
        ``strict``: raised)."""
        from brake_squeal import __version__
        from brake_squeal.bag.recorder import RunRecorder
        topics = {self.topics[k]: (TOPICS[k].type_name, TOPICS[k].qos)
                  for k in self._recorded_topics()}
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

    # ------------------------------------------------------------ counts and diagnostics
    def final_counts(self):
        """dict: what the run took and published (logged at shutdown as one JSON line;
        after a recording was closed, what it holds). ``states_published`` counts the
        states the node put out, ``states_unsubscribed`` those of them no subscriber was
        there for (not handed to DDS: see ``TickLoop._emit``), ``states_untaken`` the states
        that fell due while neither a subscriber nor a recording took them (not
        assembled)."""
        s = self.engine.stats(0)
        out = {"inputs_received": {i.topic: i.received for i in s.inputs},
               "inputs_accepted": {i.topic: i.accepted for i in s.inputs},
               "states_published": self.published["vibration"],
               "states_unsubscribed": self.states_unsubscribed,
               "states_untaken": s.states_untaken,
               "risks_published": self.published["risk"],
               "measured_published": self.published.get("measured", 0),
               "scorecard": dict(self.scorecard.counts) if self.scorecard is not None else {},
               "overruns": s.overruns, "sim_s": s.sim_time_s,
               "integrated_s": s.integrated_s, "skipped_s": s.skipped_s}
        rec = self.recorder or getattr(self, "_closed_recorder", None)
        if rec is not None:
            out["recorded"] = dict(rec.writer.message_counts)
            out["record_error"] = rec.error
        return out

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
