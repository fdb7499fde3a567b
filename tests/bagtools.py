"""Test helpers: synthetic recordings written with the project's BagWriter and
pure-Python CDR (mcap_ros2), no ROS needed."""

import math

from brake_squeal.bag import writer as R
from cdrtools import encode


def _header(t_ns, frame="rig"):
    return {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": frame}


def synthetic_run(path, duration_s=2.0, t0_ns=1_700_000_000 * 10**9, v_c=3.0, modes=None, **writer_kw):
    """A node-like run: speed ramps 5 -> 1 m/s at 1 MPa; squeal below v_c.

    ``modes``: optional bank of fake outputs, ``[(name, v_c, f_hz), ...]``: the
    messages then carry the per-mode fields, mode ``name`` squealing at ``f_hz``
    below its own ``v_c`` (``v_c`` is then unused; a mode's ``v_c`` may be a band
    ``(v_lo, v_hi)``: it squeals for v_lo < v < v_hi); the scalars are those of the
    most unstable mode (squeal = any mode), the vibration scalars the sums.
    """
    if modes is not None:
        return _synthetic_bank_run(path, duration_s, t0_ns, modes, **writer_kw)
    w = R.BagWriter(path, metadata={"brake_squeal_params": {"pad_radius": 0.1}}, **writer_kw)
    _add_topics(w)
    n = int(duration_s * 1000)
    for i in range(n):
        t = t0_ns + i * 10**6
        v = 5.0 - 4.0 * i / n
        _write_inputs(w, t, v)
        sq = v < v_c
        amp = 0.4 if sq else 0.01
        w.write("/brake_squeal/vibration", encode("brake_squeal_msgs/msg/VibrationState", {
            "header": _header(t), "x": 1e-4 * math.sin(i), "y": 5e-6 * math.sin(i),
            "x_dot": 8 * amp * math.cos(i), "y_dot": amp * math.cos(i), "friction_coefficient": 0.4,
            "sliding_speed": v, "brake_force": 100.0, "window_s": 0.01, "y_dot_peak": amp,
            "y_dot_rms": amp / 1.4, "dominant_freq_hz": 7180.0 if sq else 7200.0}), t)
        if i % 20 == 0:
            w.write("/brake_squeal/risk", encode("brake_squeal_msgs/msg/SquealRisk", {
                "header": _header(t), "squeal": sq, "level": 2 if sq else 0,
                "max_real_part": 100.0 if sq else 3.0, "min_damping_ratio": -0.002,
                "squeal_freq_hz": 7170.0, "hopf_margin": 0.0, "speed_margin": v - v_c,
                "sliding_speed": v, "brake_force": 100.0, "reason": "test"}), t)
    w.close()
    return w


def _add_topics(w):
    w.add_topic("/brake/pressure", "sensor_msgs/msg/FluidPressure", R.QOS_SENSOR_DATA)
    w.add_topic("/wheel/speed", "sensor_msgs/msg/JointState", R.QOS_SENSOR_DATA)
    w.add_topic("/brake_squeal/vibration", "brake_squeal_msgs/msg/VibrationState")
    w.add_topic("/brake_squeal/risk", "brake_squeal_msgs/msg/SquealRisk")


def _write_inputs(w, t, v):
    w.write("/brake/pressure", encode("sensor_msgs/msg/FluidPressure",
            {"header": _header(t), "fluid_pressure": 1e6, "variance": 0.0}), t)
    w.write("/wheel/speed", encode("sensor_msgs/msg/JointState",
            {"header": _header(t), "name": ["wheel"], "position": [], "velocity": [v / 0.1],
             "effort": []}), t)


def _synthetic_bank_run(path, duration_s, t0_ns, modes, **writer_kw):
    """synthetic_run with a bank: per-mode fields in SquealRisk and VibrationState."""
    names = [str(m[0]) for m in modes]
    bands = [tuple(vc) if isinstance(vc, (tuple, list)) else (-math.inf, vc) for _, vc, _ in modes]
    params = {"pad_radius": 0.1, "mode_names": names}      # the writer stores str(list), as the node
    for name in names:
        params.update({f"modes.{name}.{k}": val for k, val in (("m1", 1.2), ("m2", 1.0), ("theta", 0.0018))})
    w = R.BagWriter(path, metadata={"brake_squeal_params": params}, **writer_kw)
    _add_topics(w)
    n = int(duration_s * 1000)
    for i in range(n):
        t = t0_ns + i * 10**6
        v = 5.0 - 4.0 * i / n
        _write_inputs(w, t, v)
        sq = [lo < v < hi for lo, hi in bands]
        growth = [50.0 * min(v - lo, hi - v) for lo, hi in bands]    # > 0 exactly inside the band
        amp = [0.4 if s else 0.01 for s in sq]
        ydot = [a * math.cos(i * (1 + k)) for k, a in enumerate(amp)]
        fdom = [f - 10.0 if s else f + 20.0 for (_, _, f), s in zip(modes, sq)]
        top = max(range(len(modes)), key=lambda k: growth[k])      # the most unstable mode
        loud = max(range(len(modes)), key=lambda k: amp[k])
        w.write("/brake_squeal/vibration", encode("brake_squeal_msgs/msg/VibrationState", {
            "header": _header(t), "x": 1e-4 * math.sin(i), "y": 5e-6 * math.sin(i),
            "x_dot": 8 * sum(ydot), "y_dot": sum(ydot), "friction_coefficient": 0.4,
            "sliding_speed": v, "brake_force": 100.0, "window_s": 0.01, "y_dot_peak": sum(amp),
            "y_dot_rms": sum(amp) / 1.4, "dominant_freq_hz": fdom[loud],
            "mode_y_dot": ydot, "mode_y_dot_peak": amp, "mode_dominant_freq_hz": fdom}), t)
        if i % 20 == 0:
            w.write("/brake_squeal/risk", encode("brake_squeal_msgs/msg/SquealRisk", {
                "header": _header(t), "squeal": any(sq), "level": 2 if sq[top] else 0,
                "max_real_part": growth[top], "min_damping_ratio": -0.002,
                "squeal_freq_hz": float(modes[top][2]), "hopf_margin": 0.0,
                "speed_margin": v - bands[top][1], "sliding_speed": v, "brake_force": 100.0,
                "reason": "test", "mode_names": names, "mode_level": [2 if s else 0 for s in sq],
                "mode_squeal": sq, "mode_freq_hz": [float(f) for _, _, f in modes],
                "mode_max_real_part": growth, "mode_hopf_margin": [0.0] * len(modes),
                "mode_critical_speed": [float(hi) for _, hi in bands]}), t)
    w.close()
    return w
