"""Offline run analysis on a synthetic recording with known episodes."""

import json

import pytest

from brake_squeal.bag import report
from brake_squeal.bag.reader import BagReadError

from bagtools import synthetic_run


def test_episode_and_critical_speed(tmp_path):
    f = tmp_path / "run.mcap"
    synthetic_run(f, duration_s=2.0, v_c=3.0)
    s = report.summarize(report.load_run(f))
    assert s["duration_s"] == pytest.approx(1.999)
    assert s["message_counts"]["/brake/pressure"] == 2000
    assert len(s["squeal_episodes"]) == 1
    e = s["squeal_episodes"][0]
    assert e["speed_range"][1] < 3.0 and e["pressure_range"] == [1e6, 1e6]
    assert e["freq_hz"] == 7180.0
    assert s["critical_speed_observed"] == pytest.approx(3.0, abs=0.05)
    assert s["inputs"]["/wheel/speed"]["rate_hz"] == pytest.approx(1000.0, rel=1e-6)


def test_analyze_cli_writes_report(cli, tmp_path):
    f = tmp_path / "run.mcap"
    synthetic_run(f, duration_s=0.5, v_c=4.5)
    code, out, err = cli("analyze", str(f), "--out", str(tmp_path / "rep"), "--json")
    assert code == 0, err
    d = json.loads(out)
    for key in ("duration_s", "message_counts", "squeal_episodes", "critical_speed_observed"):
        assert key in d
    assert len(d["plots"]) == 4 and all((tmp_path / "rep" / p.split("/")[-1]).exists() for p in d["plots"])
    assert json.loads((tmp_path / "rep" / "summary.json").read_text())["message_counts"] == d["message_counts"]


def test_no_known_topics(tmp_path):
    from brake_squeal.bag import writer as R
    w = R.BagWriter(tmp_path / "other.mcap")
    w.add_topic("/chatter", "std_msgs/msg/String")
    w.close()
    with pytest.raises(BagReadError, match="none of the brake_squeal topics"):
        report.load_run(tmp_path / "other.mcap")


def test_info_cli_and_damage_exit(cli, tmp_path):
    f = tmp_path / "run.mcap"
    synthetic_run(f, duration_s=0.3, chunk_size=4096)
    code, out, err = cli("info", str(f), "--json")
    d = json.loads(out)
    assert code == 0 and d["message_count"] == 900 + 15 and d["ros_distro"] == "jazzy"
    assert {t["name"] for t in d["topics"]} >= {"/brake/pressure", "/wheel/speed"}
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    code, out, err = cli("info", str(cut))
    assert code == 1 and "recording damaged" in err and len(err.strip().splitlines()) == 1
    code, out, err = cli("info", str(tmp_path / "missing.mcap"))
    assert code == 2 and "recording not found" in err
