"""MCAP writing in the ROS 2 profile; read back by mcap, mcap_ros2 and rosbags."""

from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from brake_squeal.bag import writer as R
from brake_squeal.errors import ParameterError

from bagtools import encode, synthetic_run


def test_message_definition_has_dependencies():
    text = R.message_definition("brake_squeal_msgs/msg/SquealRisk")
    assert text.startswith("#") or "bool squeal" in text
    assert "=" * 80 + "\nMSG: std_msgs/msg/Header\n" in text
    assert "MSG: builtin_interfaces/msg/Time" in text
    diag = R.message_definition("diagnostic_msgs/msg/DiagnosticArray")
    assert diag.count("MSG: ") == 4            # Header, Time, DiagnosticStatus, KeyValue
    assert R.type_description_hash("std_msgs/msg/Bool").startswith("RIHS01_")
    with pytest.raises(ParameterError, match="unknown message type"):
        R.message_definition("nosuch_msgs/msg/Thing")
    with pytest.raises(ParameterError, match="pkg/msg/Type"):
        R.message_definition("Bool")


def test_profile_schema_channel_metadata(tmp_path):
    f = tmp_path / "run.mcap"
    synthetic_run(f, duration_s=0.2)
    with open(f, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert all(s.encoding == "ros2msg" for s in schemas.values())
        chans = {c.topic: c for c in summary.channels.values()}
        assert all(c.message_encoding == "cdr" for c in chans.values())
        qos = yaml.safe_load(chans["/brake/pressure"].metadata["offered_qos_profiles"])
        assert qos[0]["reliability"] == "best_effort" and qos[0]["durability"] == "volatile"
        assert chans["/brake/pressure"].metadata["topic_type_hash"].startswith("RIHS01_")
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        ros = yaml.safe_load(meta["rosbag2"]["serialized_metadata"])
        assert ros["ros_distro"] == "jazzy" and ros["storage_identifier"] == "mcap"
        assert meta["brake_squeal_params"]["pad_radius"] == "0.1"
        decoded = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/brake_squeal/risk"])]
        assert len(decoded) == 10 and decoded[0].reason == "test"


def test_rosbags_reads_file_and_bag_directory(tmp_path):
    from rosbags.highlevel import AnyReader
    synthetic_run(tmp_path / "bag", duration_s=0.1)
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["relative_file_paths"] == ["bag_0.mcap"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts["/brake/pressure"] == 100 and counts["/brake_squeal/risk"] == 5
    for paths in ([tmp_path / "bag"], [tmp_path / "bag" / "bag_0.mcap"]):
        with AnyReader(paths) as reader:
            seen = {}
            for conn, _, raw in reader.messages():
                msg = reader.deserialize(raw, conn.msgtype)
                seen[conn.topic] = seen.get(conn.topic, 0) + 1
            assert seen["/wheel/speed"] == 100 and msg is not None


def test_refuses_to_overwrite_and_bad_options(tmp_path):
    f = tmp_path / "x.mcap"
    R.BagWriter(f).close()
    with pytest.raises(R.RecordingError, match="refusing to overwrite"):
        R.BagWriter(f)
    R.BagWriter(f, overwrite=True).close()
    with pytest.raises(ParameterError, match="compression must be one of"):
        R.BagWriter(tmp_path / "y.mcap", compression="gzip")
    with pytest.raises(ParameterError, match="flush_period_s must be > 0"):
        R.BagWriter(tmp_path / "y.mcap", flush_period_s=0)


def test_unwritable_path(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        import os
        if os.geteuid() == 0:
            target = Path("/proc/brake_squeal_cannot_write.mcap")
        else:
            target = ro / "x.mcap"
        with pytest.raises(R.RecordingError, match="cannot write recording"):
            R.BagWriter(target)
    finally:
        ro.chmod(0o700)


def test_disk_full_raises_recording_error(tmp_path):
    """Writes to /dev/full fail with ENOSPC: the writer reports a RecordingError."""
    w = R.BagWriter(tmp_path / "ok.mcap")
    w._file = open("/dev/full", "wb", buffering=0)
    w._writer._Writer__stream = w._file
    w.add_topic("/brake/pressure", "sensor_msgs/msg/FluidPressure")
    data = encode("sensor_msgs/msg/FluidPressure",
                  {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                   "fluid_pressure": 1.0, "variance": 0.0})
    with pytest.raises(R.RecordingError, match="No space left"):
        for i in range(10):
            w.write("/brake/pressure", data, i)
            w.flush()


@pytest.mark.parametrize("comp", ["none", "lz4", "zstd"])
def test_compression_options(tmp_path, comp):
    from brake_squeal.bag.reader import Bag
    f = tmp_path / f"{comp}.mcap"
    synthetic_run(f, duration_s=0.05, compression=comp)
    info = Bag(f).info()
    assert info.compression == ["" if comp == "none" else comp]
    assert info.message_count == 50 * 3 + 3 and info.has_summary


def test_flush_period_bounds_loss(tmp_path):
    """After flush(), everything written so far is on disk and readable without a summary."""
    from brake_squeal.bag.reader import Bag
    f = tmp_path / "live.mcap"
    w = R.BagWriter(f, flush_period_s=0.01)
    w.add_topic("/brake/pressure", "sensor_msgs/msg/FluidPressure")
    data = encode("sensor_msgs/msg/FluidPressure",
                  {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                   "fluid_pressure": 1.0, "variance": 0.0})
    for i in range(200):
        w.write("/brake/pressure", data, i * 1000)
    w.flush()
    copy = tmp_path / "copy.mcap"            # what a kill -9 would leave: no summary, no footer
    copy.write_bytes(f.read_bytes())
    info = Bag(copy).info()
    assert info.message_count == 200 and not info.has_summary
    w.close()


def test_run_recorder_registers_a_topic_at_its_first_message(tmp_path):
    """A topic the run never carries (no microphone) leaves no empty channel; an unknown type
    fails at start."""
    from brake_squeal.bag.recorder import RunRecorder
    from brake_squeal.sim.cdr import pack_fluid_pressure
    from brake_squeal.sim.topics import TOPICS
    f = tmp_path / "run.mcap"
    topics = {"/brake/pressure": (TOPICS["pressure"].type_name, TOPICS["pressure"].qos),
              "/brake/microphone/audio_stamped": (TOPICS["microphone"].type_name,
                                                  TOPICS["microphone"].qos)}
    rec = RunRecorder(f, topics, {})
    for k in range(3):
        rec.write("/brake/pressure", pack_fluid_pressure(1, k, 1e6), 1_000_000_000 + k)
    rec.close()
    assert rec.error is None and rec.writer.message_counts == {"/brake/pressure": 3}
    with open(f, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert [c.topic for c in summary.channels.values()] == ["/brake/pressure"]
    with pytest.raises(Exception, match="no_such_msgs|NoSuch"):
        RunRecorder(tmp_path / "bad.mcap", {"/x": ("no_such_msgs/msg/NoSuch", TOPICS["pressure"].qos)}, {})
    assert not (tmp_path / "bad.mcap").exists()


@pytest.mark.parametrize("comp", ["none", "zstd"])
def test_write_many_writes_the_same_file_as_write(tmp_path, comp):
    """The bulk path (resimulate's) and the message-by-message path give the same bytes:
    records, sequence numbers, chunk boundaries (a small chunk_size forces several), message
    indexes, statistics and the rosbag2 metadata (same run, so bit for bit)."""
    import random
    rnd = random.Random(1)
    msgs = [(rnd.choice(["/a", "/b", "/c"]), rnd.randbytes(rnd.randrange(1, 300)),
             10**18 + i * 1000 - rnd.randrange(3000), None if i % 3 else 5 + i) for i in range(3000)]
    files = []
    for mode in ("one", "many"):
        (tmp_path / mode).mkdir()
        w = R.BagWriter(tmp_path / mode / "x.mcap", compression=comp, chunk_size=20000,
                        flush_period_s=1e6, metadata={"m": {"a": 1}})
        for t in ("/a", "/b", "/c"):
            w.add_topic(t, "std_msgs/msg/Bool")
        if mode == "one":
            for m in msgs:
                w.write(*m)
        else:
            for k in range(0, len(msgs), 777):
                w.write_many(msgs[k:k + 777])
            w.write_many([])
        w.close()
        files.append((tmp_path / mode / "x.mcap").read_bytes())
    assert files[0] == files[1]
