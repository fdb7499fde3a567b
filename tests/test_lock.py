"""A node that can be locked, and a bridge that serves ``wss://`` with read-only parameters
(README "Running on a shared network").

Without DDS-Security any participant on the domain can call a node's parameter services,
and nothing tells the node who called. So the tests call them as such a participant would:
a plain rclpy client (tests/drivers/lock_client.py) on the node's domain, and a real
WebSocket client (``websockets``, the ``Fox`` client of tests/test_foxglove.py) with TLS
against a certificate the test makes with ``openssl``. The pure parts (the two settings in
the one spec table, the "parameter lock" status, the TLS file checks) are tested without
ROS.
"""

import json
import shutil
import ssl
import subprocess
import types

import pytest

import rostools
from brake_squeal.errors import ParameterError
from brake_squeal.ros import foxglove_protocol
from brake_squeal.sim import health
from brake_squeal.sim.config import NODE_PARAM_SPECS, NodeConfig, from_values, parameters_from_record, \
    run_parameters

DOMAIN_LOCK, DOMAIN_MANAGED = 212, 213
NODE = "/brake_squeal_node"
LOCKED = "parameters are locked"
ros = pytest.mark.ros


# ---------------------------------------------------------------- pure: settings and status
def test_the_lock_settings_are_read_only_specs_of_the_one_table():
    lock, unlocked = NODE_PARAM_SPECS["lock_parameters"], NODE_PARAM_SPECS["unlocked_parameters"]
    assert (lock.type, lock.default, lock.read_only) == ("bool", False, True)
    assert (unlocked.type, unlocked.default, unlocked.read_only) == ("string_array", (), True)
    assert all(s.read_only for n, s in NODE_PARAM_SPECS.items() if n.startswith(("record_", "lock_")))
    c = NodeConfig(lock_parameters=True, unlocked_parameters=["squeal_on", "modes.m7nd.c1"])
    assert c.unlocked_parameters == ("squeal_on", "modes.m7nd.c1")
    # a recording's metadata holds them as text and reads them back
    from brake_squeal.bank import Bank
    from brake_squeal.params import ModelParams
    rec = {k: str(v) for k, v in run_parameters(Bank.of(ModelParams()), c).items()}
    assert (rec["lock_parameters"], rec["unlocked_parameters"]) == ("true", "squeal_on,modes.m7nd.c1")
    assert from_values(parameters_from_record(rec))[1] == c
    for bad, match in [(dict(lock_parameters=1), "lock_parameters must be true or false"),
                       (dict(unlocked_parameters="squeal_on"), "must be a list of strings"),
                       (dict(unlocked_parameters=["squeal_onn"]), "no such parameter.*squeal_onn")]:
        with pytest.raises(ParameterError, match=match):
            NodeConfig(**bad)


def test_the_lock_descriptors_are_typed():
    pytest.importorskip("rclpy")
    from rcl_interfaces.msg import ParameterType
    from brake_squeal.ros.node_parameters import descriptor as _descriptor
    d = _descriptor(NODE_PARAM_SPECS["lock_parameters"])
    assert d.type == ParameterType.PARAMETER_BOOL and d.read_only
    d = _descriptor(NODE_PARAM_SPECS["unlocked_parameters"])
    assert d.type == ParameterType.PARAMETER_STRING_ARRAY and d.read_only


def _window(*locks):
    w = health.HealthWindow()
    for k, lock in enumerate(locks):
        w.advance(health.Snapshot(types.SimpleNamespace(clock_jumps=0, now_ns=k * 10**9),
                                  health.LoopStats(lock=lock)))
    return w


