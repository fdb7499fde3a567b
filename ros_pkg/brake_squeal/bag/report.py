"""Offline analysis of a recorded run: squeal episodes, critical speed, input health.

Owns: the ``analyze`` report (episodes, critical speed, input gaps, plots).
May import: ``bag.reader``, ``plots`` (inside the plotting functions), ``sim.topics``; never rclpy.

Works on recordings made by the node, by ``brake-squeal record`` and by rosbag2
(same profile). Decoding is pure Python (no ROS needed).

A bank of modes: SquealRisk and VibrationState carry per-mode arrays
(``mode_names``, ``mode_squeal``, ... in bank order). The report keys them by mode
name over the whole timeline, so a bank that changes mid-recording still reads
(a mode's values are NaN, its flag off, where a message does not carry it).
Recordings made before the bank (no per-mode fields in the embedded schema, or
empty arrays) read as one mode named ``"mode"`` whose values are the scalars.
"""

import math
import re
from dataclasses import dataclass, field

import numpy as np

from brake_squeal.bag.reader import Bag, BagReadError
from brake_squeal.sim.topics import resolve

__all__ = ["TOPIC_PRESSURE", "TOPIC_WHEEL", "TOPIC_VIBRATION", "TOPIC_RISK", "TOPIC_SQUEAL",
           "TOPIC_DIAGNOSTICS", "SINGLE_MODE_NAME", "RunData", "load_run", "summarize", "plot_report"]

#: The node's topics in the root namespace, from the topic table.
(TOPIC_PRESSURE, TOPIC_WHEEL, TOPIC_VIBRATION, TOPIC_RISK, TOPIC_SQUEAL,
 TOPIC_DIAGNOSTICS) = (resolve(k) for k in ("pressure", "wheel", "vibration", "risk", "squeal",
                                            "diagnostics"))
#: The topics :func:`load_run` reads, by key, unless told other names.
_DEFAULT_NAMES = {"pressure": TOPIC_PRESSURE, "wheel": TOPIC_WHEEL, "vibration": TOPIC_VIBRATION,
                  "risk": TOPIC_RISK}
_DEFAULT_PAD_RADIUS_M = 0.1
#: Flag transitions below this sliding speed are the disc stopping, not a critical speed [m/s].
_STANDSTILL_M_S = 0.1
#: Name of the one mode of a recording without per-mode fields (as ``bank.SINGLE_MODE_NAME``).
SINGLE_MODE_NAME = "mode"


@dataclass
class RunData:
    """Time series of a recorded run (log times in s from the first message).

    Attributes
    ----------
    t0_ns : int
        Log time of the first message [ns].
    pressure : ndarray, shape (n, 2)
        (t [s], pressure [Pa]).
    wheel : ndarray, shape (n, 2)
        (t [s], wheel speed [rad/s]).
    vibration : dict of str to ndarray
        ``t`` [s] and the VibrationState fields.
    risk : dict of str to ndarray
        ``t`` [s] and the SquealRisk fields.
    counts : dict of str to int
        Messages per topic.
    pad_radius : float
        [m] from the recorded parameters (default 0.1).
    params : dict
        Recorded node parameters (metadata record), if any.
    damage : str or None
    mode_names : list of str
        The modes seen, in order of first appearance (bank order); ``["mode"]``
        for a recording without per-mode fields.
    risk_modes : dict of str to dict of str to ndarray
        Per mode name, over the risk timeline (``risk["t"]``): ``squeal``
        (0/1), ``level``, ``freq_hz``, ``max_real_part``, ``hopf_margin``,
        ``critical_speed``; NaN (flag 0) where a message does not carry the mode.
    vibration_modes : dict of str to dict of str to ndarray
        Per mode name, over the vibration timeline (``vibration["t"]``):
        ``y_dot``, ``y_dot_peak``, ``dominant_freq_hz`` (NaN where absent).
    """

    t0_ns: int
    pressure: np.ndarray
    wheel: np.ndarray
    vibration: dict
    risk: dict
    counts: dict
    duration_s: float
    pad_radius: float = _DEFAULT_PAD_RADIUS_M
    params: dict = field(default_factory=dict)
    damage: str = None
    mode_names: list = field(default_factory=list)
    risk_modes: dict = field(default_factory=dict)
    vibration_modes: dict = field(default_factory=dict)


