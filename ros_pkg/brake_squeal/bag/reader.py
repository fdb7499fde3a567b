"""Reading MCAP recordings (files or rosbag2 bag directories), robust to damage.

Owns: :class:`Bag` (info, messages, a pure-Python CDR decoder), the damage report.
May import: ``mcap``, ``mcap_ros2``, ``bag.writer`` (encodings), the core errors; never rclpy.

Records are read with a linear scan, so a file whose writer was killed (no
summary, possibly a half-written last chunk) yields everything up to the
damage; :attr:`Bag.damage` then says what stopped the scan. Files that are
empty, not MCAP, or hold no ROS 2 channels raise :class:`BagReadError`.
"""

import contextlib
import io
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from brake_squeal.errors import BrakeSquealError
from brake_squeal.bag.writer import MESSAGE_ENCODING, SCHEMA_ENCODING

__all__ = ["BagReadError", "RecordedMessage", "TopicInfo", "BagInfo", "Bag", "resolve_mcap_files"]

_MAGIC = b"\x89MCAP0\r\n"
#: Largest record accepted (guards against corrupted length fields) [bytes].
_RECORD_LIMIT = 256 << 20


class BagReadError(BrakeSquealError, ValueError):
    """A recording is missing, empty, not MCAP, or unusable."""


@dataclass
class RecordedMessage:
    """One message as recorded.

    Attributes
    ----------
    topic, type_name : str
    log_time_ns, publish_time_ns : int
        [ns] (node clock).
    data : bytes
        CDR payload.
    """

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class TopicInfo:
    """A recorded topic.

    Attributes
    ----------
    name, type_name : str
    count : int
        Messages read.
    offered_qos_profiles : str
        YAML from the channel metadata ("" if absent).
    type_hash : str
    """

    name: str
    type_name: str
    count: int = 0
    offered_qos_profiles: str = ""
    type_hash: str = ""


@dataclass
class BagInfo:
    """What ``ros2 bag info`` shows, plus the damage found.

    Attributes
    ----------
    files : list of Path
    size_bytes : int
    start_ns, end_ns : int or None
        First and last log time [ns].
    message_count : int
    topics : list of TopicInfo
    compression : list of str
        Chunk compressions found ("" = none).
    profile, library : str
    has_summary : bool
        False when the file ends without its summary (e.g. the writer was killed).
    damage : str or None
        Why the scan stopped early, if it did.
    metadata : dict of str to dict
        Metadata records (``rosbag2``, ``brake_squeal_params``, ...).
    """

    files: list
    size_bytes: int
    start_ns: int = None
    end_ns: int = None
    message_count: int = 0
    topics: list = field(default_factory=list)
    compression: list = field(default_factory=list)
    profile: str = ""
    library: str = ""
    has_summary: bool = False
    damage: str = None
    metadata: dict = field(default_factory=dict)

    @property
    def duration_s(self):
        """float: last minus first log time [s] (0 without messages)."""
        return 0.0 if self.start_ns is None else (self.end_ns - self.start_ns) * 1e-9


def resolve_mcap_files(path):
    """MCAP files of a recording: the file itself, or a bag directory's files.

    Parameters
    ----------
    path : str or os.PathLike
        ``*.mcap`` file, or a rosbag2 directory (``metadata.yaml`` lists the
        files; without it every ``*.mcap`` inside, sorted).

    Returns
    -------
    list of Path

    Raises
    ------
    BagReadError
        Missing path, or a directory without MCAP files.
    """
    p = Path(path)
    if not p.exists():
        raise BagReadError(f"recording not found: {p}")
    if p.is_file():
        return [p]
    meta = p / "metadata.yaml"
    files = []
    if meta.is_file():
        try:
            doc = yaml.safe_load(meta.read_text()) or {}
            rel = doc["rosbag2_bagfile_information"]["relative_file_paths"]
            files = [p / r for r in rel if (p / r).is_file()]
        except (yaml.YAMLError, KeyError, TypeError):
            files = []
    if not files:
        files = sorted(p.glob("*.mcap"))
    if not files:
        raise BagReadError(f"no MCAP file in bag directory {p}")
    return files


