"""Offline re-simulation of a recorded run: the node's engine driven by the
recorded inputs, as fast as possible, with no DDS.

The inputs (the FluidPressure and JointState topics of the recording) are
replayed into :class:`brake_squeal.sim.engine.Engine` on the node's own schedule:
ticks every ``block_period`` of recorded time, each integrating up to the tick
and then taking the inputs logged up to it, exactly as the node drains its
subscriptions. The outputs (vibration, risk, squeal flag) are written to a new
MCAP together with the unchanged inputs, so the result opens in the same tools
and ``analyze`` compares it with the original. Same inputs and parameters give
identical outputs. Diagnostics are not re-created offline.
"""

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from brake_squeal.bag.reader import Bag, BagReadError
from brake_squeal.sim.cdr import pack_bool, pack_squeal_risk, pack_vibration
from brake_squeal.sim.engine import Engine
from brake_squeal.errors import ParameterError
from brake_squeal.sim.config import ALL_PARAM_SPECS, NodeConfig, split_values
from brake_squeal.params import PARAM_SPECS, ModelParams, read_ros_parameters
from brake_squeal.bag.writer import QOS_LATCHED, QOS_RELIABLE, QOS_SENSOR_DATA, BagWriter

__all__ = ["ResimStats", "recorded_parameters", "resimulate", "PRESSURE_TYPE", "WHEEL_TYPE"]

PRESSURE_TYPE = "sensor_msgs/msg/FluidPressure"
WHEEL_TYPE = "sensor_msgs/msg/JointState"
_NOT_REPLAYED = {"record_path", "record_compression", "record_flush_period"}


@dataclass
class ResimStats:
    """What a re-simulation did.

    Attributes
    ----------
    out : str
    inputs : dict of str to int
        Input messages replayed per topic.
    outputs : dict of str to int
    recording_s, wall_s : float
        Recorded span and wall time [s].
    speedup : float
        Recorded seconds per wall second.
    params : dict
        Parameters used.
    damage : str or None
    """

    out: str = ""
    inputs: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)
    recording_s: float = 0.0
    wall_s: float = 0.0
    speedup: float = 0.0
    params: dict = field(default_factory=dict)
    damage: str = None


def _typed(name, text):
    spec = ALL_PARAM_SPECS[name]
    if spec.type == "string":
        return text
    try:
        return float(text)
    except (TypeError, ValueError):
        raise BagReadError(f"recorded parameter {name} = {text!r} is not a number") from None


def recorded_parameters(info):
    """Model and node parameters stored in a recording's ``brake_squeal_params`` record.

    Parameters
    ----------
    info : BagInfo

    Returns
    -------
    dict
        Typed values (empty when the recording has none).
    """
    raw = info.metadata.get("brake_squeal_params", {})
    return {k: _typed(k, v) for k, v in raw.items()
            if k in ALL_PARAM_SPECS and k not in _NOT_REPLAYED}


def _default_out(path):
    p = Path(path)
    return p.with_name(p.stem + "_resim.mcap") if p.suffix == ".mcap" else p.parent / f"{p.name}_resim.mcap"