_VIB_FIELDS = ("x", "y", "x_dot", "y_dot", "friction_coefficient", "sliding_speed", "brake_force",
               "y_dot_peak", "y_dot_rms", "dominant_freq_hz")
_RISK_FIELDS = ("squeal", "level", "max_real_part", "min_damping_ratio", "squeal_freq_hz",
                "hopf_margin", "speed_margin", "sliding_speed", "brake_force")


#: Per-mode SquealRisk arrays -> RunData.risk_modes keys, and the scalar an old recording gives.
_RISK_MODE_FIELDS = (("squeal", "mode_squeal", "squeal"), ("level", "mode_level", "level"),
                     ("freq_hz", "mode_freq_hz", "squeal_freq_hz"),
                     ("max_real_part", "mode_max_real_part", "max_real_part"),
                     ("hopf_margin", "mode_hopf_margin", "hopf_margin"),
                     ("critical_speed", "mode_critical_speed", None))
#: Per-mode VibrationState arrays -> RunData.vibration_modes keys, and their scalars.
_VIB_MODE_FIELDS = (("y_dot", "mode_y_dot", "y_dot"), ("y_dot_peak", "mode_y_dot_peak", "y_dot_peak"),
                    ("dominant_freq_hz", "mode_dominant_freq_hz", "dominant_freq_hz"))


def _param_mode_names(params):
    """Mode names from the recorded parameters (a list, or its ``str``: "['a', 'b']", "a, b")."""
    raw = params.get("mode_names")
    if raw is None:
        return []
    if isinstance(raw, str):
        raw = [t for t in re.split(r"[\s,\[\]'\"]+", raw) if t]
    try:
        return [str(n) for n in raw]
    except TypeError:
        return []


def _array(msg, name):
    """A per-mode array field as a list ([] when the message's schema lacks it)."""
    v = getattr(msg, name, None)
    if v is None or isinstance(v, (str, bytes)):
        return list(v) if isinstance(v, bytes) else []
    try:
        return list(v)
    except TypeError:
        return []


def _fallback_names(n):
    return [SINGLE_MODE_NAME] if n == 1 else [f"{SINGLE_MODE_NAME}{i}" for i in range(n)]


def _mode_values(msg, names, fields):
    """``{mode name: {key: value}}`` of one message; no per-mode arrays: one mode from the scalars."""
    arrays = {key: _array(msg, arr) for key, arr, _ in fields}
    n = max((len(a) for a in arrays.values()), default=0)
    if n == 0 or (names is not None and not names):
        return {SINGLE_MODE_NAME: {key: (getattr(msg, sc, math.nan) if sc else math.nan)
                                   for key, _, sc in fields}}
    names = list(names) if names else _fallback_names(n)
    if len(names) < n:                       # more entries than names: name the extra ones by index
        names += [f"{SINGLE_MODE_NAME}{i}" for i in range(len(names), n)]
    out = {}
    for i, name in enumerate(names):
        if name in out:                      # duplicate name in a damaged message: first wins
            continue
        out[name] = {key: (a[i] if i < len(a) else math.nan) for key, a in arrays.items()}
    return out


def _per_mode_arrays(rows, order, fields):
    """``{name: {key: ndarray}}`` over the rows (dicts of mode -> values); absent: NaN (flag 0)."""
    keys = [key for key, _, _ in fields]
    out = {}
    for name in order:
        cols = {k: np.full(len(rows), 0.0 if k == "squeal" else np.nan) for k in keys}
        for j, row in enumerate(rows):
            vals = row.get(name)
            if vals is None:
                continue
            for k, x in vals.items():
                if k not in cols:
                    continue
                try:
                    cols[k][j] = float(x)
                except (TypeError, ValueError):
                    pass
        out[name] = cols
    return out


