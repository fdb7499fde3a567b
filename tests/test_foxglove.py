"""The Foxglove bridge (``brake-squeal foxglove``, ``ros/foxglove_bridge.py``) and its layout.

ROS tests (marked ``ros``) run a node and bridges as processes on a private domain and talk
to the bridge with a real WebSocket client (``websockets``, subprotocol ``foxglove.sdk.v1``);
message frames are decoded with ``rosbags`` from the schema text the bridge advertised, and
compared with what rclpy deserializes from the same topic on DDS. The pure helpers
(``ros/foxglove_protocol.py``) and the shipped layout are tested without ROS.

What the foxglove-sdk server does itself for bad client frames is asserted as such
(``test_bad_frames_get_a_status_and_others_keep_streaming``): a status error per client for
invalid JSON, an unknown op, an unknown channel, an unknown binary opcode; a frame over
16 MiB closes that client's connection.
"""

import base64
import json
import math
import re
import socket
import struct
import subprocess
import time
from pathlib import Path

import pytest

import rostools
from brake_squeal.ros import foxglove_protocol

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "ros_pkg" / "foxglove" / "brake_squeal.json"
DOMAIN = 216
SUBPROTOCOL = "foxglove.sdk.v1"
NODE_TOPICS = {"/brake_squeal/vibration": "brake_squeal_msgs/msg/VibrationState",
               "/brake_squeal/risk": "brake_squeal_msgs/msg/SquealRisk",
               "/brake_squeal/squeal": "std_msgs/msg/Bool",
               "/brake_squeal/measured": "brake_squeal_msgs/msg/MeasuredNoise",
               "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
ros = pytest.mark.ros


# ---------------------------------------------------------------- the pure helpers
def test_parameter_values_both_ways():
    assert foxglove_protocol.to_foxglove(foxglove_protocol.DOUBLE, 1) == (1.0, "float64")
    assert foxglove_protocol.to_foxglove(foxglove_protocol.DOUBLE_ARRAY, [1, 2.5]) == ([1.0, 2.5], "float64_array")
    assert foxglove_protocol.to_foxglove(foxglove_protocol.BYTE_ARRAY, [b"\x01", b"\xff"]) == (b"\x01\xff", "byte_array")
    assert foxglove_protocol.to_foxglove(foxglove_protocol.STRING_ARRAY, ["a"]) == (["a"], None)
    assert foxglove_protocol.to_foxglove(foxglove_protocol.NOT_SET, None) == (None, None)
    # a slider's integer for a double, a whole float for an integer: the parameter's type wins
    assert foxglove_protocol.from_foxglove(7, foxglove_protocol.DOUBLE) == (foxglove_protocol.DOUBLE, 7.0)
    assert foxglove_protocol.from_foxglove(3.0, foxglove_protocol.INTEGER) == (foxglove_protocol.INTEGER, 3)
    assert foxglove_protocol.from_foxglove([1, 2], foxglove_protocol.DOUBLE_ARRAY) == (foxglove_protocol.DOUBLE_ARRAY, [1.0, 2.0])
    assert foxglove_protocol.from_foxglove("AQI=", foxglove_protocol.BYTE_ARRAY) == (foxglove_protocol.BYTE_ARRAY, b"\x01\x02")
    assert foxglove_protocol.from_foxglove(True) == (foxglove_protocol.BOOL, True)
    assert foxglove_protocol.from_foxglove([1, 2.5]) == (foxglove_protocol.DOUBLE_ARRAY, [1.0, 2.5])
    assert foxglove_protocol.from_foxglove(["a", "b"]) == (foxglove_protocol.STRING_ARRAY, ["a", "b"])
    for value, code, match in [(3.5, foxglove_protocol.INTEGER, "expected integer"), ("x", foxglove_protocol.DOUBLE, "expected double"),
                               (True, foxglove_protocol.DOUBLE, "expected double"), (None, None, "deleting"),
                               ([1, "a"], None, "one type"), ([], None, "empty array"),
                               (1 << 70, foxglove_protocol.INTEGER, "64-bit"), ({"a": 1}, None, "not ROS parameter"),
                               ([1.5], foxglove_protocol.INTEGER_ARRAY, "element 0")]:
        with pytest.raises(ValueError, match=match):
            foxglove_protocol.from_foxglove(value, code)


def test_parameter_names():
    assert foxglove_protocol.parameter_name("/brake_squeal_node", "modes.m7nd.c1") == "/brake_squeal_node.modes.m7nd.c1"
    assert foxglove_protocol.split_parameter_name("/rig1/brake_squeal_node.modes.m7nd.c1") == \
        ("/rig1/brake_squeal_node", "modes.m7nd.c1")
    for bad in ("mu_s", "/node", "/node.", "node.mu_s", "/.mu_s"):
        with pytest.raises(ValueError):
            foxglove_protocol.split_parameter_name(bad)


def test_rate_limiter_keeps_the_average_rate():
    lim = foxglove_protocol.RateLimiter(60.0)
    passed = sum(lim.allow(k * 1_000_000) for k in range(10_000))        # 10 s of 1 kHz
    assert 599 <= passed <= 601 and lim.dropped == 10_000 - passed
    lim = foxglove_protocol.RateLimiter(60.0)
    assert lim.allow(0) and not lim.allow(1_000_000)
    assert lim.allow(5_000_000_000) and not lim.allow(5_001_000_000)   # after a pause: at once, no burst
    with pytest.raises(ValueError):
        foxglove_protocol.RateLimiter(0)


def test_rate_limit_option_and_filters():
    assert foxglove_protocol.parse_rate_limits(["/brake_squeal/vibration=60", "/a=0.5"]) == \
        {"/brake_squeal/vibration": 60.0, "/a": 0.5}
    from brake_squeal.errors import ParameterError
    for bad in (["vibration=60"], ["/a=0"], ["/a=x"], ["/a"], ["/a=1", "/a=2"], ["/a=inf"]):
        with pytest.raises(ParameterError, match="--rate-limit"):
            foxglove_protocol.parse_rate_limits(bad)
    f = foxglove_protocol.NameFilter(["/brake_squeal/.*", "/diagnostics"])
    assert f("/brake_squeal/risk") and f("/diagnostics") and not f("/rosout") and not f("/diagnostics_agg")
    assert foxglove_protocol.NameFilter(None)("/anything")
    with pytest.raises(ParameterError, match="--params"):
        foxglove_protocol.NameFilter(["("], "--params")


def test_client_accounting_reads_the_sdk_records():
    acc = foxglove_protocol.ClientAccounting()
    assert acc.feed("Registered client 127.0.0.1:5000") == ("connected", "127.0.0.1:5000")
    assert acc.feed("outbox for client 127.0.0.1:5000 full") == ("outbox_full", "127.0.0.1:5000")
    assert acc.feed("something else") is None
    assert acc.connected() == ["127.0.0.1:5000"] and acc.outbox_full_total() == 1
    assert acc.feed("Unregistered client 127.0.0.1:5000") == ("disconnected", "127.0.0.1:5000")
    assert acc.connected() == [] and acc.clients["127.0.0.1:5000"].outbox_full == 1


def test_cli_bad_input_before_ros(cli):
    for argv, match in [(["--rate-limit", "vib=60"], "--rate-limit: expected /TOPIC=HZ"),
                        (["--port", "70000"], "--port must be <= 65535"),
                        (["--queue-size", "0"], "--queue-size must be >= 1"),
                        (["--topics", "("], "--topics: '(' is not a regular expression"),
                        (["--duration", "0"], "--duration must be > 0")]:
        code, out, err = cli("foxglove", *argv)
        assert code == 2 and match in err and len(err.strip().splitlines()) == 1 and not out, err


# ---------------------------------------------------------------- the layout
def _msg_fields(type_name):
    """Field names of a message type (from the installed .msg text), nested as dicts."""
    from brake_squeal.bag.writer import message_definition
    sections = _sections(message_definition(type_name), type_name)

    def fields(name):
        out = {}
        for line in sections[name].splitlines():
            tok = line.split("#", 1)[0].split()
            if len(tok) >= 2 and "=" not in line.split("#", 1)[0]:
                base = tok[0].split("[")[0]
                if base == "Header":
                    base = "std_msgs/Header"
                full = base.replace("/", "/msg/") if base.count("/") == 1 else base
                out[tok[1]] = fields(full) if full in sections else None
        return out
    return fields(type_name)


def _sections(text, root):
    """{type name: .msg text} of a ros2msg schema with its dependencies."""
    parts = re.split(r"^={80}\nMSG: (\S+)\n", text, flags=re.M)
    out = {root: parts[0]}
    for name, body in zip(parts[1::2], parts[2::2]):
        out[name] = body
    return out


def _path_ok(path, topics):
    """Whether a Foxglove message path ``/topic.field[i].sub`` names a field of a node topic."""
    m = re.match(r"^(/[\w/]+)\.(.+)$", path)
    if not m or m.group(1) not in topics:
        return False
    node = topics[m.group(1)]
    for part in m.group(2).split("."):
        name = re.sub(r"\[[^\]]*\]$", "", part)
        if not isinstance(node, dict) or name not in node:
            return False
        node = node[name]
    return True


def test_layout_is_importable_and_names_real_fields():
    layout = json.loads(LAYOUT.read_text())
    assert set(layout) >= {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    cfg = layout["configById"]

    def leaves(node):
        if isinstance(node, str):
            return [node]
        assert set(node) >= {"first", "second", "direction"}
        return leaves(node["first"]) + leaves(node["second"])
    ids = leaves(layout["layout"])
    assert sorted(ids) == sorted(cfg) and len(set(ids)) == len(ids)
    kinds = [i.split("!")[0] for i in ids]
    for kind in ("Plot", "Indicator", "StateTransitions", "DiagnosticSummary",
                 "DiagnosticStatusPanel", "Parameters"):
        assert kind in kinds, kind
    topics = {t: _msg_fields(ty) for t, ty in NODE_TOPICS.items()}
    topics["/brake/pressure"] = _msg_fields("sensor_msgs/msg/FluidPressure")
    script_outputs = {}
    for node in layout["userNodes"].values():
        out = re.search(r'export const output = "([^"]+)"', node["sourceCode"]).group(1)
        script_outputs[out] = {k: None for k in re.findall(r"^\s+(\w+): number;", node["sourceCode"], re.M)}
        for t in re.search(r"export const inputs = \[([^\]]*)\]", node["sourceCode"]).group(1).split(","):
            assert t.strip().strip('"') in topics or t.strip().strip('"') == "/parameter_events"
    topics.update(script_outputs)
    paths = []
    for pid, c in cfg.items():
        if pid.startswith(("Plot!", "StateTransitions!")):
            paths += [p["value"] for p in c["paths"]]
        elif pid.startswith("Indicator!"):
            paths.append(c["path"])
            assert c["path"] == "/brake_squeal/squeal.data"
        elif pid.startswith("Diagnostic"):
            assert c["topicToRender"] == "/diagnostics"
    bad = [p for p in paths if not _path_ok(p, topics)]
    assert not bad, bad
    for needed in ("/brake_squeal/vibration.sliding_speed", "/brake/pressure.fluid_pressure",
                   "/brake_squeal/risk.max_real_part", "/brake_squeal/vibration.y_dot_peak",
                   "/brake_squeal/vibration.dominant_freq_hz", "/brake_squeal/risk.level",
                   "/brake_squeal/vibration.mode_y_dot_peak[0]",
                   "/brake_squeal/risk.mode_max_real_part[7]"):
        assert needed in paths, needed
    from brake_squeal.sim.risk import RiskThresholds
    th = RiskThresholds()
    src = next(iter(layout["userNodes"].values()))["sourceCode"]
    for name in ("squeal_on", "squeal_off", "warn_on", "warn_off"):
        assert re.search(rf"\b{name}: {getattr(th, name)!r}\b", src), name   # the code's defaults


def test_layout_panel_settings_are_foxglove_settings():
    """Every setting of a panel (and of a series) is one Foxglove knows: the names the SDK's
    own layout model (``foxglove.layouts``, generated from the app's panel schemas) writes."""
    import foxglove.layouts as fl

    def keys(cls):
        return set(cls()._to_dict())
    model = {"Plot": keys(fl.PlotConfig), "Indicator": keys(fl.IndicatorConfig),
             "StateTransitions": keys(fl.StateTransitionsConfig),
             "DiagnosticSummary": keys(fl.DiagnosticsSummaryConfig),
             "DiagnosticStatusPanel": keys(fl.DiagnosticsDetailConfig) | {"collapsedSections"},
             "Parameters": set()}
    series = {"Plot": keys(fl.PlotSeries), "StateTransitions": keys(fl.StateTransitionsSeries)}
    rule = keys(fl.IndicatorRule)
    for pid, c in json.loads(LAYOUT.read_text())["configById"].items():
        kind = pid.split("!")[0]
        extra = set(c) - model[kind] - {"foxglovePanelTitle"}
        assert not extra, (pid, extra)
        for p in c.get("paths", []):
            assert not set(p) - series[kind], (pid, set(p) - series[kind])
        for r in c.get("rules", []):
            assert not set(r) - rule, (pid, r)


def test_layout_is_installed_with_the_package():
    text = (ROOT / "ros_pkg" / "setup.py").read_text()
    assert 'glob("foxglove/*.json")' in text and "share/{PACKAGE}/foxglove" in text


# ---------------------------------------------------------------- a Foxglove client
class Fox:
    """A Foxglove WebSocket client (``websockets``' sync client): everything received is
    sorted into ``info``, ``channels`` (id -> advertised channel), ``unadvertised``,
    ``statuses``, ``params`` (parameterValues messages) and ``frames`` ([sid, log_time_ns,
    payload, t_mono])."""

    def __init__(self, port, ssl_context=None):
        """``ssl_context``: connect with ``wss://`` (TLS) trusting it, else ``ws://``."""
        from websockets.sync.client import connect
        scheme = "ws" if ssl_context is None else "wss"
        self.ws = connect(f"{scheme}://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None,
                          open_timeout=20, close_timeout=2, legacy=True, ssl=ssl_context)
        self.info, self.channels, self.unadvertised = None, {}, []
        self.statuses, self.params, self.frames, self.removed = [], [], [], []
        self.closed = False

    def pump(self, seconds):
        t_end = time.monotonic() + seconds
        while not self.closed:
            left = t_end - time.monotonic()
            if left <= 0:
                return
            try:
                m = self.ws.recv(timeout=min(left, 0.2))
            except TimeoutError:
                continue
            except Exception:               # ConnectionClosed*
                self.closed = True
                return
            if isinstance(m, bytes):
                if m[0] == 1:
                    sid, t = struct.unpack_from("<IQ", m, 1)
                    self.frames.append([sid, t, m[13:], time.monotonic()])
                continue
            d = json.loads(m)
            op = d.get("op")
            if op == "serverInfo":
                self.info = d
            elif op == "advertise":
                self.channels.update({c["id"]: c for c in d["channels"]})
            elif op == "unadvertise":
                self.unadvertised += d["channelIds"]
                for i in d["channelIds"]:
                    self.channels.pop(i, None)
            elif op == "status":
                self.statuses.append(d)
            elif op == "removeStatus":
                self.removed += d["statusIds"]
            elif op == "parameterValues":
                self.params.append(d)

    def wait(self, pred, timeout=20.0):
        t_end = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > t_end or self.closed:
                return False
            self.pump(0.05)
        return True

    def topics(self):
        return {c["topic"]: c for c in self.channels.values()}

    def send(self, obj):
        self.ws.send(obj if isinstance(obj, (bytes, str)) else json.dumps(obj))

    def subscribe(self, topics, first_sid=1):
        """Subscribe to ``topics``; returns {topic: subscription id}."""
        chans = self.topics()
        sids = {t: first_sid + k for k, t in enumerate(topics)}
        self.send({"op": "subscribe", "subscriptions": [{"id": s, "channelId": chans[t]["id"]}
                                                        for t, s in sids.items()]})
        return sids

    def payloads(self, sid):
        return [f for f in self.frames if f[0] == sid]

    def close(self):
        try:
            self.ws.close()
        except Exception:
            pass


def typestore_of(channel):
    """A rosbags typestore built only from the schema text the bridge advertised."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.EMPTY)
    types = {}
    for name, text in _sections(channel["schema"], channel["schemaName"]).items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


def bridge(*args, domain=DOMAIN):
    """``brake-squeal foxglove --port 0 ARGS`` as a process; returns (Proc, port)."""
    p = rostools.Proc([rostools.PY, "-m", "brake_squeal.cli", "foxglove", "--port", "0", *args],
                      rostools.ros_env(domain), ready="listening on", timeout=60)
    port = int(re.search(r"listening on wss?://[\d.]+:(\d+)", p.text()).group(1))
    return p, port


@pytest.fixture(scope="module")
def graph():
    """The node and a bridge (vibration limited to 60 Hz, clients may set parameters) on
    DOMAIN. (Without --allow-parameter-set parameters are read-only for clients:
    tests/test_lock.py.)"""
    rostools.machine_probe()
    node = br = None
    try:
        node = rostools.node(DOMAIN)
        br, port = bridge("--rate-limit", "/brake_squeal/vibration=60", "--allow-parameter-set")
        yield {"node": node, "bridge": br, "port": port}
    finally:
        rostools.stop_proc(br)
        rostools.stop_proc(node)


@pytest.fixture
def client(graph):
    clients = []

    def make(port=None):
        c = Fox(port or graph["port"])
        clients.append(c)
        assert c.wait(lambda: set(NODE_TOPICS) <= set(c.topics()), 30), c.topics().keys()
        return c
    yield make
    for c in clients:
        c.close()


# ---------------------------------------------------------------- channels and frames
@ros
def test_server_info_and_channels_with_full_schemas(client):
    from brake_squeal.bag.writer import message_definition
    c = client()
    assert c.info["op"] == "serverInfo" and "parameters" in c.info["capabilities"]
    assert "clientPublish" not in c.info["capabilities"]          # off unless --client-publish
    for topic, type_name in NODE_TOPICS.items():
        ch = c.topics()[topic]
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == ("cdr", "ros2msg", type_name)
        assert ch["schema"] == message_definition(type_name)      # what the recordings carry
    risk = c.topics()["/brake_squeal/risk"]["schema"]
    assert "\nMSG: std_msgs/msg/Header\n" in risk and "\nMSG: builtin_interfaces/msg/Time\n" in risk


@ros
def test_frames_decode_to_the_values_on_the_ros_topic(graph, client):
    c = client()
    env = rostools.ros_env(DOMAIN)
    bench = listener = None
    try:
        bench = rostools.Proc([rostools.PY, "-m", "brake_squeal.cli", "bench", "--profile", "steps",
                               "--loop", "--quiet", "--wait", "20"], env)
        # the node's inputs appear as channels once the bench publishes them
        assert c.wait(lambda: {"/brake/pressure", "/wheel/speed"} <= set(c.topics()), 30), c.topics().keys()
        assert c.topics()["/wheel/speed"]["schemaName"] == "sensor_msgs/msg/JointState"
        listener = rostools.driver("fox_ros", env, "listen", "/brake_squeal/risk",
                                   "brake_squeal_msgs/msg/SquealRisk", 6, ready="listening")
        sids = c.subscribe(["/brake_squeal/risk", "/brake_squeal/vibration", "/brake_squeal/squeal"])
        wall0 = time.time_ns()
        c.pump(6.5)
        wall1 = time.time_ns()
        ros_side = rostools.result(listener)["messages"]
    finally:
        rostools.stop_proc(bench)
        rostools.stop_proc(listener)
    ts = typestore_of(c.topics()["/brake_squeal/risk"])
    dds = {}                  # header stamp -> [(cdr, fields)]: a level change may share a stamp
    for _, b64, fields in ros_side:
        st = fields["header"]["stamp"]
        dds.setdefault((st["sec"], st["nanosec"]), []).append((base64.b64decode(b64), fields))
    matched = 0
    for _, log_time, payload, _ in c.payloads(sids["/brake_squeal/risk"]):
        msg = ts.deserialize_cdr(payload, "brake_squeal_msgs/msg/SquealRisk")
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        assert wall0 - 10**9 <= log_time <= wall1           # stamped with the receive time
        if key not in dds:
            continue
        matched += 1
        same = [fields for raw, fields in dds[key] if raw == payload]
        assert same, "relayed as received: the bytes of a message on DDS"
        fields = same[0]
        for name in ("level", "squeal", "reason", "max_real_part", "sliding_speed", "brake_force",
                     "squeal_freq_hz", "hopf_margin"):
            a, b = getattr(msg, name), fields[name]
            assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), name
        assert list(msg.mode_names) == fields["mode_names"]
        assert [float(x) for x in msg.mode_max_real_part] == fields["mode_max_real_part"]
    assert matched >= 50, (matched, len(dds))
    speeds = {round(f["sliding_speed"], 3) for entries in dds.values() for _, f in entries}
    assert len(speeds) > 1                                   # the bench moved the inputs
    vts = typestore_of(c.topics()["/brake_squeal/vibration"])
    vib = c.payloads(sids["/brake_squeal/vibration"])
    v = vts.deserialize_cdr(vib[-1][2], "brake_squeal_msgs/msg/VibrationState")
    assert v.window_s > 0 and math.isfinite(v.y_dot)
    # --rate-limit /brake_squeal/vibration=60: the node publishes 1 kHz
    span = (vib[-1][1] - vib[0][1]) * 1e-9
    assert len(vib) >= 2 and (len(vib) - 1) <= 60 * span + 2, (len(vib), span)
    sq = c.payloads(sids["/brake_squeal/squeal"])
    assert sq, "the latched flag arrives at subscription"
    bts = typestore_of(c.topics()["/brake_squeal/squeal"])
    assert isinstance(bts.deserialize_cdr(sq[0][2], "std_msgs/msg/Bool").data, bool)


@ros
def test_late_subscriber_gets_the_latched_flag(client):
    a = client()
    sa = a.subscribe(["/brake_squeal/squeal"])
    assert a.wait(lambda: a.payloads(sa["/brake_squeal/squeal"]), 10)
    b = client()
    sb = b.subscribe(["/brake_squeal/squeal"])
    assert b.wait(lambda: b.payloads(sb["/brake_squeal/squeal"]), 10)


@ros
def test_topics_appear_and_vanish_with_their_publishers(client):
    c = client()
    talker = rostools.driver("fox_ros", DOMAIN, "talk", "/fox_test/chatter", ready="talking",
                             stdin=subprocess.PIPE)
    try:
        assert c.wait(lambda: "/fox_test/chatter" in c.topics(), 20)
        ch = c.topics()["/fox_test/chatter"]
        assert ch["schemaName"] == "std_msgs/msg/String" and "\nstring data\n" in ch["schema"]
        sid = c.subscribe(["/fox_test/chatter"], first_sid=50)["/fox_test/chatter"]
        assert c.wait(lambda: c.payloads(sid), 10)
        ts = typestore_of(ch)
        assert ts.deserialize_cdr(c.payloads(sid)[0][2], "std_msgs/msg/String").data.startswith("hello ")
    finally:
        talker.stop()
    assert c.wait(lambda: ch["id"] in c.unadvertised, 20)


# ---------------------------------------------------------------- parameters
def _get(c, names, rid):
    c.send({"op": "getParameters", "parameterNames": names, "id": rid})
    assert c.wait(lambda: any(p.get("id") == rid for p in c.params), 20), rid
    return {p["name"]: p for p in next(p for p in c.params if p.get("id") == rid)["parameters"]}


def _set(c, name, value, rid):
    c.send({"op": "setParameters", "parameters": [{"name": name, "value": value}], "id": rid})
    assert c.wait(lambda: any(p.get("id") == rid for p in c.params), 20), rid
    return {p["name"]: p for p in next(p for p in c.params if p.get("id") == rid)["parameters"]}


@ros
def test_parameters_list_get_set_and_rejection(client):
    c = client()
    allp = _get(c, [], "all")
    n = "/brake_squeal_node."
    for name in ("mu_s", "squeal_on", "state_rate_hz", "record_path", "wheel_joint"):
        assert n + name in allp, name
    assert allp[n + "mu_s"]["value"] == pytest.approx(0.4625) and allp[n + "mu_s"]["type"] == "float64"
    assert not any(k.startswith("/" + "brake_squeal_foxglove_bridge.") for k in allp)
    # set: an integer for a double parameter (a slider) is converted to the parameter's type
    got = _set(c, n + "squeal_on", 7, "s1")
    assert got[n + "squeal_on"]["value"] == 7.0
    assert _get(c, [n + "squeal_on"], "g1")[n + "squeal_on"]["value"] == 7.0
    # rejected by the node's own check: its reason as a status, the value unchanged
    got = _set(c, n + "squeal_on", 1.0, "s2")
    assert got[n + "squeal_on"]["value"] == 7.0
    assert c.wait(lambda: any("squeal_off must be < squeal_on" in s["message"] for s in c.statuses), 5)
    st = next(s for s in c.statuses if "squeal_off must be < squeal_on" in s["message"])
    assert st["level"] == 2 and n + "squeal_on" in st["message"]
    assert _get(c, [n + "squeal_on"], "g2")[n + "squeal_on"]["value"] == 7.0
    # read-only and wrong type: rejected, unchanged
    _set(c, n + "record_path", "/tmp/x.mcap", "s3")
    assert c.wait(lambda: any(n + "record_path" in s["message"] for s in c.statuses), 5)
    assert _get(c, [n + "record_path"], "g3")[n + "record_path"]["value"] == ""
    _set(c, n + "mu_s", "high", "s4")
    assert c.wait(lambda: any("expected double" in s["message"] for s in c.statuses), 5)
    assert _set(c, n + "squeal_on", 6.0, "s5")[n + "squeal_on"]["value"] == 6.0
    # a successful set clears that parameter's error status
    assert c.wait(lambda: f"parameter/{n}squeal_on" in c.removed, 5), c.removed


@ros
def test_a_change_made_elsewhere_reaches_a_subscribed_panel(client):
    c = client()
    name = "/brake_squeal_node.warn_off"
    c.send({"op": "subscribeParameterUpdates", "parameterNames": [name]})
    c.pump(0.5)
    n = len(c.params)
    try:
        out = rostools.run_driver("params", DOMAIN, "/brake_squeal_node",
                                  json.dumps([["set", "warn_off", 3.5]]))
        assert out[0]["ok"], out
        assert c.wait(lambda: any(p["name"] == name and p["value"] == 3.5
                                  for m in c.params[n:] for p in m["parameters"]), 10), c.params[n:]
    finally:
        rostools.run_driver("params", DOMAIN, "/brake_squeal_node", json.dumps([["set", "warn_off", 3.6]]))


# ---------------------------------------------------------------- bad frames
@ros
def test_bad_frames_get_a_status_and_others_keep_streaming(client):
    good = client()
    sid = good.subscribe(["/brake_squeal/risk"])["/brake_squeal/risk"]
    bad = client()
    cases = [("not json", "Invalid message"),
             (json.dumps({"op": "bogus"}), "Invalid message: unknown variant `bogus`"),
             (json.dumps({"op": "subscribe", "subscriptions": [{"id": 9, "channelId": 999999}]}),
              "Unknown channel ID: 999999"),
             (b"\x07junk", "Invalid message: Unknown binary opcode 7"),
             (b"\x01" + struct.pack("<I", 4242) + b"data", "Unknown channel ID: 4242"),
             (json.dumps({"op": "advertise", "channels": [{"id": 1, "topic": "/brake/pressure",
                                                          "encoding": "cdr", "schemaName": "x"}]}),
              "Server does not support clientPublish capability")]
    for frame, message in cases:               # the SDK's own answers, one per bad frame
        n = len(bad.statuses)
        bad.send(frame)
        assert bad.wait(lambda: len(bad.statuses) > n, 10), frame
        st = bad.statuses[n]
        assert st["level"] == 2 and st["message"].startswith(message), (frame, st)
    # a frame over the SDK's 16 MiB limit: that client's connection is closed, no status
    try:
        bad.send("x" * (17 << 20))
    except Exception:
        pass
    assert bad.wait(lambda: False, 10) is False and bad.closed
    n0 = len(good.payloads(sid))
    assert good.wait(lambda: len(good.payloads(sid)) > n0 + 10, 10)
    assert not any("Invalid message" in s["message"] or "Unknown channel" in s["message"]
                   for s in good.statuses)             # the errors went to the bad client only


# ---------------------------------------------------------------- a stalled client
def _stalled_client(port, channel_ids):
    """A client that shakes hands, subscribes and then never reads (a tiny receive buffer)."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1024)
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(b"0123456789abcdef").decode()
    s.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
               f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
               f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(1)
    assert head.startswith(b"HTTP/1.1 101"), head
    body = json.dumps({"op": "subscribe", "subscriptions": [{"id": 100 + k, "channelId": c}
                                                            for k, c in enumerate(channel_ids)]}).encode()
    mask = b"\x01\x02\x03\x04"
    n = len(body)
    hdr = b"\x81" + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
    s.sendall(hdr + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(body)))
    return s


@ros
def test_a_stalled_client_does_not_stop_another(graph, client):
    br, port = bridge("--queue-size", "16", "--topics", "/brake_squeal/.*", "/diagnostics")
    stalled = None
    try:
        good = client(port)
        chans = good.topics()
        sid = good.subscribe(["/brake_squeal/vibration"])["/brake_squeal/vibration"]
        # the stream's own gaps before the other client stalls: what this machine shows now
        good.pump(2.0)
        tb = time.monotonic()
        before = [f[3] for f in good.payloads(sid) if f[3] >= tb - 1.5]
        base_gap = max((b - a for a, b in zip(before, before[1:])), default=0.0)
        stalled = _stalled_client(port, [chans[t]["id"] for t in NODE_TOPICS])
        addr = "%s:%d" % stalled.getsockname()
        t0 = time.monotonic()
        # the stalled client's outbox fills once the kernel's socket buffers are full
        assert good.wait(lambda: any(addr in s["message"] and "outbox" in s["message"]
                                     for s in good.statuses), 90), good.statuses
        good.pump(2.0)
        t1 = time.monotonic()
        st = next(s for s in good.statuses if addr in s["message"])
        assert st["level"] == 1 and "oldest are dropped" in st["message"]
        assert br.wait_for(f"client {addr}: outbox full", 5)
        times = [f[3] for f in good.payloads(sid) if f[3] >= t0 + 1.0]
        assert len(times) > 100
        # the 1 kHz stream to the good client never stopped while the other stalled
        gap = max(b - a for a, b in zip(times, times[1:]))
        bound = 0.1 + rostools.slack(t0, t1, hops=3) + 2.0 * base_gap
        assert gap <= bound, (gap, bound, base_gap, rostools.machine_probe().summary(t0, t1))
    finally:
        if stalled is not None:
            stalled.close()
        rc = br.stop()
    assert rc == 0, br.text()[-3000:]         # a clean exit right after a client's reset


# ---------------------------------------------------------------- client publish
def _cdr_pressure(pa):
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    FP = ts.types["sensor_msgs/msg/FluidPressure"]
    H = ts.types["std_msgs/msg/Header"]
    T = ts.types["builtin_interfaces/msg/Time"]
    return bytes(ts.serialize_cdr(FP(header=H(stamp=T(sec=0, nanosec=0), frame_id=""),
                                     fluid_pressure=pa, variance=0.0), "sensor_msgs/msg/FluidPressure"))


@ros
def test_client_publish_drives_the_node(graph, client):
    br, port = bridge("--client-publish", "--topics", "/brake_squeal/.*")
    try:
        c = Fox(port)
        assert c.wait(lambda: {"/brake_squeal/risk", "/brake_squeal/squeal"} <= set(c.topics()), 30)
        assert "clientPublish" in c.info["capabilities"]
        assert set(c.info["supportedEncodings"]) == {"cdr", "json"}
        c.send({"op": "advertise", "channels": [
            {"id": 1, "topic": "/brake/pressure", "encoding": "cdr",
             "schemaName": "sensor_msgs/msg/FluidPressure"},
            {"id": 2, "topic": "/wheel/speed", "encoding": "json", "schemaName": "sensor_msgs/msg/JointState"},
            {"id": 3, "topic": "/brake_squeal/risk", "encoding": "json",
             "schemaName": "brake_squeal_msgs/msg/SquealRisk"}]})
        assert c.wait(lambda: any("/brake_squeal/risk refused" in s["message"] for s in c.statuses), 10)
        sids = c.subscribe(["/brake_squeal/risk", "/brake_squeal/squeal"])
        ts = typestore_of(c.topics()["/brake_squeal/risk"])
        bts = typestore_of(c.topics()["/brake_squeal/squeal"])
        pressure = b"\x01" + struct.pack("<I", 1) + _cdr_pressure(1.0e6)           # 1 MPa -> 100 N
        speed = b"\x01" + struct.pack("<I", 2) + json.dumps({"name": ["wheel"], "velocity": [25]}).encode()

        def risk():
            f = c.payloads(sids["/brake_squeal/risk"])
            return ts.deserialize_cdr(f[-1][2], "brake_squeal_msgs/msg/SquealRisk") if f else None

        def squealing():
            f = c.payloads(sids["/brake_squeal/squeal"])
            return bool(f) and bts.deserialize_cdr(f[-1][2], "std_msgs/msg/Bool").data
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end:
            c.send(pressure)
            c.send(speed)
            c.pump(0.01)
            r = risk()
            if r is not None and squealing() and abs(r.sliding_speed - 2.5) < 1e-9 \
                    and abs(r.brake_force - 100.0) < 1e-6:
                break
        r = risk()
        assert r is not None and abs(r.sliding_speed - 2.5) < 1e-9 and abs(r.brake_force - 100.0) < 1e-6, r
        assert squealing() and r.level == 2          # 2.5 m/s at 100 N squeals (README)
        # a client message that is not a JointState: a status, nothing published
        c.send(b"\x01" + struct.pack("<I", 2) + b'{"velocity": "fast"}')
        assert c.wait(lambda: any("/wheel/speed dropped" in s["message"] for s in c.statuses), 10)
        c.close()
    finally:
        rostools.stop_proc(br)
    assert "publish on /brake_squeal/risk refused" in br.text()