def resimulate(path, params_file=None, out=None, overwrite=False, progress=None):
    """Re-run the model over a recording's inputs and write the new outputs.

    Parameters
    ----------
    path : str or os.PathLike
        Recording (node run, ``record`` or rosbag2) with FluidPressure and
        JointState input topics.
    params_file : str or os.PathLike, optional
        ROS parameter YAML; its values override those recorded (default: the
        recorded parameters, else the defaults).
    out : str or os.PathLike, optional
        Output MCAP (default ``<name>_resim.mcap`` beside the input).
    overwrite : bool
        Replace an existing ``out``.
    progress : callable, optional
        Called with the fraction done (0..1) now and then.

    Returns
    -------
    ResimStats

    Raises
    ------
    BagReadError
        Unreadable recording or no input topics.
    ParameterError, RecordingError
    """
    bag = Bag(path)
    info = bag.info()
    by_type = {}
    for t in info.topics:
        by_type.setdefault(t.type_name, []).append(t.name)
    if PRESSURE_TYPE not in by_type and WHEEL_TYPE not in by_type:
        raise BagReadError(f"{path}: no input topics ({PRESSURE_TYPE} or {WHEEL_TYPE}) to re-simulate")
    pressure_topics = set(by_type.get(PRESSURE_TYPE, ()))
    wheel_topics = set(by_type.get(WHEEL_TYPE, ()))
    values = recorded_parameters(info)
    if params_file:
        values.update(read_ros_parameters(params_file))
    model, node_vals, other = split_values(values)
    other = [k for k in other if k != "use_sim_time"]
    if other:
        raise ParameterError(f"unknown parameter(s): {', '.join(sorted(other))}")
    p = ModelParams.from_dict(model)
    c = NodeConfig().replace(**{k: v for k, v in node_vals.items() if k not in _NOT_REPLAYED})
    out = Path(out) if out else _default_out(path)
    if out.resolve() == Path(path).resolve():
        raise ParameterError("--out must differ from the input recording")

    ns_prefix = _namespace(sorted(pressure_topics | wheel_topics))
    topics = {"vibration": f"{ns_prefix}/brake_squeal/vibration", "risk": f"{ns_prefix}/brake_squeal/risk",
              "squeal": f"{ns_prefix}/brake_squeal/squeal"}
    from brake_squeal import __version__
    writer = BagWriter(out, overwrite=overwrite, metadata={
        "brake_squeal_params": {**p.to_dict(), **c.to_dict()},
        "brake_squeal_version": {"version": __version__, "ros_distro": "jazzy",
                                 "node": "brake-squeal resimulate"},
        "brake_squeal_resimulate": {"source": str(path)}})
    for t in sorted(pressure_topics):
        writer.add_topic(t, PRESSURE_TYPE, QOS_SENSOR_DATA)
    for t in sorted(wheel_topics):
        writer.add_topic(t, WHEEL_TYPE, QOS_SENSOR_DATA)
    writer.add_topic(topics["vibration"], "brake_squeal_msgs/msg/VibrationState", QOS_RELIABLE)
    writer.add_topic(topics["risk"], "brake_squeal_msgs/msg/SquealRisk", QOS_RELIABLE)
    writer.add_topic(topics["squeal"], "std_msgs/msg/Bool", QOS_LATCHED)
    state = {"now": 0}

    def on_state(ns, vals):
        writer.write(topics["vibration"], pack_vibration(ns // 1_000_000_000, ns % 1_000_000_000, vals), ns)

    def on_risk(now, a, op, speed, force, crit):
        margins = (0.0,) * 5 if op is None else (
            _fin(op.max_real_part), _fin(op.min_damping_ratio), _fin(op.freq_hz),
            _fin(op.hopf_margin), _fin(abs(speed) - crit))
        sec, nsec = divmod(int(now), 1_000_000_000)
        writer.write(topics["risk"], pack_squeal_risk(sec, nsec, a.squeal, int(a.level),
                                                      margins + (speed, force), a.reason), now)

    def on_squeal(flag):
        writer.write(topics["squeal"], pack_bool(flag), state["now"])

    engine = Engine(p, c, sorted(pressure_topics)[0] if pressure_topics else "-",
                    sorted(wheel_topics)[0] if wheel_topics else "-", on_state, on_risk, on_squeal)
    msgs = sorted(bag.messages(pressure_topics | wheel_topics), key=lambda m: m.log_time_ns)
    if not msgs:
        writer.close()
        raise BagReadError(f"{path}: the input topics hold no messages")
    decode = bag.decoder()
    block_ns = int(round(c.block_period * 1e9))
    t0, t_end = msgs[0].log_time_ns, msgs[-1].log_time_ns
    counts = {t: 0 for t in pressure_topics | wheel_topics}
    t_wall = time.perf_counter()
    i, n = 0, len(msgs)
    tick = t0
    last_progress = t_wall
    while i < n:
        state["now"] = tick
        engine.integrate_to(tick)
        moved = False
        while i < n and msgs[i].log_time_ns <= tick:
            m = msgs[i]
            i += 1
            counts[m.topic] += 1
            writer.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
            fallback = (lambda _raw, m=m: decode(m))
            if m.topic in pressure_topics:
                moved |= engine.take_pressure(m.data, tick, fallback)
            else:
                moved |= engine.take_wheel(m.data, tick, fallback)
        if moved:
            engine.maybe_assess(tick)
        engine.periodic_risk(tick)
        tick += block_ns
        if progress and time.perf_counter() - last_progress > 0.5:
            last_progress = time.perf_counter()
            progress((tick - t0) / max(1, t_end - t0))
    writer.close()
    wall = time.perf_counter() - t_wall
    span = (t_end - t0) * 1e-9
    outputs = {topics[k]: writer.message_counts[topics[k]] for k in topics}
    return ResimStats(out=str(out), inputs=counts, outputs=outputs, recording_s=span, wall_s=wall,
                      speedup=span / wall if wall > 0 else math.inf,
                      params={**p.to_dict(), **c.to_dict()}, damage=bag.damage)


def _fin(x):
    x = float(x)
    return x if math.isfinite(x) else 0.0


def _namespace(input_topics):
    """Namespace of the recorded inputs (``/rig1/brake/pressure`` -> ``/rig1``)."""
    for t in input_topics:
        for suffix in ("/brake/pressure", "/wheel/speed"):
            if t.endswith(suffix):
                return t[: -len(suffix)]
    return ""
