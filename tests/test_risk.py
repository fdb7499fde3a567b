"""Squeal-risk classification (pure core) and node parameter validation."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from brake_squeal import ModelParams, cea, stability
from brake_squeal.errors import ParameterError
from brake_squeal.sim.config import NODE_PARAM_SPECS, NodeConfig
from brake_squeal.sim.risk import RiskClassifier, RiskLevel, RiskThresholds

P = ModelParams()
HOPF = cea.hopf_point(P, 0.0, 5.0)


def op(v, force=100.0, p=P):
    return stability.operating_point(p, v, force, HOPF if p is P else None)


def fresh(v, force=100.0):
    return RiskClassifier().classify(op(v, force))


@pytest.mark.parametrize("v", [0.5, 1.5, 2.5])
def test_squeal_at_low_speed(v):
    a = fresh(v)
    assert a.squeal and a.level is RiskLevel.SQUEAL and "flutter" in a.reason


@pytest.mark.parametrize("v", [3.5, 5.0, 10.0])
def test_no_squeal_at_high_speed(v):
    a = fresh(v)
    assert not a.squeal and a.level in (RiskLevel.OK, RiskLevel.WARN)


def _transitions(speeds):
    clf = RiskClassifier()
    flags = [clf.classify(op(v)).squeal for v in speeds]
    return [speeds[i] for i in range(1, len(flags)) if flags[i] != flags[i - 1]], flags


def test_transition_window_both_directions():
    up = list(np.arange(2.5, 3.51, 0.005))
    ups, flags = _transitions(up)
    assert flags[0] and not flags[-1] and len(ups) == 1 and 2.8 <= ups[0] <= 3.2
    down = up[::-1]
    downs, flags = _transitions(down)
    assert not flags[0] and flags[-1] and len(downs) == 1 and 2.8 <= downs[0] <= 3.2
    # documented: on at the 6 1/s crossing (3.13 m/s), off at the 5.3 1/s crossing (~3.195)
    assert downs[0] == pytest.approx(3.13, abs=0.01)
    assert ups[0] == pytest.approx(3.195, abs=0.01)
    assert stability.critical_speed_exact(P, 100.0, threshold=6.0) == pytest.approx(3.127, abs=0.005)


def test_hysteresis_prevents_chatter():
    clf = RiskClassifier()
    assert clf.classify(op(3.0)).squeal
    # speed noise around the on-threshold crossing (3.13 m/s): stays on
    flags = [clf.classify(op(3.15 + 0.03 * math.sin(i))).squeal for i in range(40)]
    assert all(flags)
    # without hysteresis the same noise would flip the flag
    plain = [fresh(3.15 + 0.03 * math.sin(i)).squeal for i in range(40)]
    assert len(set(plain)) == 2


def test_warn_level_and_release():
    clf = RiskClassifier()
    assert clf.classify(op(3.3)).level is RiskLevel.WARN      # growth 4.6 > warn_on 4
    assert clf.classify(op(3.5)).level is RiskLevel.WARN      # 3.85 > warn_off 3.6 (held)
    assert clf.classify(op(4.0)).level is RiskLevel.OK
    assert fresh(3.5).level is RiskLevel.OK                   # 3.85 < warn_on from scratch


def test_stopped_disc_and_released_brake_are_ok():
    assert fresh(0.0).level is RiskLevel.OK
    assert fresh(2.5, force=0.0).level is RiskLevel.OK


def test_force_moves_the_boundary():
    assert not fresh(3.5, 100.0).squeal
    assert fresh(3.5, 200.0).squeal      # slope term doubles: crossing at ~4.0 m/s


def test_stale_and_reset():
    clf = RiskClassifier()
    clf.classify(op(3.0))
    a = clf.stale("no pressure")
    assert a.level is RiskLevel.STALE and not a.squeal and a.reason == "no pressure"
    # after a stale period the hysteresis restarts: 3.16 m/s (5.6 1/s) is not squeal from scratch
    assert not clf.classify(op(3.16)).squeal


def test_non_finite_growth_is_warn():
    bad = SimpleNamespace(max_real_part=math.nan, speed=1.0, force=1.0, freq_hz=0.0, hopf_margin=0.0)
    a = RiskClassifier().classify(bad)
    assert a.level is RiskLevel.WARN and not a.squeal


def test_level_values_match_message_constants():
    # msgs_schema/brake_squeal_msgs/msg/SquealRisk.msg: OK=0, WARN=1, SQUEAL=2, STALE=3
    assert [int(x) for x in (RiskLevel.OK, RiskLevel.WARN, RiskLevel.SQUEAL, RiskLevel.STALE)] == [0, 1, 2, 3]


@pytest.mark.parametrize("kw, word", [
    (dict(squeal_off=6.0), "squeal_off"),
    (dict(squeal_off=7.0), "squeal_off"),
    (dict(warn_on=5.5), "warn_on"),
    (dict(warn_off=4.0), "warn_off"),
    (dict(squeal_on=math.nan), "squeal_on"),
    (dict(warn_off=-1.0), "warn_off"),
    (dict(squeal_on="x"), "squeal_on"),
])
def test_threshold_validation(kw, word):
    with pytest.raises(ParameterError, match=word):
        RiskThresholds().replace(**kw)


def test_threshold_unknown_name():
    with pytest.raises(ParameterError, match="unknown"):
        RiskThresholds().replace(bogus=1.0)


def test_node_config_defaults_and_validation():
    c = NodeConfig()
    assert c.pad_radius == 0.1 and c.force_per_pascal == 1e-4 and c.state_rate_hz == 1000.0
    assert c.risk_rate_hz == 50.0 and c.diagnostic_period == 1.0
    assert set(c.to_dict()) == set(NODE_PARAM_SPECS)
    for kw, word in [(dict(pad_radius=0.0), "pad_radius"), (dict(state_rate_hz=-5), "state_rate_hz"),
                     (dict(input_rate_min_hz=6000.0), "input_rate_min_hz"),
                     (dict(squeal_off=9.0), "squeal_off"), (dict(block_period=1.0), "block_period"),
                     (dict(max_lag=0.002), "max_lag"), (dict(hardware_id=3), "hardware_id"),
                     (dict(nope=1), "unknown")]:
        with pytest.raises(ParameterError, match=word):
            c.replace(**kw)


def test_node_keys_accepted_by_load_params(tmp_path):
    from brake_squeal.params import load_params, save_params
    f = tmp_path / "p.yaml"
    save_params(f, P)
    f.write_text(f.read_text() + "    pad_radius: 0.2\n    risk_rate_hz: 20.0\n")
    from brake_squeal.sim.config import FILE_KEYS
    assert load_params(f, other_keys=FILE_KEYS) == P
    # the caller says which other names are allowed: nothing depends on import order
    with pytest.raises(ParameterError, match="pad_radius, risk_rate_hz"):
        load_params(f)