def _wheel_speed(msg, joint):
    vel = list(msg.velocity)
    if not vel:
        return math.nan
    names = list(msg.name)
    if joint and joint in names:
        i = names.index(joint)
        return vel[i] if i < len(vel) else math.nan
    return vel[0]


def load_run(path, topics=None):
    """Decode the topics of a run into arrays.

    Parameters
    ----------
    path : str or os.PathLike
        MCAP file or bag directory.
    topics : mapping of str to str, optional
        The names of the run's ``pressure``, ``wheel``, ``vibration`` and ``risk``
        topics (keys of the topic table) where they are not the root namespace's
        (a namespaced or remapped recording); a key left out keeps its default.

    Returns
    -------
    RunData

    Raises
    ------
    BagReadError
        Unreadable recording, or none of the known topics.
    """
    bag = Bag(path)
    info = bag.info()
    names = {**_DEFAULT_NAMES, **(topics or {})}
    known = set(names.values()) | {TOPIC_SQUEAL, TOPIC_DIAGNOSTICS}
    if not any(t.name in known for t in info.topics):
        raise BagReadError(f"{path}: none of the brake_squeal topics ({', '.join(sorted(known))}) "
                           "is recorded" + (f"; {info.damage}" if info.damage else ""))
    params = info.metadata.get("brake_squeal_params", {})
    try:
        pad_radius = float(params.get("pad_radius", _DEFAULT_PAD_RADIUS_M))
    except ValueError:
        pad_radius = _DEFAULT_PAD_RADIUS_M
    joint = params.get("wheel_joint", "")
    t0 = info.start_ns or 0
    pres, wheel, vib, risk, risk_rows, vib_rows, order = _decode_topics(
        bag, t0, joint, _param_mode_names(params), names)
    return RunData(
        t0_ns=t0, pressure=np.array(pres, dtype=float).reshape(-1, 2),
        wheel=np.array(wheel, dtype=float).reshape(-1, 2),
        vibration={k: np.asarray(v, dtype=float) for k, v in vib.items()},
        risk={k: np.asarray(v, dtype=float) for k, v in risk.items()},
        counts={t.name: t.count for t in info.topics}, duration_s=info.duration_s,
        pad_radius=pad_radius, params=params, damage=info.damage, mode_names=list(order),
        risk_modes=_per_mode_arrays(risk_rows, order, _RISK_MODE_FIELDS),
        vibration_modes=_per_mode_arrays(vib_rows, order, _VIB_MODE_FIELDS))


def _decode_topics(bag, t0, joint, param_names, topic_names):
    """The run's inputs, vibration and risk decoded: (pressure rows (t [s], Pa), wheel rows
    (t [s], rad/s), vibration and risk columns by field, the risk and vibration messages' per-mode
    rows, the mode names in bank order). ``t0`` [ns] is the run's start, ``param_names`` the
    recorded bank's mode names (empty: unknown), ``topic_names`` the topic names by key."""
    decode = bag.decoder()
    pres, wheel = [], []
    vib = {k: [] for k in ("t",) + _VIB_FIELDS}
    risk = {k: [] for k in ("t",) + _RISK_FIELDS}
    # per-mode rows; vibration carries no names: those of the latest SquealRisk (bank order)
    risk_rows, vib_rows, order = [], [], []
    names_now = first_names = None                # None: no SquealRisk with mode_names yet
    pending = []                                  # vibration rows read before the first names

    def note(row):
        for name in row:
            if name not in order:
                order.append(name)
    for m in bag.messages([topic_names[k] for k in _DEFAULT_NAMES]):
        t = (m.log_time_ns - t0) * 1e-9
        msg = decode(m)
        if m.topic == topic_names["pressure"]:
            pres.append((t, msg.fluid_pressure))
        elif m.topic == topic_names["wheel"]:
            wheel.append((t, _wheel_speed(msg, joint)))
        elif m.topic == topic_names["vibration"]:
            vib["t"].append(t)
            for k in _VIB_FIELDS:
                vib[k].append(getattr(msg, k))
            if names_now is None and _array(msg, "mode_y_dot"):
                pending.append((len(vib_rows), msg))
                vib_rows.append(None)
            else:
                vib_rows.append(_mode_values(msg, names_now or param_names or None, _VIB_MODE_FIELDS))
        else:
            risk["t"].append(t)
            for k in _RISK_FIELDS:
                risk[k].append(getattr(msg, k))
            names = [str(n) for n in _array(msg, "mode_names")]
            if names:
                names_now = names
                first_names = first_names or names
            risk_rows.append(_mode_values(msg, names or None, _RISK_MODE_FIELDS))
            note(risk_rows[-1])
    for j, msg in pending:                        # named by the first names the run gives
        vib_rows[j] = _mode_values(msg, first_names or param_names or None, _VIB_MODE_FIELDS)
    for row in vib_rows:
        note(row)
    if param_names:                               # the recorded bank order first
        order = [n for n in param_names if n in order] + [n for n in order if n not in param_names]
    return pres, wheel, vib, risk, risk_rows, vib_rows, order


