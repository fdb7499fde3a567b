"""The node's measured side: the rig's microphone and brake temperature in, MeasuredNoise out.

Owns: the mixin :class:`MeasuredSide` of :class:`~brake_squeal.ros.node_core.NodeCore`: the
subscriptions of the ``microphone``, ``audio_info`` and ``temperature`` topics and their own
thread (``brake_squeal_measured``: it waits in an rcl wait set on the three and takes their
serialized CDR by hand, as the real-time thread takes the inputs: no executor callback, whose
Python costs more per chunk than the detector; never the real-time thread), the ``measured``
publisher, the
MeasuredNoise of each detector frame beside the prediction in force at its stamp, the live
scorecard fed with the engine's risk reports and the frames, the temperature applied to
the engine as ``mu_s(T)`` (between steps, by the real-time thread), the recording of the
microphone topics, and the "microphone", temperature and "prediction vs measurement"
diagnostics tasks. All logic is in ``sim.microphone``, ``sim.inputs``, ``sim.scorecard``
and ``sim.health``.

May import: rclpy, the generated messages, the core (``agreement``), ``ros.rcl_adapter``,
``ros.util``, ``sim.cdr``, ``sim.health``,
``sim.inputs``, ``sim.microphone``, ``sim.scorecard``, ``sim.topics``.
"""

import contextlib
import math
import threading

from audio_common_msgs.msg import AudioDataStamped, AudioInfo
from sensor_msgs.msg import Temperature

from brake_squeal_msgs.msg import MeasuredNoise
from brake_squeal.agreement import match_mode
from brake_squeal.ros import rcl_adapter
from brake_squeal.ros.util import raw_subscription, to_qos_profile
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
#: The measured thread wakes at least this often when nothing arrives (scorecard expiry) [s].
_IDLE_WAKE_S = 0.25
#: Messages taken per subscription per wake, at most (a full queue drains over a few wakes).
_TAKE_MAX = 400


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
        self._measured_thread, self._measured_running, self._measured_wake = None, False, None
        #: Guards the scorecard and the prediction track (the thread and the diagnostics).
        self._measured_lock = threading.Lock()
        self.measured_errors, self.last_measured_error = 0, ""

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
            (raw_subscription(self, MEASURED_MSG_TYPES[key], TOPICS[key].name,
                              to_qos_profile(input_qos(key) if key != "audio_info"
                                             else TOPICS[key].qos)), MEASURED_MSG_TYPES[key], cb)
            for key, cb in subs]

    def _teardown_measured(self):
        self._stop_measured()
        for handle, _typ, _cb in self._measured_subs:
            try:
                handle.destroy_when_not_in_use()
            except Exception:  # pragma: no cover - best effort at shutdown
                pass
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

    # ------------------------------------------------------------ the measured thread
    def _start_measured(self):
        """Start the measured thread (with the real-time thread)."""
        if self._measured_thread is None and self._measured_subs:
            self._measured_running = True
            if self._measured_wake is None:
                self._measured_wake = rcl_adapter.guard_condition(self.context)
            self._measured_thread = threading.Thread(target=self._measured_run,
                                                     name="brake_squeal_measured", daemon=True)
            self._measured_thread.start()

    def _stop_measured(self):
        """Stop and join the measured thread."""
        self._measured_running = False
        rcl_adapter.trigger(self._measured_wake)
        if self._measured_thread is not None:
            self._measured_thread.join(timeout=2.0)
            self._measured_thread = None

    def _measured_run(self):
        """Wait on the three subscriptions (and the stop guard), take what arrived, handle it;
        survives any error (counted)."""
        subs = list(self._measured_subs)
        ws = rcl_adapter.wait_set(len(subs), 1, self.context)
        with contextlib.ExitStack() as keep:
            for h in (*(s[0] for s in subs), self._measured_wake, self.context.handle):
                keep.enter_context(h)
            while self._measured_running and self.context.ok():
                try:
                    ws.clear_entities()
                    for handle, _typ, _cb in subs:
                        ws.add_subscription(handle)
                    ws.add_guard_condition(self._measured_wake)
                    ws.wait(int(_IDLE_WAKE_S * 1e9))
                    if not self._measured_running:
                        break
                    for handle, typ, cb in subs:
                        for _ in range(_TAKE_MAX):
                            with handle:
                                r = handle.take_message(typ, True)
                            if r is None:
                                break
                            cb(r[0])
                except Exception as exc:  # the thread must survive anything
                    if not (self._measured_running and self.context.ok()):
                        break
                    self.measured_errors += 1
                    self.last_measured_error = f"{type(exc).__name__}: {exc}"
                    if self.measured_errors < 5:
                        self.get_logger().error(f"measured side: {self.last_measured_error}")

    # ------------------------------------------------------------ taking (the measured thread)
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
        """The engine's new risk reports into the prediction track and the scorecard (with
        :attr:`_measured_lock` held)."""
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
        frames = self.mic.take_chunk(raw, now)
        with self._measured_lock:
            self._take_reports()
            if frames:
                self._measure(frames, now)

    def _measure(self, frames, now):
        """Publish (and record) the MeasuredNoise of each frame beside the prediction in force
        at its stamp; score them."""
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
        now = self._now()
        fresh = self.mic.age_s(now) <= self.config.input_timeout
        with self._measured_lock:
            self._take_reports()
            self.scorecard.expire(now, self.config.min_squeal_s)
            return health.agreement_status(self.scorecard, fresh)
