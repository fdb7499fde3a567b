"""A small diagnostic_updater replacement (diagnostic_updater is not on PyPI).

It *uses* a node (publisher on ``/diagnostics``, the node clock), it is not a
node. Conventions of ``diagnostic_updater``: one
``diagnostic_msgs/DiagnosticArray`` per period holding one
``DiagnosticStatus`` per task, status names prefixed ``"<node name>: "``,
``hardware_id`` set, levels OK / WARN / ERROR / STALE, key/value pairs as
strings.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = ["OK", "WARN", "ERROR", "STALE", "StatusWrapper", "Updater", "level_name"]

OK, WARN, ERROR, STALE = 0, 1, 2, 3
_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


def level_name(level):
    """'OK', 'WARN', 'ERROR' or 'STALE'."""
    return _NAMES.get(int(level), str(level))


def _fmt(value):
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class StatusWrapper:
    """Collects the summary and key values of one status (like DiagnosticStatusWrapper).

    ``summary`` sets level and message; ``merge`` keeps the worse level and joins
    messages; ``add`` appends a key value.
    """

    def __init__(self):
        self.level = OK
        self.message = ""
        self.values = []

    def summary(self, level, message):
        self.level, self.message = int(level), str(message)

    def merge(self, level, message):
        level = int(level)
        if level > self.level:
            self.level = level
        if message:
            self.message = f"{self.message}; {message}" if self.message else str(message)

    def add(self, key, value):
        self.values.append((str(key), _fmt(value)))


class Updater:
    """Periodic diagnostics of a node.

    Parameters
    ----------
    node : rclpy.node.Node
    hardware_id : str
    topic : str
        Default ``/diagnostics`` (absolute, as diagnostic_updater).
    """

    def __init__(self, node, hardware_id, topic="/diagnostics"):
        self.node = node
        self.hardware_id = str(hardware_id)
        self.prefix = f"{node.get_name()}: "
        self._tasks = []
        self._pub = node.create_publisher(DiagnosticArray, topic, 10)

    def add(self, name, fn):
        """Register ``fn(status: StatusWrapper)`` under ``name`` (prefix added)."""
        self._tasks.append((self.prefix + name, fn))

    def build(self):
        """One DiagnosticArray stamped with the node clock (exceptions become ERROR)."""
        arr = DiagnosticArray()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        for name, fn in self._tasks:
            w = StatusWrapper()
            try:
                fn(w)
            except Exception as exc:  # a diagnostic task must never take the node down
                w.summary(ERROR, f"diagnostic task failed: {type(exc).__name__}: {exc}")
            st = DiagnosticStatus()
            st.level = bytes([w.level])
            st.name = name
            st.message = w.message
            st.hardware_id = self.hardware_id
            st.values = [KeyValue(key=k, value=v) for k, v in w.values]
            arr.status.append(st)
        return arr

    def update(self):
        """Build and publish; returns the published DiagnosticArray."""
        arr = self.build()
        self._pub.publish(arr)
        return arr
