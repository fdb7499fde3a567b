"""Parameter object, validation and ROS parameter YAML round trip."""

import math

import pytest
import yaml

from brake_squeal import params as P
from brake_squeal.errors import ParameterError, ParameterFileError


def test_defaults_are_the_published_values():
    p = P.ModelParams()
    assert (p.m1, p.m2, p.k1, p.k2, p.theta) == (1.2, 1.0, 2.3658e9, 2.0858e9, 0.0018)
    assert (p.c1, p.c2, p.mu_s, p.mu_k, p.F_brake) == (0.0, 0.0, 0.4625, 0.025, 100.0)
    assert P.load_params() == p          # shipped paper.yaml equals the defaults


def test_yaml_round_trip(tmp_path):
    p = P.ModelParams(k1=2.4e9, theta=-0.01, c1=1.5)
    f = tmp_path / "x.yaml"
    P.save_params(f, p, header="test")
    doc = yaml.safe_load(f.read_text())
    assert doc["brake_squeal_node"]["ros__parameters"]["k1"] == 2.4e9
    assert P.load_params(f) == p
    assert P.load_params(f, {"m1": 2.0}).m1 == 2.0


def test_shipped_fitted_yaml_meets_targets():
    from brake_squeal import fitting
    a = fitting.achieved_values(P.load_params(P.FITTED_PARAMS_FILE))
    assert a["hopf_mu"] == pytest.approx(0.4, rel=1e-6)
    assert a["coalescence_hz"] == pytest.approx(7168.6, rel=1e-6)
    assert a["re_at_mu_0_9"] == pytest.approx(713.41, rel=1e-6)


@pytest.mark.parametrize("name,value,match", [
    ("m1", 0.0, "m1 must be > 0"),
    ("m2", -1.0, "m2 must be > 0"),
    ("k1", -5.0, "k1 must be > 0"),
    ("k2", 0.0, "k2 must be > 0"),
    ("theta", math.pi / 2, "theta must be < 1.5708"),
    ("theta", -2.0, "theta must be > -1.5708"),
    ("c1", -0.1, "c1 must be >= 0"),
    ("F_brake", float("nan"), "F_brake must be finite"),
    ("mu_k", float("inf"), "mu_k must be finite"),
    ("k1", "abc", "k1 must be a number"),
])
def test_invalid_values_are_rejected(name, value, match):
    with pytest.raises(ParameterError, match=match):
        P.ModelParams().replace(**{name: value})


def test_unknown_names_rejected(tmp_path):
    with pytest.raises(ParameterError, match="unknown parameter.*k3"):
        P.ModelParams().replace(k3=1.0)
    f = tmp_path / "bad.yaml"
    f.write_text("brake_squeal_node:\n  ros__parameters:\n    k1: 2.4e9\n    stiffnes: 3\n")
    with pytest.raises(ParameterError, match="unknown parameter.*stiffnes"):
        P.load_params(f)


@pytest.mark.parametrize("text,match", [
    ("brake_squeal_node: [1, 2", "malformed YAML"),
    ("- 1\n- 2\n", "expected a mapping"),
    ("other_node:\n  ros__parameters: {k1: 1}\n", "no 'brake_squeal_node' section"),
    ("brake_squeal_node:\n  k1: 1\n", "no 'ros__parameters' mapping"),
])
def test_malformed_files(tmp_path, text, match):
    f = tmp_path / "f.yaml"
    f.write_text(text)
    with pytest.raises(ParameterFileError, match=match):
        P.load_params(f)


def test_missing_file():
    with pytest.raises(ParameterFileError, match="parameter file not found"):
        P.load_params("/nonexistent/params.yaml")


def test_parse_assignments():
    assert P.parse_assignments(["k1=2.4e9", "theta = 0.002"]) == {"k1": 2.4e9, "theta": 0.002}
    with pytest.raises(ParameterError, match="NAME=VALUE"):
        P.parse_assignments(["k1"])
    with pytest.raises(ParameterError, match="unknown parameter 'kk'"):
        P.parse_assignments(["kk=1"])
    with pytest.raises(ParameterError, match="k1 must be finite"):
        P.parse_assignments(["k1=nan"])
