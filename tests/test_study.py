"""Monte-Carlo parameter studies (brake_squeal.batch.study) and where they run
(brake_squeal.batch.executor): a hand-computed propensity, the study file's errors,
determinism in process, on an embedded Dask cluster and on a real external one
(``dask scheduler`` and ``dask worker`` as separate processes on loopback), a worker
killed mid-run, an unreachable scheduler, and the noise matrix on the same executor."""

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from brake_squeal import stability
from brake_squeal.bank import Bank, load_bank
from brake_squeal.errors import ClusterError, ParameterError
from brake_squeal.params import PAPER_PARAMS_FILE, ModelParams
from brake_squeal.schedule import parse_schedule
from brake_squeal.batch import study as st
from brake_squeal.sim.config import NodeConfig
from brake_squeal.batch.executor import Executor, open_executor
from brake_squeal.batch.dyno import run_matrix

PAPER = Bank.of(ModelParams())
BIN = Path(sys.executable).parent
SPEC = {"samples": 3000, "seed": 7,
        "parameters": {"mu_s": {"dist": "normal", "mean": 0.4625, "std": 0.02},
                       "k1": {"dist": "uniform", "low": 2.30e9, "high": 2.43e9},
                       "theta": {"dist": "lognormal", "median": 0.0018, "sigma": 0.2}},
        "operating_points": {"speed": [0.5, 2.0, 3.0, 4.0], "pressure": [0.5e6, 1.0e6]},
        "criterion": "linear"}


def spec(**changes):
    doc = json.loads(json.dumps(SPEC))
    doc.update(changes)
    return st.parse_spec(doc, PAPER)


def same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def in_process(s, bank=PAPER, chunk=None):
    return st.run_study(s, bank, NodeConfig(), Executor("in-process", 1), chunk)


# --------------------------------------------------------------------------- hand-computed
def test_propensity_of_one_scattered_parameter_against_its_known_threshold():
    """mu_s ~ U(0.40, 0.52) at v = 1 m/s, F = 100 N: a sample squeals exactly when its
    mu_s is above the mu_s* where the linearised growth rate equals squeal_on."""
    th = NodeConfig().thresholds.squeal_on

    def g(mu_s):
        return stability.operating_point(ModelParams(mu_s=mu_s), 1.0, 100.0).max_real_part - th

    star = brentq(g, 0.40, 0.52, xtol=1e-13)
    s = st.parse_spec({"samples": 4000, "seed": 11,
                       "parameters": {"mu_s": {"dist": "uniform", "low": 0.40, "high": 0.52}},
                       "operating_points": {"speed": [1.0], "pressure": [1.0e6]}}, PAPER)
    r = in_process(s)
    mu = r.arrays["values"][:, 0]
    assert np.array_equal(r.arrays["squeal"][:, 0], mu > star)
    summary = st.summarize(r)
    expected = 100.0 * (0.52 - star) / 0.12
    sigma = 100.0 * math.sqrt(expected / 100 * (1 - expected / 100) / 4000)
    assert summary["propensity_percent"] == pytest.approx(100.0 * np.mean(mu > star), abs=1e-12)
    assert abs(summary["propensity_percent"] - expected) < 4 * sigma
    assert summary["by_operating_point"][0]["percent"] == summary["propensity_percent"]
    assert summary["sensitivity"]["mu_s"] > 0.95          # growth rises with mu_s: rank corr ~1
    # the Hopf point does not depend on mu_s: one value, the paper's
    h = summary["hopf"]["mode"]
    assert h["p05"] == h["p95"] == pytest.approx(0.3895, abs=1e-4)
    assert h["bins"] == [h["p50"], h["p50"]] and h["counts"] == [4000] and h["none"] == 0


def test_samples_follow_their_distributions_and_do_not_depend_on_the_chunking():
    s = spec(samples=20000)
    v = st.draw(s, 0, s.samples)
    assert v[:, 0].mean() == pytest.approx(0.4625, abs=0.001) and v[:, 0].std() == pytest.approx(0.02, rel=0.03)
    assert 2.30e9 <= v[:, 1].min() and v[:, 1].max() <= 2.43e9
    assert np.median(v[:, 2]) == pytest.approx(0.0018, rel=0.02)
    assert np.log(v[:, 2]).std() == pytest.approx(0.2, rel=0.03)
    assert np.array_equal(np.concatenate([st.draw(s, 0, 1500), st.draw(s, 1500, 20000)]), v)
    assert np.array_equal(st.draw(s, 1023, 1025), v[1023:1025])
    assert not np.array_equal(st.draw(spec(seed=8), 0, 10), v[:10])
    same(in_process(spec(), chunk=3000).arrays, in_process(spec(), chunk=499).arrays)


