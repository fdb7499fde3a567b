"""The damage-tolerant reader: truncated, corrupted, empty, non-MCAP, bag directories."""

import pytest

from brake_squeal.bag.reader import Bag, BagReadError, resolve_mcap_files

from bagtools import synthetic_run


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    f = tmp_path_factory.mktemp("bag") / "run.mcap"
    synthetic_run(f, duration_s=1.0, chunk_size=16 * 1024)
    return f


def test_info_counts(run_file):
    info = Bag(run_file).info()
    assert info.message_count == 3000 + 50
    assert {t.name: t.count for t in info.topics}["/brake_squeal/risk"] == 50
    assert info.duration_s == pytest.approx(0.999)
    assert info.has_summary and info.damage is None and info.profile == "ros2"


def test_decoder(run_file):
    bag = Bag(run_file)
    dec = bag.decoder()
    msgs = [dec(m) for m in bag.messages(["/wheel/speed"])]
    assert len(msgs) == 1000 and list(msgs[0].velocity) == [50.0]


@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.95])
def test_truncated_reads_up_to_damage(run_file, tmp_path, fraction):
    data = run_file.read_bytes()
    f = tmp_path / "cut.mcap"
    f.write_bytes(data[: int(len(data) * fraction)])
    bag = Bag(f)
    info = bag.info()
    assert 0 < info.message_count <= 3050 and not info.has_summary
    assert info.damage and "cut.mcap" in info.damage
    assert sum(1 for _ in bag.messages()) == info.message_count


def test_corrupted_chunk_is_reported(run_file, tmp_path):
    data = bytearray(run_file.read_bytes())
    zstd_frames = [i for i in range(len(data) - 4) if data[i:i + 4] == b"\x28\xb5\x2f\xfd"]
    mid = zstd_frames[len(zstd_frames) // 2] + 40          # inside a compressed chunk
    data[mid:mid + 64] = bytes(64)
    f = tmp_path / "bad.mcap"
    f.write_bytes(bytes(data))
    info = Bag(f).info()
    assert info.damage is not None and info.message_count < 3050


@pytest.mark.parametrize("content,match", [(b"", "is empty"), (b"PAR1 not mcap at all", "not an MCAP file")])
def test_not_mcap(tmp_path, content, match):
    f = tmp_path / "x.mcap"
    f.write_bytes(content)
    with pytest.raises(BagReadError, match=match):
        Bag(f)


def test_missing_and_empty_directory(tmp_path):
    with pytest.raises(BagReadError, match="recording not found"):
        Bag(tmp_path / "nope.mcap")
    (tmp_path / "d").mkdir()
    with pytest.raises(BagReadError, match="no MCAP file in bag directory"):
        resolve_mcap_files(tmp_path / "d")


def test_unknown_schema_encoding(tmp_path):
    from mcap.writer import Writer
    f = tmp_path / "proto.mcap"
    with open(f, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        sid = w.register_schema("pkg.Thing", "protobuf", b"\x00")
        cid = w.register_channel("/thing", "protobuf", sid)
        w.add_message(cid, log_time=1, data=b"\x01", publish_time=1)
        w.finish()
    bag = Bag(f)
    m = next(bag.messages())
    with pytest.raises(BagReadError, match="unsupported schema encoding 'protobuf'"):
        bag.decoder()(m)


def _mcap_messages(path):
    """(topic, log time, publish time, data) of every message, by mcap's own record reader
    (the independent decoder of the bulk read)."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader
    channels, out = {}, []
    with open(path, "rb") as fh:
        for r in StreamReader(fh, validate_crcs=True).records:
            if isinstance(r, Channel):
                channels[r.id] = r.topic
            elif isinstance(r, Message):
                out.append((channels[r.channel_id], r.log_time, r.publish_time, bytes(r.data)))
    return out


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_bulk_read_equals_mcap_reader(tmp_path, compression):
    """Every message, byte for byte and in order, as mcap's StreamReader reads it, for each
    chunk compression (small chunks: many chunk boundaries) and for the recordings shipped."""
    from pathlib import Path
    f = tmp_path / f"{compression}.mcap"
    synthetic_run(f, duration_s=0.5, chunk_size=4 * 1024, compression=compression)
    files = [f] + sorted(Path(__file__).resolve().parents[1].joinpath("recordings").glob("*.mcap"))
    for path in files:
        got = [(m.topic, m.log_time_ns, m.publish_time_ns, m.data) for m in Bag(path).messages()]
        assert got == _mcap_messages(path), path
    info = Bag(f).info()
    assert info.compression == ["" if compression == "none" else compression]   # as mcap names it
