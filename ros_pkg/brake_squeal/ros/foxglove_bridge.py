"""Foxglove bridge: serves the ROS graph's topics and parameters over the Foxglove
WebSocket protocol (``foxglove.sdk.v1``), as foxglove_bridge does for a full ROS install.

Owns: :class:`FoxgloveBridge` (graph discovery -> one Foxglove channel per topic,
raw relay of the CDR bytes stamped with their receive time, per-topic rate limits,
subscriptions on demand, ``wss://`` only with a TLS certificate and key, statuses for
slow clients) and :func:`run` (the ``brake-squeal foxglove`` loop). Its capabilities are
mixins of their own: the Parameters capability through the nodes' parameter services
(read-only for clients unless ``allow_parameter_set``,
:mod:`brake_squeal.ros.foxglove_parameters`) and client publish of the node's inputs
(:mod:`brake_squeal.ros.foxglove_client_publish`). The pure parts (parameter
conversion, rate limiter, filters, client accounting) are
:mod:`brake_squeal.ros.foxglove_protocol`.

May import: rclpy, rcl_interfaces, foxglove (foxglove-sdk), the core ``errors``,
``bag.writer`` (the ros2msg schema text, :func:`~brake_squeal.bag.writer.message_definition`),
``ros.foxglove_client_publish``, ``ros.foxglove_parameters``, ``ros.foxglove_protocol``,
``ros.util``.

What the foxglove-sdk server (0.30.3) does itself, per client, and the bridge relies on:
a status error for invalid JSON, an unknown op, a subscription to an unknown channel, a
binary frame of an unknown opcode or for a channel the client did not advertise, and
an advertisement when client publish is off; a frame over 16 MiB closes that client's
connection (no status: the SDK's WebSocket limit). Each client has an outbox of
``message_backlog_size`` messages that drops its oldest data messages when full, so a
stalled client never blocks ``Channel.log``. The SDK gives Python no per-client
status call and no drop counter: the bridge's own statuses go to every client, and a
full outbox is known from the SDK's log record (see
:class:`~brake_squeal.ros.foxglove_protocol.ClientAccounting`). With ``tls_cert`` and
``tls_key`` the SDK's server accepts only ``wss://`` (a plain ``ws://`` handshake fails);
it has no client authentication: TLS protects the link, not who may connect.
"""

import collections
import logging
import sys
import threading
import time
from dataclasses import dataclass, field

from brake_squeal.errors import ParameterError
from brake_squeal.ros import foxglove_protocol
from brake_squeal.ros.foxglove_client_publish import CLIENT_ENCODINGS, ClientPublish
from brake_squeal.ros.foxglove_parameters import ParameterCapability

__all__ = ["BRIDGE_NODE", "DEFAULT_QUEUE", "FoxgloveBridge", "BridgeStats", "run"]

#: Name of the bridge's ROS node.
BRIDGE_NODE = "brake_squeal_foxglove_bridge"
#: Default outbox of each client [messages] (the SDK's default: ~1 s of the 1 kHz vibration).
DEFAULT_QUEUE = 1024


@dataclass
class _Served:
    """One topic served as a Foxglove channel."""

    topic: str
    type_name: str
    cls: type
    channel: object
    qos: object                       # rclpy QoSProfile of the subscription
    latched: bool
    limiter: object = None            # foxglove_protocol.RateLimiter or None
    sub: object = None                # raw subscription while a client is subscribed
    last: tuple = None                # (bytes, log_time) of a latched topic
    relayed: int = 0
    replay: bool = False


@dataclass
class BridgeStats:
    """What the bridge did (``brake-squeal foxglove --json`` at exit)."""

    port: int = 0
    relayed: dict = field(default_factory=dict)
    rate_limited: dict = field(default_factory=dict)
    advertised: list = field(default_factory=list)
    unadvertised: list = field(default_factory=list)
    client_published: dict = field(default_factory=dict)
    client_publish_refused: int = 0
    client_publish_errors: int = 0
    parameter_sets: int = 0
    parameter_sets_rejected: int = 0
    parameter_sets_read_only: int = 0
    parameters_settable: bool = False
    tls: bool = False
    outbox_full: dict = field(default_factory=dict)
    wall_s: float = 0.0

    def to_dict(self):
        return dict(self.__dict__)