def test_invalid_samples_are_counted_and_left_out():
    s = spec(samples=2000, parameters={"k1": {"dist": "normal", "mean": 1e8, "std": 1e8}})
    r = in_process(s)
    bad = r.arrays["values"][:, 0] <= 0.0
    assert bad.any() and np.array_equal(~r.arrays["valid"], bad)
    assert np.isnan(r.arrays["growth"][bad]).all() and not r.arrays["squeal"][bad].any()
    summary = st.summarize(r)
    assert summary["invalid_samples"] == int(bad.sum())
    assert summary["valid_samples"] + summary["invalid_samples"] == 2000


def test_a_bank_scatters_shared_and_per_mode_parameters():
    bank = load_bank(PAPER_PARAMS_FILE.parent / "bank_example.yaml").select(["m7nd", "mode_35"])
    s = st.parse_spec({"samples": 300, "seed": 2,
                       "parameters": {"mu_s": {"dist": "normal", "mean": 0.4625, "std": 0.02},
                                      "modes.mode_35.k1": {"dist": "uniform", "low": 2.2e9,
                                                           "high": 2.6e9}},
                       "operating_points": {"speed": [1.0, 3.0], "pressure": [1e6]}}, bank)
    r = in_process(s, bank)
    a = r.arrays
    for i in (0, 17, 299):
        mu_s, k1 = a["values"][i]
        modes = [bank.mode("m7nd").replace(mu_s=mu_s), bank.mode("mode_35").replace(mu_s=mu_s, k1=k1)]
        for o, v in enumerate((1.0, 3.0)):
            g = [stability.operating_point(p, v, 100.0).max_real_part for p in modes]
            assert a["growth"][i, o] == pytest.approx(max(g), abs=1e-7)
            assert a["mode_squeal"][i, :, o].tolist() == [x > 6.0 for x in g]
    summary = st.summarize(r)
    assert set(summary["hopf"]) == {"m7nd", "mode_35"}
    assert set(summary["by_operating_point"][0]["modes"]) == {"m7nd", "mode_35"}


# --------------------------------------------------------------------------- the file
@pytest.mark.parametrize("change, key", [
    ({"parameters": {"mu_s": {"dist": "gauss", "mean": 0.4, "std": 0.1}}}, "parameters.mu_s.dist"),
    ({"parameters": {"mu_s": {"dist": "normal", "mean": 0.4, "std": -0.02}}}, "parameters.mu_s.std"),
    ({"parameters": {"mu_x": {"dist": "normal", "mean": 0.4, "std": 0.02}}}, "parameters.mu_x"),
    ({"operating_points": {"speed": [], "pressure": [1e6]}}, "operating_points.speed"),
    ({"operating_points": {"speed": [1.0], "pressure": []}}, "operating_points.pressure"),
    ({"operating_points": {"speed": [1.0]}}, "operating_points.pressure"),
    ({"parameters": {"k1": {"dist": "uniform", "low": 2.4e9, "high": 2.3e9}}}, "parameters.k1.high"),
    ({"parameters": {"theta": {"dist": "lognormal", "median": -1.0, "sigma": 0.2}}},
     "parameters.theta.median"),
    ({"parameters": {"theta": {"dist": "lognormal", "median": 0.0018}}}, "parameters.theta.sigma"),
    ({"parameters": {"k1": {"dist": "normal", "mean": 2e9, "std": 1e7, "low": 0}}}, "parameters.k1.low"),
    ({"parameters": {"F_brake": {"dist": "normal", "mean": 100, "std": 5}}}, "parameters.F_brake"),
    ({"parameters": {}}, "parameters"),
    ({"samples": 0}, "samples"),
    ({"samples": 2.5}, "samples"),
    ({"criterion": "nonlinear"}, "criterion"),
    ({"operating_points": {"speed": [500.0], "pressure": [1e6]}}, "operating_points.speed"),
    ({"extra": 1}, "extra"),
])
def test_every_bad_study_file_is_one_line_naming_the_key(tmp_path, cli, change, key):
    doc = json.loads(json.dumps(SPEC))
    doc.update(change)
    if "operating_points" in change and "pressure" not in change["operating_points"]:
        doc["operating_points"] = change["operating_points"]
    f = tmp_path / "bad.yaml"
    f.write_text(json.dumps(doc))
    code, out, err = cli("study", "--spec", str(f), "--workers", "1")
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"{f}: {key}:" in lines[0], err


