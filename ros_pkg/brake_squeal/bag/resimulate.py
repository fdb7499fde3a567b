"""Offline re-simulation of a recorded run: the node's engine driven by the
recorded inputs, as fast as possible, with no DDS.

Owns: :func:`resimulate` (a driver of the engine over recorded inputs, through the
node's own step in batches of steps, :func:`brake_squeal.sim.outputs.run`) and the
recorded-parameter reading.
May import: ``bag.reader``, ``bag.writer``, ``sim.config``, ``sim.engine``,
``sim.outputs``, ``sim.topics``, the core (``brake_squeal`` for its version, ``bank``,
``errors``, ``params``); never rclpy.

The inputs (the FluidPressure and JointState topics of the recording) are
replayed into :class:`brake_squeal.sim.engine.Engine` on the node's own schedule:
a step every ``block_period`` of recorded time, taking the inputs logged up to it
(exactly as the node drains its subscriptions), assessing them and then integrating
up to the step. The outputs (vibration, risk, squeal flag) are written to a new
MCAP together with the unchanged inputs, in the node's file order (per step: the
inputs taken, then the step's messages as :func:`~brake_squeal.sim.outputs.step`
returns them), so the result opens in the same tools and ``analyze`` compares it
with the original. Same inputs and parameters give identical outputs. Diagnostics
are not re-created offline.
"""

import contextlib
import gc
import math
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from brake_squeal.bag.reader import Bag, BagReadError, RecordedMessage
from brake_squeal.sim.engine import Engine
from brake_squeal.sim.outputs import run
from brake_squeal.sim.topics import TOPICS, namespace_of, resolve
from brake_squeal.errors import ParameterError
from brake_squeal.bank import MODE_FIELDS, is_bank_key
from brake_squeal.sim.config import from_values, parameters_from_record, run_parameters
from brake_squeal.params import read_ros_parameters
from brake_squeal.bag.writer import BagWriter

__all__ = ["ResimStats", "recorded_parameters", "resimulate", "PRESSURE_TYPE", "WHEEL_TYPE"]

PRESSURE_TYPE = TOPICS["pressure"].type_name
WHEEL_TYPE = TOPICS["wheel"].type_name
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
        Recorded span and wall time of the simulation and its writing [s].
    speedup : float
        Recorded seconds per wall second (``recording_s / wall_s``).
    total_wall_s : float
        Wall time of the whole call [s]: the recording read, then simulated and written.
    total_speedup : float
        ``recording_s / total_wall_s``: what the user waits for.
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
    total_wall_s: float = 0.0
    total_speedup: float = 0.0
    params: dict = field(default_factory=dict)
    damage: str = None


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
    try:
        return parameters_from_record(raw, skip=_NOT_REPLAYED)
    except ParameterError as exc:
        raise BagReadError(f"recorded parameter: {exc}") from None


def _override(recorded, override):
    """Recorded values with a parameter file's on top. A file with its own bank replaces the
    recorded bank; a single-mode file's mode fields (say ``c1``) apply to every recorded mode."""
    if any(is_bank_key(k) for k in override):
        drop = is_bank_key
    else:
        fields = {k for k in override if k in MODE_FIELDS}
        drop = lambda k: k.startswith("modes.") and k.rsplit(".", 1)[-1] in fields  # noqa: E731
    return {**{k: v for k, v in recorded.items() if not drop(k)}, **override}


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
    t_call = time.perf_counter()
    bag = Bag(path)
    info = bag.info()
    pressure_topics, wheel_topics = _input_topics(path, info)
    values = recorded_parameters(info)
    if params_file:
        values = _override(values, read_ros_parameters(params_file))
    bank, config, _ = from_values({k: v for k, v in values.items() if k not in _NOT_REPLAYED})
    out = Path(out) if out else _default_out(path)
    if out.resolve() == Path(path).resolve():
        raise ParameterError("--out must differ from the input recording")
    ns = namespace_of(sorted(pressure_topics | wheel_topics)[0])
    topics = {k: resolve(k, ns) for k in ("vibration", "risk", "squeal")}
    writer = _open_writer(out, overwrite, path, bank, config, pressure_topics, wheel_topics, topics)
    msgs = sorted(bag.messages(pressure_topics | wheel_topics), key=lambda m: m.log_time_ns)
    if not msgs:
        writer.close()
        raise BagReadError(f"{path}: the input topics hold no messages")
    decode = bag.decoder()
    engine = Engine(bank, config, sorted(pressure_topics)[0] if pressure_topics else "-",
                    sorted(wheel_topics)[0] if wheel_topics else "-",
                    decoders={"pressure": _raw_decoder(decode, "pressure", PRESSURE_TYPE),
                              "wheel": _raw_decoder(decode, "wheel", WHEEL_TYPE)})
    counts = {t: 0 for t in pressure_topics | wheel_topics}
    counts.update(Counter(m.topic for m in msgs))
    t_wall = time.perf_counter()
    with _collector_paused():
        _run_ticks(engine, config, msgs, pressure_topics, topics, writer.write_many, progress)
    writer.close()
    end = time.perf_counter()
    wall, total = end - t_wall, end - t_call
    span = (msgs[-1].log_time_ns - msgs[0].log_time_ns) * 1e-9
    outputs = {topics[k]: writer.message_counts[topics[k]] for k in topics}
    return ResimStats(out=str(out), inputs=counts, outputs=outputs, recording_s=span, wall_s=wall,
                      speedup=span / wall if wall > 0 else math.inf, total_wall_s=total,
                      total_speedup=span / total if total > 0 else math.inf,
                      params=run_parameters(bank, config), damage=bag.damage)


