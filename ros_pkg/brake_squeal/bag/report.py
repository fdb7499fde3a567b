"""Offline analysis of a recorded run: squeal episodes, critical speed, input health.

Owns: the ``analyze`` report (episodes, critical speed, input gaps, plots).
May import: ``bag.reader``, the core (plots, errors), ``sim.topics``; never rclpy.

Works on recordings made by the node, by ``brake-squeal record`` and by rosbag2
(same profile). Decoding is pure Python (no ROS needed).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from brake_squeal.bag.reader import Bag, BagReadError
from brake_squeal.sim.topics import resolve

__all__ = ["TOPIC_PRESSURE", "TOPIC_WHEEL", "TOPIC_VIBRATION", "TOPIC_RISK", "TOPIC_SQUEAL",
           "TOPIC_DIAGNOSTICS", "RunData", "load_run", "summarize", "plot_report"]

#: The node's topics in the root namespace, from the topic table.
(TOPIC_PRESSURE, TOPIC_WHEEL, TOPIC_VIBRATION, TOPIC_RISK, TOPIC_SQUEAL,
 TOPIC_DIAGNOSTICS) = (resolve(k) for k in ("pressure", "wheel", "vibration", "risk", "squeal",
                                            "diagnostics"))
_DEFAULT_PAD_RADIUS_M = 0.1
#: Flag transitions below this sliding speed are the disc stopping, not a critical speed [m/s].
_STANDSTILL_M_S = 0.1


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


_VIB_FIELDS = ("x", "y", "x_dot", "y_dot", "friction_coefficient", "sliding_speed", "brake_force",
               "y_dot_peak", "y_dot_rms", "dominant_freq_hz")
_RISK_FIELDS = ("squeal", "level", "max_real_part", "min_damping_ratio", "squeal_freq_hz",
                "hopf_margin", "speed_margin", "sliding_speed", "brake_force")


def _wheel_speed(msg, joint):
    vel = list(msg.velocity)
    if not vel:
        return math.nan
    names = list(msg.name)
    if joint and joint in names:
        i = names.index(joint)
        return vel[i] if i < len(vel) else math.nan
    return vel[0]


def load_run(path):
    """Decode the topics of a run into arrays.

    Parameters
    ----------
    path : str or os.PathLike
        MCAP file or bag directory.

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
    known = {TOPIC_PRESSURE, TOPIC_WHEEL, TOPIC_VIBRATION, TOPIC_RISK, TOPIC_SQUEAL, TOPIC_DIAGNOSTICS}
    if not any(t.name in known for t in info.topics):
        raise BagReadError(f"{path}: none of the brake_squeal topics ({', '.join(sorted(known))}) "
                           "is recorded" + (f"; {info.damage}" if info.damage else ""))
    params = info.metadata.get("brake_squeal_params", {})
    try:
        pad_radius = float(params.get("pad_radius", _DEFAULT_PAD_RADIUS_M))
    except ValueError:
        pad_radius = _DEFAULT_PAD_RADIUS_M
    joint = params.get("wheel_joint", "")
    decode = bag.decoder()
    t0 = info.start_ns or 0
    pres, wheel = [], []
    vib = {k: [] for k in ("t",) + _VIB_FIELDS}
    risk = {k: [] for k in ("t",) + _RISK_FIELDS}
    for m in bag.messages([TOPIC_PRESSURE, TOPIC_WHEEL, TOPIC_VIBRATION, TOPIC_RISK]):
        t = (m.log_time_ns - t0) * 1e-9
        msg = decode(m)
        if m.topic == TOPIC_PRESSURE:
            pres.append((t, msg.fluid_pressure))
        elif m.topic == TOPIC_WHEEL:
            wheel.append((t, _wheel_speed(msg, joint)))
        elif m.topic == TOPIC_VIBRATION:
            vib["t"].append(t)
            for k in _VIB_FIELDS:
                vib[k].append(getattr(msg, k))
        else:
            risk["t"].append(t)
            for k in _RISK_FIELDS:
                risk[k].append(getattr(msg, k))
    return RunData(
        t0_ns=t0, pressure=np.array(pres, dtype=float).reshape(-1, 2),
        wheel=np.array(wheel, dtype=float).reshape(-1, 2),
        vibration={k: np.asarray(v, dtype=float) for k, v in vib.items()},
        risk={k: np.asarray(v, dtype=float) for k, v in risk.items()},
        counts={t.name: t.count for t in info.topics}, duration_s=info.duration_s,
        pad_radius=pad_radius, params=params, damage=info.damage)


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
        ``inputs`` (rate and gap statistics), ``damage``.
    """
    r = run.risk
    episodes, transitions = [], []
    if r["t"].size:
        sq = r["squeal"] > 0.5
        edges = np.flatnonzero(np.diff(sq.astype(int)) != 0) + 1
        bounds = np.concatenate([[0], edges, [sq.size]])
        for a, b in zip(bounds[:-1], bounds[1:]):
            if not sq[a]:
                continue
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
        for i in edges:
            # a genuine speed-driven transition: brake applied on both sides, disc not at standstill
            # (squeal also ends when the disc stops: friction fades out below v_stop)
            v_mid = 0.5 * (r["sliding_speed"][i] + r["sliding_speed"][i - 1])
            if r["brake_force"][i] > 0 and r["brake_force"][i - 1] > 0 and abs(v_mid) > _STANDSTILL_M_S:
                transitions.append((v_mid, bool(sq[i])))
    return {
        "duration_s": run.duration_s,
        "message_counts": dict(run.counts),
        "squeal_episodes": episodes,
        "squeal_time_s": float(sum(e["end_s"] - e["start_s"] for e in episodes)),
        "critical_speed_observed": float(np.mean([v for v, _ in transitions])) if transitions else None,
        "critical_speed_onsets": [float(v) for v, on in transitions if on],
        "critical_speed_releases": [float(v) for v, on in transitions if not on],
        "inputs": {TOPIC_PRESSURE: _rate_stats(run.pressure[:, 0]) if run.pressure.size else _rate_stats(np.zeros(0)),
                   TOPIC_WHEEL: _rate_stats(run.wheel[:, 0]) if run.wheel.size else _rate_stats(np.zeros(0))},
        "pad_radius": run.pad_radius,
        "damage": run.damage,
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

    from brake_squeal import plots
    plt = plots.plt
    out_dir = Path(out_dir)
    written = []
    r, v = run.risk, run.vibration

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
        axes[2].plot(r["t"], r["max_real_part"], lw=1.0, color="tab:red")
        axes[2].set_yscale("symlog", linthresh=10)
        axes[3].step(r["t"], r["squeal"], where="post", color="k", label="squeal flag")
        axes[3].plot(r["t"], r["level"] / 3.0, lw=0.6, color="tab:orange", label="level / 3")
    axes[2].set(ylabel="max Re(lambda) [1/s]")
    axes[3].set(ylabel="squeal", xlabel="time [s]")
    axes[3].legend(fontsize=8)
    for e in summary["squeal_episodes"]:
        for ax in axes:
            ax.axvspan(e["start_s"], e["end_s"], color="tab:red", alpha=0.08)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle("squeal risk over the run")
    written.append(plots.save_figure(fig, out_dir / "risk_timeline.png"))

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    if v["t"].size:
        a.plot(v["t"], v["dominant_freq_hz"], ".", ms=1.5)
        b.plot(v["t"], v["y_dot_peak"], lw=0.6, label="peak |Ydot|")
        b.plot(v["t"], v["y_dot_rms"], lw=0.6, label="RMS Ydot")
    a.set(xlabel="time [s]", ylabel="dominant frequency of Ydot [Hz]", title="squeal frequency")
    b.set(xlabel="time [s]", ylabel="[m/s]", title="vibration window summary")
    b.legend(fontsize=8)
    for ax in (a, b):
        ax.grid(alpha=0.3)
    written.append(plots.save_figure(fig, out_dir / "frequency.png"))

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
    written.append(plots.save_figure(fig, out_dir / "phase_portrait.png"))

    fig, ax = plt.subplots(figsize=(10, 3.6))
    for data, label in ((run.pressure, TOPIC_PRESSURE), (run.wheel, TOPIC_WHEEL)):
        if data.shape[0] > 1:
            ax.plot(data[1:, 0], np.diff(data[:, 0]) * 1e3, ".", ms=1.5, label=label)
    ax.set(xlabel="time [s]", ylabel="inter-arrival gap [ms]", title="input rates and gaps")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    written.append(plots.save_figure(fig, out_dir / "input_gaps.png"))
    return written
