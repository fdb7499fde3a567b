"""Health of the engine and its driver as diagnostic statuses: pure functions, no DDS.

Owns: :class:`Status` (level, message, key values: what a ``DiagnosticStatus``
holds, like diagnostic_updater's ``DiagnosticStatusWrapper``), the levels, the
statistics of the driver's loop (:class:`LoopStats`), the diagnostics window
(:class:`Snapshot`, :class:`HealthWindow`: rates and deltas between two
snapshots, since-start figures), the parameter lock's counts (:class:`LockStats`) and
one task per status: :func:`risk_status`, :func:`input_status`, :func:`realtime_status`,
:func:`integrator_status`, :func:`recorder_status`, :func:`lock_status`, and the measured
side's :func:`microphone_status`, :func:`temperature_status` and :func:`agreement_status`.
Each reads only
the snapshots it is given, so tests
check them without a node; ``brake_squeal.ros.diagnostics`` turns the statuses
into ``/diagnostics``.

May import: ``sim.messages``, ``sim.risk``; no ROS.
"""

import math
from dataclasses import dataclass

from brake_squeal.sim.messages import finite_or
from brake_squeal.sim.risk import RiskLevel

__all__ = ["OK", "WARN", "ERROR", "STALE", "level_name", "Status", "LoopStats", "Snapshot",
           "HealthWindow", "risk_status", "input_status", "realtime_status", "integrator_status",
           "recorder_status", "RecorderInfo", "LockStats", "lock_status", "LOCKED_REASON",
           "NO_CALLER", "microphone_status", "temperature_status", "agreement_status"]

#: The reason a locked node gives for every parameter set it refuses (``lock_parameters``).
LOCKED_REASON = "parameters are locked"
#: What the lock status says of who tried: rclpy hands a parameter set no caller identity.
NO_CALLER = ("unknown: rclpy gives a parameter set no caller identity (and without "
             "DDS-Security the graph has none)")

#: Levels, equal to diagnostic_msgs/DiagnosticStatus OK, WARN, ERROR, STALE.
OK, WARN, ERROR, STALE = 0, 1, 2, 3
_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}
_RISK_LEVELS = {RiskLevel.OK: OK, RiskLevel.WARN: WARN, RiskLevel.SQUEAL: WARN,
                RiskLevel.STALE: STALE}


def level_name(level):
    """'OK', 'WARN', 'ERROR' or 'STALE'."""
    return _NAMES.get(int(level), str(level))