def _rate_stats(t):
    if t.size < 2:
        return {"count": int(t.size), "rate_hz": None, "max_gap_s": None, "gaps_over_10ms": 0}
    d = np.diff(t)
    span = t[-1] - t[0]
    return {"count": int(t.size), "rate_hz": float((t.size - 1) / span) if span > 0 else None,
            "max_gap_s": float(d.max()), "gaps_over_10ms": int((d > 0.01).sum())}


def _range(a):
    a = a[np.isfinite(a)]
    return [float(a.min()), float(a.max())] if a.size else None


def _flag_runs(r, flag):
    """Episodes and genuine transitions of a squeal flag over the risk timeline.

    One definition for the overall flag and each mode's.

    Parameters
    ----------
    r : dict of str to ndarray
        ``RunData.risk`` (``sliding_speed``, ``brake_force``).
    flag : ndarray of bool
        The flag per risk message.

    Returns
    -------
    runs : list of (int, int)
        ``[a, b)`` index ranges where the flag is on.
    transitions : list of (float, bool)
        (mean sliding speed across the flip [m/s], flag after it) for each flip
        while braking on both sides and faster than the standstill speed.
    """
    runs, transitions = [], []
    if not flag.size:
        return runs, transitions
    edges = np.flatnonzero(np.diff(flag.astype(int)) != 0) + 1
    bounds = np.concatenate([[0], edges, [flag.size]])
    runs = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if flag[a]]
    for i in edges:
        # a genuine speed-driven transition: brake applied on both sides, disc not at standstill
        # (squeal also ends when the disc stops: friction fades out below v_stop)
        v_mid = 0.5 * (r["sliding_speed"][i] + r["sliding_speed"][i - 1])
        if r["brake_force"][i] > 0 and r["brake_force"][i - 1] > 0 and abs(v_mid) > _STANDSTILL_M_S:
            transitions.append((float(v_mid), bool(flag[i])))
    return runs, transitions


def _critical_speed(transitions):
    """``critical_speed_observed`` (mean over the transitions), ``_onsets``, ``_releases``."""
    return {"critical_speed_observed": float(np.mean([v for v, _ in transitions])) if transitions else None,
            "critical_speed_onsets": [float(v) for v, on in transitions if on],
            "critical_speed_releases": [float(v) for v, on in transitions if not on]}


def _finite_median(a):
    a = a[np.isfinite(a) & (a > 0)]
    return float(np.median(a)) if a.size else None


def _finite_max(a):
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else None


