"""The noise matrix from a rig over real DDS: ``bench`` plays a small schedule into the node,
the node records, ``analyze --matrix`` finds the applications in the recording and agrees
with the offline matrix (``brake-squeal matrix``) on which squeal."""

import importlib.util
import json
import subprocess

import pytest

pytestmark = pytest.mark.ros
if importlib.util.find_spec("rclpy") is None:  # pragma: no cover
    pytest.skip("rclpy not installed", allow_module_level=True)

import rostools  # noqa: E402
from rostools import PY  # noqa: E402

DOMAIN = 186
GAP_S = 0.5
#: Published parameters, 1 MPa -> 100 N: the flag turns on below ~3.13 m/s, so the 2.0 m/s
#: drag squeals, the 4.0 m/s one does not, the decel 5 -> 1 m/s crosses into squeal and the
#: decel 4.5 -> 3.5 m/s stays above the boundary.
SCHEDULE = """\
name: rig_small
sections:
  - name: drag
    kind: drag
    speed: [2.0, 4.0]
    pressure: 1.0e6
    duration: 1.0
  - name: decel
    kind: decel
    speed_from: [5.0]
    speed_to: 1.0
    pressure: 1.0e6
    duration: 2.0
  - name: decel_high
    kind: decel
    speed_from: 4.5
    speed_to: 3.5
    pressure: 1.0e6
    duration: 1.0
"""
EXPECTED = [True, False, True, False]


def _cli(*args, env=None, timeout=300):
    r = subprocess.run([PY, "-m", "brake_squeal.cli", *map(str, args)], env=env,
                       capture_output=True, text=True, timeout=timeout)
    return r.returncode, r.stdout, r.stderr


def test_bench_schedule_node_record_analyze_matrix_agrees_with_offline(tmp_path):
    sched = tmp_path / "rig_small.yaml"
    sched.write_text(SCHEDULE)
    rec = tmp_path / "run.mcap"
    n = rostools.node(DOMAIN, ["--record", str(rec)])
    try:
        code, _out, bench_err = _cli("bench", "--profile", sched, "--gap", GAP_S, "--wait", 30,
                                     "--min-subscribers", 1, env=n.env, timeout=120)
    finally:
        n.stop()
    assert code == 0, bench_err
    assert n.proc.returncode == 0, n.text()
    assert "4 applications" in bench_err

    # the rig's matrix: the recording cut into applications, labelled by the schedule
    code, out, err = _cli("analyze", rec, "--matrix", "--schedule", sched, "--out", tmp_path / "rig",
                          "--json")
    assert code == 0, err
    rig = json.loads(out)
    assert rig["rig"]["matched"] and rig["rig"]["segments"] == 4, rig["rig"]
    assert not rig["rig"]["deviations"], rig["rig"]
    assert [(r["section"], r["index"]) for r in rig["results"]] == [
        ("drag", 0), ("drag", 1), ("decel", 2), ("decel_high", 3)]
    assert [r["squeal"] for r in rig["results"]] == EXPECTED, rig["results"]
    for r in rig["results"]:
        assert (r["freq_hz"] is not None) == r["squeal"], r
    assert (tmp_path / "rig" / "matrix.json").is_file()
    assert (tmp_path / "rig" / "applications.csv").is_file()

    # the same applications found without the schedule, from the measured values
    code, out, err = _cli("analyze", rec, "--matrix", "--out", tmp_path / "measured", "--json")
    assert code == 0, err
    measured = json.loads(out)["results"]
    # measured speeds: a ramp's start speed is read at the brake-on edge, so a few ms of
    # sample jitter on a loaded machine moves it by ~0.01 m/s (4 m/s per s: 0.008 m/s per 2 ms)
    want = [("drag", 2.0, 2.0), ("drag", 4.0, 4.0), ("decel", 5.0, 1.0), ("decel", 4.5, 3.5)]
    assert [r["kind"] for r in measured] == [k for k, _, _ in want], measured
    for r, (_k, v0, v1) in zip(measured, want):
        assert r["speed"] == pytest.approx(v0, abs=0.03) and r["speed_to"] == pytest.approx(v1, abs=0.03), r
    assert [r["squeal"] for r in measured] == EXPECTED

    # the offline matrix of the same schedule agrees on which squeal
    code, out, err = _cli("matrix", "--schedule", sched, "--json", "--out", tmp_path / "offline")
    assert code == 0, err
    offline = json.loads(out)
    assert [r["index"] for r in offline["results"]] == [0, 1, 2, 3]
    assert [r["squeal"] for r in offline["results"]] == [r["squeal"] for r in rig["results"]]
    assert offline["matrix"]["speeds"] == rig["matrix"]["speeds"]
    assert offline["occurrence_percent"] == rig["occurrence_percent"] == 50.0