class _SdkLog(logging.Handler):
    """Feeds the SDK's log records to the bridge (client connects, full outboxes)."""

    def __init__(self, events):
        super().__init__(logging.INFO)
        self.events = events

    def emit(self, record):
        try:
            self.events.append(record.getMessage())
        except Exception:      # never raise into the SDK
            pass


class _Throttle(logging.Filter):
    """Lets one SDK message of the same text through per ``period`` [s] (the SDK logs an
    error per message it cannot send to a client that went away)."""

    def __init__(self, period=10.0):
        super().__init__()
        self.period = period
        self._last = {}

    def filter(self, record):
        now = time.monotonic()
        key = record.getMessage()
        if now - self._last.get(key, -1e9) < self.period:
            return False
        if len(self._last) > 1000:
            self._last.clear()
        self._last[key] = now
        return True


def _subscription_qos(offered):
    """A QoS that matches every offered profile (best effort if any publisher is, transient
    local only if all are), depth >= 100 so a held-up relay loses nothing."""
    from brake_squeal.ros.util import to_qos_profile
    spec = type(offered[0])(
        reliability="best_effort" if any(o.reliability == "best_effort" for o in offered) else "reliable",
        durability="transient_local" if all(o.durability == "transient_local" for o in offered) else "volatile",
        history="keep_last", depth=max(100, offered[0].depth))
    return to_qos_profile(spec), spec.durability == "transient_local"


