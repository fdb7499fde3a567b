"""A recorded rig run cut into brake applications: the noise matrix from what the node flagged.

Owns: the segmentation of a recording into applications (brake on/off from the
pressure), the measured values of each (pressure, start and end speed, kind),
the node's verdict over each (squeal flag time, frequency, peak Y', per mode),
the matching of the segments to a schedule's applications and the matrix
records of ``brake-squeal analyze --matrix``.
May import: the core (``noise_report``: the record format, ``MIN_SQUEAL_S``, the brake-on rule's
``PRESSURE_FLOOR_PA`` and ``MIN_BLIP_S``, ``level_db``);
it reads a :class:`~brake_squeal.bag.report.RunData` and a schedule's applications
(:class:`~brake_squeal.schedule.Application`) handed to it; never rclpy, ``cli`` or ``ros``.

The rules (README "The matrix from a rig"):

* **brake on** while the pressure is above the on-threshold: 5 % of the median
  of the samples above :data:`PRESSURE_FLOOR_PA` (1e4 Pa = 0.1 bar), and never
  below that floor (so sensor noise and a residual pressure at release are
  "off", and an application at 1/20 of the median pressure is still "on");
  ``threshold_pa`` fixes it instead. Releases shorter than :data:`MIN_BLIP_S`
  (pressure dropouts) are bridged, then applications shorter than it (blips)
  dropped.
* **an application** runs from its first on-sample to the first off-sample
  after it. Its pressure is the mean of its on-samples; its start and end speed
  come from the wheel speed (x ``pad_radius``), each a straight line fitted to
  the edge window (10 % of the application, at most 0.2 s) and evaluated at
  the edge, so noise averages out and a ramp is not biased; ``kind`` is
  ``drag`` when they differ by at most :data:`DRAG_TOLERANCE_M_S` + 5 % of
  the faster, else ``decel``.
* **squeal** is the node's flag (``SquealRisk.squeal``, each message held until
  the next) on for at least ``MIN_SQUEAL_S`` in total within the application;
  ``squeal_s`` that total; ``freq_hz`` the median ``VibrationState``
  ``dominant_freq_hz`` while flagged (``SquealRisk.squeal_freq_hz`` if no
  vibration was recorded), None without squeal; ``peak_y_dot`` the largest
  ``VibrationState.y_dot_peak`` within the application; per mode the same from
  the per-mode arrays.
* **with a schedule** the segments are aligned to the schedule's applications
  in order (an alignment that may skip: a schedule application with no segment
  is *missing*, a segment with no application *extra*; matched pairs whose
  measured values differ from the schedule's are listed as *deviations*) and
  labelled with the schedule's section, index, speeds, pressure and
  temperature; without one they are labelled from the measured values
  (section ``recorded``, temperature NaN: a recording has no temperature).
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from brake_squeal.noise_report import MIN_BLIP_S, MIN_SQUEAL_S, PRESSURE_FLOOR_PA, level_db

__all__ = ["PRESSURE_FLOOR_PA", "ON_FRACTION", "MIN_BLIP_S", "DRAG_TOLERANCE_M_S", "RECORDED_SECTION",
           "Segment", "Matching", "on_threshold", "time_sorted", "find_segments", "node_verdict",
           "match_schedule", "describe_application", "rig_results"]

#: The on-threshold is this fraction of the median pressure above the floor.
ON_FRACTION = 0.05
#: An application is a drag if its speed changes by at most this + 5 % of the faster [m/s].
DRAG_TOLERANCE_M_S = 0.1
_DRAG_RELATIVE = 0.05
#: Edge window of the start and end speed fits: this fraction of the application, at most 0.2 s.
_EDGE_FRACTION, _EDGE_MAX_S = 0.1, 0.2
#: The section label of applications found without a schedule.
RECORDED_SECTION = "recorded"
#: Alignment costs: skipping an application or a segment; a pair costs its relative misfit.
_SKIP_COST = 1.0
#: Alignment band: |segment - application position| up to the count difference + this.
_BAND_MIN, _BAND_FRACTION = 50, 0.1
#: Deviation report: pressure off by more than 10 %, a speed by more than 0.2 m/s + 10 %, the
#: duration by more than 20 % + 0.1 s.
_DEV_PRESSURE, _DEV_SPEED_ABS, _DEV_SPEED_REL, _DEV_DUR_REL, _DEV_DUR_ABS = 0.10, 0.2, 0.10, 0.20, 0.1


@dataclass(frozen=True)
class Segment:
    """One brake application found in a recording.

    Attributes
    ----------
    index : int
        0-based over the recording.
    start_s, end_s : float
        First on-sample and first off-sample after it (the last sample if the
        recording ends braking) [s from the recording's first message].
    pressure : float
        Mean pressure of the on-samples [Pa].
    speed_from, speed_to : float
        Sliding speed at the start and the end [m/s] (NaN without wheel speed).
    kind : str
        ``drag`` or ``decel`` (measured).
    """

    index: int
    start_s: float
    end_s: float
    pressure: float
    speed_from: float
    speed_to: float
    kind: str

    @property
    def duration_s(self):
        return self.end_s - self.start_s

    def describe(self):
        """One line: times, kind, speeds, pressure."""
        speeds = (f"{self.speed_from:.2f} m/s" if self.kind == "drag"
                  else f"{self.speed_from:.2f} -> {self.speed_to:.2f} m/s")
        return (f"{self.start_s:.3f}-{self.end_s:.3f} s ({self.duration_s:.2f} s): {self.kind} "
                f"{speeds} at {self.pressure / 1e6:.3f} MPa")

    def as_dict(self):
        return {"index": self.index, "start_s": self.start_s, "end_s": self.end_s,
                "duration_s": self.duration_s, "kind": self.kind, "speed": self.speed_from,
                "speed_to": self.speed_to, "pressure": self.pressure}


@dataclass
class Matching:
    """Segments aligned to a schedule's applications.

    Attributes
    ----------
    pairs : list of (Segment, Application)
        In schedule order.
    missing : list of Application
        Scheduled, not found in the recording.
    extra : list of Segment
        Found, matching no application.
    deviations : list of str
        Matched pairs whose measured values differ from the schedule's.
    """

    pairs: list = field(default_factory=list)
    missing: list = field(default_factory=list)
    extra: list = field(default_factory=list)
    deviations: list = field(default_factory=list)

    @property
    def ok(self):
        """True when every application has a segment and every segment an application."""
        return not self.missing and not self.extra


# ------------------------------------------------------------------ segmentation
def on_threshold(pressure, floor=PRESSURE_FLOOR_PA):
    """The brake-on pressure threshold of a recording [Pa] (see the module docstring).

    Parameters
    ----------
    pressure : ndarray
        Pressure samples [Pa].
    floor : float
        Lowest threshold [Pa].
    """
    p = np.asarray(pressure, dtype=float)
    on = p[np.isfinite(p) & (p > floor)]
    return float(max(floor, ON_FRACTION * np.median(on))) if on.size else float(floor)


def _runs(on):
    """``[a, b)`` index ranges where ``on`` holds."""
    if not on.size:
        return []
    edges = np.flatnonzero(np.diff(on.astype(np.int8)) != 0) + 1
    bounds = np.concatenate([[0], edges, [on.size]])
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if on[a]]


def _edge_speed(t, v, a, b, at_start, edge=None):
    """Sliding speed at the start (``at_start``) or end of [a, b] from a line fitted to the
    edge window, evaluated at ``edge`` (default a or b); NaN without wheel samples.
    ``t`` sorted."""
    if not t.size:
        return math.nan
    w = min(_EDGE_MAX_S, _EDGE_FRACTION * (b - a))
    if edge is None:
        edge = a if at_start else b
    lo, hi = (a, a + w) if at_start else (b - w, b)
    i0, i1 = np.searchsorted(t, lo, "left"), np.searchsorted(t, hi, "right")
    tt, vv = t[i0:i1], v[i0:i1]
    ok = np.isfinite(vv)
    if ok.sum() >= 3 and np.ptp(tt[ok]) > 0:
        _slope, icpt = np.polyfit(tt[ok] - edge, vv[ok], 1)
        return float(icpt)
    k = int(np.searchsorted(t, edge))              # too few samples: the nearest ones
    tt, vv = t[max(k - 2, 0):k + 2], v[max(k - 2, 0):k + 2]
    ok = np.isfinite(vv)
    return float(np.interp(edge, tt[ok], vv[ok])) if ok.any() else math.nan


def _kind(v_from, v_to):
    if not (math.isfinite(v_from) and math.isfinite(v_to)):
        return "drag"
    tol = DRAG_TOLERANCE_M_S + _DRAG_RELATIVE * max(abs(v_from), abs(v_to))
    return "drag" if abs(v_to - v_from) <= tol else "decel"


def time_sorted(run):
    """``run`` with every series in log-time order (a copy only if one is not)."""
    def order(t):
        return None if t.size < 2 or bool(np.all(np.diff(t) >= 0)) else np.argsort(t, kind="stable")
    changes = {}
    for name in ("pressure", "wheel"):
        arr = getattr(run, name)
        o = order(arr[:, 0]) if arr.size else None
        if o is not None:
            changes[name] = arr[o]
    for series, per_mode in (("risk", "risk_modes"), ("vibration", "vibration_modes")):
        o = order(getattr(run, series)["t"])
        if o is not None:
            changes[series] = {k: v[o] for k, v in getattr(run, series).items()}
            changes[per_mode] = {n: {k: v[o] for k, v in d.items()}
                                 for n, d in getattr(run, per_mode).items()}
    return dataclasses.replace(run, **changes) if changes else run


def find_segments(run, threshold_pa=None, min_blip_s=MIN_BLIP_S):
    """The brake applications of a recorded run.

    Parameters
    ----------
    run : brake_squeal.bag.report.RunData
    threshold_pa : float, optional
        Brake-on threshold [Pa] (default: :func:`on_threshold` of the run).
    min_blip_s : float
        Shorter releases are bridged, then shorter applications dropped [s].

    Returns
    -------
    segments : list of Segment
    threshold : float
        The threshold used [Pa].
    """
    run = time_sorted(run)
    tp, pa = (run.pressure[:, 0], run.pressure[:, 1]) if run.pressure.size else (np.zeros(0),) * 2
    thr = on_threshold(pa) if threshold_pa is None else float(threshold_pa)
    on = np.isfinite(pa) & (pa > thr)
    runs = _runs(on)
    n = tp.size

    def t_end(b):
        return tp[b] if b < n else tp[-1]
    merged = []
    for a, b in runs:                         # bridge dropouts (first off-sample -> next on-sample)
        if merged and tp[a] - t_end(merged[-1][1]) < min_blip_s:
            merged[-1] = (merged[-1][0], b)
        else:
            merged.append((a, b))
    merged = [(a, b) for a, b in merged if t_end(b) - tp[a] >= min_blip_s]
    tw = run.wheel[:, 0] if run.wheel.size else np.zeros(0)
    vw = run.wheel[:, 1] * run.pad_radius if run.wheel.size else np.zeros(0)
    segments = []
    for a, b in merged:
        start, end, last_on = float(tp[a]), float(t_end(b)), float(tp[b - 1])
        sel = on[a:b]
        v_from = _edge_speed(tw, vw, start, last_on, True)
        v_to = _edge_speed(tw, vw, start, last_on, False, edge=end)      # at the release
        segments.append(Segment(len(segments), start, end, float(np.mean(pa[a:b][sel])),
                                v_from, v_to, _kind(v_from, v_to)))
    return segments, thr


# ------------------------------------------------------------------ the node's verdict
def _held_overlap(t_msg, flag, a, b, t_stop):
    """Time [s] in [a, b] that a message-held flag (message k holds until message k+1, the
    last until ``t_stop``) is on. ``t_msg`` sorted."""
    n = t_msg.size
    k0 = max(int(np.searchsorted(t_msg, a, "right")) - 1, 0)      # the message holding at a
    k1 = int(np.searchsorted(t_msg, b, "left"))                    # messages before b
    if k1 <= k0:
        return 0.0
    ends = t_msg[k0 + 1:k1 + 1]
    if k1 == n:
        ends = np.append(ends, max(t_stop, t_msg[-1]))
    lo, hi = np.maximum(t_msg[k0:k1], a), np.minimum(ends, b)
    return float(np.sum(np.where(flag[k0:k1], np.clip(hi - lo, 0.0, None), 0.0)))


def _held_at(t_msg, flag, t):
    """The message-held flag at times ``t`` (off before the first message)."""
    if not t_msg.size:
        return np.zeros(np.shape(t), dtype=bool)
    k = np.searchsorted(t_msg, t, side="right") - 1
    return np.where(k >= 0, flag[np.clip(k, 0, None)], False)


def _median_pos(a):
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a) & (a > 0)]
    return float(np.median(a)) if a.size else None


def _max_finite(a):
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else None


def _verdict(t_risk, flag, risk_freq, t_vib, vib_freq, vib_peak, a, b, t_stop, min_squeal_s):
    """squeal, squeal_s, freq_hz, peak_y_dot of one flag over [a, b]."""
    squeal_s = _held_overlap(t_risk, flag, a, b, t_stop)
    squeal = squeal_s >= min_squeal_s
    v0, v1 = np.searchsorted(t_vib, a, "left"), np.searchsorted(t_vib, b, "left")
    freq = None
    if squeal:
        flagged = _held_at(t_risk, flag, t_vib[v0:v1])
        freq = _median_pos(vib_freq[v0:v1][flagged]) if vib_freq is not None else None
        if freq is None and risk_freq is not None:
            r0, r1 = np.searchsorted(t_risk, a, "left"), np.searchsorted(t_risk, b, "left")
            freq = _median_pos(risk_freq[r0:r1][flag[r0:r1]])
    peak = _max_finite(vib_peak[v0:v1]) if vib_peak is not None else None
    return {"squeal": bool(squeal), "squeal_s": squeal_s, "freq_hz": freq, "peak_y_dot": peak}


def node_verdict(run, segment, min_squeal_s):
    """What the node flagged over one application.

    Parameters
    ----------
    run : brake_squeal.bag.report.RunData
        Its series in log-time order (as a recording written in log-time order
        loads; :func:`rig_results` sorts them if not).
    segment : Segment
    min_squeal_s : float
        Flag time that counts as squeal [s] (the matrix's ``MIN_SQUEAL_S``).

    Returns
    -------
    dict
        ``squeal`` (bool), ``squeal_s`` [s], ``freq_hz`` [Hz] (None without
        squeal), ``peak_y_dot`` [m/s] (None without vibration messages), and
        ``modes``: one dict per mode (bank order) with ``name`` and the same
        four values from the per-mode arrays.
    """
    r, v = run.risk, run.vibration
    t_r, t_v = r["t"], v["t"]
    a, b, stop = segment.start_s, segment.end_s, run.duration_s
    out = _verdict(t_r, r["squeal"] > 0.5, r["squeal_freq_hz"], t_v, v["dominant_freq_hz"],
                   v["y_dot_peak"], a, b, stop, min_squeal_s)
    modes = []
    for name in run.mode_names:
        rm, vm = run.risk_modes.get(name, {}), run.vibration_modes.get(name, {})
        flag = rm.get("squeal", np.zeros(t_r.size)) > 0.5
        modes.append({"name": name, **_verdict(t_r, flag, rm.get("freq_hz"), t_v,
                                                vm.get("dominant_freq_hz"), vm.get("y_dot_peak"),
                                                a, b, stop, min_squeal_s)})
    out["modes"] = modes
    return out


# ------------------------------------------------------------------ the schedule
def _app_speeds(app):
    vf = float(app.speed_from)
    return vf, (vf if app.kind == "drag" else float(app.speed_to))


def _misfits(segments, applications, thr):
    """Relative misfit of every segment (rows) to every application (columns); 0: identical.

    The sum of the pressure difference relative to the scheduled pressure (at least the
    on-threshold), the start and end speed differences relative to the faster scheduled one
    (at least 0.5 m/s; 0.5 each without wheel speed) and half the duration difference
    relative to the scheduled duration.
    """
    def cols(rows):
        return (np.array(rows, dtype=float).reshape(-1, 4).T)
    sp, sf, st, sd = cols([(s.pressure, s.speed_from, s.speed_to, s.duration_s) for s in segments])
    ap, af, at, ad = cols([(a.pressure, *_app_speeds(a), a.duration) for a in applications])
    scale_v = np.maximum(np.maximum(np.abs(af), np.abs(at)), 0.5)[None, :]
    dv = sum(np.where(np.isfinite(meas)[:, None], np.abs(meas[:, None] - want[None, :]) / scale_v, 0.5)
             for meas, want in ((sf, af), (st, at)))
    dp = np.abs(sp[:, None] - ap[None, :]) / np.maximum(ap, thr)[None, :]
    dd = np.abs(sd[:, None] - ad[None, :]) / np.maximum(ad, MIN_BLIP_S)[None, :]
    return dp + dv + 0.5 * dd


def describe_application(app):
    """One line: index, section, kind, speeds, pressure, duration."""
    vf, vt = _app_speeds(app)
    speeds = f"{vf:.2f} m/s" if app.kind == "drag" else f"{vf:.2f} -> {vt:.2f} m/s"
    return (f"application {app.index} (section {app.section}): {app.kind} {speeds} at "
            f"{app.pressure / 1e6:.3f} MPa for {app.duration:g} s")


def _deviation(seg, app):
    vf, vt = _app_speeds(app)
    bad = []
    if abs(seg.pressure - app.pressure) > _DEV_PRESSURE * max(app.pressure, PRESSURE_FLOOR_PA):
        bad.append(f"pressure {seg.pressure / 1e6:.3f} MPa, scheduled {app.pressure / 1e6:.3f}")
    for what, meas, want in (("start speed", seg.speed_from, vf), ("end speed", seg.speed_to, vt)):
        if math.isfinite(meas) and abs(meas - want) > _DEV_SPEED_ABS + _DEV_SPEED_REL * abs(want):
            bad.append(f"{what} {meas:.2f} m/s, scheduled {want:.2f}")
    if abs(seg.duration_s - app.duration) > _DEV_DUR_ABS + _DEV_DUR_REL * app.duration:
        bad.append(f"duration {seg.duration_s:.2f} s, scheduled {app.duration:g}")
    if seg.kind != app.kind:
        bad.append(f"measured a {seg.kind}, scheduled a {app.kind}")
    return f"application {app.index} (section {app.section}): " + "; ".join(bad) if bad else None


def match_schedule(segments, applications, threshold_pa=PRESSURE_FLOOR_PA):
    """Align the recording's segments to the schedule's applications, in order.

    An edit-distance alignment: a pair costs the relative misfit of its
    pressure, speeds and duration, skipping a segment or an application costs
    1, so with the same count and plausible values it is the one-to-one pairing
    in order, and an application the rig skipped (or a blip it added) shows as
    missing (extra) instead of shifting every label after it.

    Parameters
    ----------
    segments : list of Segment
    applications : list of brake_squeal.schedule.Application
    threshold_pa : float
        The on-threshold (scales the pressure misfit of low pressures).

    Returns
    -------
    Matching
    """
    n, m = len(segments), len(applications)
    fit = _misfits(segments, applications, threshold_pa)
    # cost[i, j]: best alignment of the first i segments to the first j applications, within a
    # band around the diagonal (wide enough for any count difference and some more)
    band = abs(n - m) + max(_BAND_MIN, int(_BAND_FRACTION * max(n, m)))
    cost = np.full((n + 1, m + 1), np.inf)
    cost[:, 0] = np.arange(n + 1) * _SKIP_COST
    cost[0, :] = np.arange(m + 1) * _SKIP_COST
    for i in range(1, n + 1):
        for j in range(max(1, i - band), min(m, i + band) + 1):
            cost[i, j] = min(cost[i - 1, j - 1] + fit[i - 1, j - 1],
                             cost[i - 1, j] + _SKIP_COST, cost[i, j - 1] + _SKIP_COST)
    out = Matching()
    i, j = n, m
    while i or j:
        if i and j and math.isclose(cost[i, j], cost[i - 1, j - 1] + fit[i - 1, j - 1]):
            out.pairs.append((segments[i - 1], applications[j - 1]))
            i, j = i - 1, j - 1
        elif i and math.isclose(cost[i, j], cost[i - 1, j] + _SKIP_COST):
            out.extra.append(segments[i - 1])
            i -= 1
        else:
            out.missing.append(applications[j - 1])
            j -= 1
    for part in (out.pairs, out.extra, out.missing):
        part.reverse()
    out.deviations = [d for d in (_deviation(s, a) for s, a in out.pairs) if d]
    return out


# ------------------------------------------------------------------ the records
def _record(label, verdict, segment):
    """A matrix record: the label, the node's verdict, and the rig's times and measured values."""
    peak = verdict["peak_y_dot"]
    measured = {k: v for k, v in segment.as_dict().items() if k not in ("index", "start_s", "end_s")}
    return {**label, "squeal": verdict["squeal"], "squeal_s": verdict["squeal_s"],
            "freq_hz": verdict["freq_hz"], "peak_y_dot": peak,
            "level_db": None if peak is None else level_db(peak), "modes": verdict["modes"],
            "start_s": segment.start_s, "end_s": segment.end_s, "measured": measured}


def _schedule_label(app):
    vf, vt = _app_speeds(app)
    return {"section": app.section, "index": int(app.index), "kind": app.kind, "speed": vf,
            "speed_to": vt, "pressure": float(app.pressure), "temperature": float(app.temperature)}


def _measured_label(seg):
    vt = seg.speed_from if seg.kind == "drag" else seg.speed_to
    return {"section": RECORDED_SECTION, "index": seg.index, "kind": seg.kind,
            "speed": round(seg.speed_from, 2), "speed_to": round(vt, 2),
            "pressure": round(seg.pressure, -3), "temperature": math.nan}


def rig_results(run, applications=None, threshold_pa=None, min_squeal_s=MIN_SQUEAL_S):
    """Matrix records of a recorded run (see the module docstring).

    Parameters
    ----------
    run : brake_squeal.bag.report.RunData
    applications : list of brake_squeal.schedule.Application, optional
        The schedule the run played (labels, and the mismatch report).
    threshold_pa : float, optional
        Brake-on threshold [Pa] (default: from the run).
    min_squeal_s : float
        Flag time that counts as squeal [s] (default the matrix's ``MIN_SQUEAL_S``).

    Returns
    -------
    results : list of dict
        One matrix record per application found (schedule order): ``section,
        index, kind, speed, speed_to, pressure, temperature, squeal, squeal_s,
        freq_hz, peak_y_dot, level_db, modes``, and the rig's own ``start_s``,
        ``end_s`` and ``measured`` (``duration_s, kind, speed, speed_to,
        pressure``).
    rig : dict
        ``segments`` (count), ``on_threshold_pa``, ``pad_radius``, and with a
        schedule ``scheduled`` (count), ``missing`` (lines), ``extra`` (lines),
        ``deviations`` (lines), ``matched`` (bool: nothing missing or extra).
    """
    run = time_sorted(run)
    segments, thr = find_segments(run, threshold_pa)
    rig = {"segments": len(segments), "on_threshold_pa": thr, "pad_radius": run.pad_radius}
    if applications is None:
        results = [_record(_measured_label(s), node_verdict(run, s, min_squeal_s), s)
                   for s in segments]
        return results, rig
    applications = list(applications)
    mt = match_schedule(segments, applications, thr)
    results = [_record(_schedule_label(a), node_verdict(run, s, min_squeal_s), s)
               for s, a in mt.pairs]
    rig.update({"scheduled": len(applications), "matched": mt.ok,
                "missing": [describe_application(a) for a in mt.missing],
                "extra": [f"segment {s.index} at {s.describe()}" for s in mt.extra],
                "deviations": mt.deviations})
    return results, rig
