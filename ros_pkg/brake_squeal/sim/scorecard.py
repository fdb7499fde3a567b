"""Predicted against measured, live: the node's scorecard per brake application, no ROS.

Owns: :class:`PredictionTrack` (the node's recent risk reports, and the one in force at a
stamp: what a measured frame is compared with), :class:`LiveApplication` (one application
while it runs and after) and :class:`LiveScorecard` (applications segmented by pressure
on/off from the risk reports, the predicted and measured squeal time of each, its outcome
and the running confusion counts the "prediction vs measurement" diagnostics show).
May import: the core (``agreement``, ``noise_report``), ``sim.messages``; no ROS, no MCAP.

The rules are those of ``analyze --measured`` where the node can follow them live: the
brake is on while the pressure (``brake_force / force_per_pascal`` of the reports) is at
or above :data:`~brake_squeal.noise_report.PRESSURE_FLOOR_PA`; an application shorter than
:data:`~brake_squeal.noise_report.MIN_BLIP_S` is a blip and not scored; it squeals
(predicted) when the node's flag was raised for ``min_squeal_s`` within it, and (measured)
when the microphone's frames were at or above the threshold for ``min_squeal_s`` (one hop
per squealing frame); the outcome comes from :func:`brake_squeal.agreement.outcome`. An
application is scored once the microphone's frames have passed its end (they arrive
about a frame late), or, with the microphone silent, ``UNMEASURED_AFTER_S`` after its end:
it is then counted ``unmeasured``. Offline, the recording's whole pressure trace is known,
so ``analyze --measured`` uses the adaptive on-threshold of ``bag.applications``; live
there is only the floor.
"""

import bisect
import math
from collections import deque
from dataclasses import dataclass, field

from brake_squeal.agreement import OUTCOMES, agreement_percent, match_mode, outcome
from brake_squeal.noise_report import MIN_BLIP_S, PRESSURE_FLOOR_PA

__all__ = ["PredictionTrack", "LiveApplication", "LiveScorecard", "UNMEASURED_AFTER_S"]

#: An application the microphone has not covered this long after its end is unmeasured [s].
UNMEASURED_AFTER_S = 2.0
#: Reports kept for the look-up by stamp [s].
_KEEP_S = 10.0


class PredictionTrack:
    """The node's recent risk reports in stamp order; :meth:`at` the one in force at a stamp."""

    def __init__(self):
        self._stamps, self._reports = [], []

    def push(self, report):
        """Append a RiskReport (stamps non-decreasing; an older one restarts the track)."""
        if self._stamps and report.stamp_ns < self._stamps[-1]:
            self._stamps, self._reports = [], []
        self._stamps.append(report.stamp_ns)
        self._reports.append(report)
        if len(self._stamps) > 64 and self._stamps[0] < report.stamp_ns - _KEEP_S * 1e9:
            k = bisect.bisect_left(self._stamps, report.stamp_ns - _KEEP_S * 1e9)
            del self._stamps[:k], self._reports[:k]

    def at(self, stamp_ns):
        """RiskReport in force at ``stamp_ns`` [ns] (the last at or before it), or None."""
        k = bisect.bisect_right(self._stamps, stamp_ns)
        return self._reports[k - 1] if k else None


@dataclass
class LiveApplication:
    """One application as the node saw it.

    Attributes
    ----------
    index : int
        0-based, in the order of the run.
    start_ns, end_ns : int
        Brake on and off on the node clock [ns] (``end_ns`` None while on).
    pressure_pa, speed_mps : float
        At the start.
    predicted_s, measured_s : float
        Time the node's flag / the microphone's frames were at squeal [s].
    predicted_freq_hz, measured_freq_hz, measured_level_dba : float
        The node's squeal frequency while flagged (last), the loudest measured frame's
        peak frequency and level (NaN: none).
    measured_mode : str
        The bank mode the loudest measured peak matched ("" none).
    frames : int
        Measured frames within the application.
    outcome : str
        ``hit``, ``miss``, ``false_alarm``, ``silent`` or ``unmeasured`` once scored, else "".
    """

    index: int
    start_ns: int
    pressure_pa: float
    speed_mps: float
    end_ns: int = None
    predicted_s: float = 0.0
    measured_s: float = 0.0
    predicted_freq_hz: float = math.nan
    measured_freq_hz: float = math.nan
    measured_level_dba: float = -math.inf
    measured_mode: str = ""
    frames: int = 0
    outcome: str = ""