def _fmt(value):
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class Status:
    """Summary and key values of one status.

    ``summary`` sets level and message; ``merge`` keeps the worse level and joins
    messages; ``add`` appends a key value (as a string: floats with 6 digits).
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

    def as_dict(self):
        """``{key: value}`` of the key values."""
        return dict(self.values)


@dataclass(frozen=True)
class LockStats:
    """The parameter lock (``lock_parameters``) as the node has seen it so far.

    Attributes
    ----------
    enabled : bool
        ``lock_parameters`` is true.
    active : bool
        The node is configured and the lock refuses sets.
    unlocked : tuple of str
        ``unlocked_parameters``: names that may still be set.
    refused : int
        Parameter sets the lock refused since start (one per parameter of a request).
    refused_by_name : tuple of (str, int)
        The same by parameter name, sorted by name.
    last_refused : str
        The name of the last refused parameter ("" before any).
    """

    enabled: bool = False
    active: bool = False
    unlocked: tuple = ()
    refused: int = 0
    refused_by_name: tuple = ()
    last_refused: str = ""


@dataclass(frozen=True)
class LoopStats:
    """The driver's real-time loop, read with the engine snapshot.

    Attributes
    ----------
    mono_s, cpu_s : float
        Monotonic time and process CPU time (user + system) [s].
    ticks : int
    tick_wall_sum_s, tick_wall_max_s : float
        Wall time of all ticks; longest tick since the last snapshot [s].
    silent_s : float
        Time since the last tick [s].
    loop_errors : int
    last_loop_error : str
    param_accepted, param_rejected : int
    param_last_reject : str
    lock : LockStats
        The parameter lock (refusals are not in ``param_rejected``).
    """

    mono_s: float = 0.0
    cpu_s: float = 0.0
    ticks: int = 0
    tick_wall_sum_s: float = 0.0
    tick_wall_max_s: float = 0.0
    silent_s: float = 0.0
    loop_errors: int = 0
    last_loop_error: str = ""
    param_accepted: int = 0
    param_rejected: int = 0
    param_last_reject: str = ""
    lock: LockStats = LockStats()


@dataclass(frozen=True)
class Snapshot:
    """Engine and loop statistics read at the same instant."""

    engine: object
    loop: LoopStats


@dataclass(frozen=True)
class RecorderInfo:
    """What the recorder status shows (None fields when not recording)."""

    path: str = ""
    error: str = ""
    recording: bool = False
    messages: int = 0
    bytes: int = 0
    flush_period_s: float = 0.0
    compression: str = ""


class HealthWindow:
    """Consecutive snapshots: the window between the last two, and the start of the run.

    The since-start figures restart when the clock jumps (``clock_jumps`` changes).
    """

    def __init__(self):
        self.prev = self.cur = self.start = None
        self.span_s = 1e-9

    def advance(self, snap):
        """Take the next snapshot; returns self."""
        prev = self.cur or snap
        if self.start is None or snap.engine.clock_jumps != prev.engine.clock_jumps:
            self.start = snap
        self.prev, self.cur = prev, snap
        self.span_s = max(1e-9, (snap.engine.now_ns - prev.engine.now_ns) * 1e-9)
        return self

    @property
    def first(self):
        """bool: only one snapshot so far."""
        return self.prev is self.cur


def risk_status(w):
    """Status "squeal risk": level, margins, thresholds of the latest assessment; with a
    bank the squealing modes (named in the message) and each mode's level and margins."""
    e = w.cur.engine
    st = Status()
    a, op = e.assessment, e.op
    st.summary(_RISK_LEVELS[a.level], f"{a.level.name}: {a.reason}")
    st.add("level", a.level.name)
    st.add("squeal", str(bool(a.squeal)).lower())
    st.add("sliding_speed [m/s]", e.speed)
    st.add("brake_force [N]", e.force)
    if op is not None:
        st.add("max_real_part [1/s]", op.max_real_part)
        st.add("squeal_freq [Hz]", op.freq_hz)
        st.add("min_damping_ratio", op.min_damping_ratio)
        st.add("hopf_margin (mu0 - mu)", finite_or(op.hopf_margin))
    st.add("critical_speed [m/s]", e.critical_speed)
    st.add("speed_margin [m/s]", abs(e.speed) - e.critical_speed)
    th = e.thresholds
    st.add("thresholds [1/s]", f"squeal_on {th.squeal_on:g}, squeal_off {th.squeal_off:g}, "
                               f"warn_on {th.warn_on:g}, warn_off {th.warn_off:g}")
    st.add("level_changes", e.level_changes)
    if len(e.modes) > 1:
        squealing = [m.name for m in e.modes if m.assessment.squeal]
        st.add("squealing_modes", ", ".join(squealing) or "none")
        if squealing and a.level is not RiskLevel.STALE:
            st.message += f" [squealing: {', '.join(squealing)}]"
        for m in e.modes:
            op = m.op
            st.add(f"mode {m.name}", f"{m.assessment.level.name}, growth "
                   f"{finite_or(op.max_real_part) if op else 0.0:.4g} 1/s at "
                   f"{finite_or(op.freq_hz) if op else 0.0:.0f} Hz, mu0 - mu "
                   f"{finite_or(op.hopf_margin) if op else 0.0:.4g}, critical speed "
                   f"{m.critical_speed:.4g} m/s")
    return st


