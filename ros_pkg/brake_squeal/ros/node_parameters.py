"""The node's parameters: declare, read, validate, queue and apply.

Owns: :func:`descriptor` (a ``ParameterDescriptor`` of a
:class:`~brake_squeal.validation.ParamSpec`: type, range, ``read_only``) and the mixin
:class:`NodeParameters` of :class:`~brake_squeal.ros.node_core.NodeCore`: every node
parameter declared from the spec table (plus the bank's ``mode_names`` and each mode's
group), the (Bank, NodeConfig) of their values, and changes at run time. A change is
validated in the on-set-parameters callback (the same validators as the core; settings
fixed at start are ``read_only``), queued in the post-set callback and applied by the
real-time thread between steps (:meth:`NodeParameters._apply_pending`; at once while the
thread does not run). The lock in front of all of this is
:class:`~brake_squeal.ros.parameter_lock.ParameterLock`.

May import: rclpy, rcl_interfaces, the core (``bank``, ``errors``, ``params``,
``transient``), ``sim.config``.
"""

import dataclasses
import threading

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.parameter import Parameter

from brake_squeal.bank import MODE_FIELDS, bank_from_values, mode_param_name
from brake_squeal.errors import BrakeSquealError
from brake_squeal.params import PARAM_SPECS
from brake_squeal.sim.config import ALL_PARAM_SPECS, NodeConfig, split_values
from brake_squeal.transient import default_dt, method_value

__all__ = ["NodeParameters", "descriptor"]

#: The bank's mode names: read at start (the modes' parameter groups are declared from it).
_MODE_NAMES_DESCRIPTOR = ParameterDescriptor(
    name="mode_names", type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
    description="modes of the bank in order; each has the parameters modes.<name>.m1, m2, k1, "
                "k2, theta, c1, c2 (empty: one mode from the top-level m1 ... c2; set at start)")
#: ROS parameter types of the spec types other than ``double``.
_ROS_TYPES = {"string": ParameterType.PARAMETER_STRING, "bool": ParameterType.PARAMETER_BOOL,
              "integer": ParameterType.PARAMETER_INTEGER,
              "string_array": ParameterType.PARAMETER_STRING_ARRAY,
              "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY}

#: Arrays declared statically typed (with no value) when a file or --ros-args gives them.
_ARRAY_TYPES = {"string_array": Parameter.Type.STRING_ARRAY,
                "double_array": Parameter.Type.DOUBLE_ARRAY}


def _check_integration(bank, config):
    """Each mode has a reference frequency (its default step), and the configured integrator
    is one the bank kernels run (every one runs one mode and banks; ParameterError otherwise)."""
    for p in bank.modes:
        default_dt(p, config.steps_per_period)
    method_value(config.integrator)


def descriptor(spec):
    """ParameterDescriptor of a :class:`~brake_squeal.validation.ParamSpec` (type, range, read_only).

    Parameters
    ----------
    spec : ParamSpec

    Returns
    -------
    rcl_interfaces.msg.ParameterDescriptor
        The description carries the unit (``[m]``); a double with both bounds has a
        floating-point range.
    """
    unit = f" [{spec.unit}]" if spec.unit else ""
    d = ParameterDescriptor(name=spec.name, description=f"{spec.description}{unit}",
                            read_only=spec.read_only, additional_constraints=spec.constraint_text())
    if spec.type == "integer" and spec.low is not None and spec.high is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
    if spec.type in _ROS_TYPES:
        d.type = _ROS_TYPES[spec.type]
        return d
    d.type = ParameterType.PARAMETER_DOUBLE
    if spec.low is not None and spec.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=float(spec.high), step=0.0)]
    return d