class Bag:
    """A recording opened for reading.

    Parameters
    ----------
    path : str or os.PathLike
        MCAP file or rosbag2 bag directory.

    Raises
    ------
    BagReadError
        Missing, empty or non-MCAP input.
    """

    def __init__(self, path):
        self.path = Path(path)
        self.files = resolve_mcap_files(path)
        for f in self.files:
            try:
                with open(f, "rb") as fh:
                    head = fh.read(len(_MAGIC))
            except OSError as exc:
                raise BagReadError(f"cannot read {f}: {exc.strerror or exc}") from None
            if not head:
                raise BagReadError(f"{f} is empty")
            if head != _MAGIC:
                raise BagReadError(f"{f} is not an MCAP file (bad magic)")
        self.damage = None
        self._info = None
        self._schemas = {}          # schema name -> Schema record, filled by every scan

    def messages(self, topics=None):
        """Iterate messages in file order (log-time order for our writers).

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics.

        Yields
        ------
        RecordedMessage
        """
        wanted = None if topics is None else set(topics)
        for f in self.files:
            yield from self._scan(f, wanted, None)

    def info(self):
        """Scan the whole recording and summarise it.

        Returns
        -------
        BagInfo
        """
        if self._info is None:
            info = BagInfo(files=list(self.files), size_bytes=sum(f.stat().st_size for f in self.files))
            for f in self.files:
                for _ in self._scan(f, None, info):
                    pass
            info.damage = self.damage
            self._info = info
        return self._info

    def topic_types(self):
        """dict of str to str: topic name to ``pkg/msg/Type``."""
        return {t.name: t.type_name for t in self.info().topics}

    def _scan(self, f, wanted, info):
        from mcap.records import Channel, Footer, Header, Metadata, Schema
        schemas, channels = {}, {}
        topics = {} if info is None else {t.name: t for t in info.topics}
        try:
            fh = open(f, "rb")
        except OSError as exc:
            raise BagReadError(f"cannot read {f}: {exc.strerror or exc}") from None
        with fh:
            records = _records(fh)
            while True:
                try:
                    r = next(records)
                except StopIteration:
                    break
                except _ChunkError as exc:
                    self.damage = f"{f.name}: corrupted chunk ({_describe(exc.__cause__ or exc)})"
                    break
                except Exception as exc:  # noqa: BLE001 - any damage ends the scan cleanly
                    self.damage = f"{f.name}: {_describe(exc)} at byte {fh.tell()}"
                    break
                if type(r) is tuple:                  # a message (the bulk: no record object)
                    channel_id, log_time, publish_time, data = r
                    ch = channels.get(channel_id)
                    if ch is None:
                        self.damage = f"{f.name}: message on unknown channel {channel_id}"
                        return
                    if info is not None:
                        topics[ch.topic].count += 1
                        info.message_count += 1
                        info.start_ns = log_time if info.start_ns is None else min(info.start_ns, log_time)
                        info.end_ns = log_time if info.end_ns is None else max(info.end_ns, log_time)
                    if wanted is not None and ch.topic not in wanted:
                        continue
                    s = schemas.get(ch.schema_id)
                    yield RecordedMessage(ch.topic, s.name if s else "", log_time, publish_time, data)
                elif isinstance(r, str):              # a chunk's compression
                    if info is not None:
                        info.compression = sorted(set(info.compression) | {r})
                elif isinstance(r, Header):
                    if info is not None:
                        info.profile, info.library = r.profile, r.library
                elif isinstance(r, Schema):
                    schemas[r.id] = r
                    self._schemas[r.name] = r
                elif isinstance(r, Channel):
                    channels[r.id] = r
                    if info is not None and r.topic not in topics:
                        s = schemas.get(r.schema_id)
                        t = TopicInfo(r.topic, s.name if s else "", 0,
                                      r.metadata.get("offered_qos_profiles", ""),
                                      r.metadata.get("topic_type_hash", ""))
                        topics[r.topic] = t
                        info.topics.append(t)
                elif isinstance(r, Metadata):
                    if info is not None:
                        info.metadata[r.name] = dict(r.metadata)
                elif isinstance(r, Footer):
                    if info is not None:
                        info.has_summary = True

    def decoder(self):
        """A function ``decode(RecordedMessage) -> object`` (pure-Python CDR, no rclpy).

        Schemas must be ``ros2msg`` with ``cdr`` messages; others raise
        :class:`BagReadError` on first use.

        Returns
        -------
        callable
        """
        from mcap_ros2.decoder import DecoderFactory
        factory = DecoderFactory()
        if not self._schemas:
            self.info()             # one scan collects the schemas (cached for later calls)
        schemas = self._schemas
        cache = {}

        def decode(m):
            fn = cache.get(m.type_name)
            if fn is None:
                entry = schemas.get(m.type_name)
                if entry is None:
                    raise BagReadError(f"no schema for {m.type_name!r} on {m.topic}")
                if entry.encoding != SCHEMA_ENCODING:
                    raise BagReadError(f"unsupported schema encoding {entry.encoding!r} for {m.type_name}")
                try:
                    with _quiet():   # the vendored .msg parser prints on errors
                        fn = factory.decoder_for(MESSAGE_ENCODING, entry)
                except Exception as exc:  # noqa: BLE001
                    raise BagReadError(f"cannot parse schema of {m.type_name}: {_describe(exc)}") from None
                if fn is None:
                    raise BagReadError(f"no decoder for {m.type_name}")
                cache[m.type_name] = fn
            try:
                with _quiet():
                    return fn(m.data)
            except Exception as exc:  # noqa: BLE001
                raise BagReadError(f"cannot decode a {m.type_name} message on {m.topic} at "
                                   f"{m.log_time_ns} ns: {_describe(exc)}") from None
        return decode


