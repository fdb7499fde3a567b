"""The interface packages of msgs_schema/: audio_common_msgs is upstream's Jazzy 0.4.0 byte for
byte (so its type hashes are upstream's), the installed type descriptions and their hashes,
scripts/build_msgs' check of an audio_common_msgs the environment provides (no cmake build),
and rclpy serialisation of the new types. Fast; no DDS."""

import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = ROOT / "msgs_schema"
AUDIO_SRC = SCHEMA / "audio_common_msgs"
BUILD_MSGS = ROOT / "scripts" / "build_msgs"

# Git blob ids (sha1 of b"blob <size>\0" + content, as `git hash-object` prints them) of
# audio_common_msgs in ros2-gbp/audio_common-release, tag release/jazzy/audio_common_msgs/0.4.0-2
# (commit 191aac7455cb6eba4cfe8d50c9f67c3fe345232c; the same blobs in 0.4.0-1, commit
# 4797ad411dcf891673ece35955d57505478e6d3a, and under audio_common_msgs/ of upstream/0.4.0,
# commit 5f59bffd088190486051df68d2a5b963f51b66bc). LICENSE: the repository's root licence at
# upstream/0.4.0. The .msg files fix the type hashes; the others are shipped verbatim too.
UPSTREAM_BLOBS = {
    "msg/AudioData.msg": "dd2331bbe65eb851a2d14a7265695448e603933f",
    "msg/AudioDataStamped.msg": "30e7e2b16efebb8c7421f080527f22396dc53b55",
    "msg/AudioInfo.msg": "ca4b55e34f856ab02ec3e6af06b0d6584416046b",
    "package.xml": "17e5beabff1bb84741c2e7a602ef1d73556f5cb8",
    "CMakeLists.txt": "e161c8830fda6229d73281a1e38767e64e9bbf76",
    "LICENSE": "c319170e5835b73b7c41de9556ee86104462be40",
}

# RIHS01 type hashes rosidl (Jazzy) generates from those files; computed in this repository's
# venv from the byte-identical definitions (std_msgs/Header's is the PyPI wheel's).
AUDIO_HASHES = {
    "audio_common_msgs/msg/AudioData":
        "RIHS01_a9742fba1567e649bbdba6ae034a72c7ef129b97c7a4da50fd2f3e1bfd8ffa86",
    "audio_common_msgs/msg/AudioDataStamped":
        "RIHS01_6fc679d5a868ed68e4d301f1ef42abecc86140afb57d255656ff2d9e476ea9e3",
    "audio_common_msgs/msg/AudioInfo":
        "RIHS01_b3494d204e513d2cceefae1888e5be3da7c8c8ca31eb277f7b5b62f364bcb1fb",
}
NEW_TYPES = ("audio_common_msgs/msg/AudioData", "audio_common_msgs/msg/AudioDataStamped",
             "audio_common_msgs/msg/AudioInfo", "brake_squeal_msgs/msg/MeasuredNoise")


def _git_blob_id(data):
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def _rihs01(type_description_msg):
    """REP 2011's RIHS01 hash of a type description (as rosidl writes it into the .json): sha256
    of its JSON without the fields' default values, separators ', ' and ': ', keys in order."""
    d = json.loads(json.dumps(type_description_msg))
    for td in [d["type_description"], *d["referenced_type_descriptions"]]:
        for field in td["fields"]:
            del field["default_value"]
    text = json.dumps(d, ensure_ascii=True, allow_nan=False, separators=(", ", ": "))
    return "RIHS01_" + hashlib.sha256(text.encode()).hexdigest()


# -- the sources -----------------------------------------------------------------------------

def test_audio_common_msgs_is_upstream_jazzy_0_4_0_byte_for_byte():
    ours = {p.relative_to(AUDIO_SRC).as_posix(): _git_blob_id(p.read_bytes())
            for p in AUDIO_SRC.rglob("*") if p.is_file() and p.name != "README.md"}
    assert ours == UPSTREAM_BLOBS


