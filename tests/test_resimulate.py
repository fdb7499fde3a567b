"""Offline re-simulation: deterministic, node-equivalent risk transitions, parameter override."""

import json

import pytest

from brake_squeal.bag import report
from brake_squeal.bag.reader import Bag, BagReadError
from brake_squeal.bag.resimulate import resimulate

from bagtools import synthetic_run


@pytest.fixture(scope="module")
def decel(tmp_path_factory):
    """Inputs: 5 -> 1 m/s over 2 s at 1 MPa (1 kHz), plus fake outputs."""
    f = tmp_path_factory.mktemp("resim") / "decel.mcap"
    synthetic_run(f, duration_s=2.0)
    return f


def _messages(path, topics):
    return [(m.topic, m.log_time_ns, m.data) for m in Bag(path).messages(topics)]


def test_deterministic_and_flag_at_critical_speed(decel, tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    sa = resimulate(decel, out=a)
    assert sa.out == str(a)
    resimulate(decel, out=b)
    outs = ["/brake_squeal/vibration", "/brake_squeal/risk", "/brake_squeal/squeal"]
    assert _messages(a, outs) == _messages(b, outs)
    assert sa.inputs == {"/brake/pressure": 2000, "/wheel/speed": 2000}
    assert sa.outputs["/brake_squeal/vibration"] == pytest.approx(2000, abs=3)
    s = report.summarize(report.load_run(a))
    # decelerating: the flag turns on where the linearised growth reaches 6 1/s (3.13 m/s)
    assert len(s["squeal_episodes"]) == 1
    assert s["critical_speed_observed"] == pytest.approx(3.13, abs=0.03)


def test_params_override(decel, tmp_path):
    y = tmp_path / "damped.yaml"
    y.write_text("brake_squeal_node:\n  ros__parameters:\n    c1: 5.0\n    c2: 5.0\n")
    st = resimulate(decel, params_file=y, out=tmp_path / "d.mcap")
    assert st.params["c1"] == 5.0
    s = report.summarize(report.load_run(tmp_path / "d.mcap"))
    assert s["critical_speed_observed"] == pytest.approx(2.98, abs=0.03)     # damping lowers it


def test_no_inputs_and_overwrite(tmp_path, decel):
    from brake_squeal.bag import writer as R
    w = R.BagWriter(tmp_path / "outputs_only.mcap")
    w.add_topic("/brake_squeal/risk", "brake_squeal_msgs/msg/SquealRisk")
    w.close()
    with pytest.raises(BagReadError, match="no input topics"):
        resimulate(tmp_path / "outputs_only.mcap")
    resimulate(decel, out=tmp_path / "x.mcap")
    with pytest.raises(R.RecordingError, match="refusing to overwrite"):
        resimulate(decel, out=tmp_path / "x.mcap")
    with pytest.raises(Exception, match="must differ"):
        resimulate(decel, out=decel, overwrite=True)


def test_cli(cli, decel, tmp_path):
    code, out, err = cli("resimulate", str(decel), "--out", str(tmp_path / "c.mcap"), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["speedup"] > 1 and d["outputs"]["/brake_squeal/risk"] > 50
    assert d["out"] == str(tmp_path / "c.mcap")
    code, _, err = cli("resimulate", str(tmp_path / "nope.mcap"))
    assert code == 2 and "recording not found" in err


def test_resimulate_writes_the_nodes_step_messages_in_the_nodes_file_order(decel, tmp_path):
    """The node records, per step, the inputs it took (at the step's time) and then the
    messages :func:`sim.outputs.step` returns; resimulate writes the same: its file holds,
    step by step, the inputs logged up to the step and then exactly the messages of
    ``step`` over those inputs (the one encoder, the one order: states, risks, flags)."""
    from brake_squeal.sim.config import from_values
    from brake_squeal.sim.engine import Engine
    from brake_squeal.sim.outputs import step
    from brake_squeal.bag.resimulate import recorded_parameters
    out = tmp_path / "order.mcap"
    resimulate(decel, out=out)
    ins = ["/brake/pressure", "/wheel/speed"]
    outs = {"vibration": "/brake_squeal/vibration", "risk": "/brake_squeal/risk",
            "squeal": "/brake_squeal/squeal"}
    got = [(m.topic, m.log_time_ns, m.data) for m in Bag(out).messages()
           if m.topic in ins or m.topic in outs.values()]
    bag = Bag(decel)
    bank, config, _ = from_values(recorded_parameters(bag.info()))
    engine = Engine(bank, config, "/brake/pressure", "/wheel/speed")
    msgs = sorted(bag.messages(ins), key=lambda m: m.log_time_ns)
    block_ns = int(round(config.block_period * 1e9))
    want, i, now = [], 0, msgs[0].log_time_ns
    while i < len(msgs):
        j = i
        while j < len(msgs) and msgs[j].log_time_ns <= now:
            j += 1
        want += [(m.topic, m.log_time_ns, m.data) for m in msgs[i:j]]
        samples = [("pressure" if m.topic == ins[0] else "wheel", m.data) for m in msgs[i:j]]
        want += [(outs[o.key], o.stamp_ns, o.data) for o in step(engine, now, samples)]
        i, now = j, now + block_ns
    assert len(got) == len(want) and got == want
    kinds = [t for t, _ns, _d in got if t in outs.values()]
    assert kinds.count("/brake_squeal/risk") > 50 and "/brake_squeal/squeal" in kinds
