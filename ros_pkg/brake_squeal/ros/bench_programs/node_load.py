"""Load driver of the node benchmark: inputs at a fixed rate, input-to-risk latency measured.

Owns the driver side of :func:`brake_squeal.ros.node_latency.bench_node` (which starts the
node and this program in separate processes on one ROS_DOMAIN_ID): it publishes both
inputs (``brake/pressure``, ``wheel/speed``, sensor QoS) at RATE each, playing speed steps
LOW <-> HIGH m/s (default 2.5 <-> 3.5: squeal <-> none for the paper's mode) every STEP
seconds at 1 MPa, and records

* latency: from publishing the first wheel-speed sample of a speed step
  (``time.time_ns()`` just before its publish; the wheel speed goes out first, then the
  pressure, both stamped with that time) to the DDS reception timestamp of the first
  SquealRisk that reflects it (squeal flag of the new speed, not STALE), and to that of
  the ``brake_squeal/squeal`` Bool with the new flag; steps in the first second are not
  probed;
* the node's real-time status from /diagnostics (lag, overruns, CPU);
* the number of SquealRisk messages received.

Owns: the benchmark's input load and its latency, lag and risk-count measurement.
May import: rclpy and the messages (it runs in its own interpreter), the core (``pcm``),
``sim.cdr``, ``sim.topics``, ``ros.util``.

Command line::

    python -m brake_squeal.ros.bench_programs.node_load DURATION RATE STEP [LOW HIGH [MIC_RATE [STATES]]]

DURATION [s], RATE [Hz] of each input, STEP [s] between speed steps, LOW and HIGH the two
speeds [m/s] (the node must squeal at LOW and not at HIGH), MIC_RATE [Hz] a microphone
stream beside the inputs (0: none): S16LE mono in chunks of :data:`MIC_CHUNK` samples, a
2 kHz tone at 80 dB(A) over white noise, with its AudioInfo (latched), as audio_capture
publishes it. STATES 1: the driver also subscribes to the node's VibrationState stream (as a
plot in Foxglove does; the node assembles and publishes its states only for a subscriber or a
recording) and counts them. Prints one JSON
line: ``{"latency_ms": [...], "flag_latency_ms": [...], "diagnostics": [{"t", "lag_ms",
"overruns", "cpu"}, ...], "risks": n, "states": n, "samples": n, "wall_s": s}``.
"""

import json
import sys
import time

from brake_squeal.sim.topics import TOPICS

__all__ = ["main", "MIC_CHUNK"]

#: Samples per AudioDataStamped chunk of the microphone stream (audio_capture-like).
MIC_CHUNK = 1024