def test_bank_mode_fields_need_their_mode(tmp_path):
    bank = load_bank(PAPER_PARAMS_FILE.parent / "bank_example.yaml")
    doc = {**SPEC, "parameters": {"k1": {"dist": "normal", "mean": 2.3e9, "std": 1e7}}}
    with pytest.raises(ParameterError, match=r"parameters\.k1: belongs to each mode"):
        st.parse_spec(doc, bank)
    doc["parameters"] = {"modes.nope.k1": {"dist": "normal", "mean": 2.3e9, "std": 1e7}}
    with pytest.raises(ParameterError, match=r"parameters\.modes\.nope\.k1: no mode 'nope'"):
        st.parse_spec(doc, bank)


def test_cli_json_out_dir_and_plots(tmp_path, cli):
    f = tmp_path / "s.yaml"
    f.write_text("samples: 800\nseed: 1\nparameters:\n  mu_s: {dist: normal, mean: 0.4625, std: 0.02}\n"
                 "  k1: {dist: uniform, low: 2.30e9, high: 2.43e9}\n"
                 "operating_points: {speed: [1.0, 3.0], pressure: [0.5e6, 1.0e6]}\n")
    code, out, err = cli("study", "--spec", str(f), "--workers", "1", "--json", "--out", str(tmp_path / "o"))
    assert code == 0, err
    d = json.loads(out)
    assert {"samples", "propensity_percent", "by_operating_point", "sensitivity", "engine"} <= set(d)
    assert d["samples"] == 800 and d["engine"] == {"kind": "in-process", "workers": 1}
    assert [(o["speed"], o["pressure"]) for o in d["by_operating_point"]] == [
        (1.0, 0.5e6), (1.0, 1e6), (3.0, 0.5e6), (3.0, 1e6)]
    assert set(d["sensitivity"]) == {"mu_s", "k1"}
    assert d["propensity_percent"] == pytest.approx(np.mean([o["percent"] for o in d["by_operating_point"]]))
    names = {Path(p).name for p in d["report"]}
    assert {"study.json", "samples.csv", "propensity.png", "sensitivity.png", "hopf_histogram.png",
            "growth_scatter.png"} <= names
    rows = (tmp_path / "o" / "samples.csv").read_text().splitlines()
    assert len(rows) == 801 and rows[0].startswith("sample,valid,mu_s,k1,worst_growth_per_s")
    code, out, err = cli("study", "--spec", str(f), "--workers", "1")
    assert code == 0 and "squeal propensity" in out and "sensitivity" in out


def test_transient_criterion_agrees_with_the_linear_one_away_from_the_threshold():
    s = st.parse_spec({"samples": 4, "seed": 5, "criterion": "transient",
                       "transient": {"duration_s": 0.3},
                       "parameters": {"mu_s": {"dist": "normal", "mean": 0.4625, "std": 0.01}},
                       "operating_points": {"speed": [1.0, 6.0], "pressure": [1e6]}}, PAPER)
    a = in_process(s).arrays
    assert a["squeal"][:, 0].all() and not a["squeal"][:, 1].any()   # flutter at 1 m/s, none at 6
    assert (a["growth"][:, 0] > 50).all()
    lin = in_process(st.parse_spec({**SPEC, "samples": 4, "seed": 5,
                                    "parameters": {"mu_s": {"dist": "normal", "mean": 0.4625, "std": 0.01}},
                                    "operating_points": {"speed": [1.0, 6.0], "pressure": [1e6]}},
                                   PAPER)).arrays
    assert np.array_equal(lin["values"], a["values"])
    assert np.allclose(a["growth"][:, 0], lin["growth"][:, 0], rtol=0.15)