class NodeParameters:
    """Mixin: the node's parameters (see the module docstring).

    Uses the node it is mixed into (``declare_parameter``, ``get_parameter``) and its
    :attr:`bank`, :attr:`config`, :attr:`engine`, :attr:`updater`, ``_diag_timer`` and
    ``_thread``.
    """

    #: Whether parameter values that fail at declaration are kept as errors (reported by
    #: configure) instead of raised (the plain node refuses to start).
    _LENIENT_DECLARE = False

    def _init_parameters(self):
        """The bookkeeping of parameter changes (before any parameter is declared)."""
        self._pending_lock = threading.Lock()
        self._pending = None
        self._validated = None
        self.param_accepted = 0
        self.param_rejected = 0
        self.param_last_reject = ""
        #: Parameters whose start value was refused at declaration: name -> reason.
        self.param_errors = {}

    # ------------------------------------------------------------ at start
    def _declare(self, name, default, descriptor_):
        """declare_parameter; with ``_LENIENT_DECLARE`` a refused start value (range, type) is
        kept in :attr:`param_errors` and the parameter declared with its default."""
        try:
            return self.declare_parameter(name, default, descriptor_)
        except rclpy.exceptions.ParameterException as exc:
            if not self._LENIENT_DECLARE:
                raise
            self.param_errors[name] = str(exc).splitlines()[0]
            self._parameter_overrides.pop(name, None)
            return self.declare_parameter(name, default, descriptor_)

    def _declare_parameters(self):
        """Declare every node parameter (descriptors from the spec table; the bank's
        ``mode_names`` and each mode's group)."""
        # (an empty array default would type the parameter as a byte array: a string array
        # is declared statically typed when a file or --ros-args gives it)
        overrides = getattr(self, "_parameter_overrides", {})
        for name, spec in ALL_PARAM_SPECS.items():
            default = spec.default
            if spec.type in _ARRAY_TYPES:
                given = name in overrides and bool(overrides[name].value)
                default = _ARRAY_TYPES[spec.type] if given else list(default)
            self._declare(name, default, descriptor(spec))
        # the bank: mode names first, then each mode's group (defaults: the top-level fields)
        given = "mode_names" in overrides
        self._declare("mode_names", Parameter.Type.STRING_ARRAY if given else [],
                      _MODE_NAMES_DESCRIPTOR)
        for mode in self.get_parameter("mode_names").value:
            for field in MODE_FIELDS:
                spec = PARAM_SPECS[field]
                name = mode_param_name(mode, field)
                d = descriptor(dataclasses.replace(spec, name=name,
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
        _check_integration(bank, config)
        return bank, config

    # ------------------------------------------------------------ at run time
    def _changes(self, params):
        """(new Bank, new NodeConfig) with ``params`` applied on top of the pending set.

        Shared model parameters change every mode; ``modes.<mode>.<field>`` one mode;
        with a bank of several modes a top-level mode field (``k1``) is refused.
        """
        model_ch, node_ch, _ = split_values({p.name: p.value for p in params})
        if not model_ch and not node_ch:
            return None
        with self._pending_lock:
            base_bank, base_config = self._pending or (self.bank, self.config)
        new_bank = base_bank.with_values(model_ch) if model_ch else base_bank
        new_config = base_config.replace(**node_ch) if node_ch else base_config
        _check_integration(new_bank, new_config)
        return new_bank, new_config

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
        with self._pending_lock:
            self._pending = change
        self.param_accepted += 1
        if self._thread is None and self.engine is not None:
            self._apply_pending()

    def _apply_pending(self):
        """Apply the queued change (between steps): the engine reconfigured, the hardware id
        and the diagnostics period updated."""
        with self._pending_lock:
            pending, self._pending = self._pending, None
        if pending is None:
            return
        bank, config = pending
        self.engine.configure(bank, config)
        self.bank, self.config = bank, config
        self.updater.hardware_id = config.hardware_id
        if self._diag_timer.timer_period_ns != int(config.diagnostic_period * 1e9):
            self._diag_timer.timer_period_ns = int(config.diagnostic_period * 1e9)
            self._diag_timer.reset()