class FoxgloveBridge(ParameterCapability, ClientPublish):
    """The bridge: a Foxglove WebSocket server fed from the ROS graph.

    Parameters
    ----------
    node : rclpy.node.Node
        The bridge's node (uses it, is not it); spun by :meth:`run`'s executor thread.
    host : str
        Address to bind (default loopback only).
    port : int
        TCP port (0: any free port, see :attr:`port`).
    topics : iterable of str, optional
        Regular expressions of the topics to serve (default: every topic with a publisher).
    rate_limits : dict of str to float, optional
        Topic -> at most this many messages per second [Hz] to the clients.
    client_publish : bool
        Let clients advertise and publish the node's inputs (``/brake/pressure``,
        ``/wheel/speed``, under any namespace) in ``cdr`` or ``json``.
    queue_size : int
        Outbox of each client [messages]; a client that falls behind loses its oldest.
    params : iterable of str, optional
        Regular expressions of the parameters served (``/node.param``; default all).
    allow_parameter_set : bool
        Forward the clients' parameter sets to the nodes. Without it parameters are
        read-only for clients: the Parameters capability serves gets, and a set is refused
        (:data:`~brake_squeal.ros.foxglove_protocol.READ_ONLY_REASON` as an error status,
        the current values sent back unchanged).
    tls : (bytes, bytes), optional
        PEM certificate and private key
        (:func:`~brake_squeal.ros.foxglove_protocol.read_tls_files`): serve ``wss://`` only.
    discovery_period : float
        Graph polling period [s].
    poll_period : float
        Relay period [s]: messages are taken from the subscriptions in batches this often.
    """

    def __init__(self, node, host="127.0.0.1", port=8765, topics=None, rate_limits=None,
                 client_publish=False, queue_size=DEFAULT_QUEUE, params=None,
                 allow_parameter_set=False, tls=None, discovery_period=0.5, poll_period=0.002):
        import foxglove
        from foxglove.websocket import Capability
        self.node = node
        self.topic_filter = foxglove_protocol.NameFilter(topics, "--topics")
        self.param_filter = foxglove_protocol.NameFilter(params, "--params")
        self.rate_limits = dict(rate_limits or {})
        self.client_publish = bool(client_publish)
        self.allow_parameter_set = bool(allow_parameter_set)
        self.tls = tls is not None
        self.discovery_period = float(discovery_period)
        self.poll_period = float(poll_period)
        self.stats = BridgeStats(parameters_settable=self.allow_parameter_set, tls=self.tls)
        self.accounting = foxglove_protocol.ClientAccounting()
        self._served = {}                 # topic -> _Served
        self._by_channel = {}             # channel id -> topic
        self._unservable = set()          # (topic, type) warned about
        self._relayed_before = {}         # topic -> relayed while served before (came and went)
        self._wake = threading.Event()    # subscriptions changed
        self._next_discovery = 0.0        # time.monotonic() of the next graph poll [s]
        self._sdk_events = collections.deque(maxlen=10000)
        self._init_parameters()
        self._init_client_publish()
        self._own = (node.get_name(), node.get_namespace())

        fox = logging.getLogger("foxglove")
        fox.setLevel(logging.INFO)
        fox.propagate = False
        fox.addHandler(_SdkLog(self._sdk_events))
        err = logging.StreamHandler(sys.stderr)
        err.setLevel(logging.WARNING)
        err.addFilter(_Throttle())
        err.setFormatter(logging.Formatter("foxglove: sdk: %(message)s"))
        fox.addHandler(err)
        foxglove.set_log_level("INFO")

        caps = [Capability.Parameters]
        if self.client_publish:
            caps.append(Capability.ClientPublish)
        cert, key = tls if tls is not None else (None, None)
        try:
            self.server = foxglove.start_server(
                name="brake_squeal", host=host, port=int(port), capabilities=caps,
                server_listener=_Listener(self),
                supported_encodings=list(CLIENT_ENCODINGS) if self.client_publish else None,
                message_backlog_size=int(queue_size), tls_cert=cert, tls_key=key)
        except RuntimeError as exc:          # FoxgloveError: address in use, unknown host, TLS
            raise ParameterError(f"cannot serve on {host}:{port}"
                                 f"{' with TLS' if self.tls else ''}: {exc}") from None
        self.port = self.server.port
        self.stats.port = self.port
        from rcl_interfaces.msg import ParameterEvent
        self._param_events = node.create_subscription(ParameterEvent, "/parameter_events",
                                                      self._on_parameter_event, 100)

    # ------------------------------------------------------------ discovery
    def discover(self):
        """Advertise topics that appeared in the graph, unadvertise those that vanished."""
        from brake_squeal.ros.util import from_qos_profile, message_class
        from foxglove import Channel, Schema
        from brake_squeal.bag.writer import message_definition
        seen = {}
        for topic, types in self.node.get_topic_names_and_types():
            if not types or not self.topic_filter(topic):
                continue
            infos = self.node.get_publishers_info_by_topic(topic)   # the bridge's own count:
            if infos:                                                # a client's inputs echo back
                seen[topic] = (types[0], [from_qos_profile(i.qos_profile) for i in infos])
        for topic in list(self._served):
            s = self._served[topic]
            if topic not in seen or seen[topic][0] != s.type_name:
                self._unadvertise(topic)
        for topic, (type_name, offered) in seen.items():
            if topic in self._served:         # the next subscription matches today's publishers
                s = self._served[topic]
                s.qos, s.latched = _subscription_qos(offered)
                continue
            if (topic, type_name) in self._unservable:
                continue
            try:
                cls = message_class(type_name)
                text = message_definition(type_name)
            except ParameterError as exc:
                self._unservable.add((topic, type_name))
                foxglove_protocol.say(f"not serving {topic}: {exc}")
                continue
            qos, latched = _subscription_qos(offered)
            channel = Channel(topic, schema=Schema(name=type_name, encoding="ros2msg",
                                                   data=text.encode()),
                              message_encoding="cdr")
            rate = self.rate_limits.get(topic)
            self._served[topic] = _Served(topic, type_name, cls, channel, qos, latched,
                                          foxglove_protocol.RateLimiter(rate) if rate else None)
            self._by_channel[channel.id()] = topic
            self.stats.advertised.append(topic)
            foxglove_protocol.say(f"advertised {topic} ({type_name})" + (f", at most {rate:g} Hz" if rate else ""))

    def _unadvertise(self, topic):
        s = self._served.pop(topic)
        self._by_channel.pop(s.channel.id(), None)
        self._drop_subscription(s)
        s.channel.close()
        self._relayed_before[topic] = self._relayed_before.get(topic, 0) + s.relayed
        self.stats.unadvertised.append(topic)
        foxglove_protocol.say(f"unadvertised {topic}")

    # ------------------------------------------------------------ relay
    def _drop_subscription(self, s):
        if s.sub is not None:
            s.sub.destroy_when_not_in_use()
            s.sub = None
            s.last = None

    def _reconcile(self):
        """ROS subscriptions follow the clients' subscriptions (created on the first,
        destroyed after the last); a latched topic's last message goes out again when
        another client subscribes."""
        from brake_squeal.ros.util import raw_subscription
        for s in self._served.values():
            wanted = s.channel.has_sinks()
            if wanted and s.sub is None:
                s.sub = raw_subscription(self.node, s.cls, s.topic, s.qos)
                s.replay = False              # transient local delivers the latched value
            elif not wanted and s.sub is not None:
                self._drop_subscription(s)
            if s.replay:
                s.replay = False
                if s.last is not None:
                    s.channel.log(s.last[0], log_time=s.last[1])

    def relay_once(self):
        """Take what waits on every subscription and log it to its channel; returns the
        number of messages relayed."""
        from brake_squeal.ros.util import take_all
        n = 0
        for s in self._served.values():
            if s.sub is None:
                continue
            for data, info in take_all(s.sub, s.cls, limit=1000):
                t = int(info.get("received_timestamp") or 0) or time.time_ns()
                if s.latched:
                    s.last = (data, t)
                if s.limiter is not None and not s.limiter.allow(t):
                    continue
                s.channel.log(data, log_time=t)
                s.relayed += 1
                n += 1
        return n

    def _sdk_event(self, message):
        from foxglove import StatusLevel
        ev = self.accounting.feed(message)
        if ev is None:
            return
        event, addr = ev
        st = self.accounting.clients[addr]
        if event == "outbox_full":
            self.server.publish_status(
                f"client {addr} is not keeping up: its outbox of queued messages is full and "
                f"the oldest are dropped (event {st.outbox_full}; the SDK reports at most one "
                "per 30 s)", StatusLevel.Warning, id=f"outbox/{addr}")
            foxglove_protocol.say(f"client {addr}: outbox full, oldest messages dropped (event {st.outbox_full})")
        elif event == "disconnected":
            self.server.remove_status([f"outbox/{addr}"])
            foxglove_protocol.say(f"client {addr} disconnected")
        else:
            foxglove_protocol.say(f"client {addr} connected")

    def step(self, now=None):
        """One pass of the relay loop: SDK events, discovery when due, subscriptions, relay."""
        now = time.monotonic() if now is None else now
        while self._sdk_events:
            self._sdk_event(self._sdk_events.popleft())
        if now >= self._next_discovery:
            self._next_discovery = now + self.discovery_period
            self.discover()
            self._wake.set()
        if self._wake.is_set():
            self._wake.clear()
            self._reconcile()
        return self.relay_once()

    def close(self):
        """Stop the server, unadvertise, destroy subscriptions and publishers."""
        for topic in list(self._served):
            s = self._served.pop(topic)
            self._drop_subscription(s)
            s.channel.close()
        self.server.stop()
        with self._pub_lock:
            for pub, _ in self._publishers.values():
                self.node.destroy_publisher(pub)
            self._publishers.clear()

    def collect_stats(self):
        """Refresh and return :attr:`stats`."""
        self.stats.relayed = dict(self._relayed_before)
        for s in self._served.values():
            self.stats.relayed[s.topic] = self.stats.relayed.get(s.topic, 0) + s.relayed
            if s.limiter is not None:
                self.stats.rate_limited[s.topic] = s.limiter.dropped
        self.stats.outbox_full = {a: c.outbox_full for a, c in self.accounting.clients.items()
                                  if c.outbox_full}
        return self.stats


