"""MCAP recording in the ROS 2 profile, as rosbag2_storage_mcap writes it.

Owns: :class:`BagWriter`, message definitions and type hashes of the schemas,
compression, :class:`RecordingError`.
May import: ``mcap``, PyYAML, numpy, the core errors, ``sim.topics`` (QoS); never rclpy.

Profile ``ros2``; one schema per message type, encoding ``ros2msg``, holding the
complete definition with its dependencies appended (each after a line of 80
``=`` and ``MSG: pkg/msg/Type``), so Foxglove and other readers decode custom
messages with no workspace; message encoding ``cdr`` (bytes from rclpy's own
``serialize_message``); channel metadata ``offered_qos_profiles`` (YAML) and
``topic_type_hash``; a ``rosbag2`` metadata record whose
``serialized_metadata`` is the bag's metadata YAML (``ros_distro: jazzy``).
A directory path gives a rosbag2 bag directory (``metadata.yaml`` + ``<name>_0.mcap``).

The writer finishes a chunk and flushes the file at least every
``flush_period_s``, so a crash loses at most that much: the file then lacks
its summary (``info`` and readers fall back to a linear scan), not its data.
No rclpy import: callers pass serialised bytes.
"""

import enum
import functools
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from brake_squeal.errors import BrakeSquealError, ParameterError
from brake_squeal.sim.topics import QOS_LATCHED, QOS_RELIABLE, QOS_SENSOR_DATA, QosSpec

__all__ = [
    "PROFILE",
    "SCHEMA_ENCODING",
    "MESSAGE_ENCODING",
    "ROS_DISTRO",
    "Compression",
    "QosSpec",
    "QOS_SENSOR_DATA",
    "QOS_RELIABLE",
    "QOS_LATCHED",
    "RecordingError",
    "message_definition",
    "type_description_hash",
    "BagWriter",
]

#: MCAP profile of ROS 2 recordings.
PROFILE = "ros2"
#: Schema encoding: .msg text with dependencies.
SCHEMA_ENCODING = "ros2msg"
#: Message encoding: CDR as rmw serialises it.
MESSAGE_ENCODING = "cdr"
#: ROS distribution written into the rosbag2 metadata.
ROS_DISTRO = "jazzy"
#: Version of the rosbag2 metadata format of Jazzy.
ROSBAG2_METADATA_VERSION = 9
_SEPARATOR = "=" * 80
#: An MCAP Message record's opcode, length, channel id, sequence, log and publish time.
_MESSAGE_HEAD = np.dtype([("op", "u1"), ("len", "<u8"), ("cid", "<u2"), ("seq", "<u4"),
                          ("log", "<u8"), ("pub", "<u8")])
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}


class RecordingError(BrakeSquealError, OSError):
    """The recording cannot be written (path, permissions, disk full, closed writer)."""


class Compression(str, enum.Enum):
    """Chunk compression."""

    NONE = "none"
    ZSTD = "zstd"
    LZ4 = "lz4"


def _share_dirs():
    dirs = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs.append(Path(sys.prefix) / "share")
    return dirs


def _interface_file(type_name, suffix):
    try:
        pkg, kind, name = type_name.split("/")
    except ValueError:
        raise ParameterError(f"type name must be pkg/msg/Type, got {type_name!r}") from None
    for share in _share_dirs():
        f = share / pkg / kind / f"{name}{suffix}"
        if f.is_file():
            return f
    raise ParameterError(f"unknown message type {type_name!r}: no {pkg}/{kind}/{name}{suffix} "
                         "in the ament prefix path")


def _dependencies(pkg, text):
    """Nested message types referenced by the fields of a .msg text, in order."""
    deps = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        tokens = line.split()
        if len(tokens) < 2 or "=" in line:          # blank, comment or constant
            continue
        base = tokens[0].split("[", 1)[0].split("<", 1)[0]
        if base in _PRIMITIVES:
            continue
        if base == "Header":
            base = "std_msgs/Header"
        parts = base.split("/")
        deps.append(f"{parts[0]}/msg/{parts[-1]}" if len(parts) > 1 else f"{pkg}/msg/{base}")
    return deps


