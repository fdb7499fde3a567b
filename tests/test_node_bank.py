"""The node over real DDS with a 3-mode bank: each mode squeals in its own speed range,
the messages carry every mode, and the recording goes through resimulate and analyze."""

import importlib.util
import json

import pytest

pytestmark = pytest.mark.ros
if importlib.util.find_spec("rclpy") is None:  # pragma: no cover
    pytest.skip("rclpy not installed", allow_module_level=True)

import rostools  # noqa: E402
from banktools import bank_file  # noqa: E402

DOMAIN = 185
STALE = 3
#: Speeds [m/s] and the modes squealing there (critical speeds at 100 N: low 4.69,
#: mid 2.71, high 1.53 m/s; see tests/banktools.py).
PHASES = ((5.5, set()), (3.6, {"low"}), (2.0, {"low", "mid"}), (1.0, {"low", "mid", "high"}))


def test_bank_node_per_mode_squeal_record_resimulate_analyze(tmp_path):
    from brake_squeal import stability
    from brake_squeal.bag import report
    from brake_squeal.bag.resimulate import resimulate
    path, bank = bank_file(tmp_path / "bank3.yaml", extra={"wheel_joint": "wheel"})
    rec = tmp_path / "run.mcap"
    n = rostools.node(DOMAIN, ["--params-file", str(path), "--record", str(rec)])
    try:
        out = rostools.run_driver("phases", n.env, json.dumps(dict(
            phases=[dict(dur=0.8, speed=v, pressure=1e6) for v, _s in PHASES], warmup=True,
            tail=0.3)))
    finally:
        n.stop()
    assert n.proc.returncode == 0, n.text()
    live = [r for r in out["risk"] if r["level"] != STALE]
    for v, squealing in PHASES:
        at = [r for r in live if r["v"] == pytest.approx(v)]
        assert at, (v, {r["v"] for r in live})
        last = at[-1]
        assert last["modes"] == ["low", "mid", "high"]
        assert {m for m, s in zip(last["modes"], last["mode_squeal"]) if s} == squealing, (v, last)
        assert last["squeal"] == bool(squealing)
        for name, g in zip(last["modes"], last["mode_g"]):   # LAPACK's, to rounding
            assert g == pytest.approx(stability.operating_point(bank.mode(name), v, 100.0).max_real_part,
                                      abs=1e-8)
    vib = out["vib_last"]
    assert len(vib["mode_y_dot"]) == 3 == len(vib["mode_y_dot_peak"]) == len(vib["mode_freq"])
    assert vib["y_dot"] == pytest.approx(sum(vib["mode_y_dot"]), rel=1e-9, abs=1e-12)
    d = [e for e in out["diag"] if e["t"] <= out["phases"][-1]][-1]
    risk = next(s for name, s in d["status"].items() if name.endswith("squeal risk"))
    assert "squealing: " in risk["message"] and risk["values"]["squealing_modes"]
    integ = next(s for name, s in d["status"].items() if name.endswith("integrator"))
    assert all(f"mode {m}" in integ["values"] for m in bank.names)
    # the recording carries the bank: resimulate it and analyze per mode
    st = resimulate(rec, out=tmp_path / "resim.mcap")
    assert st.params["mode_names"] == "low,mid,high"
    for f in (rec, tmp_path / "resim.mcap"):
        s = report.summarize(report.load_run(f))
        modes = {m["name"]: m for m in s["modes"]}
        assert list(modes) == ["low", "mid", "high"]
        assert all(modes[m]["squeal_episodes"] for m in modes), f
        lo, _hi = modes["high"]["squeal_episodes"][0]["speed_range"]
        assert lo == pytest.approx(1.0, abs=0.01)
        assert modes["low"]["squeal_time_s"] > modes["mid"]["squeal_time_s"] > \
            modes["high"]["squeal_time_s"]
