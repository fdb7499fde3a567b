"""The virtual rig recorded offline: its messages written to MCAP far faster than real time.

Owns: :func:`record_rig` (a :class:`~brake_squeal.sim.rig.VirtualRig` stepped through to its
end, span by span, every message written as it comes: memory stays bounded on any schedule),
:func:`rig_metadata` (what the recording says about the rig: the truth file, the seed, the
microphone; never node parameters, ``brake_squeal_params``: it is a rig, not the node) and
:class:`RigRecordStats`.
May import: ``bag.writer``, ``sim.rig``, ``sim.topics``; no ROS.

Topics, types and QoS are the table's (:data:`brake_squeal.sim.topics.TOPICS`): AudioInfo
with its transient-local QoS, written at the start and every ``info_period_s`` (as
audio_capture re-sends it). Log and publish times are the messages' stamps.
"""

import time
from dataclasses import dataclass, field

from brake_squeal.bag.writer import BagWriter, Compression, message_definition
from brake_squeal.sim.rig import RIG_TOPICS
from brake_squeal.sim.topics import TOPICS, resolve

__all__ = ["RigRecordStats", "record_rig", "rig_metadata", "RIG_METADATA", "SPAN_NS"]

#: Name of the metadata record that describes the rig.
RIG_METADATA = "brake_squeal_virtual_rig"
#: Rig time stepped per writer round [ns].
SPAN_NS = 1_000_000_000


@dataclass
class RigRecordStats:
    """What :func:`record_rig` wrote.

    Attributes
    ----------
    path : str
    counts : dict of str to int
        Messages per topic name.
    rig_s : float
        Rig time recorded [s].
    wall_s : float
        Wall time [s].
    bytes : int
        Size of the recording [bytes].
    """

    path: str
    counts: dict = field(default_factory=dict)
    rig_s: float = 0.0
    wall_s: float = 0.0
    bytes: int = 0

    @property
    def rig_s_per_wall_s(self):
        """float: rig seconds recorded per wall second."""
        return self.rig_s / self.wall_s if self.wall_s > 0 else float("inf")


def rig_metadata(rig, truth_file=None, schedule_file=None):
    """The metadata records of a rig recording.

    Parameters
    ----------
    rig : VirtualRig
    truth_file, schedule_file : str, optional
        Where the truth and the schedule came from (None: the shipped defaults).

    Returns
    -------
    dict of str to dict
        :data:`RIG_METADATA` (the rig's settings, the truth file, the seed, the schedule) and
        ``brake_squeal_version``.
    """
    from brake_squeal import __version__
    s = rig.settings
    rig_doc = {"kind": "virtual rig (brake-squeal rig): not a node run",
               "truth": truth_file or "paper.yaml (default)",
               "truth_modes": ",".join(rig.truth.names), "seed": s.seed,
               "schedule": rig.schedule.name, "schedule_file": schedule_file or rig.schedule.source,
               "applications": len(rig.profile.applications), "duration_s": rig.duration_s,
               "audio_rate_hz": s.audio_rate_hz, "chunk_samples": s.chunk_samples,
               "sample_format": "S16LE", "noise_dba": s.noise_dba,
               "radiation_pa_per_mps": s.radiation_pa_per_mps,
               "mic_pa_per_full_scale": s.mic_pa_per_full_scale, "input_rate_hz": s.input_rate_hz,
               "temperature_rate_hz": s.temperature_rate_hz, "gap_s": s.gap_s, "joint": s.joint,
               "pad_radius": rig.config.pad_radius, "force_per_pascal": rig.config.force_per_pascal,
               "oversampling": rig.pad.k, "chunk_stamp": "end (the time just after the last sample)"}
    return {RIG_METADATA: rig_doc,
            "brake_squeal_version": {"version": __version__, "ros_distro": "jazzy",
                                     "node": "brake-squeal rig"}}


def record_rig(rig, path, metadata=None, compression=Compression.ZSTD, overwrite=False,
               on_progress=None, span_ns=SPAN_NS):
    """Write every message of ``rig`` to a recording.

    Parameters
    ----------
    rig : VirtualRig
        Not stepped yet.
    path : str or os.PathLike
        ``*.mcap`` or a rosbag2 bag directory.
    metadata : dict of str to dict, optional
        Metadata records (default :func:`rig_metadata` of ``rig``).
    compression : Compression or str
    overwrite : bool
    on_progress : callable, optional
        ``on_progress(t_s)`` after each span (rig time done [s]).
    span_ns : int
        Rig time per round [ns].

    Returns
    -------
    RigRecordStats

    Raises
    ------
    RecordingError
        The path exists (without ``overwrite``) or cannot be written.
    """
    names = {k: resolve(k) for k in RIG_TOPICS}
    for key in RIG_TOPICS:          # an uninstalled message package fails before the file is made
        message_definition(TOPICS[key].type_name)
    t0 = time.perf_counter()
    writer = BagWriter(path, compression=compression, overwrite=overwrite,
                       metadata=rig_metadata(rig) if metadata is None else metadata)
    try:
        for key in RIG_TOPICS:
            writer.add_topic(names[key], TOPICS[key].type_name, TOPICS[key].qos)
        t = rig.start_ns
        while not rig.done:
            t += span_ns
            for key, stamp, data in rig.step(t):
                writer.write(names[key], data, stamp)
            if on_progress is not None:
                on_progress(min(rig.duration_s, (t - rig.start_ns) * 1e-9))
    finally:
        writer.close()
    stats = RigRecordStats(str(path), {names[k]: n for k, n in rig.counts.items()},
                           (rig.end_ns - rig.start_ns) * 1e-9, time.perf_counter() - t0)
    stats.bytes = writer.mcap_path.stat().st_size
    return stats