def test_audio_common_msgs_manifest_is_upstreams():
    pkg = ET.parse(AUDIO_SRC / "package.xml").getroot()
    assert (pkg.findtext("name"), pkg.findtext("version"), pkg.findtext("license")) == \
        ("audio_common_msgs", "0.4.0", "BSD")
    assert "rosidl_interface_packages" in [e.text for e in pkg.iter("member_of_group")]


def test_packages_are_where_colcon_finds_them():
    found = sorted(p.parent.name for p in SCHEMA.glob("*/package.xml"))
    assert found == ["audio_common_msgs", "brake_squeal_msgs"]
    assert not (SCHEMA / "package.xml").exists()
    for name in found:
        assert ET.parse(SCHEMA / name / "package.xml").getroot().findtext("name") == name
    cmake = (SCHEMA / "brake_squeal_msgs" / "CMakeLists.txt").read_text()
    for msg in sorted((SCHEMA / "brake_squeal_msgs" / "msg").glob("*.msg")):
        assert f'"msg/{msg.name}"' in cmake, msg.name      # registered with rosidl


def test_node_manifest_depends_on_the_audio_messages():
    pkg = ET.parse(ROOT / "ros_pkg" / "package.xml").getroot()
    deps = [e.text for e in pkg.iter("exec_depend")]
    assert "audio_common_msgs" in deps and "brake_squeal_msgs" in deps


# -- what build_msgs installed -----------------------------------------------------------------

def _share_file(type_name, suffix):
    pkg, kind, name = type_name.split("/")
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        f = Path(prefix) / "share" / pkg / kind / f"{name}{suffix}"
        if f.is_file():
            return f
    pytest.fail(f"no share/{pkg}/{kind}/{name}{suffix}: run scripts/build_msgs")


def _type_hashes(type_name):
    return {h["type_name"]: h["hash_string"]
            for h in json.loads(_share_file(type_name, ".json").read_text())["type_hashes"]}


@pytest.mark.parametrize("type_name", NEW_TYPES)
def test_installed_type_description_hash(type_name):
    desc = json.loads(_share_file(type_name, ".json").read_text())
    own = desc["type_hashes"][0]
    assert own["type_name"] == type_name
    assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", own["hash_string"])
    assert _rihs01(desc["type_description_msg"]) == own["hash_string"]
    if type_name in AUDIO_HASHES:
        assert own["hash_string"] == AUDIO_HASHES[type_name]
    pkg, _, name = type_name.split("/")
    src = SCHEMA / pkg / "msg" / f"{name}.msg"
    assert _share_file(type_name, ".msg").read_bytes() == src.read_bytes()


@pytest.mark.parametrize("type_name", ["audio_common_msgs/msg/AudioDataStamped",
                                       "brake_squeal_msgs/msg/MeasuredNoise"])
def test_stamped_types_depend_on_the_installed_header(type_name):
    header = "std_msgs/msg/Header"
    deps = _type_hashes(type_name)
    assert deps[header] == _type_hashes(header)[header]
    assert deps["builtin_interfaces/msg/Time"] == _type_hashes(header)["builtin_interfaces/msg/Time"]
    if type_name.endswith("AudioDataStamped"):
        data = "audio_common_msgs/msg/AudioData"
        assert deps[data] == _type_hashes(data)[data] == AUDIO_HASHES[data]


def test_message_definitions_for_recordings():
    from brake_squeal.bag.writer import message_definition
    sep = "\n" + "=" * 80 + "\n"
    text = message_definition("audio_common_msgs/msg/AudioDataStamped")
    parts = text.split(sep)
    assert parts[0] == (AUDIO_SRC / "msg" / "AudioDataStamped.msg").read_text().rstrip("\n")
    assert [p.split("\n", 1)[0] for p in parts[1:]] == [
        "MSG: std_msgs/msg/Header", "MSG: builtin_interfaces/msg/Time",
        "MSG: audio_common_msgs/msg/AudioData"]
    assert parts[-1].rstrip("\n") == "MSG: audio_common_msgs/msg/AudioData\nuint8[] data"
    text = message_definition("brake_squeal_msgs/msg/MeasuredNoise")
    parts = text.split(sep)
    src = SCHEMA / "brake_squeal_msgs" / "msg" / "MeasuredNoise.msg"
    assert parts[0] == src.read_text().rstrip("\n")
    assert [p.split("\n", 1)[0] for p in parts[1:]] == [
        "MSG: std_msgs/msg/Header", "MSG: builtin_interfaces/msg/Time"]
    assert message_definition("audio_common_msgs/msg/AudioInfo").startswith(
        "# This message contains the audio meta data")