@contextlib.contextmanager
def _collector_paused():
    """Python's cyclic garbage collector paused while the steps run: they allocate some
    100,000 small containers per recorded second and make no reference cycles, and each of
    the collector's passes walks every recorded message held in memory (up to a third of
    the run's time otherwise)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _input_topics(path, info):
    """The recording's FluidPressure and JointState topics (sets of names); raises
    BagReadError when it has neither."""
    by_type = {}
    for t in info.topics:
        by_type.setdefault(t.type_name, []).append(t.name)
    if PRESSURE_TYPE not in by_type and WHEEL_TYPE not in by_type:
        raise BagReadError(f"{path}: no input topics ({PRESSURE_TYPE} or {WHEEL_TYPE}) to re-simulate")
    return set(by_type.get(PRESSURE_TYPE, ())), set(by_type.get(WHEEL_TYPE, ()))


def _open_writer(out, overwrite, source, bank, config, pressure_topics, wheel_topics, topics):
    """The output recording with its metadata and channels: the inputs, then the outputs."""
    from brake_squeal import __version__
    writer = BagWriter(out, overwrite=overwrite, metadata={
        "brake_squeal_params": run_parameters(bank, config),
        "brake_squeal_version": {"version": __version__, "ros_distro": "jazzy",
                                 "node": "brake-squeal resimulate"},
        "brake_squeal_resimulate": {"source": str(source)}})
    for t in sorted(pressure_topics):
        writer.add_topic(t, PRESSURE_TYPE, TOPICS["pressure"].qos)
    for t in sorted(wheel_topics):
        writer.add_topic(t, WHEEL_TYPE, TOPICS["wheel"].qos)
    for k, name in topics.items():
        writer.add_topic(name, TOPICS[k].type_name, TOPICS[k].qos)
    return writer


#: Steps run as one batch (:func:`brake_squeal.sim.outputs.run`): 1 s at the default 2 ms.
BATCH_STEPS = 500


def _run_ticks(engine, config, msgs, pressure_topics, topics, write_many, progress):
    """The node's schedule over the recorded inputs ``msgs`` (sorted by log time): a tick
    every ``block_period``, taking what arrived up to it; per tick the inputs taken, then
    the step's outputs (those of :func:`brake_squeal.sim.outputs.step`), in the node's file
    order. The ticks run in batches of :data:`BATCH_STEPS` (:func:`~brake_squeal.sim.outputs.run`),
    each batch written in one call."""
    block_ns = int(round(config.block_period * 1e9))
    t0, t_end = msgs[0].log_time_ns, msgs[-1].log_time_ns
    samples = [("pressure" if m.topic in pressure_topics else "wheel", m.data) for m in msgs]
    n_ticks = -(-(t_end - t0) // block_ns) + 1      # the last tick takes the last input
    ticks = t0 + block_ns * np.arange(n_ticks, dtype=np.int64)
    ends = np.searchsorted(np.array([m.log_time_ns for m in msgs], dtype=np.int64), ticks,
                           side="right")
    inputs = [(m.topic, m.data, m.log_time_ns, m.publish_time_ns) for m in msgs]
    i, last_progress = 0, time.perf_counter()
    for a in range(0, n_ticks, BATCH_STEPS):
        b = min(n_ticks, a + BATCH_STEPS)
        batch_ends = ends[a:b].tolist()
        records = []
        for j, messages in zip(batch_ends, run(engine, ticks[a:b].tolist(), samples[i:batch_ends[-1]],
                                               [e - i for e in batch_ends])):
            records += inputs[i:j]
            records += [(topics[o.key], o.data, o.stamp_ns, None) for o in messages]
            i = j
        write_many(records)
        if progress and time.perf_counter() - last_progress > 0.5:
            last_progress = time.perf_counter()
            progress((int(ticks[b - 1]) - t0) / max(1, t_end - t0))


def _raw_decoder(decode, topic, type_name):
    """``raw -> message`` for the engine's fallback, from the bag's decoder."""
    return lambda raw: decode(RecordedMessage(topic, type_name, 0, 0, raw))