def test_lock_status_counts_and_names_the_parameters_but_not_the_caller():
    st = health.lock_status(_window(health.LockStats()))
    assert st.level == health.OK and "not locked" in st.message
    locked = health.LockStats(enabled=True, active=True, unlocked=("squeal_on",))
    st = health.lock_status(_window(locked))
    assert st.level == health.OK and st.as_dict()["refused"] == "0"
    assert st.as_dict()["unlocked_parameters"] == "squeal_on"
    hit = health.LockStats(enabled=True, active=True, unlocked=("squeal_on",), refused=3,
                           refused_by_name=(("k1", 1), ("mu_s", 2)), last_refused="mu_s")
    st = health.lock_status(_window(locked, hit))
    v = st.as_dict()
    assert st.level == health.WARN and "3 parameter set(s) refused (k1 x1, mu_s x2)" in st.message
    assert (v["refused"], v["refused in window"], v["refused.mu_s"], v["refused.k1"]) == ("3", "3", "2", "1")
    assert v["last_refused"] == "mu_s" and v["caller"].startswith("unknown")
    st = health.lock_status(_window(locked, hit, hit))      # nothing new: OK, the count stays
    assert st.level == health.OK and st.as_dict()["refused"] == "3"
    assert "3 parameter set(s) refused since start" in st.message