# -- build_msgs: an audio_common_msgs the environment provides -----------------------------------

def _fake_prefix(root, edit=None):
    """A prefix that provides audio_common_msgs' definitions (share/ only), optionally edited."""
    share = root / "share" / "audio_common_msgs"
    shutil.copytree(AUDIO_SRC / "msg", share / "msg")
    shutil.copy(AUDIO_SRC / "package.xml", share / "package.xml")
    if edit:
        edit(share / "msg")
    return root


def _run(*args, env=None):
    return subprocess.run([str(BUILD_MSGS), *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=120)


def test_check_provided_matching_prefix_is_skipped(tmp_path):
    prefix = _fake_prefix(tmp_path / "ros")
    r = _run("--check-provided", prefix)
    assert r.returncode == 0, r.stderr
    assert r.stdout == (f"audio_common_msgs: provided by {prefix.resolve()} (msg/*.msg identical "
                        "to msgs_schema/audio_common_msgs), not built\n")
    assert r.stderr == ""


def _change_field(msg_dir):
    f = msg_dir / "AudioInfo.msg"
    f.write_text(f.read_text().replace("uint32 bitrate", "uint64 bitrate"))


def _change_comment(msg_dir):       # same fields and type hash, but not upstream's file
    f = msg_dir / "AudioData.msg"
    f.write_text("# audio\n" + f.read_text())


@pytest.mark.parametrize("edit, named", [
    (_change_field, "msg/AudioInfo.msg"),
    (_change_comment, "msg/AudioData.msg"),
    (lambda d: (d / "AudioDataStamped.msg").unlink(), "msg/AudioDataStamped.msg missing"),
    (lambda d: (d / "AudioLevel.msg").write_text("float32 level\n"),
     "msg/AudioLevel.msg not in msgs_schema/audio_common_msgs"),
])
def test_check_provided_differing_prefix_fails_in_one_line(tmp_path, edit, named):
    prefix = _fake_prefix(tmp_path / "ros", edit)
    r = _run("--check-provided", prefix)
    assert r.returncode == 1 and r.stdout == ""
    assert r.stderr == (f"build_msgs: error: audio_common_msgs provided by {prefix.resolve()} "
                        f"differs from msgs_schema/audio_common_msgs: {named}\n")


def _venv():
    venv = Path(sys.prefix)
    if not (venv / "bin" / "python").exists() or venv == Path(sys.base_prefix):
        pytest.skip("not running in the project's venv")
    return venv


@pytest.mark.parametrize("var", ["AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"])
def test_build_msgs_finds_a_differing_provider_in_the_environment(tmp_path, var):
    """Detection looks at the caller's environment and fails before building anything."""
    venv = _venv()
    prefix = _fake_prefix(tmp_path / "ros", _change_field)
    stamps = {p: p.stat().st_mtime_ns for p in venv.glob(".*_msgs.stamp")}
    env = dict(os.environ, **{var: f"{tmp_path / 'nonexistent'}:{venv}:{prefix}"})
    r = _run(venv, env=env)
    assert r.returncode == 1 and r.stdout == ""
    assert r.stderr == (f"build_msgs: error: audio_common_msgs provided by {prefix.resolve()} "
                        "differs from msgs_schema/audio_common_msgs: msg/AudioInfo.msg\n")
    assert {p: p.stat().st_mtime_ns for p in venv.glob(".*_msgs.stamp")} == stamps


def test_check_provided_loads_a_real_provider_with_the_venv(tmp_path):
    """A second install of the venv's audio_common_msgs (as a full ROS install or a workspace
    would hold it) passes the definitions and the import check; share/ alone does not."""
    venv = _venv()
    build = venv / "build" / "audio_common_msgs"
    if not (build / "install_manifest.txt").is_file():
        pytest.skip("audio_common_msgs was not built into this venv (provided elsewhere)")
    prefix = tmp_path / "ros"
    subprocess.run(["cmake", "--install", str(build), "--prefix", str(prefix)], check=True,
                   capture_output=True)
    r = _run("--check-provided", prefix, venv)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"audio_common_msgs: provided by {prefix.resolve()} (")
    bare = _fake_prefix(tmp_path / "bare")
    r = _run("--check-provided", bare, venv)
    assert r.returncode == 1 and r.stderr.count("\n") == 1
    assert "has no Python package for python" in r.stderr


