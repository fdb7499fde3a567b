"""Replay of MCAP recordings onto ROS 2 topics with their recorded timing.

Owns: :func:`replay` (publishers with the recorded QoS, optional /clock).
May import: rclpy, rosgraph_msgs, yaml, ``bag.reader``, the core ``errors``, ``ros.util``,
``sim.topics``.

``rate`` scales time (1 = real time); ``clock`` publishes /clock
(rosgraph_msgs/Clock) with the recorded log times, so a node running with
``use_sim_time`` follows the recording. Messages are published as the
recorded CDR bytes (no re-serialisation), with each topic's recorded QoS.
"""

import time
from dataclasses import dataclass, field

import yaml

from brake_squeal.bag.reader import Bag, BagReadError
from brake_squeal.errors import ParameterError
from brake_squeal.sim.topics import QosSpec

__all__ = ["ReplayStats", "replay", "CLOCK_TOPIC", "SKIPPED_TOPICS"]

CLOCK_TOPIC = "/clock"
#: Topics never replayed (they belong to the live graph).
SKIPPED_TOPICS = ("/rosout", "/parameter_events", CLOCK_TOPIC)
#: Period of /clock messages between recorded messages [s of recording time].
_CLOCK_PERIOD_S = 0.005


@dataclass
class ReplayStats:
    """What a replay did.

    Attributes
    ----------
    published : dict of str to int
        Messages per topic.
    loops : int
    wall_s : float
    recording_s : float
        Recorded time span replayed (per loop) [s].
    max_lateness_s : float
        Worst delay of a publish behind its schedule [s].
    damage : str or None
    """

    published: dict = field(default_factory=dict)
    loops: int = 0
    wall_s: float = 0.0
    recording_s: float = 0.0
    max_lateness_s: float = 0.0
    clock_messages: int = 0
    damage: str = None


def _qos_of(topic_info):
    try:
        profiles = yaml.safe_load(topic_info.offered_qos_profiles or "[]") or []
    except yaml.YAMLError:
        profiles = []
    return QosSpec.from_dict(profiles[0]) if profiles and isinstance(profiles[0], dict) else QosSpec()


def replay(path, rate=1.0, loop=False, clock=False, topics=None, node=None, should_stop=None,
           progress=None, wait_s=0.0, min_subscribers=1):
    """Publish a recording's messages with their timing.

    Parameters
    ----------
    path : str or os.PathLike
        MCAP file or bag directory (written by the node, ``record`` or rosbag2).
    rate : float
        Time scale (> 0): 2 plays twice as fast.
    loop : bool
        Start over at the end (until ``should_stop`` says stop).
    clock : bool
        Publish /clock with the recorded times.
    topics : iterable of str, optional
        Only these topics (default: all but /rosout, /parameter_events, /clock).
    node : rclpy.node.Node, optional
        Node to publish from (default: a new ``brake_squeal_replay`` node in the
        current rclpy context, which must be initialised).
    should_stop : callable, optional
        Polled between messages; True ends the replay.
    progress : callable, optional
        Called with (recording time [s], span [s]) about every 0.5 s of wall time.
    wait_s : float
        Wait up to this long for every replayed topic to have ``min_subscribers``
        subscribers (discovery can take seconds on a busy machine) [s].
    min_subscribers : int
        Subscribers to wait for per topic (e.g. 2: the node and a recorder).

    Returns
    -------
    ReplayStats

    Raises
    ------
    BagReadError, ParameterError
    """
    from rosgraph_msgs.msg import Clock

    from brake_squeal.ros.util import message_class, to_qos_profile, wait_for_subscribers
    if not rate > 0:
        raise ParameterError(f"--rate must be > 0, got {rate!r}")
    bag = Bag(path)
    info = bag.info()
    available = {t.name: t for t in info.topics}
    chosen = _chosen_topics(path, info, available, topics)
    own = node is None
    if own:
        import rclpy
        node = rclpy.create_node("brake_squeal_replay")
    pubs = {t: node.create_publisher(message_class(available[t].type_name), t,
                                     to_qos_profile(_qos_of(available[t]))) for t in chosen}
    stats = ReplayStats(published={t: 0 for t in chosen}, recording_s=info.duration_s)
    replay_clock = _ReplayClock(node.create_publisher(Clock, CLOCK_TOPIC, 10), Clock, stats) \
        if clock else None
    stop = should_stop or (lambda: False)
    if wait_s > 0:
        wait_for_subscribers(pubs.values(), min_subscribers, wait_s, should_stop=stop)
    t0_wall = time.monotonic()
    last_progress = [t0_wall]

    def report(t_s):
        if progress and time.monotonic() - last_progress[0] > 0.5:
            last_progress[0] = time.monotonic()
            progress(t_s, info.duration_s)
    try:
        while True:
            if _play_once(bag, chosen, pubs, replay_clock, rate, stop, stats, report):
                return stats
            stats.loops += 1
            stats.damage = bag.damage
            if not loop or stop():
                return stats
    finally:
        stats.wall_s = time.monotonic() - t0_wall
        if own:
            node.destroy_node()