@dataclass
class LiveScorecard:
    """The running scorecard (see the module docstring).

    Feed it every risk report (:meth:`on_report`, in stamp order) and every measured frame
    (:meth:`on_frame`); :meth:`expire` scores what the microphone will not cover.
    """

    counts: dict = field(default_factory=lambda: {k: 0 for k in (*OUTCOMES, "unmeasured")})
    last: LiveApplication = None
    current: LiveApplication = None
    pending: deque = field(default_factory=deque)
    applications: int = 0
    blips: int = 0
    _prev: object = None

    def on_report(self, report, config):
        """Take one RiskReport (after the previous one): brake on/off, predicted squeal time."""
        prev, self._prev = self._prev, report
        fpp = config.force_per_pascal
        pressure = report.brake_force / fpp if fpp > 0.0 else 0.0
        cur = self.current
        if cur is not None and prev is not None and prev.squeal:
            cur.predicted_s += max(0.0, (report.stamp_ns - prev.stamp_ns) * 1e-9)
            if prev.squeal_freq_hz > 0.0:
                cur.predicted_freq_hz = prev.squeal_freq_hz
        on = pressure >= PRESSURE_FLOOR_PA
        if on and cur is None:
            self.current = LiveApplication(self.applications, report.stamp_ns, pressure,
                                           abs(report.sliding_speed))
            self.applications += 1
        elif not on and cur is not None:
            cur.end_ns = report.stamp_ns
            self.current = None
            if (cur.end_ns - cur.start_ns) * 1e-9 < MIN_BLIP_S:
                self.blips += 1
            else:
                self.pending.append(cur)

    def on_frame(self, stamp_ns, frame, hop_s, mode_names=(), mode_freqs_hz=(),
                 tolerance_pct=3.0, min_squeal_s=0.05):
        """Take one measured frame ending at ``stamp_ns`` [ns]; score the applications the
        frames have passed."""
        target = None
        for app in (*self.pending, self.current):
            if app is not None and app.start_ns <= stamp_ns and (app.end_ns is None
                                                                 or stamp_ns <= app.end_ns):
                target = app
                break
        if target is not None:
            target.frames += 1
            if frame.squeal:
                target.measured_s += hop_s
            if frame.level_dba > target.measured_level_dba:
                target.measured_level_dba = float(frame.level_dba)
                target.measured_freq_hz = float(frame.peak_freq_hz)
                target.measured_mode = match_mode(frame.peak_freq_hz, mode_names, mode_freqs_hz,
                                                  tolerance_pct)
        while self.pending and self.pending[0].end_ns <= stamp_ns:
            self._score(self.pending.popleft(), min_squeal_s)

    def expire(self, now_ns, min_squeal_s=0.05):
        """Score as ``unmeasured`` the applications that ended ``UNMEASURED_AFTER_S`` ago
        without the frames having passed their end."""
        while self.pending and now_ns - self.pending[0].end_ns > UNMEASURED_AFTER_S * 1e9:
            app = self.pending.popleft()
            if app.frames:
                self._score(app, min_squeal_s)
            else:
                app.outcome = "unmeasured"
                self.counts["unmeasured"] += 1
                self.last = app

    def _score(self, app, min_squeal_s):
        app.outcome = outcome(app.predicted_s >= min_squeal_s, app.measured_s >= min_squeal_s)
        self.counts[app.outcome] += 1
        self.last = app

    @property
    def scored(self):
        """int: applications with an outcome other than ``unmeasured``."""
        return sum(self.counts[k] for k in OUTCOMES)

    @property
    def agreement_percent(self):
        """float: hits and silent applications over the scored ones [%] (NaN: none)."""
        pct = agreement_percent(self.counts)
        return math.nan if pct is None else pct
