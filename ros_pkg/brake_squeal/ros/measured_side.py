"""The node's measured side: the rig's microphone and brake temperature in, MeasuredNoise out.

Owns: the mixin :class:`MeasuredSide` of :class:`~brake_squeal.ros.node_core.NodeCore`: the
subscriptions of the ``microphone``, ``audio_info`` and ``temperature`` topics (executor
callbacks on serialized CDR, never the real-time thread), the ``measured`` publisher, the
MeasuredNoise of each detector frame beside the prediction in force at its stamp, the live
scorecard fed with the engine's risk reports and the frames, the temperature applied to
the engine as ``mu_s(T)`` (between steps, by the real-time thread), the recording of the
microphone topics, and the "microphone", temperature and "prediction vs measurement"
diagnostics tasks. All logic is in ``sim.microphone``, ``sim.inputs``, ``sim.scorecard``
and ``sim.health``.

May import: rclpy, the generated messages, the core (``agreement``), ``ros.util``, ``sim.cdr``, ``sim.health``,
``sim.inputs``, ``sim.microphone``, ``sim.scorecard``, ``sim.topics``.
"""

import math

from audio_common_msgs.msg import AudioDataStamped, AudioInfo
from sensor_msgs.msg import Temperature

from brake_squeal_msgs.msg import MeasuredNoise
from brake_squeal.agreement import match_mode
from brake_squeal.ros.util import to_qos_profile
from brake_squeal.sim import health
from brake_squeal.sim.cdr import pack_measured_noise
from brake_squeal.sim.inputs import TemperatureInput
from brake_squeal.sim.microphone import MicrophoneInput
from brake_squeal.sim.scorecard import LiveScorecard, PredictionTrack
from brake_squeal.sim.topics import TOPICS, input_qos

__all__ = ["MeasuredSide", "MEASURED_MSG_TYPES"]

#: Message classes of the measured side by topic key.
MEASURED_MSG_TYPES = {"temperature": Temperature, "microphone": AudioDataStamped,
                      "audio_info": AudioInfo, "measured": MeasuredNoise}
#: Topics not recorded with ``record_microphone`` false.
_MIC_KEYS = ("microphone", "audio_info")