def _mode_summary(run, name):
    """The ``modes`` entry of one mode (its flag's episodes, as the overall ones)."""
    r, rm = run.risk, run.risk_modes.get(name, {})
    vm = run.vibration_modes.get(name, {})
    flag = rm.get("squeal", np.zeros(r["t"].size)) > 0.5
    runs, transitions = _flag_runs(r, flag)
    episodes = []
    for a, b in runs:
        t_start, t_end = r["t"][a], r["t"][b - 1]
        vsel = (run.vibration["t"] >= t_start) & (run.vibration["t"] <= t_end)
        episodes.append({
            "start_s": float(t_start), "end_s": float(t_end), "duration_s": float(t_end - t_start),
            "freq_hz": _finite_median(rm["freq_hz"][a:b]) if "freq_hz" in rm else None,
            "speed_range": _range(r["sliding_speed"][a:b]),
            "max_real_part": _finite_max(rm["max_real_part"][a:b]) if "max_real_part" in rm else None,
            "dominant_freq_hz": _finite_median(vm["dominant_freq_hz"][vsel]) if "dominant_freq_hz" in vm else None,
            "y_dot_peak": _finite_max(vm["y_dot_peak"][vsel]) if "y_dot_peak" in vm else None,
        })
    crit = rm.get("critical_speed", np.zeros(0))
    speeds = _critical_speed(transitions)
    # a mode may squeal in a speed band (onset at its upper edge, release at the lower one):
    # its critical speed is where its flag first turns on, not the mean over both directions
    onsets = speeds["critical_speed_onsets"]
    speeds["critical_speed_observed"] = onsets[0] if onsets else None
    return {"name": name, "squeal_episodes": episodes,
            "squeal_time_s": float(sum(e["duration_s"] for e in episodes)),
            **speeds, "critical_speed_predicted": _finite_median(crit)}


def summarize(run):
    """JSON-ready summary of a run.

    Parameters
    ----------
    run : RunData

    Returns
    -------
    dict
        ``duration_s``, ``message_counts``, ``squeal_episodes`` (each with
        ``start_s``, ``end_s``, ``speed_range``, ``pressure_range`` (Pa),
        ``force_range`` (N), ``freq_hz``), ``critical_speed_observed`` (mean
        sliding speed at the squeal flag's transitions while braking and moving
        faster than 0.1 m/s [m/s], None without any), ``critical_speed_onsets``
        and ``critical_speed_releases`` (the transitions by direction),
        ``inputs`` (rate and gap statistics), ``damage``. These are of the
        overall flag (any mode squeals). ``modes``: one entry per mode (bank
        order; one named ``"mode"`` for a recording without per-mode fields)
        with ``name``, ``squeal_episodes`` (``start_s``, ``end_s``,
        ``duration_s``, ``freq_hz`` (median of the mode's predicted frequency
        while flagged), ``speed_range``, ``max_real_part``, ``dominant_freq_hz``
        (median of the mode's Y' dominant frequency), ``y_dot_peak``),
        ``squeal_time_s``, ``critical_speed_onsets`` and
        ``critical_speed_releases`` (the mode flag's transitions, selected as the
        overall ones), ``critical_speed_observed`` (the first onset: a mode may
        squeal in a speed band, so not the mean of both directions; None without
        one) and ``critical_speed_predicted`` (median of the mode's recorded
        critical speed, None if not recorded).
    """
    r = run.risk
    episodes = []
    runs, transitions = _flag_runs(r, r["squeal"] > 0.5)
    for a, b in runs:
        t_start, t_end = r["t"][a], r["t"][b - 1]
        sel_p = (run.pressure[:, 0] >= t_start) & (run.pressure[:, 0] <= t_end) if run.pressure.size else []
        vsel = (run.vibration["t"] >= t_start) & (run.vibration["t"] <= t_end)
        freq = run.vibration["dominant_freq_hz"][vsel]
        freq = freq[freq > 0]
        episodes.append({
            "start_s": float(t_start), "end_s": float(t_end),
            "speed_range": _range(r["sliding_speed"][a:b]),
            "force_range": _range(r["brake_force"][a:b]),
            "pressure_range": _range(run.pressure[sel_p, 1]) if run.pressure.size else None,
            "freq_hz": float(np.median(freq)) if freq.size else float(np.median(r["squeal_freq_hz"][a:b])),
            "max_real_part": float(np.max(r["max_real_part"][a:b])),
        })
    return {
        "duration_s": run.duration_s,
        "message_counts": dict(run.counts),
        "squeal_episodes": episodes,
        "squeal_time_s": float(sum(e["end_s"] - e["start_s"] for e in episodes)),
        **_critical_speed(transitions),
        "inputs": {TOPIC_PRESSURE: _rate_stats(run.pressure[:, 0]) if run.pressure.size else _rate_stats(np.zeros(0)),
                   TOPIC_WHEEL: _rate_stats(run.wheel[:, 0]) if run.wheel.size else _rate_stats(np.zeros(0))},
        "pad_radius": run.pad_radius,
        "damage": run.damage,
        "modes": [_mode_summary(run, name) for name in (run.mode_names or [SINGLE_MODE_NAME])],
    }