class _Listener:
    """The SDK's ServerListener: hands every callback to the bridge (never raises into the SDK)."""

    def __init__(self, bridge):
        self.b = bridge

    def _guard(self, fn, *args, default=None):
        try:
            return fn(*args)
        except Exception as exc:          # a bug must not kill the SDK's thread
            foxglove_protocol.say(f"internal error in {getattr(fn, '__name__', fn)}: {type(exc).__name__}: {exc}")
            return default

    def on_subscribe(self, client, channel):
        s = self.b._served.get(self.b._by_channel.get(channel.id))
        if s is not None:
            s.replay = True
        self.b._wake.set()

    def on_unsubscribe(self, client, channel):
        self.b._wake.set()

    def on_client_advertise(self, client, channel):
        self._guard(self.b.client_advertise, client, channel)

    def on_client_unadvertise(self, client, client_channel_id):
        self._guard(self.b.client_unadvertise, client, client_channel_id)

    def on_message_data(self, client, client_channel_id, data):
        self._guard(self.b.client_message, client, client_channel_id, data)

    def on_get_parameters(self, client, param_names, request_id=None):
        return self._guard(self.b.get_parameters, list(param_names), default=[])

    def on_set_parameters(self, client, parameters, request_id=None):
        return self._guard(self.b.set_parameters, list(parameters), default=[])

    def on_parameters_subscribe(self, param_names):
        self.b._param_subscribed.update(param_names)

    def on_parameters_unsubscribe(self, param_names):
        self.b._param_subscribed.difference_update(param_names)