class MeasuredSide:
    """Mixin: the measured side (see the module docstring).

    Uses the node's :attr:`engine`, :attr:`bank`, :attr:`config`, :attr:`recorder`,
    ``topics`` and :attr:`updater`.
    """

    def _init_measured(self):
        self.mic = self.temperature = self.scorecard = None
        self._measured_subs, self._measured_pub = [], None
        self._track = None
        self._mic_prev = None

    def _setup_measured(self):
        """Subscriptions, the publisher and the ROS-free parts (after the engine exists)."""
        t = self.topics
        self.mic = MicrophoneInput(t["microphone"], t["audio_info"], self.config)
        self.temperature = TemperatureInput(t["temperature"])
        self.scorecard, self._track = LiveScorecard(), PredictionTrack()
        self._mic_prev = self.mic.stats()
        self._measured_pub = self._create_output(MeasuredNoise, TOPICS["measured"].name,
                                                 to_qos_profile(TOPICS["measured"].qos))
        subs = (("microphone", self._on_audio), ("audio_info", self._on_audio_info),
                ("temperature", self._on_temperature))
        self._measured_subs = [
            self.create_subscription(MEASURED_MSG_TYPES[key], TOPICS[key].name, cb,
                                     to_qos_profile(input_qos(key) if key != "audio_info"
                                                    else TOPICS[key].qos), raw=True)
            for key, cb in subs]

    def _teardown_measured(self):
        for sub in self._measured_subs:
            self.destroy_subscription(sub)
        self._measured_subs = []
        if self._measured_pub is not None:
            self._destroy_output(self._measured_pub)
            self._measured_pub = None

    def _recorded_topics(self):
        """Keys the recording holds: every topic, less the microphone's unless
        ``record_microphone``."""
        return [k for k in TOPICS if self.config.record_microphone or k not in _MIC_KEYS]

    def _record_raw(self, key, raw, now):
        rec = self.recorder
        if rec is not None and (self.config.record_microphone or key not in _MIC_KEYS):
            rec.write(self.topics[key], raw, now)

    # ------------------------------------------------------------ callbacks (executor thread)
    def _now(self):
        return self._clock_handle.get_now().nanoseconds

    def _on_audio_info(self, raw):
        self._record_raw("audio_info", raw, self._now())
        self.mic.take_info(raw)

    def _on_temperature(self, raw):
        now = self._now()
        self._record_raw("temperature", raw, now)
        self.temperature.take(raw, now, self.config)

    def _take_reports(self):
        """The engine's new risk reports into the prediction track and the scorecard."""
        reports, config = self.engine.reports, self.config
        while reports:
            rep = reports.popleft()
            self._track.push(rep)
            self.scorecard.on_report(rep, config)

    def _on_audio(self, raw):
        now = self._now()
        if self.mic.config is not self.config:
            self.mic.configure(self.config)       # a parameter change (applied between steps)
        self._record_raw("microphone", raw, now)
        self._take_reports()
        frames = self.mic.take_chunk(raw, now)
        if not frames:
            return
        config = self.config
        hop_s = self.mic.detector.config.hop_s
        for mf in frames:
            f, rep = mf.frame, self._track.at(mf.stamp_ns)
            names = rep.mode_names if rep is not None else ()
            freqs = rep.mode_freq_hz if rep is not None else ()
            self.scorecard.on_frame(mf.stamp_ns, f, hop_s, names, freqs,
                                    config.match_tolerance_pct, config.min_squeal_s)
            mode = match_mode(f.peak_freq_hz, names, freqs, config.match_tolerance_pct)
            predicted = rep is not None and rep.squeal
            pred_freq = rep.squeal_freq_hz if predicted else math.nan
            data = pack_measured_noise(
                mf.stamp_ns, f.squeal, (f.level_dba, f.peak_freq_hz, f.overall_dba,
                                        config.squeal_threshold_dba, self.mic.detector.config.frame_s),
                f.calibrated, f.clipped, f.band_center_hz, f.band_level_dba, mode, predicted,
                pred_freq)
            self._measured_pub.publish(data)
            self.published["measured"] += 1
            self._record_raw("measured", data, now)

    # ------------------------------------------------------------ temperature (real-time thread)
    def _apply_temperature(self):
        """``mu_s`` of the brake temperature into the engine, when the table moves it (between
        steps; nothing to do with a flat table)."""
        table = self.config.temperature_table
        if table.flat or self.temperature is None:
            return
        t = self.temperature.temperature_c(self.config)
        mu = table.mu_s_at(t, self.bank.shared.mu_s)
        if mu != self.engine.bank.shared.mu_s:
            self.engine.configure(table.bank_at(self.bank, t), self.config)

    @property
    def mu_s_in_force(self):
        """float: the engine's ``mu_s`` now [-]."""
        return self.engine.bank.shared.mu_s

    # ------------------------------------------------------------ diagnostics
    def _add_measured_diagnostics(self):
        self.updater.add(f"input {self.topics['temperature']}", lambda: health.temperature_status(
            self.temperature, self._now(), self.config, self.mu_s_in_force))
        self.updater.add("microphone", self._mic_status)
        self.updater.add("prediction vs measurement", self._agreement_status)

    def _mic_status(self):
        cur = self.mic.stats()
        st = health.microphone_status(cur, self._mic_prev, self._now(), self.config)
        self._mic_prev = cur
        return st

    def _agreement_status(self):
        self._take_reports()
        now = self._now()
        fresh = self.mic.age_s(now) <= self.config.input_timeout
        self.scorecard.expire(now, self.config.min_squeal_s)
        return health.agreement_status(self.scorecard, fresh)
