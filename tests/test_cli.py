"""brake-squeal command line: JSON outputs and error paths (exit 2, one line)."""

import json
import subprocess
import sys
from pathlib import Path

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


def test_simulate_json_and_outputs(cli, tmp_path):
    npz, png = tmp_path / "run.npz", tmp_path / "run.png"
    code, out, err = cli("simulate", "--speed", "2.5", "--duration", "0.2", "--out", str(npz),
                         "--plot", str(png), "--json")
    assert code == 0, err
    d = json.loads(out)
    for key in ("speed", "duration", "steps", "wall_s", "realtime_factor", "max_abs_Ydot_last_0_1s",
                "max_abs_Xdot_last_0_1s", "final_state", "dominant_freq_hz"):
        assert key in d
    assert len(d["final_state"]) == 4 and 7100 < d["dominant_freq_hz"] < 7300
    import numpy as np
    data = np.load(npz)
    assert data["Ydot"].size == d["samples"] and png.stat().st_size > 10_000
    code, out, _ = cli("simulate", "--speed", "1", "--duration", "0.01", "--out", str(tmp_path / "r.csv"))
    assert code == 0 and (tmp_path / "r.csv").read_text().startswith("t_s,X_m")


def test_simulate_integrator_etd4(cli, tmp_path):
    """--integrator etd4: the streamed summary and a stored run agree (one kernel), the tone
    is RK4's within 0.1 % (measured 0.002 %); a bank of several modes runs it too; an unknown
    integrator exits 2 in one line."""
    runs = {}
    for extra in ((), ("--out", str(tmp_path / "etd.npz"))):
        code, out, err = cli("simulate", "--speed", "2.5", "--duration", "0.3", "--integrator", "etd4",
                             "--dt-per-period", "24", "--json", *extra)
        assert code == 0, err
        runs[bool(extra)] = json.loads(out)
    assert runs[True]["integrator"] == "etd4" and runs[True]["final_state"] == runs[False]["final_state"]
    code, out, _ = cli("simulate", "--speed", "2.5", "--duration", "0.3", "--json")
    rk4 = json.loads(out)
    assert runs[False]["dominant_freq_hz"] == pytest.approx(rk4["dominant_freq_hz"], rel=1e-3)
    bank = Path(__file__).resolve().parents[1] / "ros_pkg" / "params" / "bank_example.yaml"
    code, out, err = cli("simulate", "--speed", "2.5", "--duration", "0.05", "--params", str(bank),
                         "--integrator", "etd4", "--dt-per-period", "24", "--json")
    assert code == 0, err
    assert json.loads(out)["integrator"] == "etd4"
    code, _, err = cli("simulate", "--speed", "2.5", "--integrator", "euler")
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_simulate_divergence_exits_1_with_data(cli, tmp_path):
    f = tmp_path / "div.npz"
    code, out, err = cli("simulate", "--speed", "1", "--duration", "0.2", "--set", "mu_k=0",
                         "--set", "mu_s=0.9", "--out", str(f), "--json")
    assert code == 1 and "diverged" in err
    assert json.loads(out)["diverged"] is True and f.exists()


def test_sweep_and_stability_json(cli, tmp_path):
    code, out, err = cli("sweep", "--speed", "0.5:3.5:1.5", "--duration", "0.3", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert len(d["amplitude_y_dot"]) == 3 and d["amplitude_y_dot"][0] > d["amplitude_y_dot"][-1]
    code, out, err = cli("stability", "--speed", "2.8:3.4:0.2", "--duration", "0.4",
                         "--damping", "5", "--plot", str(tmp_path / "s.png"), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["critical_speed_linear"] == pytest.approx(3.127, abs=0.01)
    assert "critical_speed_transient" in d and len(d["growth_rate_linear"]) == 4
    assert d["damping"]["5.0"]["critical_speed_linear"] < d["critical_speed_linear"]


@pytest.mark.parametrize("argv,match", [
    (["simulate", "--speed", "nan"], "--speed must be finite"),
    (["simulate", "--speed", "1", "--duration", "-1"], "--duration must be >= 0"),
    (["simulate", "--speed", "1", "--force", "inf"], "--force must be finite"),
    (["simulate", "--speed", "1", "--dt-per-period", "1e9"], "steps_per_period must be <= 100000"),
    (["simulate", "--speed", "1", "--duration", "1e7"], "more than"),
    (["simulate", "--speed", "1", "--out", "x.txt"], "--out must end in .npz or .csv"),
    (["sweep", "--speed", "3:1:0.5"], "empty"),
    (["stability", "--speed", "1"], "at least 2 speeds"),
    (["stability", "--threshold", "-1"], "--threshold must be > 0"),
])
def test_transient_bad_input(cli, argv, match):
    code, _, err = cli(*argv)
    assert code == 2 and match in err and len(err.strip().splitlines()) == 1


def test_every_subcommand_has_a_handler_and_help_lists_every_group():
    import argparse
    from brake_squeal.cli import GROUPS, build_parser, group_modules
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    declared = [name for group in group_modules() for name in group.COMMANDS.names]
    assert list(sub.choices) == declared and len(set(declared)) == len(declared)
    for name, p in sub.choices.items():
        assert callable(p.get_default("func")), name
    assert [g.__name__.rsplit(".", 1)[1] for g in group_modules()] == list(GROUPS)
    r = subprocess.run([sys.executable, "-m", "brake_squeal.cli", "--help"],
                       capture_output=True, text=True)
    assert r.returncode == 0
    for group in group_modules():
        for name in group.COMMANDS.names:
            assert f"    {name} " in r.stdout, (group.__name__, name)


def test_core_commands_never_load_ros():
    code = ("import sys; from brake_squeal.cli import main; rc = main(['cea', '--mu', '0.3,0.4']); "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_parser', "
            "'rcl_interfaces', 'builtin_interfaces') or m.split('.')[0].endswith('_msgs') "
            "or m.startswith('brake_squeal.ros')); print(rc, bad)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "0 []"


def test_ros_group_runs_standalone_without_warnings():
    r = subprocess.run([sys.executable, "-m", "brake_squeal.cli.ros", "replay", "/no/such.mcap"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "brake-squeal replay: error: recording not found: /no/such.mcap"


@pytest.mark.parametrize("argv,match", [
    (["replay", "x.mcap", "--wait", "-1"], "--wait must be >= 0"),
    (["replay", "x.mcap", "--wait", "4000"], "--wait must be <= 3600"),
    (["replay", "x.mcap", "--min-subscribers", "0"], "--min-subscribers must be >= 1"),
    (["replay", "x.mcap", "--rate", "0"], "--rate must be > 0"),
    (["record", "x.mcap", "--duration", "0"], "--duration must be > 0"),
    (["record"], "FILE is required"),
    (["bench", "--min-subscribers", "-1"], "--min-subscribers must be >= 0"),
    (["bench", "--rate", "0"], "--rate must be >= 1"),
    (["monitor", "--refresh", "100"], "--refresh must be <= 10"),
    (["monitor", "--timeout", "0"], "--timeout must be > 0"),
])
def test_ros_commands_bad_input_before_ros(cli, argv, match):
    code, out, err = cli(*argv)
    assert code == 2 and match in err and len(err.strip().splitlines()) == 1 and not out
