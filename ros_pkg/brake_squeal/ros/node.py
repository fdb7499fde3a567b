"""ROS 2 node ``brake_squeal_node``: the squeal model integrated in real time; its entry points.

Owns: the entry points :func:`run` / :func:`main` / :func:`main_managed` (console scripts
``brake_squeal_node`` and ``brake_squeal_lifecycle_node``, ``python -m
brake_squeal.ros.node``, ``brake-squeal node``), their parser and the parameter file's
start values. The node itself is in parts with one job each, re-exported here:

* :class:`~brake_squeal.ros.plain_node.BrakeSquealNode` (``ros.plain_node``), the plain
  node, and :class:`~brake_squeal.ros.lifecycle_node.BrakeSquealLifecycleNode`
  (``ros.lifecycle_node``), the managed node;
* :class:`~brake_squeal.ros.node_core.NodeCore` (``ros.node_core``), what both share:
  set-up, teardown, recording, diagnostics;
* ``ros.node_parameters`` (declare, read, validate, queue, apply), ``ros.parameter_lock``
  (``--lock-parameters``), ``ros.tick_loop`` (the real-time thread: wait, take, step,
  emit) and ``ros.rcl_adapter`` (rclpy's private wait set, guard condition and
  subscription).

The node is a thin driver of the engine through :func:`brake_squeal.sim.outputs.step`
(``Engine.assess`` then ``Engine.advance``): all simulation, input checking and risk
logic lives in ``sim/``, all statuses in :mod:`brake_squeal.sim.health`.

May import: rclpy, the core (``bank``, ``errors``, ``params``), ``ros.lifecycle_node``,
``ros.node_core``, ``ros.plain_node``, ``sim.config``.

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

The real-time design is described in :mod:`brake_squeal.ros.tick_loop`, the parameter
handling in :mod:`brake_squeal.ros.node_parameters` and
:mod:`brake_squeal.ros.parameter_lock`, the managed node in
:mod:`brake_squeal.ros.lifecycle_node`.
"""

import argparse
import signal
import sys
import threading

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from brake_squeal.bank import flatten
from brake_squeal.errors import BrakeSquealError, ParameterError, ParameterFileError
from brake_squeal.params import NODE_NAME, read_ros_parameters
from brake_squeal.ros.lifecycle_node import BrakeSquealLifecycleNode
from brake_squeal.ros.node_core import NodeCore
from brake_squeal.ros.plain_node import BrakeSquealNode
from brake_squeal.sim.config import FILE_KEYS, add_node_arguments, load_node_file, spec_of

__all__ = ["BrakeSquealNode", "BrakeSquealLifecycleNode", "NodeCore", "main", "main_managed", "run",
           "NODE_NAME"]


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


def run(params_file=None, ros_args=None, record=None, managed=False, wake_on_input=True,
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
        Wake the real-time thread per input arrival (the default; False: ``--periodic``,
        see :class:`BrakeSquealNode`).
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
    return _run_plain(args, overrides, wake_on_input)


def _run_plain(args, overrides, wake_on_input=True):
    """:func:`run` of the plain node: spin until Ctrl-C / SIGTERM, then destroy the node
    (its teardown: the recording closed, the final counts logged)."""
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


def _run_managed(args, overrides, errors, wake_on_input=True):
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
    """The parser of ``brake_squeal_node`` (``managed``: ``brake_squeal_lifecycle_node``, no
    ``--managed``); the arguments are :func:`brake_squeal.sim.config.add_node_arguments`."""
    ap = argparse.ArgumentParser(prog="brake_squeal_lifecycle_node" if managed else "brake_squeal_node",
                                 description="brake_squeal real-time simulation node"
                                 + (" (managed: a lifecycle node)" if managed else ""))
    return add_node_arguments(ap, managed_option=not managed)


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