# ---------------------------------------------------------------- pure: the TLS files
@pytest.fixture(scope="module")
def tls(tmp_path_factory):
    """A self-signed certificate for 127.0.0.1 and its key, another key, and a client
    context that trusts the certificate: ``{"cert", "key", "other", "ctx"}``."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl not installed")
    d = tmp_path_factory.mktemp("tls")
    cert, key, other = d / "cert.pem", d / "key.pem", d / "other.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt",
                    "ec_paramgen_curve:prime256v1", "-nodes", "-keyout", str(key), "-out", str(cert),
                    "-days", "2", "-subj", "/CN=127.0.0.1",
                    "-addext", "subjectAltName=IP:127.0.0.1,DNS:localhost"],
                   check=True, capture_output=True)
    subprocess.run(["openssl", "genpkey", "-algorithm", "ec", "-pkeyopt",
                    "ec_paramgen_curve:prime256v1", "-out", str(other)], check=True, capture_output=True)
    ctx = ssl.create_default_context(cafile=str(cert))
    return {"cert": cert, "key": key, "other": other, "ctx": ctx}


def test_tls_files_are_checked_with_one_line_errors(tls, cli, tmp_path):
    cert, key = tls["cert"], tls["key"]
    assert foxglove_protocol.read_tls_files(None, None) is None
    assert foxglove_protocol.read_tls_files(cert, key) == (cert.read_bytes(), key.read_bytes())
    garbage = tmp_path / "garbage.pem"
    garbage.write_text("-----BEGIN PRIVATE KEY-----\nnot base64\n-----END PRIVATE KEY-----\n")
    for argv, match in [(["--tls-cert", cert], "--tls-cert and --tls-key go together"),
                        (["--tls-key", key], "--tls-cert and --tls-key go together"),
                        (["--tls-cert", tmp_path / "none.pem", "--tls-key", key],
                         "--tls-cert: file not found"),
                        (["--tls-cert", key, "--tls-key", key], "holds no PEM certificate"),
                        (["--tls-cert", cert, "--tls-key", cert], "holds no PEM private key"),
                        (["--tls-cert", cert, "--tls-key", tls["other"]],
                         "does not match the certificate"),
                        (["--tls-cert", cert, "--tls-key", garbage], "not a usable certificate")]:
        code, out, err = cli("foxglove", *map(str, argv))
        assert code == 2 and match in err and len(err.strip().splitlines()) == 1 and not out, err


# ---------------------------------------------------------------- over DDS
def _calls(domain, ops, timeout=120.0):
    return rostools.run_driver("lock_client", domain, NODE, json.dumps(ops), timeout=timeout)


@pytest.fixture(scope="module")
def locked():
    """The node, locked, with squeal_on and warn_off left settable, on DOMAIN_LOCK."""
    n = rostools.node(DOMAIN_LOCK, ["--lock-parameters", "--ros-args",
                                    "-p", "unlocked_parameters:=[squeal_on, warn_off]",
                                    "-p", "diagnostic_period:=0.25"])
    yield n
    rc = n.stop()
    assert rc == 0, n.text()


@ros
def test_a_locked_node_refuses_sets_over_dds_except_the_unlocked(locked):
    out = _calls(DOMAIN_LOCK, [
        ["get", "squeal_on"],                                  # the first call after discovery
        ["lock_status", 0, 60, 1.0],                           # the count before (other tests)
        ["set", "mu_s", 0.5],
        ["set", "record_path", "/tmp/locked.mcap"],            # read-only: the lock answers first
        ["set", "k1", -1.0],                                   # out of range: the lock first
        ["atomic", [["squeal_on", 7.0], ["mu_s", 0.5]]],       # one locked name: all refused
        ["set", "squeal_on", 7.0],                             # unlocked: set
        ["set", "squeal_on", 1.0],                             # unlocked: the usual checks
        ["get", "mu_s"], ["get", "squeal_on"], ["get", "lock_parameters"],
        ["get", "unlocked_parameters"],
        ["set", "squeal_on", 6.0],
        ["lock_status", 4, 60]])
    by = [o for o in out if o["op"] in ("set", "atomic")]
    refused = [o for o in by if not o["ok"] and o["reason"] == LOCKED]
    assert [o.get("name", o.get("names")) for o in refused] == \
        ["mu_s", "record_path", "k1", ["squeal_on", "mu_s"]], by
    ok = [o for o in by if o["ok"]]
    assert [o["name"] for o in ok] == ["squeal_on", "squeal_on"], by
    bad = next(o for o in by if o["op"] == "set" and o["name"] == "squeal_on" and not o["ok"])
    assert "squeal_off must be < squeal_on" in bad["reason"], bad
    gets = {o["name"]: o["value"] for o in out if o["op"] == "get"}
    assert gets["mu_s"] == pytest.approx(0.4625) and gets["squeal_on"] == 7.0
    assert gets["lock_parameters"] is True and gets["unlocked_parameters"] == ["squeal_on", "warn_off"]
    before, st = [o for o in out if o["op"] == "lock_status"]
    assert not before.get("missing") and not st.get("missing"), out
    v, v0 = st["values"], before["values"]
    # a resent refused call (the driver retries once) may count twice
    attempts = sum(o["attempts"] for o in refused)
    assert 4 <= int(v["refused"]) - int(v0["refused"]) <= attempts, (v, v0, attempts)
    assert int(v["refused.mu_s"]) >= 2 and int(v["refused.record_path"]) >= 1 and int(v["refused.k1"]) >= 1
    assert "refused.squeal_on" not in v                       # in an atomic set with mu_s: not locked
    assert v["locked"] == "true" and v["unlocked_parameters"] == "squeal_on, warn_off"
    assert v["caller"].startswith("unknown") and "caller identity" in v["caller"]
    assert "parameters locked" in locked.text() and "except squeal_on, warn_off" in locked.text()


@ros
def test_a_managed_node_locks_at_configure_and_stays_locked():
    """``brake-squeal node --managed --lock-parameters`` (the CLI's option; the plain node's
    test uses the node's own entry point)."""
    n = rostools.Proc([rostools.PY, "-m", "brake_squeal.cli", "node", "--managed", "--lock-parameters"],
                      rostools.ros_env(DOMAIN_MANAGED), ready="running", timeout=60)
    try:
        out = _calls(DOMAIN_MANAGED, [
            ["set", "squeal_on", 7.0],                          # unconfigured: not locked yet
            ["transition", "configure"],
            ["set", "squeal_on", 6.5],
            ["transition", "cleanup"],                          # the lock holds after cleanup
            ["set", "squeal_on", 6.0],
            ["get", "squeal_on"],
            ["transition", "shutdown"]])
    finally:
        rc = n.stop()
    assert rc == 0, n.text()
    sets = [(o["ok"], o["reason"]) for o in out if o["op"] == "set"]
    assert sets == [(True, ""), (False, LOCKED), (False, LOCKED)], out
    assert [o["ok"] for o in out if o["op"] == "transition"] == [True, True, True], out
    assert next(o for o in out if o["op"] == "get")["value"] == 7.0


# ---------------------------------------------------------------- over WebSocket
def _value_once_served(c, name, timeout=60.0):
    """The value of ``name`` once the bridge has found the node's parameter services (a get
    right after the bridge starts may come back without it)."""
    import time
    from test_foxglove import _get
    t_end, k = time.monotonic() + timeout, 0
    while True:
        k += 1
        got = _get(c, [name], f"warm-{k}")
        if name in got or time.monotonic() > t_end:
            assert name in got, (name, got)
            return got[name]["value"]
        time.sleep(0.2)


@ros
def test_a_tls_bridge_serves_wss_only_and_parameters_read_only(locked, tls):
    from test_foxglove import Fox, _get, _set, bridge
    br, port = bridge("--tls-cert", str(tls["cert"]), "--tls-key", str(tls["key"]),
                      "--topics", "/brake_squeal/.*", domain=DOMAIN_LOCK)
    c = None
    try:
        assert f"listening on wss://127.0.0.1:{port}" in br.text() and "read-only for clients" in br.text()
        c = Fox(port, ssl_context=tls["ctx"])
        assert c.wait(lambda: c.info is not None, 30)
        assert c.info["op"] == "serverInfo" and "parameters" in c.info["capabilities"]
        assert "clientPublish" not in c.info["capabilities"]
        assert c.wait(lambda: "/brake_squeal/risk" in c.topics(), 30), c.topics().keys()
        # a plain ws:// client gets no WebSocket: the server speaks TLS only
        from websockets.exceptions import WebSocketException
        with pytest.raises((WebSocketException, OSError)):
            Fox(port)
        # gets work; a set is refused by the bridge, nothing reaches the node
        name = f"{NODE}.warn_off"
        assert _value_once_served(c, name) == 3.6
        assert _set(c, name, 3.5, "s1")[name]["value"] == 3.6
        assert c.wait(lambda: any(foxglove_protocol.READ_ONLY_REASON in s["message"] for s in c.statuses), 10)
        st = next(s for s in c.statuses if foxglove_protocol.READ_ONLY_REASON in s["message"])
        assert st["level"] == 2 and name in st["message"]
        assert _get(c, [name], "g2")[name]["value"] == 3.6
    finally:
        if c is not None:
            c.close()
        rostools.stop_proc(br)
    assert "set /brake_squeal_node.warn_off rejected: parameters are read-only" in br.text()


@ros
def test_a_bridge_that_allows_sets_returns_the_lock_refusal(locked, tls):
    from test_foxglove import Fox, _get, _set, bridge
    br, port = bridge("--tls-cert", str(tls["cert"]), "--tls-key", str(tls["key"]),
                      "--allow-parameter-set", "--topics", "/brake_squeal/.*", domain=DOMAIN_LOCK)
    c = None
    try:
        c = Fox(port, ssl_context=tls["ctx"])
        assert c.wait(lambda: c.info is not None, 30)
        mu = f"{NODE}.mu_s"
        assert _value_once_served(c, mu) == pytest.approx(0.4625)
        assert _set(c, mu, 0.5, "s1")[mu]["value"] == pytest.approx(0.4625)
        assert c.wait(lambda: any(f"setting {mu} failed: {LOCKED}" in s["message"]
                                  for s in c.statuses), 10), c.statuses
        warn = f"{NODE}.warn_off"                               # unlocked: the set goes through
        assert _set(c, warn, 3.5, "s2")[warn]["value"] == 3.5
        assert _set(c, warn, 3.6, "s3")[warn]["value"] == 3.6
        assert _get(c, [mu], "g1")[mu]["value"] == pytest.approx(0.4625)
    finally:
        if c is not None:
            c.close()
        rostools.stop_proc(br)
