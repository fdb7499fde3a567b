"""Hand-written CDR packers against rclpy's own (de)serialisation (no DDS)."""

import pytest
from rclpy.serialization import deserialize_message

from brake_squeal.sim.cdr import pack_bool, pack_squeal_risk


@pytest.mark.parametrize("reason", ["", "mode coupling", "héllo µ"])
def test_squeal_risk(reason):
    from brake_squeal_msgs.msg import SquealRisk
    vals = (105.1, -0.0023, 7169.5, -0.01, -0.6, 2.5, 100.0)
    m = deserialize_message(pack_squeal_risk(12, 345, True, 2, vals, reason), SquealRisk)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (12, 345, "")
    assert m.squeal is True and m.level == SquealRisk.LEVEL_SQUEAL
    assert (m.max_real_part, m.min_damping_ratio, m.squeal_freq_hz, m.hopf_margin, m.speed_margin,
            m.sliding_speed, m.brake_force) == vals
    assert m.reason == reason
    assert pack_squeal_risk(1, 2, False, 0, vals, reason) == pack_squeal_risk(1, 2, False, 0, vals, reason)


def test_bool():
    from std_msgs.msg import Bool
    assert deserialize_message(pack_bool(True), Bool).data is True
    assert deserialize_message(pack_bool(False), Bool).data is False


@pytest.mark.parametrize("n", [0, 1, 3, 8])
def test_vibration_with_modes_decodes_independently(n):
    """The per-mode arrays (fixed-layout fast path for n >= 1) decode with rclpy and with
    mcap_ros2's pure-Python decoder of the message definition."""
    from brake_squeal_msgs.msg import VibrationState
    from cdrtools import decode
    from brake_squeal.sim.cdr import pack_vibration
    vals = tuple(0.5 + i for i in range(11))
    modes = tuple(tuple(float(k * 10 + i) for i in range(n)) for k in range(3))
    raw = pack_vibration(7, 9, vals, modes)
    m = deserialize_message(raw, VibrationState)
    assert [list(m.mode_y_dot), list(m.mode_y_dot_peak), list(m.mode_dominant_freq_hz)] == \
        [list(a) for a in modes]
    name = "brake_squeal_msgs/msg/VibrationState"
    d = decode(name, raw)
    assert (d.y_dot, list(d.mode_y_dot), list(d.mode_dominant_freq_hz)) == (3.5, list(modes[0]),
                                                                             list(modes[2]))


def test_squeal_risk_with_modes_decodes_independently():
    from brake_squeal_msgs.msg import SquealRisk
    from cdrtools import decode
    vals = (105.1, -0.0023, 7169.5, -0.01, -0.6, 2.5, 100.0)
    arrays = (("low", "m7nd"), (2, 1), (True, False), (4000.0, 7169.5), (250.0, 4.0),
              (-0.05, 0.02), (4.7, 2.7))
    raw = pack_squeal_risk(12, 345, True, 2, vals, "mode low: ...", arrays)
    m = deserialize_message(raw, SquealRisk)
    d = decode("brake_squeal_msgs/msg/SquealRisk", raw)
    for msg in (m, d):
        assert list(msg.mode_names) == ["low", "m7nd"] and list(msg.mode_level) == [2, 1]
        assert [bool(b) for b in msg.mode_squeal] == [True, False]
        assert list(msg.mode_critical_speed) == [4.7, 2.7] and msg.reason == "mode low: ..."