def input_status(w, index, config):
    """Status "input <topic>" of input ``index`` (0 pressure, 1 wheel) over the window."""
    cur, prev = w.cur.engine, w.prev.engine
    inp, old = cur.inputs[index], prev.inputs[index]
    st = Status()
    acc = inp.accepted - old.accepted
    rej = inp.rejected_total - old.rejected_total
    rate = acc / w.span_s
    age = math.inf if inp.last_accept_ns is None else (cur.now_ns - inp.last_accept_ns) * 1e-9
    if inp.last_accept_ns is None:
        st.summary(STALE, "no valid sample received yet"
                   + (f" ({inp.rejected_total} rejected, last: {inp.last_reject})"
                      if inp.rejected_total else ""))
    elif age > config.input_timeout:
        st.summary(STALE, f"no valid sample for {age:.2f} s "
                   f"(input_timeout {config.input_timeout:g} s); holding the last value")
    elif rej and not acc:
        st.summary(ERROR, f"all {rej} samples rejected ({inp.last_reject})")
    elif rej:
        st.summary(WARN, f"{rej} samples rejected ({inp.last_reject})")
    elif not config.input_rate_min_hz <= rate <= config.input_rate_max_hz:
        st.summary(WARN, f"rate {rate:.1f} Hz outside "
                   f"[{config.input_rate_min_hz:g}, {config.input_rate_max_hz:g}] Hz")
    else:
        st.summary(OK, f"{rate:.1f} Hz")
    st.add("topic", inp.topic)
    st.add("rate [Hz]", rate)
    st.add("expected rate [Hz]", f"{config.input_rate_min_hz:g} .. {config.input_rate_max_hz:g}")
    st.add("age [s]", age if math.isfinite(age) else "never")
    st.add("received", inp.received)
    st.add("accepted", inp.accepted)
    st.add("rejected", inp.rejected_total)
    st.add("rejected in window", rej)
    for reason, n in sorted(inp.rejected.items()):
        st.add(f"rejected.{reason}", n)
    st.add("last_rejection", inp.last_reject or "none")
    st.add("queue_full_events", inp.queue_full)
    st.add("stamp_resyncs (clock jumped back)", inp.stamp_resyncs)
    held = inp.value if inp.value is not None else "none"
    if index == 0:
        st.add("pressure [Pa]", held)
        st.add("brake_force [N]", cur.force)
    else:
        st.add("wheel_speed [rad/s]", held)
        st.add("sliding_speed [m/s]", cur.speed)
    return st


