"""Recording of a node's own run: what it takes and publishes, thread-safe, never fatal.

Owns: :class:`RunRecorder` (a :class:`~brake_squeal.bag.writer.BagWriter` behind a
lock, with the first write error kept for diagnostics instead of raised; paused while
a managed node is inactive).
May import: ``bag.writer``; no ROS (callers hand over serialized bytes).
"""

import threading

from brake_squeal.bag.writer import BagWriter, Compression, message_definition

__all__ = ["RunRecorder"]


class RunRecorder:
    """Thread-safe recording of a node's own run (what it takes and what it publishes).

    The node hands over the CDR bytes it received or sent; a failure to write
    (path, permissions, disk full) stops the recording, keeps the error for
    diagnostics and never raises into the node's hot path.

    Parameters
    ----------
    path : str or os.PathLike
        ``*.mcap`` or a bag directory (never overwritten).
    topics : dict of str to (str, QosSpec)
        Topic name to (type name, offered QoS). Each is registered (its channel written) at
        its first message, so a topic the run never carries (a microphone that is not there)
        leaves no empty channel; every type's definition is checked at start.
    metadata : dict of str to dict
        Metadata records (parameters, software version).
    compression : Compression or str
    flush_period_s : float

    Raises
    ------
    RecordingError, ParameterError
        The recording cannot be started.
    """

    def __init__(self, path, topics, metadata, compression=Compression.ZSTD, flush_period_s=1.0):
        self.path = str(path)
        self._lock = threading.Lock()
        for type_name, _qos in topics.values():
            message_definition(type_name)       # an unknown type fails here, not in the run
        self.writer = BagWriter(path, compression=compression, flush_period_s=flush_period_s,
                                metadata=metadata)
        self._unregistered = dict(topics)
        self.error = None
        self.written = 0
        #: While True, :meth:`write` records nothing (a managed node's inactive state).
        self.paused = False
        #: Messages handed over while paused (not recorded).
        self.dropped_paused = 0

    def write(self, topic, data, log_time_ns, publish_time_ns=None):
        """Record one message (no-op after a failure or while paused)."""
        if self.error is not None:
            return
        if self.paused:
            self.dropped_paused += 1
            return
        with self._lock:
            try:
                if topic in self._unregistered:
                    self.writer.add_topic(topic, *self._unregistered.pop(topic))
                self.writer.write(topic, data, log_time_ns, publish_time_ns)
                self.written += 1
            except OSError as exc:
                self.error = str(exc)

    def pause(self):
        """Record nothing until :meth:`resume`; what was recorded so far is flushed to disk."""
        self.paused = True
        self.flush()

    def resume(self):
        """Record again after :meth:`pause`."""
        self.paused = False

    def flush(self):
        """Flush the current chunk (called periodically)."""
        if self.error is not None:
            return
        with self._lock:
            try:
                self.writer.flush()
            except OSError as exc:
                self.error = str(exc)

    def close(self):
        """Finish the file (summary, rosbag2 metadata)."""
        with self._lock:
            try:
                self.writer.close()
            except OSError as exc:
                self.error = self.error or str(exc)