# -- serialisation -----------------------------------------------------------------------------

def test_audio_data_stamped_round_trip():
    from rclpy.serialization import deserialize_message, serialize_message
    from audio_common_msgs.msg import AudioDataStamped
    from cdrtools import decode
    m = AudioDataStamped()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 17, 250_000_000, "mic"
    pcm = bytes(range(256)) * 3 + b"\x00\xff"
    m.audio.data = pcm
    raw = serialize_message(m)
    back = deserialize_message(raw, AudioDataStamped)
    assert back == m and bytes(back.audio.data) == pcm
    d = decode("audio_common_msgs/msg/AudioDataStamped", raw)
    assert (d.header.stamp.sec, d.header.frame_id, bytes(d.audio.data)) == (17, "mic", pcm)


def test_audio_info_round_trip():
    from rclpy.serialization import deserialize_message, serialize_message
    from audio_common_msgs.msg import AudioInfo
    from cdrtools import decode
    m = AudioInfo(channels=2, sample_rate=48000, sample_format="S16LE", bitrate=1_536_000,
                  coding_format="wave")
    raw = serialize_message(m)
    assert deserialize_message(raw, AudioInfo) == m
    d = decode("audio_common_msgs/msg/AudioInfo", raw)
    assert (d.channels, d.sample_rate, d.sample_format, d.bitrate, d.coding_format) == \
        (2, 48000, "S16LE", 1_536_000, "wave")


def test_measured_noise_round_trip():
    from rclpy.serialization import deserialize_message, serialize_message
    from brake_squeal_msgs.msg import MeasuredNoise
    from cdrtools import decode
    centres = [1000.0 * 10 ** (k / 10) for k in range(-3, 14)]
    levels = [40.0 + k for k in range(len(centres))]
    m = MeasuredNoise(squeal=True, level_dba=82.5, peak_freq_hz=7168.6, overall_dba=85.25,
                      threshold_dba=70.0, frame_s=0.125, calibrated=False, clipped=True,
                      band_center_hz=centres, band_level_dba=levels, mode_name="m7nd",
                      predicted_squeal=False, predicted_freq_hz=math.nan)
    m.header.stamp.sec, m.header.stamp.nanosec = 3, 125_000_000
    raw = serialize_message(m)
    back = deserialize_message(raw, MeasuredNoise)
    assert math.isnan(back.predicted_freq_hz)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (3, 125_000_000)
    assert (back.squeal, back.calibrated, back.clipped, back.predicted_squeal) == \
        (True, False, True, False)
    assert (back.level_dba, back.peak_freq_hz, back.overall_dba, back.threshold_dba,
            back.frame_s, back.mode_name) == (82.5, 7168.6, 85.25, 70.0, 0.125, "m7nd")
    assert list(back.band_center_hz) == centres and list(back.band_level_dba) == levels
    d = decode("brake_squeal_msgs/msg/MeasuredNoise", raw)
    assert (d.mode_name, list(d.band_center_hz), d.clipped) == ("m7nd", centres, True)
    assert math.isnan(d.predicted_freq_hz)
    m.predicted_freq_hz = 7169.5
    assert deserialize_message(serialize_message(m), MeasuredNoise) == m


def test_new_types_load_their_c_typesupport():
    from audio_common_msgs.msg import AudioData, AudioDataStamped, AudioInfo
    from brake_squeal_msgs.msg import MeasuredNoise
    for t in (AudioData, AudioDataStamped, AudioInfo, MeasuredNoise):
        type(t).__import_type_support__()
        assert type(t)._TYPE_SUPPORT is not None, t
