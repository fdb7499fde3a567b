"""Bags written by another rosbag2 implementation (rosbags, MCAP storage, metadata v9)
work with info, analyze and resimulate, as rosbag2's own recordings would."""

import json

import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from brake_squeal.bag.reader import Bag


@pytest.fixture(scope="module")
def rosbags_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("rb") / "rig_bag"
    ts = get_typestore(Stores.ROS2_JAZZY)
    FluidPressure = ts.types["sensor_msgs/msg/FluidPressure"]
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    import numpy as np
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cp = w.add_connection("/brake/pressure", FluidPressure.__msgtype__, typestore=ts)
        cw = w.add_connection("/wheel/speed", JointState.__msgtype__, typestore=ts)
        t0 = 1_800_000_000 * 10**9
        for i in range(1500):
            t = t0 + i * 10**6
            h = Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id="rig")
            v = 4.0 - 2.0 * i / 1500
            w.write(cp, t, ts.serialize_cdr(FluidPressure(header=h, fluid_pressure=1e6, variance=0.0),
                                            FluidPressure.__msgtype__))
            w.write(cw, t, ts.serialize_cdr(JointState(header=h, name=["wheel"], position=np.array([]),
                                                       velocity=np.array([v / 0.1]), effort=np.array([])),
                                            JointState.__msgtype__))
    return path


def test_info(cli, rosbags_bag):
    code, out, err = cli("info", str(rosbags_bag), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["message_count"] == 3000
    assert {t["name"]: t["count"] for t in d["topics"]} == {"/brake/pressure": 1500, "/wheel/speed": 1500}


def test_resimulate_and_analyze(cli, rosbags_bag, tmp_path):
    out = tmp_path / "resim.mcap"
    code, o, err = cli("resimulate", str(rosbags_bag), "--out", str(out), "--json")
    assert code == 0, err
    assert json.loads(o)["inputs"] == {"/brake/pressure": 1500, "/wheel/speed": 1500}
    code, o, err = cli("analyze", str(out), "--json")
    assert code == 0, err
    s = json.loads(o)
    assert s["critical_speed_observed"] == pytest.approx(3.13, abs=0.03)
    assert Bag(out).info().has_summary