def realtime_status(w, config):
    """Status "real-time": real-time factor, lag, overruns, tick and CPU figures."""
    prev, cur, start, span = w.prev, w.cur, w.start, w.span_s
    pe, ce = prev.engine, cur.engine
    pl, cl = prev.loop, cur.loop
    st = Status()
    rtf = (ce.integrated_s - pe.integrated_s) / span if not w.first else 1.0
    run_span = (ce.now_ns - start.engine.now_ns) * 1e-9
    rtf_run = (ce.integrated_s - start.engine.integrated_s) / run_span if run_span > 0 else 1.0
    lag = max(0.0, (ce.now_ns - ce.sim_ns) * 1e-9)     # both read at the same instant
    over = ce.overruns - pe.overruns
    ticks = cl.ticks - pl.ticks
    steps = ce.steps - pe.steps
    step_ns = (ce.step_wall_s - pe.step_wall_s) / steps * 1e9 if steps else 0.0
    cpu = (cl.cpu_s - pl.cpu_s) / max(1e-9, cl.mono_s - pl.mono_s) * 100.0
    if cl.silent_s > max(0.5, 20 * config.block_period):
        st.summary(ERROR, f"real-time loop not ticking for {cl.silent_s:.2f} s")
    elif over:
        st.summary(WARN, f"{over} overrun(s): fell behind by > max_lag {config.max_lag:g} s and "
                   "skipped ahead")
    elif cl.loop_errors:
        st.summary(WARN, f"{cl.loop_errors} loop error(s): {cl.last_loop_error}")
    elif lag > 0.5 * config.max_lag:
        st.summary(WARN, f"lagging {lag * 1e3:.1f} ms behind the clock")
    else:
        st.summary(OK, f"real-time factor {rtf:.3f}, lag {lag * 1e3:.2f} ms")
    st.add("realtime_factor", rtf)
    st.add("realtime_factor_since_start", rtf_run)
    st.add("since_start [s]", run_span)
    st.add("lag [ms]", lag * 1e3)
    st.add("overruns", ce.overruns)
    st.add("overruns in window", over)
    st.add("skipped [s]", ce.skipped_s)
    st.add("capped_ticks", ce.capped_ticks)
    st.add("clock_jumps", ce.clock_jumps)
    st.add("tick_rate [Hz]", ticks / span)
    st.add("tick_time_mean [us]", (cl.tick_wall_sum_s - pl.tick_wall_sum_s) / ticks * 1e6
           if ticks else 0.0)
    st.add("tick_time_max [us]", cl.tick_wall_max_s * 1e6)
    st.add("step_time [ns]", step_ns)
    st.add("dt [us]", ce.dt_s * 1e6)
    st.add("sample_rate [Hz]", ce.sample_rate_hz)
    st.add("process_cpu [% of one core]", cpu)
    st.add("vibration_rate [Hz]", (ce.states_emitted - pe.states_emitted) / span)
    st.add("risk_rate [Hz]", (ce.risks_emitted - pe.risks_emitted) / span)
    st.add("loop_errors", cl.loop_errors)
    st.add("parameter_changes accepted", cl.param_accepted)
    st.add("parameter_changes rejected", cl.param_rejected)
    st.add("last_parameter_rejection", cl.param_last_reject or "none")
    return st


def integrator_status(w):
    """Status "integrator": finiteness, divergences, the state and the Ydot summary
    (of the modes' sum), and with a bank each mode's state, summary and step."""
    ce, pe = w.cur.engine, w.prev.engine
    st = Status()
    s = ce.state
    finite = all(math.isfinite(x) for x in s)
    div = ce.divergences - pe.divergences
    peak, rms, freq = ce.summary
    if not finite:
        st.summary(ERROR, "non-finite state")
    elif div:
        st.summary(ERROR, f"diverged {div} time(s), restarted from rest: {ce.last_divergence}")
    elif ce.nonfinite_skipped:
        st.summary(WARN, f"{ce.nonfinite_skipped} non-finite sample(s) not published")
    else:
        st.summary(OK, f"finite; |Ydot| peak {peak:.3g} m/s at {freq:.0f} Hz")
    st.add("finite", str(finite).lower())
    st.add("X [m]", s[0])
    st.add("Y [m]", s[1])
    st.add("Xdot [m/s]", s[2])
    st.add("Ydot [m/s]", s[3])
    st.add("Ydot_peak [m/s]", peak)
    st.add("Ydot_rms [m/s]", rms)
    st.add("dominant_freq [Hz]", freq)
    st.add("divergences", ce.divergences)
    st.add("steps", ce.steps)
    st.add("simulated_time [s]", ce.sim_time_s)
    if len(ce.mode_names) > 1:
        bad = [n for n, ms in zip(ce.mode_names, ce.mode_states)
               if not all(math.isfinite(x) for x in ms)]
        if bad:
            st.summary(ERROR, f"non-finite state of mode(s) {', '.join(bad)}")
        for n, ms, sm, dt in zip(ce.mode_names, ce.mode_states, ce.mode_summaries, ce.mode_dt_s):
            st.add(f"mode {n}", f"X {ms[0]:.4g} m, Y {ms[1]:.4g} m, Xdot {ms[2]:.4g} m/s, "
                   f"Ydot {ms[3]:.4g} m/s; |Ydot| peak {sm[0]:.4g} m/s at {sm[2]:.0f} Hz; "
                   f"dt {dt * 1e6:.4g} us")
    return st