@contextlib.contextmanager
def _quiet():
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        yield


def _describe(exc):
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}{': ' + msg if msg else ''}"[:200]


class _ChunkError(ValueError):
    """A chunk that does not decompress, fails its CRC or holds a broken record."""


_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_METADATA = (
    0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x0C)
_RECORD = struct.Struct("<BQ")              # opcode, content length [bytes]
_MESSAGE = struct.Struct("<HIQQ")           # channel id, sequence, log time, publish time [ns]
_CHUNK = struct.Struct("<QQQII")            # start, end [ns], uncompressed size, crc, len(compression)


def _records(fh):
    """The records of the MCAP file ``fh`` in file order, read in bulk: each message (in a
    chunk or not) as a tuple ``(channel_id, log_time_ns, publish_time_ns, data)``, each
    chunk first as its compression (str), the header, schemas, channels, metadata and the
    footer as mcap's record objects (parsed by mcap); the index, statistics, attachment and
    summary-offset records are skipped. A scan that ends before the footer raises
    (``EOFError``, or :class:`_ChunkError` for a damaged chunk; mcap's ``StreamReader`` with
    ``breakup_chunk(validate_crc=True)`` reads the same, record by record).

    The messages are the bulk of a recording: reading them with ``struct`` from the
    decompressed chunk (no stream object per field, no record object per message) is what
    makes a recording's read a small part of ``resimulate``.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Footer, Header, Metadata, Schema
    readers = {_OP_HEADER: Header.read, _OP_FOOTER: Footer.read, _OP_SCHEMA: Schema.read,
               _OP_CHANNEL: Channel.read, _OP_METADATA: Metadata.read}

    def parse(op, content):
        return readers[op](ReadDataStream(io.BytesIO(content)))

    if fh.read(len(_MAGIC)) != _MAGIC:
        raise ValueError("bad magic")
    while True:
        head = fh.read(_RECORD.size)
        if len(head) < _RECORD.size:
            raise EOFError("end of file before the footer")
        op, length = _RECORD.unpack(head)
        if length > _RECORD_LIMIT:
            raise ValueError(f"record of {length} bytes (opcode {op:#x}) over the limit")
        content = fh.read(length)
        if len(content) < length:
            raise EOFError(f"truncated record (opcode {op:#x})")
        if op == _OP_MESSAGE:
            ch, _seq, log_time, publish_time = _MESSAGE.unpack_from(content)
            yield ch, log_time, publish_time, content[_MESSAGE.size:]
        elif op == _OP_CHUNK:
            try:
                data, compression = _chunk_data(content)
            except Exception as exc:  # noqa: BLE001 - whatever the decompressor raises
                raise _ChunkError(str(exc)) from exc
            yield compression
            end, off = len(data), 0
            while off < end:
                if off + _RECORD.size > end:
                    raise _ChunkError("truncated record in chunk")
                op, length = _RECORD.unpack_from(data, off)
                off += _RECORD.size
                if off + length > end:
                    raise _ChunkError("truncated record in chunk")
                if op == _OP_MESSAGE:
                    ch, _seq, log_time, publish_time = _MESSAGE.unpack_from(data, off)
                    yield ch, log_time, publish_time, data[off + _MESSAGE.size:off + length]
                elif op in (_OP_SCHEMA, _OP_CHANNEL):
                    try:
                        rec = parse(op, data[off:off + length])
                    except Exception as exc:  # noqa: BLE001
                        raise _ChunkError(str(exc)) from exc
                    yield rec
                off += length
        elif op in readers:
            rec = parse(op, content)
            yield rec
            if op == _OP_FOOTER:
                return


def _chunk_data(content):
    """(uncompressed records, compression) of a Chunk record's ``content``, its CRC checked
    (mcap's ``get_chunk_data_stream`` with ``validate_crc=True``)."""
    start, end, size, crc, n = _CHUNK.unpack_from(content)
    o = _CHUNK.size
    compression = content[o:o + n].decode("utf-8")
    (n_data,) = struct.unpack_from("<Q", content, o + n)
    o += n + 8
    data = content[o:o + n_data]
    if len(data) < n_data:
        raise ValueError("truncated chunk data")
    if compression == "zstd":
        import zstandard
        data = zstandard.decompress(data, size)
    elif compression == "lz4":
        import lz4.frame
        data = lz4.frame.decompress(data)
    elif compression:
        raise ValueError(f"unsupported compression {compression!r}")
    if crc != 0 and zlib.crc32(data) != crc:
        raise ValueError(f"crc validation failed in Chunk, expected: {crc}, calculated: {zlib.crc32(data)}")
    return data, compression
