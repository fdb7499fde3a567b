"""Live monitor of the node's outputs: risk, vibration, squeal flag and diagnostics.

Owns: the logic behind ``brake-squeal monitor`` -- the subscriptions (read in
batches with :func:`brake_squeal.ros.util.take_all`), the state they build
(latest risk, vibration and diagnostics, counts, rates, levels seen, squeal
changes), the run loop (``once``, ``duration`` from the first message,
``timeout``), the text of a frame (:func:`render`) and the JSON summary
(:func:`summary_json`). Argument checks and writing to the terminal
belong to the CLI (:mod:`brake_squeal.cli.ros`).

May import: rclpy, std_msgs, diagnostic_msgs, brake_squeal_msgs,
:mod:`brake_squeal.ros.util`, :mod:`brake_squeal.sim` (topics, messages, risk, health) and the core.
"""

import json
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from std_msgs.msg import Bool

from brake_squeal.errors import ParameterError
from brake_squeal.ros.util import raw_subscription, take_all, to_qos_profile
from brake_squeal.sim.health import ERROR, OK, STALE, WARN, level_name
from brake_squeal.sim.messages import RISK_FLOAT_FIELDS, VIBRATION_FIELDS
from brake_squeal.sim.risk import RiskLevel
from brake_squeal.sim.topics import TOPICS
from brake_squeal_msgs.msg import SquealRisk, VibrationState

__all__ = ["Monitor", "render", "summary_json", "LEVELS", "DIAG_LEVELS"]

#: SquealRisk levels by number (the RiskLevel names).
LEVELS = {int(level): level.name for level in RiskLevel}
#: diagnostic_msgs/DiagnosticStatus levels by number.
DIAG_LEVELS = {level: level_name(level) for level in (OK, WARN, ERROR, STALE)}

def _risk_dict(m):
    modes = [dict(name=n, level=LEVELS.get(int(lv), str(lv)), squeal=bool(sq), growth=float(g),
                  freq_hz=float(f), critical_speed=float(vc))
             for n, lv, sq, g, f, vc in zip(m.mode_names, m.mode_level, m.mode_squeal,
                                            m.mode_max_real_part, m.mode_freq_hz,
                                            m.mode_critical_speed)]
    return dict(stamp=m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, squeal=bool(m.squeal),
                level=int(m.level), level_name=LEVELS.get(int(m.level), str(m.level)),
                **{k: getattr(m, k) for k in RISK_FLOAT_FIELDS}, reason=m.reason, modes=modes)


def _vib_dict(raw):
    m = deserialize_message(raw, VibrationState)
    d = {k: getattr(m, k) for k in VIBRATION_FIELDS}
    d["stamp"] = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    return d


def _diag_list(m):
    out = []
    for s in m.status:
        lvl = s.level[0] if isinstance(s.level, (bytes, bytearray)) else int(s.level)
        out.append(dict(name=s.name, level=lvl, level_name=DIAG_LEVELS.get(lvl, str(lvl)),
                        message=s.message, hardware_id=s.hardware_id,
                        values={kv.key: kv.value for kv in s.values}))
    return out


def render(state, elapsed):
    """Text of one monitor frame.

    Parameters
    ----------
    state : dict
        :attr:`Monitor.state`.
    elapsed : float
        Seconds since the monitor started.

    Returns
    -------
    str
        Several lines, no trailing newline.
    """
    r, v, d = state["risk"], state["vibration"], state["diagnostics"]
    lines = [f"brake_squeal monitor  ({elapsed:5.1f} s)   vibration {state['rates']['vibration']:7.1f} Hz"
             f"   risk {state['rates']['risk']:5.1f} Hz"]
    if r:
        flag = "\x1b[1;31mSQUEAL\x1b[0m" if r["squeal"] else "no squeal"
        lines.append(f"risk     {r['level_name']:<7} {flag}   growth {r['max_real_part']:8.2f} 1/s"
                     f"   f {r['squeal_freq_hz']:7.1f} Hz   hopf margin {r['hopf_margin']:+.4f}"
                     f"   speed margin {r['speed_margin']:+.3f} m/s")
        lines.append(f"         v {r['sliding_speed']:.3f} m/s   F {r['brake_force']:.1f} N   {r['reason']}")
        if len(r.get("modes", ())) > 1:     # a bank: one line per mode
            for m in r["modes"]:
                mark = "\x1b[1;31mSQUEAL\x1b[0m" if m["squeal"] else m["level"]
                lines.append(f"  mode {m['name']:<12} {mark:<7} growth {m['growth']:8.2f} 1/s"
                             f"   f {m['freq_hz']:7.1f} Hz   v_c {m['critical_speed']:.3f} m/s")
    else:
        lines.append("risk     (waiting for brake_squeal/risk)")
    if v:
        lines.append(f"vibration Ydot peak {v['y_dot_peak']:.4g} m/s  rms {v['y_dot_rms']:.4g} m/s  "
                     f"dominant {v['dominant_freq_hz']:.1f} Hz  mu {v['friction_coefficient']:.4f}  "
                     f"X {v['x']:.3e} m  Y {v['y']:.3e} m")
    else:
        lines.append("vibration (waiting for brake_squeal/vibration)")
    for s in d or []:
        lines.append(f"  [{s['level_name']:<5}] {s['name']}: {s['message']}")
    if not d:
        lines.append("  (waiting for /diagnostics)")
    return "\n".join(lines)