class _Microphone:
    """A microphone stream published in real time beside the inputs (see the docstring)."""

    def __init__(self, node, rate_hz):
        import numpy as np
        from audio_common_msgs.msg import AudioDataStamped, AudioInfo
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from brake_squeal.pcm import encode
        from brake_squeal.sim.cdr import pack_audio_data_stamped
        self.rate, self.sent, self._pack = rate_hz, 0, pack_audio_data_stamped
        info = node.create_publisher(AudioInfo, TOPICS["audio_info"].name,
                                     QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        info.publish(AudioInfo(channels=1, sample_rate=int(rate_hz), sample_format="S16LE",
                               bitrate=int(rate_hz) * 16, coding_format="wave"))
        self._info = info
        self.pub = node.create_publisher(AudioDataStamped, TOPICS["microphone"].name, 10)
        n = int(rate_hz)                 # one second of signal, played in a loop
        t = np.arange(n) / rate_hz
        x = 0.1 * np.sin(2 * np.pi * 2000.0 * t) + 0.003 * np.random.default_rng(1).standard_normal(n)
        data, _clipped = encode(x, "S16LE")
        self.pcm = data + data           # a chunk may wrap around the end of the second

    def poll(self, t):
        """Publish the chunks due at ``t`` [s] since the start."""
        while (self.sent + MIC_CHUNK) / self.rate <= t:
            k = (self.sent % int(self.rate)) * 2
            chunk = self.pcm[k:k + 2 * MIC_CHUNK]
            self.sent += MIC_CHUNK
            ns = time.time_ns()
            self.pub.publish(self._pack(ns // 1_000_000_000, ns % 1_000_000_000, chunk))


class _Recorder:
    """Takes the node's risk and diagnostics and turns them into latency and lag figures."""

    def __init__(self, node, t0, states=False):
        from rclpy.qos import QoSProfile
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import Bool
        from brake_squeal_msgs.msg import SquealRisk
        from brake_squeal.ros.util import raw_subscription, to_qos_profile
        self.t0 = t0
        self.pending = None          # (publish time [ns], expected squeal flag)
        self.pending_flag = None     # the same, for the Bool flag
        self.latency_ms, self.flag_latency_ms, self.diagnostics, self.risks = [], [], [], 0
        self.states = 0
        self.subs = [(typ, raw_subscription(node, typ, topic, qos), fn)
                     for typ, topic, qos, fn in (
                         (SquealRisk, TOPICS["risk"].name, QoSProfile(depth=500), self._risk),
                         (Bool, TOPICS["squeal"].name, to_qos_profile(TOPICS["squeal"].qos), self._flag),
                         (DiagnosticArray, TOPICS["diagnostics"].name, QoSProfile(depth=500),
                          self._diag))]
        if states:
            from brake_squeal_msgs.msg import VibrationState
            self.subs.append((VibrationState, raw_subscription(
                node, VibrationState, TOPICS["vibration"].name,
                to_qos_profile(TOPICS["vibration"].qos)), self._state))

    def _state(self, _raw, _info, _typ):
        self.states += 1

    def step(self, ns, squeal):
        """A speed step published at ``ns`` [ns] that should set the flag to ``squeal`` (one
        not seen yet is replaced by this one)."""
        self.pending = self.pending_flag = (ns, squeal)

    def poll(self):
        from brake_squeal.ros.util import take_all
        for typ, handle, fn in self.subs:
            for raw, info in take_all(handle, typ):
                fn(raw, info, typ)

    def _risk(self, raw, info, typ):
        from rclpy.serialization import deserialize_message
        self.risks += 1
        if self.pending is None:
            return
        m = deserialize_message(raw, typ)
        if m.squeal == self.pending[1] and m.level != 3:
            self.latency_ms.append((info["received_timestamp"] - self.pending[0]) * 1e-6)
            self.pending = None

    def _flag(self, raw, info, _typ):
        if self.pending_flag is not None and (raw[4:5] == b"\x01") == self.pending_flag[1]:
            self.flag_latency_ms.append((info["received_timestamp"] - self.pending_flag[0]) * 1e-6)
            self.pending_flag = None

    def _diag(self, raw, _info, typ):
        from rclpy.serialization import deserialize_message
        for s in deserialize_message(raw, typ).status:
            if s.name.endswith("real-time"):
                v = {kv.key: kv.value for kv in s.values}
                self.diagnostics.append(dict(t=time.monotonic() - self.t0,
                                             lag_ms=float(v["lag [ms]"]),
                                             overruns=int(v["overruns"]),
                                             cpu=float(v["process_cpu [% of one core]"])))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    duration, rate, step = float(argv[0]), float(argv[1]), float(argv[2])
    low, high = (float(argv[3]), float(argv[4])) if len(argv) >= 5 else (2.5, 3.5)
    mic_rate = float(argv[5]) if len(argv) >= 6 else 0.0
    states = len(argv) >= 7 and argv[6] == "1"
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import FluidPressure, JointState
    from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
    from brake_squeal.ros.util import wait_for_subscribers
    rclpy.init()
    node = rclpy.create_node("bench_driver")
    pp = node.create_publisher(FluidPressure, TOPICS["pressure"].name, qos_profile_sensor_data)
    pw = node.create_publisher(JointState, TOPICS["wheel"].name, qos_profile_sensor_data)
    rec = _Recorder(node, time.monotonic(), states)
    t_end = time.monotonic() + 10
    wait_for_subscribers((pp, pw), 1, 10.0)
    while node.count_publishers(TOPICS["risk"].name) == 0 and time.monotonic() < t_end:
        time.sleep(0.05)
    mic = _Microphone(node, mic_rate) if mic_rate > 0 else None
    period = 1.0 / rate
    t0 = rec.t0 = time.monotonic()
    k = 0
    speed = None
    while k * period < duration:
        t = k * period
        d = t0 + t - time.monotonic()
        if d > 0:
            time.sleep(d)
        new_speed = low if int(t / step) % 2 == 0 else high
        ns = time.time_ns()
        if new_speed != speed and t > 1.0:
            rec.step(ns, new_speed == low)
        speed = new_speed
        sec, nsec = ns // 1_000_000_000, ns % 1_000_000_000
        pw.publish(pack_joint_state(sec, nsec, "wheel", speed / 0.1))
        pp.publish(pack_fluid_pressure(sec, nsec, 1.0e6))
        k += 1
        if mic is not None:
            mic.poll(t)
        rec.poll()
    time.sleep(0.2)
    rec.poll()
    print(json.dumps(dict(latency_ms=rec.latency_ms, flag_latency_ms=rec.flag_latency_ms,
                          diagnostics=rec.diagnostics,
                          risks=rec.risks, states=rec.states, samples=k,
                          wall_s=time.monotonic() - t0,
                          mic_chunks=0 if mic is None else mic.sent // MIC_CHUNK)))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