def message_definition(type_name):
    """Full ``ros2msg`` schema text of a message type, dependencies appended.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type``.

    Returns
    -------
    str
        The type's .msg text, then for every nested type (depth first, once
        each) a line of 80 ``=``, ``MSG: pkg/msg/Type`` and its .msg text.
    """
    seen, order = set(), []

    def visit(name):
        text = _interface_file(name, ".msg").read_text()
        for dep in _dependencies(name.split("/")[0], text):
            if dep not in seen:
                seen.add(dep)
                order.append((dep, None))
                visit(dep)
        return text

    root = visit(type_name)
    parts = [root.rstrip("\n")]
    for dep, _ in order:
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n" + _interface_file(dep, ".msg").read_text().rstrip("\n"))
    return "\n".join(parts) + "\n"


def type_description_hash(type_name):
    """RIHS01 type hash of ``type_name`` (``pkg/msg/Type``) from its installed ``.json``
    description: ``RIHS01_<hex>``, or ``""`` when the description is not installed."""
    try:
        doc = json.loads(_interface_file(type_name, ".json").read_text())
    except (ParameterError, ValueError, OSError):
        return ""
    for entry in doc.get("type_hashes", []):
        if entry.get("type_name") == type_name:
            return entry.get("hash_string", "")
    return ""


@functools.lru_cache(maxsize=1)
def _packed_message_index():
    """mcap's MessageIndex record class with its entries packed in one call (the same bytes;
    mcap imported when first needed, as in :class:`BagWriter`)."""
    from mcap.opcode import Opcode
    from mcap.records import MessageIndex

    class PackedMessageIndex(MessageIndex):
        def write(self, stream):
            stream.start_record(Opcode.MESSAGE_INDEX)
            stream.write2(self.channel_id)
            stream.write4(len(self.records) * 16)
            stream.write(np.array(self.records, dtype="<u8").tobytes())
            stream.finish_record()
    return PackedMessageIndex


