"""The managed node: ``brake_squeal_node --managed``, ``brake_squeal_lifecycle_node``.

Owns: :class:`BrakeSquealLifecycleNode` (an ``rclpy.lifecycle.LifecycleNode`` with
:class:`~brake_squeal.ros.node_core.NodeCore`, whose transitions call the same set-up,
start, stop and teardown) and its "lifecycle" status.

The standard lifecycle services ``~/change_state``, ``~/get_state``,
``~/get_available_states``, ``~/get_available_transitions``, ``~/get_transition_graph``
and the topic ``~/transition_event`` (rcl_lifecycle's). Unconfigured it has its
parameters and nothing else; configure sets up what the plain node sets up at start (an
error fails the transition, reason logged); activate starts the thread (outputs are
lifecycle publishers); deactivate stops it, keeps the simulation state, pauses the
recording; cleanup and shutdown tear it down (the recording closed).

May import: rclpy, rcl_interfaces, the core (``errors``, ``params``), ``ros.node_core``,
``sim.config``, ``sim.health``.
"""

import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.parameter import Parameter

from brake_squeal.errors import BrakeSquealError, ParameterError
from brake_squeal.params import NODE_NAME
from brake_squeal.ros.node_core import NodeCore
from brake_squeal.sim import health
from brake_squeal.sim.config import coerce_value

__all__ = ["BrakeSquealLifecycleNode", "INACTIVE_TEXT"]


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
    it on Ctrl-C / SIGTERM (``brake_squeal.ros.node``); :meth:`destroy_node` tears down
    whatever is left.

    Parameters
    ----------
    overrides : mapping of str to object, optional
        Initial parameter values.
    param_errors : mapping of str to str, optional
        Start values already refused (e.g. an unknown name in the parameter file): they
        fail configure.
    wake_on_input : bool
        As for :class:`~brake_squeal.ros.plain_node.BrakeSquealNode`.
    **kwargs
        Passed to :class:`rclpy.lifecycle.LifecycleNode`.
    """

    _LENIENT_DECLARE = True

    def __init__(self, overrides=None, param_errors=None, wake_on_input=True, **kwargs):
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

    def _lifecycle_status(self):
        st = health.Status()
        label = self.lifecycle_state()
        st.summary(health.OK, label if self.updater.inactive is None
                   else f"{label}: {self.updater.inactive}")
        st.add("state", label)
        return st