def plot_report(run, summary, out_dir):
    """Write the report figures.

    Parameters
    ----------
    run : RunData
    summary : dict
        From :func:`summarize`.
    out_dir : Path
        Directory (created).

    Returns
    -------
    list of Path
    """
    from pathlib import Path
    out_dir = Path(out_dir)
    return [_plot_risk_timeline(run, summary, out_dir), _plot_frequency(run, out_dir),
            _plot_phase_portrait(run, summary, out_dir), _plot_input_gaps(run, out_dir)]


def _mode_colours(run):
    """(mode names, a bank of several, a colour per name) of the report's figures."""
    names = list(run.mode_names)
    return names, len(names) > 1, {n: f"C{i % 10}" for i, n in enumerate(names)}


def _plot_risk_timeline(run, summary, out_dir):
    """Speed, pressure, growth rate and flag over the run (a lane per mode for a bank)."""
    from brake_squeal import plots
    plt = plots.plt
    r = run.risk
    names, bank, colours = _mode_colours(run)
    if bank:    # a lane per mode under the overall flag: which mode squealed when
        fig, axes = plt.subplots(5, 1, figsize=(10, 11 + 0.25 * len(names)), sharex=True,
                                 gridspec_kw={"height_ratios": [1, 1, 1, 1, 0.3 + 0.2 * len(names)]})
    else:
        fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    if run.wheel.size:
        axes[0].plot(run.wheel[:, 0], run.wheel[:, 1] * run.pad_radius, lw=0.8, label="from /wheel/speed")
    if r["t"].size:
        axes[0].plot(r["t"], r["sliding_speed"], lw=1.2, label="node's sliding speed")
    axes[0].set(ylabel="sliding speed [m/s]")
    axes[0].legend(fontsize=8)
    if run.pressure.size:
        axes[1].plot(run.pressure[:, 0], run.pressure[:, 1] / 1e6, lw=0.8, color="tab:purple")
    axes[1].set(ylabel="pressure [MPa]")
    if r["t"].size:
        if bank:
            for n in names:
                mrp = run.risk_modes.get(n, {}).get("max_real_part")
                if mrp is not None:
                    axes[2].plot(r["t"], mrp, lw=0.9, color=colours[n], label=n)
            axes[2].plot(r["t"], r["max_real_part"], lw=0.6, ls=":", color="k", label="most unstable")
            axes[2].legend(fontsize=8, ncol=min(len(names) + 1, 6))
        else:
            axes[2].plot(r["t"], r["max_real_part"], lw=1.0, color="tab:red")
        axes[2].set_yscale("symlog", linthresh=10)
        axes[3].step(r["t"], r["squeal"], where="post", color="k", label="squeal flag")
        axes[3].plot(r["t"], r["level"] / 3.0, lw=0.6, color="tab:orange", label="level / 3")
    axes[2].set(ylabel="max Re(lambda) [1/s]")
    axes[3].set(ylabel="squeal", xlabel="" if bank else "time [s]")
    axes[3].legend(fontsize=8)
    if bank:
        lanes = axes[4]
        dt = float(np.median(np.diff(r["t"]))) if r["t"].size > 1 else 0.0
        by_name = {m["name"]: m for m in summary.get("modes", [])}
        for k, n in enumerate(names):
            eps = by_name.get(n, {}).get("squeal_episodes", [])
            # an episode lasts until the next assessment: draw it one risk period longer
            spans = [(e["start_s"], max(e["end_s"] - e["start_s"] + dt, dt)) for e in eps]
            if spans:
                lanes.broken_barh(spans, (k - 0.4, 0.8), facecolors=colours[n])
            for e in eps:
                if e.get("freq_hz"):
                    lanes.text(e["start_s"], k, f" {e['freq_hz']:.0f} Hz", va="center", fontsize=7)
        lanes.set_yticks(range(len(names)), names)
        lanes.set_ylim(len(names) - 0.5, -0.5)
        lanes.set(ylabel="mode", xlabel="time [s]")
    for e in summary["squeal_episodes"]:
        for ax in axes:
            ax.axvspan(e["start_s"], e["end_s"], color="tab:red", alpha=0.08)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle("squeal risk over the run")
    return plots.save_figure(fig, out_dir / "risk_timeline.png")