# --------------------------------------------------------------------------- Dask
def listening_sockets(exclude=()):
    """(ip, port) of the sockets this process and its children (but ``exclude``) listen on."""
    import psutil
    skip = {p.pid for p in exclude}
    procs = [p for p in [psutil.Process()] + psutil.Process().children(recursive=True)
             if p.pid not in skip]
    out = set()
    for p in procs:
        try:
            conns = p.net_connections(kind="inet")
        except psutil.Error:
            continue
        out |= {(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN}
    return sorted(out)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """``dask scheduler`` and ``dask worker`` processes on loopback (workers without a
    nanny, so that a worker's PID is the process that runs the tasks)."""

    def __init__(self, tmp, n_workers=2):
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.procs = []
        self.logs = []
        self._start([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                     "--no-dashboard", "--dashboard-address", "127.0.0.1:0"], tmp / "scheduler.log")
        self.workers = [self._start([str(BIN / "dask"), "worker", self.address, "--host", "127.0.0.1",
                                     "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                     "--dashboard-address", "127.0.0.1:0",
                                     "--local-directory", str(tmp / f"w{i}")], tmp / f"worker{i}.log")
                        for i in range(n_workers)]
        from distributed import Client
        with Client(self.address, timeout=60, set_as_default=False) as c:
            c.wait_for_workers(n_workers, timeout=60)

    def _start(self, cmd, log):
        fh = open(log, "w")
        env = dict(os.environ, NUMBA_NUM_THREADS="1")
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=log.parent)
        self.procs.append(p)
        self.logs.append((log, fh))
        return p

    def text(self):
        return "\n".join(f"--- {log.name}\n{log.read_text()[-3000:]}" for log, _ in self.logs)

    def stop(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for _, fh in self.logs:
            fh.close()


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path)
    yield c
    c.stop()


def test_same_results_in_process_on_an_embedded_cluster_and_on_an_external_one(tmp_path, cluster, cli):
    s = spec()
    ref = in_process(s)
    with open_executor(2) as ex:
        assert ex.kind == "local" and ex.workers == 2 and ex.address.startswith("tcp://127.0.0.1:")
        listening = listening_sockets(exclude=cluster.procs)
        assert listening and all(ip == "127.0.0.1" for ip, _ in listening), listening
        assert 8787 not in {port for _, port in listening}     # no dashboard port unless asked
        same(st.run_study(s, PAPER, NodeConfig(), ex, 700).arrays, ref.arrays)
    # the external cluster as started here listens on loopback only too
    assert all(ip == "127.0.0.1" for ip, _ in listening_sockets()), listening_sockets()
    with open_executor(scheduler=cluster.address) as ex:
        assert ex.kind == "scheduler" and ex.workers == 2
        same(st.run_study(s, PAPER, NodeConfig(), ex, 256).arrays, ref.arrays)
    # the command line, on the external cluster, without any change but the address
    f = tmp_path / "s.yaml"
    f.write_text(json.dumps(SPEC))
    code, out, err = cli("study", "--spec", str(f), "--scheduler", cluster.address, "--json")
    assert code == 0, err + cluster.text()
    d = json.loads(out)
    assert d["engine"]["kind"] == "scheduler" and d["engine"]["workers"] == 2
    local = json.loads(json.dumps(st.summarize(ref), default=float))
    for k in ("propensity_percent", "samples_squealing_percent", "sensitivity"):
        assert d[k] == pytest.approx(local[k], abs=1e-12), k
    assert [o["percent"] for o in d["by_operating_point"]] == [o["percent"] for o in local["by_operating_point"]]
    # the noise matrix on the same cluster: the same records as in process
    sched = parse_schedule({"sections": [{"name": "drag", "kind": "drag", "speed": [1.0, 4.0],
                                          "pressure": [1e6], "duration": 0.2},
                                         {"name": "decel", "kind": "decel", "speed_from": 4.0,
                                          "speed_to": 0.5, "pressure": [1e6], "duration": 0.4}]})
    one, _ = run_matrix(sched, PAPER, NodeConfig(), workers=1)
    with open_executor(scheduler=cluster.address) as ex:
        two, _ = run_matrix(sched, PAPER, NodeConfig(), chunk_size=1, executor=ex)
    assert one == two
    g = tmp_path / "m.yaml"
    g.write_text(json.dumps({"sections": [{"name": "drag", "kind": "drag", "speed": [1.0, 4.0],
                                           "pressure": [1e6], "duration": 0.2}]}))
    code, out, err = cli("matrix", "--schedule", str(g), "--scheduler", cluster.address, "--json")
    assert code == 0, err
    m = json.loads(out)
    assert m["engine"]["kind"] == "scheduler" and m["squealing"] == 1