def recorder_status(info, record_path):
    """Status "recorder" of a :class:`RecorderInfo` (``None``: never started)."""
    st = Status()
    if info is None or (not info.recording and not info.error):
        st.summary(OK, "not recording (record_path is empty)")
        return st
    if info.error:
        st.summary(ERROR, f"recording failed, simulation continues: {info.error}")
    else:
        st.summary(OK, f"recording to {info.path}")
    st.add("path", record_path)
    if info.recording:
        st.add("messages", info.messages)
        st.add("bytes", info.bytes)
        st.add("flush_period [s]", info.flush_period_s)
        st.add("compression", info.compression)
    return st


def lock_status(w):
    """Status "parameter lock": whether sets are refused, how many were and of which
    parameters (a WARN while refusals come in the window), and that the caller cannot be
    named (:data:`NO_CALLER`)."""
    cur = w.cur.loop.lock
    new = cur.refused if w.first else cur.refused - w.prev.loop.lock.refused
    st = Status()
    names = ", ".join(f"{n} x{k}" for n, k in cur.refused_by_name)
    if not cur.enabled:
        st.summary(OK, "not locked: any participant on the domain may set parameters "
                       "(lock_parameters is false)")
    elif not cur.active:
        st.summary(OK, "lock_parameters is true: parameters lock once the node is configured")
    elif new:
        st.summary(WARN, f"locked: {new} parameter set(s) refused ({names}); the caller is "
                         "unknown (no caller identity in rclpy)")
    else:
        st.summary(OK, f"locked: {cur.refused} parameter set(s) refused since start"
                   + (f" ({names})" if cur.refused else ""))
    st.add("lock_parameters", str(cur.enabled).lower())
    st.add("locked", str(cur.active).lower())
    st.add("unlocked_parameters", ", ".join(cur.unlocked) or "none")
    st.add("refused", cur.refused)
    st.add("refused in window", new)
    for name, k in cur.refused_by_name:
        st.add(f"refused.{name}", k)
    st.add("last_refused", cur.last_refused or "none")
    st.add("caller", NO_CALLER)
    return st


def microphone_status(cur, prev, now_ns, config):
    """Status "microphone": stream health and calibration.

    Parameters
    ----------
    cur, prev : MicrophoneStats
        Now and at the previous report (the window's deltas).
    now_ns : int
        Node clock [ns].
    config : NodeConfig
    """
    st = Status()
    age = math.inf if cur.last_chunk_ns is None else (now_ns - cur.last_chunk_ns) * 1e-9
    dropped, late = cur.dropped - prev.dropped, cur.late - prev.late
    clipped, bad = cur.clipped - prev.clipped, cur.bad - prev.bad
    info = cur.info
    if cur.last_chunk_ns is None:
        st.summary(STALE, f"no audio on {cur.topic} yet")
    elif age > config.input_timeout:
        st.summary(STALE, f"no audio for {age:.2f} s (input_timeout {config.input_timeout:g} s): "
                   "the stream stopped")
    elif cur.format_error:
        st.summary(ERROR, cur.format_error)
    elif bad:
        st.summary(ERROR, f"{bad} chunks could not be decoded as {info['sample_format']}")
    else:
        st.summary(OK, f"{info['sample_rate']} Hz {info['sample_format']} x{info['channels']}, "
                   f"channel {config.mic_channel}; last frame {finite_or(cur.last_level_dba):.1f} "
                   f"dB(A) at {finite_or(cur.last_freq_hz):.0f} Hz")
        if cur.rate_warning:
            st.merge(WARN, cur.rate_warning)
        if not cur.calibrated:
            st.merge(WARN, "uncalibrated: levels assume 1 Pa per full scale (set "
                     "mic_pa_per_full_scale; brake-squeal mic-calibrate derives it)")
        if dropped or late:
            st.merge(WARN, f"{dropped} chunks dropped, {late} late in the window")
        if clipped:
            st.merge(WARN, f"{clipped} samples clipped in the window")
    st.add("topic", cur.topic)
    st.add("info_topic", cur.info_topic)
    for k in ("coding_format", "sample_format", "sample_rate", "channels"):
        st.add(k, "none" if info is None else info[k])
    st.add("channel", config.mic_channel)
    st.add("calibrated", cur.calibrated)
    st.add("pa_per_full_scale [Pa]", cur.pa_per_full_scale)
    st.add("age [s]", age if math.isfinite(age) else "never")
    for k in ("chunks", "samples", "dropped", "late", "bad", "clipped", "frames", "squeal_frames"):
        st.add(k, getattr(cur, k))
    st.add("last_level [dB(A)]", finite_or(cur.last_level_dba))
    st.add("last_peak_freq [Hz]", finite_or(cur.last_freq_hz))
    return st


