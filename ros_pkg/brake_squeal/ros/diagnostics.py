"""``/diagnostics`` for a node: a small diagnostic_updater (which is not on PyPI).

Owns: :class:`Updater`, which *uses* a node (a publisher on ``/diagnostics``, the
node clock), it is not a node. Conventions of ``diagnostic_updater``: one
``diagnostic_msgs/DiagnosticArray`` per period holding one ``DiagnosticStatus``
per task, status names prefixed ``"<node name>: "``, ``hardware_id`` set, levels
OK / WARN / ERROR / STALE, key/value pairs as strings. The tasks themselves are
pure functions returning :class:`brake_squeal.sim.health.Status` (tested without
DDS); a task that raises becomes an ERROR status. While the node is inactive (a managed
node between deactivate and activate: :attr:`Updater.inactive` set) every status that
describes the running simulation is reported STALE with a message saying so (its key
values kept), so a monitor sees "inactive", not a real-time loop that stopped ticking.

May import: rclpy, diagnostic_msgs, ``sim.health``, ``sim.topics``.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from brake_squeal.sim.health import ERROR, OK, STALE, WARN, Status, level_name
from brake_squeal.sim.topics import TOPICS

__all__ = ["OK", "WARN", "ERROR", "STALE", "Status", "Updater", "level_name"]


class Updater:
    """Periodic diagnostics of a node.

    Parameters
    ----------
    node : rclpy.node.Node
    hardware_id : str
    topic : str
        Default ``/diagnostics`` (absolute, as diagnostic_updater).
    """

    def __init__(self, node, hardware_id, topic=TOPICS["diagnostics"].name):
        self.node = node
        self.hardware_id = str(hardware_id)
        self.prefix = f"{node.get_name()}: "
        self._tasks = []
        self._pub = node.create_publisher(DiagnosticArray, topic, 10)
        #: None while running; a short text (e.g. "node inactive: outputs stopped") while the
        #: node is inactive: every status added with ``live=True`` is then STALE with it.
        self.inactive = None

    def add(self, name, fn, live=True):
        """Register the task ``fn() -> Status`` under ``name`` (prefix added); ``live``: it
        describes the running simulation (reported STALE while :attr:`inactive`)."""
        self._tasks.append((self.prefix + name, fn, live))

    def destroy(self):
        """Destroy the publisher (the node stays)."""
        self.node.destroy_publisher(self._pub)

    def build(self, stamp_ns=None):
        """One DiagnosticArray stamped with the node clock (or ``stamp_ns``)."""
        arr = DiagnosticArray()
        if stamp_ns is None:
            arr.header.stamp = self.node.get_clock().now().to_msg()
        else:
            arr.header.stamp.sec, arr.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        inactive = self.inactive
        for name, fn, live in self._tasks:
            try:
                w = fn()
            except Exception as exc:  # a diagnostic task must never take the node down
                w = Status()
                w.summary(ERROR, f"diagnostic task failed: {type(exc).__name__}: {exc}")
            if inactive and live:
                w.summary(STALE, f"{inactive} (last: {w.message})" if w.message else inactive)
            st = DiagnosticStatus()
            st.level = bytes([w.level])
            st.name = name
            st.message = w.message
            st.hardware_id = self.hardware_id
            st.values = [KeyValue(key=k, value=v) for k, v in w.values]
            arr.status.append(st)
        return arr

    def update(self, stamp_ns=None):
        """Build and publish; returns the published DiagnosticArray."""
        arr = self.build(stamp_ns)
        self._pub.publish(arr)
        return arr
