"""Bench publisher: a braking profile played on the node's input topics.

Owns: the publisher loop behind ``brake-squeal bench`` -- the publishers of the
node's inputs (names, types and QoS from :data:`brake_squeal.sim.topics.TOPICS`:
``brake/pressure`` FluidPressure, ``wheel/speed`` JointState with
omega = v / pad_radius, and ``brake/temperature`` Temperature at :data:`TEMPERATURE_RATE_HZ`
when the profile gives temperatures: a schedule's), the wait for subscribers,
profile playback at a fixed rate (once, for a duration, or looped), dropping
samples instead of bursting when the machine fell far behind, and the counts
of what was sent (:class:`BenchStats`). Argument checks and terminal output
belong to the CLI (:mod:`brake_squeal.cli.ros`).

May import: rclpy, sensor_msgs, :mod:`brake_squeal.sim` (topics, profiles, cdr),
:mod:`brake_squeal.ros.util` and the core.
"""

import math
import time
from dataclasses import dataclass

from sensor_msgs.msg import FluidPressure, JointState, Temperature

from brake_squeal.ros.util import to_qos_profile, wait_for_subscribers
from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state, pack_temperature
from brake_squeal.sim.topics import TOPICS

__all__ = ["MAX_BEHIND_S", "TEMPERATURE_RATE_HZ", "BenchStats", "BenchPublisher"]

#: The bench publisher skips samples rather than bursting when it is this far behind [s]
#: (up to this, the node's 200-sample input queues take the catch-up burst).
MAX_BEHIND_S = 0.1
#: Rate of the brake temperature a schedule profile plays [Hz] (a thermocouple's).
TEMPERATURE_RATE_HZ = 10.0


@dataclass
class BenchStats:
    """What a bench run published.

    Attributes
    ----------
    sent : int
        Samples published per topic.
    late : int
        Resynchronisations (the loop was more than :data:`MAX_BEHIND_S` behind).
    skipped : int
        Samples dropped by those resynchronisations.
    wall_s : float
        Wall time of the publishing loop [s].
    """

    sent: int = 0
    late: int = 0
    skipped: int = 0
    wall_s: float = 0.0


class BenchPublisher:
    """Publish a :class:`~brake_squeal.sim.profiles.Profile` on the node's inputs.

    Parameters
    ----------
    node : rclpy.node.Node
        Owner of the two publishers (uses it, is not it).
    profile : brake_squeal.sim.profiles.Profile
    rate_hz : float
        Samples per second on each topic (> 0).
    pad_radius : float
        Wheel speed = v / pad_radius [m]; must match the node.
    joint : str
        JointState joint name.
    """

    def __init__(self, node, profile, rate_hz, pad_radius, joint="wheel"):
        self.node = node
        self.profile = profile
        self.rate_hz = rate_hz
        self.pad_radius = pad_radius
        self.joint = joint
        pressure, wheel = TOPICS["pressure"], TOPICS["wheel"]
        self.pub_pressure = node.create_publisher(FluidPressure, pressure.name, to_qos_profile(pressure.qos))
        self.pub_wheel = node.create_publisher(JointState, wheel.name, to_qos_profile(wheel.qos))
        temp = TOPICS["temperature"]
        self.pub_temperature = (node.create_publisher(Temperature, temp.name, to_qos_profile(temp.qos))
                                if profile.has_temperature else None)
        self._temp_every = max(1, int(round(rate_hz / TEMPERATURE_RATE_HZ)))

    @property
    def topics(self):
        """(str, str): the resolved pressure and wheel-speed topic names."""
        return self.pub_pressure.topic_name, self.pub_wheel.topic_name

    def wait_for_subscribers(self, minimum, timeout_s):
        """Wait up to ``timeout_s`` until both topics have ``minimum`` subscribers; returns bool."""
        return wait_for_subscribers((self.pub_pressure, self.pub_wheel), minimum, timeout_s)

    def run(self, loop=False, duration=None, on_second=None):
        """Publish the profile in real time.

        Parameters
        ----------
        loop : bool
            Repeat the profile (until ``duration``, or forever).
        duration : float, optional
            Stop after this much profile time [s] (default: one pass of the profile).
        on_second : callable, optional
            Called as ``on_second(t, v, pressure)`` with the first sample of every
            second of profile time (t [s], sliding speed [m/s], pressure [Pa]).

        Returns
        -------
        BenchStats
        """
        profile, period = self.profile, 1.0 / self.rate_hz
        stats = BenchStats()
        t0 = time.monotonic()
        k = 0
        next_print = 0.0
        clock = self.node.get_clock()
        while True:
            t = k * period
            if duration is not None and t >= duration:
                break
            tp = t % profile.duration if loop else t
            if not loop and duration is None and t > profile.duration:
                break
            delay = t0 + t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -MAX_BEHIND_S:
                # far behind (machine busy): resynchronise and drop the missed samples, as a
                # sensor would, instead of a burst that overflows the subscribers' queues
                stats.late += 1
                skip = int(-delay / period)
                if duration is not None:    # sent + skipped = the samples of the duration
                    skip = min(skip, max(0, math.ceil(duration / period - 1e-9) - k))
                if skip:
                    k += skip
                    stats.skipped += skip
                    continue                # the loop head takes the new time (and the end)
            v, pa = profile.sample(tp)
            ns = clock.now().nanoseconds
            sec, nsec = ns // 1_000_000_000, ns % 1_000_000_000
            self.pub_pressure.publish(pack_fluid_pressure(sec, nsec, pa))
            self.pub_wheel.publish(pack_joint_state(sec, nsec, self.joint, v / self.pad_radius))
            if self.pub_temperature is not None and k % self._temp_every == 0:
                temp_c = profile.temperature(tp)
                if math.isfinite(temp_c):
                    self.pub_temperature.publish(pack_temperature(sec, nsec, temp_c))
            stats.sent += 1
            k += 1
            if t >= next_print:
                next_print += 1.0
                if on_second is not None:
                    on_second(t, v, pa)
        stats.wall_s = time.monotonic() - t0
        return stats
