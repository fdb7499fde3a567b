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
        from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader
        schemas, channels = {}, {}
        topics = {} if info is None else {t.name: t for t in info.topics}
        try:
            fh = open(f, "rb")
        except OSError as exc:
            raise BagReadError(f"cannot read {f}: {exc.strerror or exc}") from None
        with fh:
            reader = StreamReader(fh, emit_chunks=True, record_size_limit=_RECORD_LIMIT)
            records = reader.records
            while True:
                try:
                    rec = next(records)
                except StopIteration:
                    break
                except Exception as exc:  # noqa: BLE001 - any damage ends the scan cleanly
                    self.damage = f"{f.name}: {_describe(exc)} at byte {fh.tell()}"
                    break
                if isinstance(rec, Chunk):
                    try:
                        from mcap.stream_reader import breakup_chunk
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception as exc:  # noqa: BLE001
                        self.damage = f"{f.name}: corrupted chunk ({_describe(exc)})"
                        break
                    if info is not None:
                        info.compression = sorted(set(info.compression) | {rec.compression})
                else:
                    inner = [rec]
                for r in inner:
                    if isinstance(r, Header) and info is not None:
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
                    elif isinstance(r, Metadata) and info is not None:
                        info.metadata[r.name] = dict(r.metadata)
                    elif isinstance(r, Footer) and info is not None:
                        info.has_summary = True
                    elif isinstance(r, Message):
                        ch = channels.get(r.channel_id)
                        if ch is None:
                            self.damage = f"{f.name}: message on unknown channel {r.channel_id}"
                            return
                        if info is not None:
                            topics[ch.topic].count += 1
                            info.message_count += 1
                            info.start_ns = r.log_time if info.start_ns is None else min(info.start_ns, r.log_time)
                            info.end_ns = r.log_time if info.end_ns is None else max(info.end_ns, r.log_time)
                        if wanted is not None and ch.topic not in wanted:
                            continue
                        s = schemas.get(ch.schema_id)
                        yield RecordedMessage(ch.topic, s.name if s else "", r.log_time,
                                              r.publish_time, bytes(r.data))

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