@pytest.mark.parametrize("n", [0, 1, 7, 1024])
def test_audio_messages_and_temperature_against_rclpy(n):
    """AudioDataStamped, AudioInfo and Temperature packed by hand decode with rclpy, and the
    parsers read what rclpy serialises (padding bytes aside, which rclpy leaves as they are)."""
    from audio_common_msgs.msg import AudioDataStamped, AudioInfo
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Temperature
    from brake_squeal.sim import cdr
    data = bytes(range(256)) * (n // 256) + bytes(range(n % 256))
    m = deserialize_message(cdr.pack_audio_data_stamped(5, 7, data, "mic"), AudioDataStamped)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (5, 7, "mic")
    assert bytes(m.audio.data) == data
    stamp, view = cdr.parse_audio_data_stamped(serialize_message(m))
    assert stamp == 5_000_000_007 and bytes(view) == data
    for ch, rate, fmt, coding in ((1, 48000, "S16LE", "wave"), (3, 44100, "F32LE", "mp3"), (255, 1, "", "")):
        info = AudioInfo(channels=ch, sample_rate=rate, sample_format=fmt, bitrate=rate * 16,
                         coding_format=coding)
        assert deserialize_message(cdr.pack_audio_info(ch, rate, fmt, rate * 16, coding), AudioInfo) == info
        assert cdr.parse_audio_info(serialize_message(info)) == dict(
            channels=ch, sample_rate=rate, sample_format=fmt, bitrate=rate * 16, coding_format=coding)
    t = deserialize_message(cdr.pack_temperature(3, 4, 155.25, 0.5), Temperature)
    assert (t.header.stamp.sec, t.header.stamp.nanosec, t.temperature, t.variance) == (3, 4, 155.25, 0.5)
    assert cdr.parse_temperature(serialize_message(t)) == (3_000_000_004, 155.25)


@pytest.mark.parametrize("bands", [0, 1, 12])
def test_measured_noise_against_rclpy(bands):
    from brake_squeal_msgs.msg import MeasuredNoise
    from brake_squeal.sim.cdr import MEASURED_FLOAT_FIELDS, pack_measured_noise
    vals = (71.5, 2011.25, 73.0, 70.0, 0.125)
    centres = tuple(1250.0 * 10 ** (i / 10) for i in range(bands))
    levels = tuple(50.0 + i for i in range(bands))
    raw = pack_measured_noise(12_000_000_345, True, vals, False, True, centres, levels, "mode b",
                              True, 2010.0)
    m = deserialize_message(raw, MeasuredNoise)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 345)
    assert m.squeal is True and m.calibrated is False and m.clipped is True
    assert tuple(getattr(m, f) for f in MEASURED_FLOAT_FIELDS) == vals
    assert tuple(m.band_center_hz) == centres and tuple(m.band_level_dba) == levels
    assert m.mode_name == "mode b" and m.predicted_squeal is True and m.predicted_freq_hz == 2010.0


@pytest.mark.parametrize("name", ["wheel", "", "wheel_joint", "héllo µ"])
def test_one_joint_fast_path_is_the_general_packing(name):
    """pack_joint_state's one-joint fast path (a template, stamp and velocity patched in) gives
    the general packer's bytes, and rclpy reads them."""
    from sensor_msgs.msg import JointState
    from brake_squeal.sim import cdr
    for sec, nsec, v in ((0, 0, 0.0), (1_700_000_000, 999_999_999, -31.25), (-3, 5, 1e300)):
        raw = cdr.pack_joint_state(sec, nsec, name, v)
        assert raw == cdr._pack_joint_state(sec, nsec, name, v)
        m = deserialize_message(raw, JointState)
        assert (m.header.stamp.sec, m.header.stamp.nanosec, list(m.name), list(m.velocity)) == \
            (sec, nsec, [name], [v])
        assert list(m.position) == [] and list(m.effort) == []


def test_joint_state_layout_of_the_last_payload_is_checked():
    """:func:`joint_state_layout` reuses the last full parse's offsets for a payload laid out
    the same way; every other layout (names, frame_id, counts, size, byte order) is parsed in
    full. Each payload of a mixed sequence, parsed after its predecessor, gives what rclpy
    decodes (exact: the same float64 bytes)."""
    import random
    import numpy as np
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from brake_squeal.sim import cdr
    rng = random.Random(7)
    layouts = [([], [], [], [], ""), (["wheel"], [], [25.0], [], ""), (["wheel"], [], [25.0], [], "f"),
               (["wheeL"], [], [25.0], [], ""), (["wheel"], [0.5], [25.0], [], ""),
               (["wheel"], [], [25.0, 1.0], [], ""), (["wheel"], [], [25.0], [2.0], ""),
               (["a", "wheel"], [1.0, 2.0], [3.0, 4.0], [5.0], "abc"), (["wheel"], [], [], [], "")]
    seq = [rng.choice(layouts) for _ in range(300)]
    for names, pos, vel, eff, fid in seq:
        scale = rng.uniform(-2.0, 2.0)
        js = JointState(name=names, position=[p * scale for p in pos],
                        velocity=[v * scale for v in vel], effort=eff)
        js.header.frame_id = fid
        js.header.stamp.sec, js.header.stamp.nanosec = rng.randrange(1 << 30), rng.randrange(10**9)
        raw = serialize_message(js)
        want = js.header.stamp.sec * 10**9 + js.header.stamp.nanosec
        for with_names in (True, False):
            stamp, got_names, got_vel = cdr.parse_joint_state(raw, with_names)
            assert stamp == want
            assert got_names == (names if with_names else len(names))
            assert np.array_equal(got_vel, js.velocity)
    raw = cdr.pack_joint_state(1, 2, "wheel", 25.0)      # (no trailing bytes: rclpy's may have)
    assert cdr.parse_joint_state(raw, False)[2] == (25.0,)
    with pytest.raises(ValueError):                       # the same, truncated, right after it
        cdr.parse_joint_state(raw[:-8], False)
