"""The one place that uses rclpy's private C extension (``_rclpy``).

Owns: :func:`guard_condition` (and :func:`trigger`), :func:`wait_set` and :func:`subscription` (rcl objects
the real-time loops use directly, without an executor: a wait set that waits on input
subscriptions and a guard condition, and subscriptions taken by hand as serialized
CDR), the check that this rclpy has them (:data:`SUPPORTED_MAJOR`, :func:`check`) and
the one error when it has not (:class:`RclpyApiError`).

These are not rclpy's public API: they are what rclpy's own executor and
``Subscription`` are built on (rclpy 7, ROS 2 Jazzy). The node (``ros.tick_loop``),
the raw subscriptions of the tools (``ros.util``) and the latency floor
(``ros.bench_programs.echo_floor``) use them through this module only, so a newer rclpy
that moves them fails here, at import, with one message that says what to do.

May import: rclpy; nothing of the package.
"""

import importlib.metadata

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

__all__ = ["RclpyApiError", "SUPPORTED_MAJOR", "check", "guard_condition", "trigger", "wait_set",
           "subscription"]

#: The rclpy major version whose private API this module was written against (Jazzy).
SUPPORTED_MAJOR = 7
#: What this module uses of ``_rclpy``.
_NEEDED = ("WaitSet", "GuardCondition", "Subscription")


class RclpyApiError(ImportError):
    """This rclpy does not have the private API the real-time loops use."""


def _rclpy_version():
    """str or None: the installed rclpy's version (None when it has no metadata)."""
    for dist in ("rclpy", "ros-jazzy-rclpy"):
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
    return None


def check(module=_rclpy, version=None):
    """Raise :class:`RclpyApiError` unless ``module`` has the private API used here.

    Parameters
    ----------
    module : module
        rclpy's ``_rclpy`` implementation.
    version : str, optional
        rclpy's version (default: the installed one's; unknown: only the names are
        checked).

    Raises
    ------
    RclpyApiError
        A name is missing or the major version is not :data:`SUPPORTED_MAJOR`.
    """
    version = _rclpy_version() if version is None else version
    missing = [name for name in _NEEDED if not hasattr(module, name)]
    major = None
    if version:
        try:
            major = int(version.split(".")[0])
        except ValueError:
            major = None
    if missing or (major is not None and major != SUPPORTED_MAJOR):
        raise RclpyApiError(
            f"rclpy {version or '(unknown version)'}: brake_squeal's real-time loop uses "
            f"rclpy's private _rclpy.{', _rclpy.'.join(_NEEDED)} as in rclpy "
            f"{SUPPORTED_MAJOR}.x (ROS 2 Jazzy)"
            + (f"; missing: {', '.join(missing)}" if missing else "")
            + ". Install ROS 2 Jazzy's rclpy, or port brake_squeal/ros/rcl_adapter.py.")


check()


def guard_condition(context):
    """A guard condition of ``context`` (an :class:`rclpy.context.Context`).

    Returns
    -------
    rcl guard condition handle
        ``with gc: gc.trigger_guard_condition()`` wakes a :func:`wait_set` holding it.
    """
    with context.handle:
        return _rclpy.GuardCondition(context.handle)


def trigger(gc):
    """Trigger the guard condition ``gc`` (wake the wait set holding it); None, or a context
    going away under it, does nothing."""
    if gc is None:
        return
    try:
        with gc:
            gc.trigger_guard_condition()
    except Exception:  # noqa: BLE001 - the context is going away under it
        pass


def wait_set(n_subscriptions, n_guard_conditions, context):
    """An rcl wait set of ``context`` for subscriptions and guard conditions only.

    Parameters
    ----------
    n_subscriptions, n_guard_conditions : int
        How many of each it holds at most.
    context : rclpy.context.Context

    Returns
    -------
    rcl wait set handle
        ``clear_entities()``, ``add_subscription(h)``, ``add_guard_condition(gc)``,
        ``wait(timeout_ns)``.
    """
    return _rclpy.WaitSet(n_subscriptions, n_guard_conditions, 0, 0, 0, 0, context.handle)


def subscription(node, msg_type, topic, qos):
    """An rcl subscription of ``node`` taken by hand (``take_message(msg_type, True)``
    gives the serialized CDR), not by an executor.

    Parameters
    ----------
    node : rclpy.node.Node
    msg_type : type
        Message class (checked to be a generated message).
    topic : str
    qos : rclpy.qos.QoSProfile

    Returns
    -------
    rcl subscription handle
        Destroy with ``destroy_when_not_in_use()``.
    """
    from rclpy.type_support import check_is_valid_msg_type
    check_is_valid_msg_type(msg_type)
    with node.handle:
        return _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())