def test_a_worker_killed_mid_run_leaves_the_result_unchanged(tmp_path, cluster):
    s = spec(samples=300_000, operating_points={"speed": [0.5, 1.0, 2.0, 3.0, 4.0],
                                                "pressure": [1e6]})
    ref = in_process(s, chunk=50_000)
    victim = cluster.workers[1]
    killed, held = [], []

    with open_executor(scheduler=cluster.address) as ex:
        client = ex._client
        addr = [a for a, pid in client.run(os.getpid).items() if pid == victim.pid]
        assert len(addr) == 1, client.run(os.getpid)

        def on_progress(done):
            if killed or done < 3 * 10_000:
                return
            deadline = time.monotonic() + 5.0
            while not held and time.monotonic() < deadline:   # kill it while it holds a task
                held.extend(client.processing(workers=addr)[addr[0]])
            victim.send_signal(signal.SIGKILL)
            killed.append(done)

        r = st.run_study(s, PAPER, NodeConfig(), ex, 10_000, on_progress=on_progress)
        assert killed and killed[0] < s.samples, "the worker was not killed mid-run"
        assert held, "the killed worker held no task"
        assert victim.wait(10) == -signal.SIGKILL
        deadline = time.monotonic() + 30
        while len(ex._client.scheduler_info()["workers"]) != 1 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert len(ex._client.scheduler_info()["workers"]) == 1     # the scheduler saw it go
    same(r.arrays, ref.arrays)


def test_an_unreachable_scheduler_is_a_clear_error_within_the_timeout(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(json.dumps(SPEC))
    bad = tmp_path / "bad.yaml"
    bad.write_text(json.dumps({**SPEC, "samples": 0}))
    cmd = [str(BIN / "brake-squeal"), "study", "--spec"]
    # what starting the command costs on this machine now (imports, reading the spec)
    t0 = time.monotonic()
    p = subprocess.run(cmd + [str(bad)], capture_output=True, text=True, timeout=120)
    startup = time.monotonic() - t0
    assert p.returncode == 2
    timeout_s = 2.0
    t0 = time.monotonic()
    p = subprocess.run(cmd + [str(f), "--scheduler", f"tcp://127.0.0.1:{free_port()}",
                              "--connect-timeout", str(timeout_s)],
                       capture_output=True, text=True, timeout=120)
    took = time.monotonic() - t0
    assert p.returncode == 2 and p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot reach the Dask scheduler at tcp://127.0.0.1:" in lines[0], p.stderr
    # bounded: the connect timeout plus the command's start-up (measured above, thrice for
    # the extra imports of distributed and a busy moment)
    assert took < timeout_s + 3.0 * startup + 1.0, (took, startup)
    with pytest.raises(ClusterError, match="cannot reach"):
        open_executor(scheduler=f"127.0.0.1:{free_port()}", connect_timeout_s=0.5)
    with pytest.raises(ParameterError, match="exclude each other"):
        open_executor(2, scheduler="tcp://127.0.0.1:1")


def test_the_shipped_studies_and_the_readme_figures():
    studies = PAPER_PARAMS_FILE.parent / "studies"
    s = st.load_spec(studies / "scatter_example.yaml", PAPER)
    assert s.samples == 5000 and len(s.operating_points) == 10 and s.criterion == "linear"
    summary = st.summarize(in_process(s))
    # the README's figures for this file (seed 1, the paper's parameters)
    assert round(summary["propensity_percent"]) == 53
    assert round(summary["samples_squealing_percent"]) == 59
    sens = summary["sensitivity"]
    assert sens["k1"] > sens["theta"] > sens["mu_s"] > 0
    assert (round(sens["k1"], 2), round(sens["theta"], 2), round(sens["mu_s"], 2)) == (0.91, 0.38, 0.09)
    bank = load_bank(PAPER_PARAMS_FILE.parent / "bank_example.yaml")
    b = st.load_spec(studies / "bank_scatter_example.yaml", bank)
    assert {p.mode for p in b.parameters} == {None, "m7nd", "mode_35"}


def test_option_errors_are_one_line(tmp_path, cli):
    f = tmp_path / "s.yaml"
    f.write_text(json.dumps(SPEC))
    for args, message in ((["--workers", "0"], "--workers must be in [1, 256], got 0"),
                          (["--workers", "two"], "--workers must be a whole number >= 1"),
                          (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
                           "--workers and --scheduler exclude each other"),
                          (["--chunk-size", "0"], "--chunk-size must be >= 1"),
                          (["--connect-timeout", "0", "--scheduler", "tcp://127.0.0.1:1"],
                           "--connect-timeout")):
        code, out, err = cli("study", "--spec", str(f), *args)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and message in err, err
    import importlib.util
    if importlib.util.find_spec("bokeh") is None:
        code, out, err = cli("study", "--spec", str(f), "--workers", "2", "--dashboard", "127.0.0.1:0")
        assert code == 2 and "--dashboard needs the bokeh package" in err
    code, out, err = cli("study", "--spec", str(tmp_path / "missing.yaml"), "--workers", "1")
    assert code == 2 and "missing.yaml" in err and len(err.strip().splitlines()) == 1