def _plot_frequency(run, out_dir):
    """The dominant frequency and the vibration window summary over the run."""
    from brake_squeal import plots
    plt = plots.plt
    v = run.vibration
    names, bank, colours = _mode_colours(run)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    if v["t"].size:
        if bank:
            a.plot(v["t"], v["dominant_freq_hz"], ".", ms=3, color="0.6", label="sum over modes")
            for n in names:
                fm = run.vibration_modes.get(n, {}).get("dominant_freq_hz")
                if fm is not None and np.isfinite(fm).any():
                    a.plot(v["t"], fm, ".", ms=1, color=colours[n], label=n)
            a.legend(fontsize=8)
        else:
            a.plot(v["t"], v["dominant_freq_hz"], ".", ms=1.5)
        b.plot(v["t"], v["y_dot_peak"], lw=0.6, label="peak |Ydot|")
        b.plot(v["t"], v["y_dot_rms"], lw=0.6, label="RMS Ydot")
    a.set(xlabel="time [s]", ylabel="dominant frequency of Ydot [Hz]", title="squeal frequency")
    b.set(xlabel="time [s]", ylabel="[m/s]", title="vibration window summary")
    b.legend(fontsize=8)
    for ax in (a, b):
        ax.grid(alpha=0.3)
    return plots.save_figure(fig, out_dir / "frequency.png")


def _plot_phase_portrait(run, summary, out_dir):
    """Phase portraits of the samples in squeal episodes."""
    from brake_squeal import plots
    plt = plots.plt
    v = run.vibration
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.2))
    sel = np.zeros(v["t"].size, dtype=bool)
    for e in summary["squeal_episodes"]:
        sel |= (v["t"] >= e["start_s"]) & (v["t"] <= e["end_s"])
    if sel.any():
        a.plot(v["x"][sel] * 1e6, v["x_dot"][sel], ".", ms=1)
        b.plot(v["y"][sel] * 1e6, v["y_dot"][sel], ".", ms=1, color="tab:red")
    a.set(xlabel="X [um]", ylabel="X' [m/s]", title="phase portrait in squeal episodes")
    b.set(xlabel="Y [um]", ylabel="Y' [m/s]", title="(samples at the state rate)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
    return plots.save_figure(fig, out_dir / "phase_portrait.png")


def _plot_input_gaps(run, out_dir):
    """Inter-arrival gaps of the inputs."""
    from brake_squeal import plots
    plt = plots.plt
    fig, ax = plt.subplots(figsize=(10, 3.6))
    for data, label in ((run.pressure, TOPIC_PRESSURE), (run.wheel, TOPIC_WHEEL)):
        if data.shape[0] > 1:
            ax.plot(data[1:, 0], np.diff(data[:, 0]) * 1e3, ".", ms=1.5, label=label)
    ax.set(xlabel="time [s]", ylabel="inter-arrival gap [ms]", title="input rates and gaps")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return plots.save_figure(fig, out_dir / "input_gaps.png")
