"""Test helpers: synthetic recordings written with the project's BagWriter and
pure-Python CDR (mcap_ros2), no ROS needed."""

import math

from mcap_ros2._dynamic import serialize_dynamic

from brake_squeal.bag import writer as R

_ENCODERS = {}


def encode(type_name, msg):
    if type_name not in _ENCODERS:
        _ENCODERS[type_name] = serialize_dynamic(type_name, R.message_definition(type_name))[type_name]
    return _ENCODERS[type_name](msg)


def _header(t_ns, frame="rig"):
    return {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": frame}


def synthetic_run(path, duration_s=2.0, t0_ns=1_700_000_000 * 10**9, v_c=3.0, **writer_kw):
    """A node-like run: speed ramps 5 -> 1 m/s at 1 MPa; squeal below v_c."""
    w = R.BagWriter(path, metadata={"brake_squeal_params": {"pad_radius": 0.1}}, **writer_kw)
    w.add_topic("/brake/pressure", "sensor_msgs/msg/FluidPressure", R.QOS_SENSOR_DATA)
    w.add_topic("/wheel/speed", "sensor_msgs/msg/JointState", R.QOS_SENSOR_DATA)
    w.add_topic("/brake_squeal/vibration", "brake_squeal_msgs/msg/VibrationState")
    w.add_topic("/brake_squeal/risk", "brake_squeal_msgs/msg/SquealRisk")
    n = int(duration_s * 1000)
    for i in range(n):
        t = t0_ns + i * 10**6
        v = 5.0 - 4.0 * i / n
        w.write("/brake/pressure", encode("sensor_msgs/msg/FluidPressure",
                {"header": _header(t), "fluid_pressure": 1e6, "variance": 0.0}), t)
        w.write("/wheel/speed", encode("sensor_msgs/msg/JointState",
                {"header": _header(t), "name": ["wheel"], "position": [], "velocity": [v / 0.1],
                 "effort": []}), t)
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
