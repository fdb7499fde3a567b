"""The virtual rig live: its messages published over DDS in real time.

Owns: :class:`RigPublisher` (one publisher per rig topic -- names, types and QoS from
:data:`brake_squeal.sim.topics.TOPICS`: FluidPressure, JointState, Temperature and
audio_common's AudioDataStamped and AudioInfo, the AudioInfo latched (transient local,
depth 1) and re-sent every ``info_period_s`` as audio_capture does -- and the loop that
steps a :class:`~brake_squeal.sim.rig.VirtualRig` on the node's clock, publishing each
message's serialized CDR when the clock passes its stamp) and :class:`LiveRigStats`.
Argument checks and terminal output belong to the CLI (:mod:`brake_squeal.cli.rig`).

May import: rclpy (through ``ros.util``), the message packages, :mod:`brake_squeal.sim`
(rig, topics) and :mod:`brake_squeal.ros.util`.
"""

import time
from dataclasses import dataclass, field

from brake_squeal.ros.util import message_class, time_ns, to_qos_profile, wait_for_subscribers
from brake_squeal.sim.rig import RIG_TOPICS
from brake_squeal.sim.topics import TOPICS

__all__ = ["LiveRigStats", "RigPublisher", "MAX_SLEEP_S"]

#: Longest sleep between two looks at the clock and the stop flag [s].
MAX_SLEEP_S = 0.05


@dataclass
class LiveRigStats:
    """What a live rig published.

    Attributes
    ----------
    published : dict of str to int
        Messages per topic name.
    passes : int
        Passes through the schedule begun.
    wall_s : float
        Wall time of the loop [s].
    max_lateness_s : float
        Largest delay of a publish after its stamp [s].
    stopped : bool
        Ended by a signal before the schedule's end.
    """

    published: dict = field(default_factory=dict)
    passes: int = 0
    wall_s: float = 0.0
    max_lateness_s: float = 0.0
    stopped: bool = False


class RigPublisher:
    """Publish a virtual rig's messages in real time (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        Owner of the publishers (uses it, is not it); its clock stamps the rig.

    Raises
    ------
    ParameterError
        A message package is not installed (audio_common_msgs).
    """

    def __init__(self, node):
        self.node = node
        self.publishers = {}
        for key in RIG_TOPICS:
            t = TOPICS[key]
            self.publishers[key] = node.create_publisher(message_class(t.type_name), t.name,
                                                         to_qos_profile(t.qos))

    @property
    def topics(self):
        """dict of str to str: resolved topic name per key."""
        return {k: p.topic_name for k, p in self.publishers.items()}

    def wait_for_subscribers(self, minimum, timeout_s, should_stop=None):
        """Wait up to ``timeout_s`` until the microphone, pressure and wheel topics have
        ``minimum`` subscribers; returns bool."""
        pubs = [self.publishers[k] for k in ("microphone", "pressure", "wheel")]
        return wait_for_subscribers(pubs, minimum, timeout_s, should_stop)

    def run(self, make_rig, loop=False, should_stop=None, on_pass=None):
        """Step rigs on the node's clock and publish, until the schedule's end.

        Parameters
        ----------
        make_rig : callable
            ``make_rig(start_ns)`` -> a fresh :class:`~brake_squeal.sim.rig.VirtualRig` whose
            rig time 0 is ``start_ns`` [ns, node clock].
        loop : bool
            Start the schedule again at its end (each pass is the same rig), until stopped.
        should_stop : callable, optional
            Polled between publishes; True ends the run.
        on_pass : callable, optional
            ``on_pass(rig)`` when a pass begins.

        Returns
        -------
        LiveRigStats
        """
        stats = LiveRigStats(published={p.topic_name: 0 for p in self.publishers.values()})
        names = self.topics
        make_rig(0).next_ns        # a throw-away rig's first block loads the compiled kernels
        t0 = time.monotonic()
        rig = make_rig(time_ns(self.node))
        stats.passes = 1
        if on_pass is not None:
            on_pass(rig)
        while True:
            if should_stop is not None and should_stop():
                stats.stopped = True
                break
            batch = rig.step(time_ns(self.node))
            for key, _stamp, data in batch:
                self.publishers[key].publish(data)
                stats.published[names[key]] += 1
            if batch:        # the first message of the batch waited longest
                late = (time_ns(self.node) - batch[0][1]) * 1e-9
                stats.max_lateness_s = max(stats.max_lateness_s, late)
            if rig.done:
                if not loop:
                    break
                rig = make_rig(rig.end_ns)
                stats.passes += 1
                if on_pass is not None:
                    on_pass(rig)
                continue
            delay = (rig.next_ns - time_ns(self.node)) * 1e-9
            if delay > 0:
                time.sleep(min(delay, MAX_SLEEP_S))
        stats.wall_s = time.monotonic() - t0
        return stats