def run(host="127.0.0.1", port=8765, topics=None, rate_limits=None, client_publish=False,
        queue_size=DEFAULT_QUEUE, params=None, duration=None, should_stop=None,
        allow_parameter_set=False, tls=None):
    """The ``brake-squeal foxglove`` loop (rclpy initialised by the caller).

    The relay runs in this thread; an executor thread serves the parameter service
    clients and ``/parameter_events``. At the end the server stops first (no SDK callback
    runs after it), then the executor thread is joined, then the node is destroyed.

    Parameters
    ----------
    host, port, topics, rate_limits, client_publish, queue_size, params, allow_parameter_set, tls
        As :class:`FoxgloveBridge`.
    duration : float, optional
        Stop after this many seconds [s] (default: until ``should_stop()``).
    should_stop : callable, optional

    Returns
    -------
    BridgeStats
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    node = rclpy.create_node(BRIDGE_NODE)
    bridge = None
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    done = threading.Event()
    spin = threading.Thread(target=_spin, args=(ex, done), name="bridge-executor")
    t0 = time.monotonic()
    stop = should_stop or (lambda: False)
    try:
        bridge = FoxgloveBridge(node, host, port, topics, rate_limits, client_publish, queue_size,
                                params, allow_parameter_set, tls)
        spin.start()
        foxglove_protocol.say(_listening(host, bridge.port, tls is not None, client_publish, allow_parameter_set))
        while not stop() and rclpy.ok() and (duration is None or time.monotonic() - t0 < duration):
            t = time.monotonic()
            bridge.step(t)
            time.sleep(max(0.0, bridge.poll_period - (time.monotonic() - t)))
    except Exception:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM: rclpy's handler shut the context down under a take
    finally:
        if bridge is not None:
            stats = bridge.collect_stats()
            bridge.close()
        else:
            stats = BridgeStats()
        stats.wall_s = time.monotonic() - t0
        done.set()
        if spin.is_alive():
            spin.join(timeout=5.0)
        ex.remove_node(node)
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
    return stats


def _listening(host, port, tls, client_publish, allow_parameter_set):
    """The bridge's "listening on" line (what it serves, how)."""
    return (f"listening on {'wss' if tls else 'ws'}://{host}:{port} "
            f"(subprotocol foxglove.sdk.v1{', TLS only' if tls else ''}); "
            f"client publish {'on' if client_publish else 'off'}; parameters "
            f"{'settable by clients' if allow_parameter_set else 'read-only for clients'}")


def _spin(ex, done):
    """The executor thread: spins until ``done`` (or the context is shut down)."""
    import rclpy
    try:
        while not done.is_set() and rclpy.ok():
            ex.spin_once(timeout_sec=0.05)
    except Exception:          # the context shut down under the executor (SIGINT)
        pass