class BagWriter:
    """Writes one recording in the rosbag2 MCAP layout.

    Parameters
    ----------
    path : str or os.PathLike
        ``*.mcap`` for a single file; any other path is a rosbag2 bag
        directory (created) holding ``<dirname>_0.mcap`` and ``metadata.yaml``.
    compression : Compression or str
        Chunk compression.
    chunk_size : int
        Chunk size before it is finished anyway [bytes].
    flush_period_s : float
        Longest time between chunk flushes [s] (checked on every write).
    overwrite : bool
        Replace an existing recording (default: refuse).
    metadata : dict of str to dict, optional
        Metadata records written at the start (e.g. parameters, version).

    Raises
    ------
    RecordingError
        The path exists (without ``overwrite``) or cannot be written.
    """

    def __init__(self, path, compression=Compression.ZSTD, chunk_size=1 << 20, flush_period_s=1.0,
                 overwrite=False, metadata=None):
        from mcap.writer import CompressionType, Writer
        try:
            compression = Compression(compression)
        except ValueError:
            raise ParameterError(f"compression must be one of none, zstd, lz4, got {compression!r}") from None
        if not flush_period_s > 0:
            raise ParameterError(f"flush_period_s must be > 0, got {flush_period_s!r}")
        path = Path(path)
        self.is_directory = path.suffix != ".mcap"
        self.bag_dir = path if self.is_directory else None
        self.mcap_path = path / f"{path.name}_0.mcap" if self.is_directory else path
        if (path.exists()) and not overwrite:
            raise RecordingError(f"recording {path} exists; refusing to overwrite")
        try:
            if self.is_directory:
                path.mkdir(parents=True, exist_ok=True)
                (path / "metadata.yaml").unlink(missing_ok=True)
            else:
                path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.mcap_path, "wb")
        except OSError as exc:
            raise RecordingError(f"cannot write recording {path}: {exc.strerror or exc}") from None
        ctype = {Compression.NONE: CompressionType.NONE, Compression.ZSTD: CompressionType.ZSTD,
                 Compression.LZ4: CompressionType.LZ4}[compression]
        self.compression = compression
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=ctype)
        self._guard(lambda: self._writer.start(profile=PROFILE, library="brake_squeal"))
        self._schemas, self._channels, self._topics = {}, {}, {}
        self.message_counts = {}
        self.start_ns, self.end_ns = None, None
        self.flush_period_s = float(flush_period_s)
        self._last_flush = time.monotonic()
        self.bytes_written = 0
        self.closed = False
        for name, data in (metadata or {}).items():
            self.add_metadata(name, data)

    def _guard(self, fn):
        try:
            return fn()
        except OSError as exc:
            raise RecordingError(f"writing {self.mcap_path} failed: {exc.strerror or exc}") from None

    def add_topic(self, topic, type_name, qos=QOS_RELIABLE):
        """Register a topic (once); returns its channel id.

        Parameters
        ----------
        topic : str
            Topic name.
        type_name : str
            ``pkg/msg/Type``.
        qos : QosSpec
            Offered QoS written into the channel metadata.

        Returns
        -------
        int
        """
        if topic in self._channels:
            return self._channels[topic]
        if type_name not in self._schemas:
            text = message_definition(type_name).encode()
            self._schemas[type_name] = self._guard(
                lambda: self._writer.register_schema(type_name, SCHEMA_ENCODING, text))
        qos_yaml = yaml.safe_dump([qos.to_dict()], sort_keys=False).strip()
        type_hash = type_description_hash(type_name)
        meta = {"offered_qos_profiles": qos_yaml, "topic_type_hash": type_hash}
        cid = self._guard(lambda: self._writer.register_channel(
            topic, MESSAGE_ENCODING, self._schemas[type_name], meta))
        self._channels[topic] = cid
        self._topics[topic] = (type_name, qos, type_hash)
        self.message_counts[topic] = 0
        return cid

    def write(self, topic, data, log_time_ns, publish_time_ns=None):
        """Write one serialised message.

        Parameters
        ----------
        topic : str
            A topic registered with :meth:`add_topic`.
        data : bytes
            CDR bytes.
        log_time_ns : int
            Receive/log time [ns since epoch, node clock].
        publish_time_ns : int, optional
            Publish time [ns] (default ``log_time_ns``).
        """
        if self.closed:
            raise RecordingError(f"recording {self.mcap_path} is closed")
        cid = self._channels[topic]
        log_time_ns = int(log_time_ns)
        pub = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        self._guard(lambda: self._writer.add_message(cid, log_time=log_time_ns, data=data,
                                                      publish_time=pub, sequence=self.message_counts[topic]))
        self.message_counts[topic] += 1
        self.bytes_written += len(data)
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = log_time_ns if self.end_ns is None else max(self.end_ns, log_time_ns)
        if time.monotonic() - self._last_flush >= self.flush_period_s:
            self.flush()

    def write_many(self, messages):
        """:meth:`write` of many messages in order, the same file content: the Message
        records packed in bulk (numpy) and added to mcap's own chunk builder, with its
        message indexes and statistics, each chunk finished where :meth:`write` would finish
        it (beyond ``chunk_size``); the flush period is checked once per call.

        Parameters
        ----------
        messages : sequence of (str, bytes, int, int or None)
            ``(topic, data, log_time_ns, publish_time_ns)`` as :meth:`write` takes them.
        """
        if self.closed:
            raise RecordingError(f"recording {self.mcap_path} is closed")
        if not messages:
            return
        w = self._writer
        chunk = getattr(w, "_Writer__chunk_builder", None)
        stats = getattr(w, "_Writer__statistics", None)
        size = getattr(w, "_Writer__chunk_size", None)
        if chunk is None or stats is None or size is None or not hasattr(chunk, "message_indices"):
            for m in messages:           # another mcap version: the message-by-message path
                self.write(*m)
            return
        m = len(messages)
        topics, datas, logs, pubs = zip(*messages)
        channels, counts = self._channels, self.message_counts
        head = np.zeros(m, _MESSAGE_HEAD)
        cid = np.array([channels[t] for t in topics], dtype=np.uint16)
        log = np.array(logs, dtype=np.int64)
        head["op"] = 0x05
        head["len"] = np.fromiter(map(len, datas), dtype=np.int64, count=m) + 22
        head["cid"] = cid
        head["log"] = log
        head["pub"] = [lt if pt is None else pt for lt, pt in zip(logs, pubs)]
        seq = np.empty(m, dtype=np.int64)
        by_cid = {c: t for t, c in channels.items()}
        for c in np.unique(cid).tolist():        # the sequence numbers: per topic, in order
            mask = cid == c
            n = int(mask.sum())
            seq[mask] = counts[by_cid[c]] + np.arange(n)
            counts[by_cid[c]] += n
        head["seq"] = seq
        hb = head.tobytes()
        hs = _MESSAGE_HEAD.itemsize
        parts = [None] * (2 * m)
        parts[0::2] = [hb[i:i + hs] for i in range(0, m * hs, hs)]
        parts[1::2] = datas
        lo, hi = int(log.min()), int(log.max())
        self.start_ns = lo if self.start_ns is None else min(self.start_ns, lo)
        self.end_ns = hi if self.end_ns is None else max(self.end_ns, hi)
        self.bytes_written += int(head["len"].sum()) - 22 * m
        if stats.message_count == 0:
            stats.message_start_time = lo
        else:
            stats.message_start_time = min(lo, stats.message_start_time)
        stats.message_end_time = max(hi, stats.message_end_time)
        stats.message_count += m
        uniq, first, n_each = np.unique(cid, return_index=True, return_counts=True)
        for k in np.argsort(first).tolist():    # in order of first appearance, as write
            stats.channel_message_counts[int(uniq[k])] += int(n_each[k])
        ends = np.cumsum(head["len"].astype(np.int64) + 9)   # each record's end in the batch
        i = 0
        while i < m:
            base = chunk.count - (int(ends[i - 1]) if i else 0)
            # the chunk ends after the first message that takes it beyond chunk_size
            j = min(m, int(np.searchsorted(ends, size - base, side="right")) + 1)
            offsets = base + np.concatenate(([ends[i - 1]] if i else [0], ends[i:j - 1]))
            if chunk.num_messages == 0:
                chunk.message_start_time = int(log[i])
            chunk.message_start_time = min(chunk.message_start_time, int(log[i:j].min()))
            chunk.message_end_time = max(chunk.message_end_time, int(log[i:j].max()))
            chunk.num_messages += j - i
            seg = cid[i:j]
            first = np.unique(seg, return_index=True)
            for c in first[0][np.argsort(first[1])].tolist():   # in order of first appearance
                mask = seg == c
                if c not in chunk.message_indices:
                    chunk.message_indices[c] = _packed_message_index()(channel_id=c, records=[])
                chunk.message_indices[c].records += zip(log[i:j][mask].tolist(),
                                                        offsets[mask].tolist())
            self._guard(lambda: chunk.record_writer.write(b"".join(parts[2 * i:2 * j])))
            self._guard(w._Writer__maybe_finalize_chunk)
            i = j
        if time.monotonic() - self._last_flush >= self.flush_period_s:
            self.flush()

    def add_metadata(self, name, data):
        """Write a metadata record (string keys and values).

        Parameters
        ----------
        name : str
        data : dict
            Values are converted with ``str``.
        """
        self._guard(lambda: self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()}))

    def flush(self):
        """Finish the current chunk and flush it to disk."""
        self._guard(self._writer.flush)
        self._last_flush = time.monotonic()

    def rosbag2_metadata(self):
        """The rosbag2 metadata mapping (``rosbag2_bagfile_information`` content).

        Returns
        -------
        dict
        """
        start = self.start_ns or 0
        duration = (self.end_ns - start) if self.end_ns is not None else 0
        count = sum(self.message_counts.values())
        comp = "" if self.compression is Compression.NONE else self.compression.value
        return {
            "version": ROSBAG2_METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t, "type": ty, "serialization_format": MESSAGE_ENCODING,
                                    "offered_qos_profiles": [q.to_dict()],
                                    "type_description_hash": h},
                 "message_count": self.message_counts[t]}
                for t, (ty, q, h) in self._topics.items()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.mcap_path.name],
            "files": [{"path": self.mcap_path.name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": {"chunk_compression": comp} if comp else None,
            "ros_distro": ROS_DISTRO,
        }

    def close(self):
        """Write the rosbag2 metadata record and the summary; close the file."""
        if self.closed:
            return
        self.closed = True
        meta = self.rosbag2_metadata()
        try:
            self._writer.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(meta, sort_keys=False)})
            self._writer.finish()
            self._file.close()
            if self.is_directory:
                (self.bag_dir / "metadata.yaml").write_text(
                    yaml.safe_dump({"rosbag2_bagfile_information": meta}, sort_keys=False))
        except OSError as exc:
            raise RecordingError(f"closing {self.mcap_path} failed: {exc.strerror or exc}") from None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