class Monitor:
    """Subscriptions to the node's outputs and the state they build.

    Parameters
    ----------
    node : rclpy.node.Node
        Owner of the subscriptions (uses it, is not it); :meth:`close` them
        before destroying it.

    Attributes
    ----------
    state : dict
        ``risk``, ``vibration``, ``diagnostics`` (latest, as dicts; None before
        the first), ``squeal`` (latest flag), ``counts`` (messages per stream),
        ``rates`` (vibration and risk [Hz] over the last second),
        ``levels_seen`` (risk levels in order of change) and ``squeal_changes``
        ([seconds since start, flag]); :meth:`summary` adds ``duration_s`` and
        ``first_message_s``.
    """

    def __init__(self, node):
        specs = [("vibration", VibrationState, QoSProfile(depth=2000)),
                 ("risk", SquealRisk, QoSProfile(depth=200)),
                 ("squeal", Bool, to_qos_profile(TOPICS["squeal"].qos)),      # latched
                 ("diagnostics", DiagnosticArray, QoSProfile(depth=20))]
        self._subs = {key: (typ, raw_subscription(node, typ, TOPICS[key].name, qos))
                      for key, typ, qos in specs}
        self.state = dict(risk=None, vibration=None, squeal=None, diagnostics=None,
                          counts={k: 0 for k in self._subs}, rates={"vibration": 0.0, "risk": 0.0},
                          levels_seen=[], squeal_changes=[])
        self.t0 = time.monotonic()
        #: Monotonic time of the first message received (None before).
        self.t_first = None
        self._last_counts, self._last_t = dict(self.state["counts"]), self.t0

    @property
    def complete(self):
        """bool: risk, vibration and diagnostics have all arrived."""
        s = self.state
        return bool(s["risk"] and s["vibration"] and s["diagnostics"])

    def poll(self):
        """Take the waiting messages and update :attr:`state`; returns the time (monotonic)."""
        state = self.state
        for key, (typ, h) in self._subs.items():
            last_raw = None
            for last_raw, _info in take_all(h, typ):
                state["counts"][key] += 1
                if key == "risk":
                    m = deserialize_message(last_raw, typ)
                    if not state["levels_seen"] or state["levels_seen"][-1] != m.level:
                        state["levels_seen"].append(int(m.level))
                    state["risk"] = _risk_dict(m)
                elif key == "squeal":
                    b = bool(deserialize_message(last_raw, typ).data)
                    state["squeal"] = b
                    state["squeal_changes"].append([round(time.monotonic() - self.t0, 3), b])
            if last_raw is not None:
                if key == "vibration":
                    state["vibration"] = _vib_dict(last_raw)
                elif key == "diagnostics":
                    state["diagnostics"] = _diag_list(deserialize_message(last_raw, typ))
        now = time.monotonic()
        if now - self._last_t >= 1.0:
            for k in state["rates"]:
                state["rates"][k] = (state["counts"][k] - self._last_counts[k]) / (now - self._last_t)
            self._last_counts, self._last_t = dict(state["counts"]), now
        if self.t_first is None and any(state["counts"].values()):
            self.t_first = now
        return now

    def run(self, once=False, duration=None, timeout=10.0, refresh=0.25, on_frame=None):
        """Poll until done.

        Parameters
        ----------
        once : bool
            Stop as soon as :attr:`complete` (polling at least every 0.1 s).
        duration : float, optional
            Stop this many seconds after the first message (default: never).
        timeout : float
            With ``once``: give up if not complete after this long [s]; with
            ``duration``: give up if nothing arrived after this long.
        refresh : float
            Polling (and frame) period [s].
        on_frame : callable, optional
            Called with the text of each frame (:func:`render`); not with ``once``.

        Raises
        ------
        ParameterError
            Timed out (one line, naming the timeout).
        """
        while True:
            time.sleep(min(refresh, 0.1) if once else refresh)
            now = self.poll()
            elapsed = now - self.t0
            if once:
                if self.complete:
                    return
                if elapsed > timeout:
                    raise ParameterError(f"monitor: nothing complete received within {timeout:g} s "
                                         f"(counts {self.state['counts']})")
                continue
            if on_frame is not None:
                on_frame(render(self.state, elapsed))
            if self.t_first is None and duration is not None and elapsed > timeout:
                raise ParameterError(f"monitor: nothing received within {timeout:g} s")
            if duration is not None and self.t_first is not None and now - self.t_first >= duration:
                return

    def close(self):
        """Destroy the subscriptions."""
        for _t, h in self._subs.values():
            h.destroy_when_not_in_use()
        self._subs = {}

    def summary(self):
        """:attr:`state` with ``duration_s`` (so far) and ``first_message_s`` (None: nothing came)."""
        self.state["duration_s"] = time.monotonic() - self.t0
        self.state["first_message_s"] = None if self.t_first is None else self.t_first - self.t0
        return self.state


def summary_json(summary):
    """One line of JSON of a :meth:`Monitor.summary` (the ``monitor --json`` output)."""
    return json.dumps(summary, default=lambda o: None if isinstance(o, float) and not math.isfinite(o) else str(o))
