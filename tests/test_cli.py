"""brake-squeal command line: JSON outputs and error paths (exit 2, one line)."""

import json
import subprocess
import sys

import pytest


def test_cea_json(cli, tmp_path):
    png = tmp_path / "cea.png"
    code, out, err = cli("cea", "--mu", "0.3:0.5:0.01", "--plot", str(png), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert len(d["mu"]) == 21 and d["mu"][0] == pytest.approx(0.3) and d["mu"][-1] == pytest.approx(0.5)
    assert len(d["eigenvalues"]) == 21 and len(d["eigenvalues"][0]) == 4
    assert set(d["eigenvalues"][0][0]) == {"re", "im"}
    assert len(d["freq_hz"][0]) == 4 and len(d["damping_ratio"][0]) == 4
    assert d["hopf_mu"] == pytest.approx(0.38950, abs=1e-5)
    assert d["coalescence_hz"] == pytest.approx(7168.25, abs=0.05)
    assert d["params"]["k1"] == 2.3658e9
    assert png.stat().st_size > 10_000


def test_cea_set_and_list(cli):
    code, out, _ = cli("cea", "--mu", "0.1,0.2", "--set", "theta=0.05", "--json")
    d = json.loads(out)
    assert code == 0 and d["params"]["theta"] == 0.05 and d["hopf_mu"] is None


def test_fit_direct_json_and_out(cli, tmp_path):
    f = tmp_path / "fitted.yaml"
    code, out, err = cli("fit", "--method", "direct", "--out", str(f), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["method"] == "direct"
    assert d["achieved"]["hopf_mu"] == pytest.approx(0.4, rel=1e-6)
    assert d["achieved"]["coalescence_hz"] == pytest.approx(7168.6, rel=1e-6)
    assert d["achieved"]["re_at_mu_0_9"] == pytest.approx(713.41, rel=1e-6)
    assert d["comparison"]["rsm"]["hopf_mu"] == pytest.approx(0.4004, abs=2e-4)
    code, out2, err = cli("cea", "--params", str(f), "--json")
    assert code == 0 and json.loads(out2)["hopf_mu"] == pytest.approx(0.4, rel=1e-6)
    code, _, err = cli("fit", "--out", str(f))
    assert code == 2 and "exists" in err


def test_fit_rsm_tables(cli):
    code, out, _ = cli("fit", "--method", "rsm", "--json")
    d = json.loads(out)
    assert code == 0 and len(d["tables"]["table3"]) == 9
    assert set(d["achieved"]) == {"coalescence_hz", "hopf_mu", "re_at_mu_0_9"}


@pytest.mark.parametrize("argv,match", [
    (["cea", "--set", "k9=1"], "unknown parameter 'k9'"),
    (["cea", "--set", "m1=-1"], "m1 must be > 0"),
    (["cea", "--set", "theta=1.6"], "theta must be < 1.5708"),
    (["cea", "--set", "k1=nan"], "k1 must be finite"),
    (["cea", "--params", "/no/such.yaml"], "parameter file not found"),
    (["cea", "--mu", "0.5:0.1:0.1"], "empty"),
    (["cea", "--mu", "0:1:0"], "step must be > 0"),
    (["cea", "--mu", "a,b"], "must be a number"),
    (["fit", "--target-freq", "nan"], "target_freq must be finite"),
    (["fit", "--method", "magic"], "invalid choice"),
    (["nosuch"], "invalid choice"),
])
def test_bad_input_one_line_exit_2(cli, argv, match):
    code, out, err = cli(*argv)
    assert code == 2
    assert match in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_malformed_yaml_from_installed_command(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("brake_squeal_node: {ros__parameters: [")
    r = subprocess.run([sys.executable, "-m", "brake_squeal.cli", "cea", "--params", str(f)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "malformed YAML" in r.stderr and "Traceback" not in r.stderr