def temperature_status(track, now_ns, config, mu_s):
    """Status "input <temperature topic>": the brake temperature and the ``mu_s`` it sets.

    Parameters
    ----------
    track : TemperatureInput
    now_ns : int
    config : NodeConfig
    mu_s : float
        The ``mu_s`` in force [-].
    """
    st = Status()
    age = track.age_s(now_ns)
    t = track.temperature_c(config)
    flat = config.temperature_table.flat
    if track.last_accept_ns is None:
        st.summary(OK, f"no sample: temperature_c {config.temperature_c:g} degC"
                   + (" (no mu_s table: mu_s constant)" if flat else f", mu_s {mu_s:.4g}"))
        if track.rejected_total:
            st.merge(WARN, f"{track.rejected_total} samples rejected ({track.last_reject})")
    elif age > config.temperature_timeout:
        st.summary(WARN, f"STALE: no sample for {age:.1f} s (temperature_timeout "
                   f"{config.temperature_timeout:g} s); holding {t:g} degC")
    else:
        st.summary(OK, f"{t:.1f} degC, mu_s {mu_s:.4g}" + (" (no table)" if flat else ""))
    st.add("topic", track.topic)
    st.add("temperature [degC]", t)
    st.add("source", "topic" if track.last_accept_ns is not None else "temperature_c parameter")
    st.add("mu_s [-]", mu_s)
    st.add("age [s]", age if math.isfinite(age) else "never")
    st.add("received", track.received)
    st.add("accepted", track.accepted)
    st.add("rejected", track.rejected_total)
    return st


def agreement_status(card, mic_fresh):
    """Status "prediction vs measurement": the running counts per application.

    Parameters
    ----------
    card : LiveScorecard
    mic_fresh : bool
        The microphone is delivering frames.
    """
    st = Status()
    c = card.counts
    n = card.scored
    if not n:
        st.summary(OK, "no application scored yet" + ("" if mic_fresh else " (no microphone)"))
    else:
        st.summary(OK, f"{card.agreement_percent:.0f} % agree over {n} applications: "
                   f"{c['hit']} hit, {c['miss']} miss, {c['false_alarm']} false alarm, "
                   f"{c['silent']} silent")
        if c["miss"] or c["false_alarm"]:
            st.merge(WARN, "the model and the rig disagree")
    last = card.last
    for k in ("hit", "miss", "false_alarm", "silent", "unmeasured"):
        st.add(k, c[k])
    st.add("agreement [%]", finite_or(card.agreement_percent, -1.0) if n else "none")
    st.add("blips (not scored)", card.blips)
    st.add("in application", card.current is not None)
    if last is not None:
        st.add("last.index", last.index)
        st.add("last.outcome", last.outcome)
        st.add("last.predicted_s", last.predicted_s)
        st.add("last.measured_s", last.measured_s)
        st.add("last.measured_level [dB(A)]", finite_or(last.measured_level_dba))
        st.add("last.measured_freq [Hz]", finite_or(last.measured_freq_hz))
        st.add("last.measured_mode", last.measured_mode or "none")
        st.add("last.predicted_freq [Hz]", finite_or(last.predicted_freq_hz))
    return st