def _chosen_topics(path, info, available, topics):
    """The topics to replay: ``topics`` (each in the recording), else all but
    :data:`SKIPPED_TOPICS`; raises when there is nothing to replay."""
    if topics:
        missing = sorted(set(topics) - set(available))
        if missing:
            raise ParameterError(f"topic(s) not in the recording: {', '.join(missing)}")
        chosen = list(topics)
    else:
        chosen = [t for t in available if t not in SKIPPED_TOPICS]
    if not chosen or info.message_count == 0:
        raise BagReadError(f"{path}: nothing to replay" + (f" ({info.damage})" if info.damage else ""))
    return chosen


def _play_once(bag, chosen, pubs, replay_clock, rate, stop, stats, report):
    """One pass over the recording, each message at its time scaled by ``rate``; True when
    ``stop`` ended it. ``report(t_s)`` is called after each message with its recording
    time [s] since the first."""
    loop_start_wall = time.monotonic()
    first_ns = None
    if replay_clock is not None:
        replay_clock.last_ns = None
    for m in bag.messages(chosen):
        if first_ns is None:
            first_ns = m.log_time_ns
        due = loop_start_wall + (m.log_time_ns - first_ns) * 1e-9 / rate
        while True:
            now = time.monotonic()
            if stop():
                return True
            if replay_clock is not None:
                replay_clock.every_period(
                    first_ns + int(min(now - loop_start_wall, due - loop_start_wall) * rate * 1e9))
            if now >= due:
                break
            time.sleep(min(due - now, _CLOCK_PERIOD_S / rate if replay_clock else 0.05))
        stats.max_lateness_s = max(stats.max_lateness_s, time.monotonic() - due)
        if replay_clock is not None:
            replay_clock.reach(m.log_time_ns)
        pubs[m.topic].publish(m.data)
        stats.published[m.topic] += 1
        report((m.log_time_ns - first_ns) * 1e-9)
    return False


class _ReplayClock:
    """/clock of a replay: the recorded time every :data:`_CLOCK_PERIOD_S` of it while
    waiting, and at least each message's time before it is published."""

    def __init__(self, pub, clock_type, stats):
        self.pub, self.clock_type, self.stats = pub, clock_type, stats
        #: The last recorded time published [ns] (None: none in this pass).
        self.last_ns = None

    def every_period(self, rec_ns):
        """Publish ``rec_ns`` [ns] if a clock period has passed since the last one."""
        if self.last_ns is None or rec_ns - self.last_ns >= _CLOCK_PERIOD_S * 1e9:
            self._send(rec_ns)

    def reach(self, ns):
        """Publish ``ns`` [ns] unless the clock is there already."""
        if self.last_ns is None or self.last_ns < ns:
            self._send(ns)

    def _send(self, ns):
        _publish_clock(self.pub, self.clock_type, ns)
        self.last_ns = ns
        self.stats.clock_messages += 1


def _publish_clock(pub, clock_type, ns):
    msg = clock_type()
    msg.clock.sec, msg.clock.nanosec = divmod(int(ns), 1_000_000_000)
    pub.publish(msg)
