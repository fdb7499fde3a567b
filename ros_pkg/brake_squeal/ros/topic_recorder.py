"""Standalone recorder: subscribes to topics and writes them to MCAP (no rosbag2 on PyPI).

Owns: :class:`Recorder` (uses a node: discovers the requested topics' types and
publishers' QoS and subscribes raw) and :func:`record` (the ``brake-squeal
record`` loop). The node's own run recording is :class:`brake_squeal.bag.recorder.RunRecorder`.
May import: rclpy, ``ros.util``, ``bag.*``, ``sim.topics``, the core errors.

Each topic is subscribed with ``raw=True`` (the CDR bytes as received), with a
QoS compatible with its publishers (best effort if any publisher is; transient
local only if all are), and recorded with the publishers' offered QoS.
Log times come from the recorder node's clock.
"""

import time
from dataclasses import dataclass, field

from brake_squeal.errors import ParameterError
from brake_squeal.bag.writer import BagWriter, Compression
from brake_squeal.sim.topics import TOPICS, resolve

__all__ = ["RecordStats", "Recorder", "DEFAULT_TOPICS", "record"]

#: Topics recorded by default: the node's inputs and outputs (the topic table, root namespace).
DEFAULT_TOPICS = tuple(resolve(k) for k in TOPICS)


@dataclass
class RecordStats:
    """Messages recorded per topic and the topics never seen."""

    counts: dict = field(default_factory=dict)
    missing: list = field(default_factory=list)
    wall_s: float = 0.0
    path: str = ""


class Recorder:
    """Record topics from a node into a :class:`BagWriter`.

    Parameters
    ----------
    node : rclpy.node.Node
        Node that owns the subscriptions (uses it, is not it).
    writer : BagWriter
    topics : iterable of str
        Topic names to record (their types are discovered from the graph).
    """

    def __init__(self, node, writer, topics):
        self.node = node
        self.writer = writer
        self.topics = list(topics)
        self._subs = {}
        self.error = None
        self._timer = node.create_timer(0.2, self.discover)

    def discover(self):
        """Subscribe to requested topics that have appeared in the graph."""
        from brake_squeal.ros.util import from_qos_profile, message_class
        types = dict(self.node.get_topic_names_and_types())
        for topic in self.topics:
            if topic in self._subs or topic not in types:
                continue
            type_name = types[topic][0]
            try:
                cls = message_class(type_name)
            except ParameterError as exc:
                self.node.get_logger().warning(str(exc))
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            offered = [from_qos_profile(i.qos_profile) for i in infos]
            spec = offered[0]
            sub_spec = type(spec)(
                reliability="best_effort" if any(o.reliability == "best_effort" for o in offered) else "reliable",
                durability="transient_local" if all(o.durability == "transient_local" for o in offered) else "volatile",
                history="keep_last", depth=max(100, spec.depth))
            self.writer.add_topic(topic, type_name, spec)
            from brake_squeal.ros.util import to_qos_profile
            self._subs[topic] = self.node.create_subscription(
                cls, topic, lambda data, t=topic: self._on_message(t, data), to_qos_profile(sub_spec), raw=True)

    def _on_message(self, topic, data):
        if self.error is not None:
            return
        try:
            self.writer.write(topic, data, self.node.get_clock().now().nanoseconds)
        except OSError as exc:
            self.error = str(exc)
            self.node.get_logger().error(f"recording stopped: {exc}")

    def missing(self):
        """list of str: requested topics not (yet) subscribed."""
        return [t for t in self.topics if t not in self._subs]


def record(path, topics=DEFAULT_TOPICS, duration=None, compression=Compression.ZSTD, overwrite=False,
           should_stop=None, flush_period_s=1.0):
    """Record ``topics`` into ``path`` until ``duration`` or ``should_stop()``.

    Parameters
    ----------
    path : str or os.PathLike
        ``*.mcap`` or a bag directory.
    topics : iterable of str
    duration : float, optional
        Stop after this many wall seconds.
    compression : Compression or str
    overwrite : bool
    should_stop : callable, optional
    flush_period_s : float
        Chunk flush period [s].

    Returns
    -------
    RecordStats
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    writer = BagWriter(path, compression=compression, overwrite=overwrite, flush_period_s=flush_period_s,
                       metadata={"brake_squeal_recorder": {"topics": ",".join(topics)}})
    node = rclpy.create_node("brake_squeal_recorder")
    rec = Recorder(node, writer, topics)
    flush_timer = node.create_timer(flush_period_s, lambda: writer.closed or writer.flush())
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    t0 = time.monotonic()
    stop = should_stop or (lambda: False)
    try:
        while not stop() and (duration is None or time.monotonic() - t0 < duration):
            ex.spin_once(timeout_sec=0.05)
    finally:
        del flush_timer
        writer.close()
        node.destroy_node()
    return RecordStats(counts=dict(writer.message_counts), missing=rec.missing(),
                       wall_s=time.monotonic() - t0, path=str(path))
