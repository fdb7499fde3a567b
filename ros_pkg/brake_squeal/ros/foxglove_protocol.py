"""The parts of the Foxglove bridge that need neither ROS nor the Foxglove SDK.

Owns: ROS parameter values <-> Foxglove parameter values (:func:`to_foxglove`,
:func:`from_foxglove`, the ROS ``ParameterType`` codes and the one type map
:data:`PARAMETER_KINDS`: name, ParameterValue field, Foxglove type), the bridge's parameter
names (``/node.param``, :func:`parameter_name`, :func:`split_parameter_name`),
the topic and parameter filter (:class:`NameFilter`), the per-topic rate limiter
(:class:`RateLimiter`, :func:`parse_rate_limits`), the accounting of slow
clients from the SDK's log records (:class:`ClientAccounting`), the TLS certificate
and key of ``wss://`` (:func:`read_tls_files`, checked with the standard ``ssl``
module before anything starts) and the bridge's refusal of client parameter sets
(:data:`READ_ONLY_REASON`) and its log line (:func:`say`).
The bridge itself (rclpy, ``foxglove``) is :mod:`brake_squeal.ros.foxglove_bridge`.

May import: ``errors`` and the standard library (ssl); never ROS, the Foxglove
SDK, MCAP, bag, ros or cli.
"""

import base64
import math
import re
import ssl
import sys
from dataclasses import dataclass, field
from pathlib import Path

from brake_squeal.errors import ParameterError

__all__ = ["say", "NOT_SET", "BOOL", "INTEGER", "DOUBLE", "STRING", "BYTE_ARRAY", "BOOL_ARRAY",
           "INTEGER_ARRAY", "DOUBLE_ARRAY", "STRING_ARRAY", "TYPE_NAMES", "ParameterKind",
           "PARAMETER_KINDS", "to_foxglove",
           "from_foxglove", "parameter_name", "split_parameter_name", "NameFilter",
           "RateLimiter", "parse_rate_limits", "ClientAccounting", "ClientState",
           "read_tls_files", "READ_ONLY_REASON"]


def say(msg):
    """The bridge's log line on stderr (``foxglove: msg``)."""
    print(f"foxglove: {msg}", file=sys.stderr, flush=True)

#: The reason a bridge started without ``--allow-parameter-set`` gives a client's set.
READ_ONLY_REASON = ("parameters are read-only for the clients of this bridge (start it with "
                    "--allow-parameter-set to let them set parameters)")

# rcl_interfaces/msg/ParameterType codes.
NOT_SET, BOOL, INTEGER, DOUBLE, STRING = 0, 1, 2, 3, 4
BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = 5, 6, 7, 8, 9
_INT64 = (-(1 << 63), (1 << 63) - 1)


def _byte_values(value):
    """bytes of a ROS byte array (ints, or the one-byte ``bytes`` rclpy gives)."""
    return bytes(bytearray(int(b) & 0xFF if isinstance(b, int) else ord(b) for b in value))


@dataclass(frozen=True)
class ParameterKind:
    """One ROS parameter type, as the bridge carries it.

    Attributes
    ----------
    name : str
        The name ROS uses in messages and errors.
    field : str
        The ``rcl_interfaces/msg/ParameterValue`` field that holds the value.
    hint : str or None
        The Foxglove type hint :func:`to_foxglove` returns (None: the JSON type suffices).
    sdk_type : str or None
        The foxglove-sdk ``ParameterType`` member of that hint.
    native : callable
        ROS value -> the native (JSON-able) value Foxglove sends.
    """

    name: str
    field: str
    hint: object
    sdk_type: object
    native: object


#: The one type map: ROS ``ParameterType`` code -> :class:`ParameterKind`.
PARAMETER_KINDS = {
    BOOL: ParameterKind("bool", "bool_value", None, None, bool),
    INTEGER: ParameterKind("integer", "integer_value", None, None, int),
    DOUBLE: ParameterKind("double", "double_value", "float64", "Float64", float),
    STRING: ParameterKind("string", "string_value", None, None, str),
    BYTE_ARRAY: ParameterKind("byte array", "byte_array_value", "byte_array", "ByteArray",
                              _byte_values),
    BOOL_ARRAY: ParameterKind("bool array", "bool_array_value", None, None,
                              lambda v: [bool(x) for x in v]),
    INTEGER_ARRAY: ParameterKind("integer array", "integer_array_value", None, None,
                                 lambda v: [int(x) for x in v]),
    DOUBLE_ARRAY: ParameterKind("double array", "double_array_value", "float64_array",
                                "Float64Array", lambda v: [float(x) for x in v]),
    STRING_ARRAY: ParameterKind("string array", "string_array_value", None, None,
                                lambda v: [str(x) for x in v]),
}
#: Type code -> the name ROS uses in messages and errors.
TYPE_NAMES = {NOT_SET: "not set", **{code: k.name for code, k in PARAMETER_KINDS.items()}}


def to_foxglove(type_code, value):
    """A ROS parameter value as Foxglove sends it.

    Parameters
    ----------
    type_code : int
        ROS ``ParameterType`` code.
    value : bool, int, float, str, bytes or list
        The value of the field that ``type_code`` selects (:attr:`ParameterKind.field`).

    Returns
    -------
    (object, str or None)
        The native value (JSON-able; a byte array as bytes) and the Foxglove type hint:
        ``"float64"`` for a double (so 1.0 stays a float on the wire), ``"float64_array"``,
        ``"byte_array"``, else None. ``(None, None)`` for an unset parameter.
    """
    kind = PARAMETER_KINDS.get(type_code)
    if kind is None:
        return None, None
    return kind.native(value), kind.hint


def _infer(value):
    if isinstance(value, bool):
        return BOOL
    if isinstance(value, int):
        return INTEGER
    if isinstance(value, float):
        return DOUBLE
    if isinstance(value, str):
        return STRING
    if isinstance(value, (bytes, bytearray)):
        return BYTE_ARRAY
    if isinstance(value, (list, tuple)):
        if not value:
            raise ValueError("an empty array has no type; set a parameter that exists")
        if all(isinstance(x, bool) for x in value):
            return BOOL_ARRAY
        if all(isinstance(x, int) and not isinstance(x, bool) for x in value):
            return INTEGER_ARRAY
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
            return DOUBLE_ARRAY
        if all(isinstance(x, str) for x in value):
            return STRING_ARRAY
        raise ValueError("arrays must hold values of one type (bool, integer, double or string)")
    raise ValueError(f"values of type {type(value).__name__} are not ROS parameter values")


def _scalar(value, code, what):
    if code == BOOL:
        if isinstance(value, bool):
            return value
    elif code == INTEGER:
        if isinstance(value, bool):
            pass
        elif isinstance(value, int):
            if _INT64[0] <= value <= _INT64[1]:
                return value
            raise ValueError(f"{what}: {value} is outside the 64-bit integer range")
        elif isinstance(value, float) and math.isfinite(value) and value == int(value):
            return int(value)
    elif code == DOUBLE:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif code == STRING:
        if isinstance(value, str):
            return value
    raise ValueError(f"{what}: expected {TYPE_NAMES[code]}, got {value!r}")


def from_foxglove(value, type_code=None):
    """A value a Foxglove client set, as the ROS parameter of type ``type_code``.

    Parameters
    ----------
    value : object
        The native value of the Foxglove parameter (``Parameter.get_value()``): bool, int,
        float, str, bytes or a list of these.
    type_code : int, optional
        The parameter's current ROS type. A compatible value is converted to it (a slider's
        ``1`` for a double parameter is 1.0, a whole float for an integer one the integer);
        None or :data:`NOT_SET`: the type is inferred from the value.

    Returns
    -------
    (int, object)
        The ROS type code and the value for its field.

    Raises
    ------
    ValueError
        The value cannot be a parameter of that type (the reason as the message).
    """
    if value is None:
        raise ValueError("deleting a parameter (no value) is not supported")
    code = _infer(value) if type_code in (None, NOT_SET) else int(type_code)
    if code in (BOOL, INTEGER, DOUBLE, STRING):
        return code, _scalar(value, code, "value")
    if code == BYTE_ARRAY:
        if isinstance(value, (bytes, bytearray)):
            return code, bytes(value)
        if isinstance(value, str):                      # base64 on the wire
            try:
                return code, base64.b64decode(value, validate=True)
            except ValueError:
                raise ValueError("value: expected a base64 byte array") from None
        if isinstance(value, (list, tuple)) and all(isinstance(x, int) and not isinstance(x, bool)
                                                     and 0 <= x <= 255 for x in value):
            return code, bytes(value)
        raise ValueError(f"value: expected byte array, got {value!r}")
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"value: expected {TYPE_NAMES.get(code, code)}, got {value!r}")
    elem = {BOOL_ARRAY: BOOL, INTEGER_ARRAY: INTEGER, DOUBLE_ARRAY: DOUBLE, STRING_ARRAY: STRING}.get(code)
    if elem is None:
        raise ValueError(f"unknown ROS parameter type {type_code!r}")
    return code, [_scalar(x, elem, f"element {i}") for i, x in enumerate(value)]


def parameter_name(node, param):
    """The bridge's name of parameter ``param`` of node ``node`` (fully qualified):
    ``/ns/node.param``, as foxglove_bridge names them."""
    return f"{node}.{param}"


def split_parameter_name(name):
    """``/ns/node.param`` -> ``("/ns/node", "param")`` (node names hold no dots; parameter
    names may: ``/brake_squeal_node.modes.m7nd.c1``).

    Raises
    ------
    ValueError
        Not of that form.
    """
    node, dot, param = name.partition(".")
    if not dot or not node.startswith("/") or not param or node.endswith("/"):
        raise ValueError(f"parameter name {name!r} is not /node.parameter")
    return node, param


class NameFilter:
    """Which topics (or parameters) the bridge serves: regular expressions matched against
    the whole name (foxglove_bridge's ``topic_whitelist``, ``param_whitelist``); a plain
    topic name matches itself.

    Parameters
    ----------
    patterns : iterable of str, optional
        Default: every name (``.*``).
    option : str
        The option named in errors.

    Raises
    ------
    ParameterError
        A pattern that is not a regular expression.
    """

    def __init__(self, patterns=None, option="--topics"):
        self.patterns = list(patterns) if patterns else [".*"]
        self._res = []
        for p in self.patterns:
            try:
                self._res.append(re.compile(p))
            except re.error as exc:
                raise ParameterError(f"{option}: {p!r} is not a regular expression ({exc})") from None

    def __call__(self, topic):
        return any(r.fullmatch(topic) for r in self._res)


class RateLimiter:
    """Passes at most ``rate_hz`` messages per second on average, evenly spaced.

    A message passes if it comes at least one period after the slot of the last one that
    passed; slots advance by whole periods, so a 1 kHz stream limited to 60 Hz passes 60
    per second (not 1000 / ceil(1000 / 60)), and after a pause the next message passes
    at once (no burst is owed).

    Parameters
    ----------
    rate_hz : float
        > 0 [Hz].
    """

    def __init__(self, rate_hz):
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError("rate must be a positive number [Hz]")
        self.rate_hz = float(rate_hz)
        self.period_ns = int(round(1e9 / self.rate_hz))
        self._next = None
        self.passed = 0
        self.dropped = 0

    def allow(self, t_ns):
        """Whether a message received at ``t_ns`` [ns] passes (counted either way)."""
        if self._next is None or t_ns >= self._next:
            if self._next is None or t_ns - self._next >= self.period_ns:
                self._next = t_ns + self.period_ns           # idle: start a new grid here
            else:
                self._next += self.period_ns
            self.passed += 1
            return True
        self.dropped += 1
        return False


def parse_rate_limits(items):
    """``--rate-limit TOPIC=HZ ...`` -> {topic: Hz}.

    Raises
    ------
    ParameterError
        Not ``/topic=HZ`` with HZ > 0, or a topic given twice.
    """
    out = {}
    for item in items or ():
        topic, eq, hz = item.rpartition("=")
        try:
            rate = float(hz)
        except ValueError:
            rate = float("nan")
        if not eq or not topic.startswith("/") or not (rate > 0 and math.isfinite(rate)):
            raise ParameterError(f"--rate-limit: expected /TOPIC=HZ with HZ > 0, got {item!r}")
        if topic in out:
            raise ParameterError(f"--rate-limit: {topic} given twice")
        out[topic] = rate
    return out


@dataclass
class ClientState:
    """What the bridge knows of one client (by its address ``host:port``)."""

    address: str
    connected: bool = True
    outbox_full: int = 0


# The records the foxglove-sdk server logs (foxglove-sdk 0.30.3, Python logger
# "foxglove.websocket..."): the only way the SDK tells a Python program that a client's
# outbox (``message_backlog_size`` messages) is full and its oldest messages are dropped.
_REGISTERED = re.compile(r"^Registered client (\S+)$")
_UNREGISTERED = re.compile(r"^Unregistered client (\S+)$")
_OUTBOX_FULL = re.compile(r"^outbox for client (\S+) full$")


@dataclass
class ClientAccounting:
    """Clients and their dropped-message events, read from the SDK's log records.

    The SDK drops a slow client's oldest queued messages when its outbox is full and
    logs ``outbox for client ADDR full`` at most once per 30 s (one throttle for all
    clients); it exposes no per-client drop counter. So :attr:`ClientState.outbox_full`
    counts those *events* (a lower bound of the episodes, not of the messages).
    """

    clients: dict = field(default_factory=dict)

    def feed(self, message):
        """Account one SDK log message; returns ``(event, address)`` or None.

        ``event`` is ``"connected"``, ``"disconnected"`` or ``"outbox_full"``.
        """
        for rx, event in ((_OUTBOX_FULL, "outbox_full"), (_REGISTERED, "connected"),
                          (_UNREGISTERED, "disconnected")):
            m = rx.match(message.strip())
            if m:
                addr = m.group(1)
                st = self.clients.setdefault(addr, ClientState(addr))
                if event == "outbox_full":
                    st.outbox_full += 1
                else:
                    st.connected = event == "connected"
                return event, addr
        return None

    def connected(self):
        """Addresses of the connected clients."""
        return sorted(a for a, s in self.clients.items() if s.connected)

    def outbox_full_total(self):
        """Outbox-full events of all clients so far."""
        return sum(s.outbox_full for s in self.clients.values())


class _EncryptedKey(Exception):
    pass


def _no_password():
    raise _EncryptedKey()


def read_tls_files(cert_path, key_path):
    """The certificate and private key that make the bridge serve ``wss://`` only.

    Parameters
    ----------
    cert_path, key_path : str or Path or None
        ``--tls-cert``: PEM X.509 certificate (chain); ``--tls-key``: its unencrypted PEM
        private key (PKCS#8, or SEC1 / PKCS#1). Both None: no TLS.

    Returns
    -------
    (bytes, bytes) or None
        The two files' contents, as ``foxglove.start_server(tls_cert=..., tls_key=...)``
        takes them; None without TLS.

    Raises
    ------
    ParameterError
        One line naming the option: only one of the two given, a missing or unreadable
        file, no PEM block of the kind, an encrypted key, a key that does not match the
        certificate (the pair is loaded by the standard ``ssl`` module as a check).
    """
    if cert_path is None and key_path is None:
        return None
    if cert_path is None or key_path is None:
        raise ParameterError("--tls-cert and --tls-key go together (got only "
                             f"{'--tls-cert' if key_path is None else '--tls-key'})")
    blobs = []
    for opt, path, marker, what in (("--tls-cert", cert_path, b"-----BEGIN CERTIFICATE-----",
                                     "PEM certificate"),
                                    ("--tls-key", key_path, b"PRIVATE KEY-----", "PEM private key")):
        try:
            blob = Path(path).read_bytes()
        except FileNotFoundError:
            raise ParameterError(f"{opt}: file not found: {path}") from None
        except OSError as exc:
            raise ParameterError(f"{opt}: cannot read {path}: {exc.strerror or exc}") from None
        if marker not in blob:
            raise ParameterError(f"{opt}: {path} holds no {what} ({marker.decode()})")
        blobs.append(blob)
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    try:
        ctx.load_cert_chain(str(cert_path), str(key_path), password=_no_password)
    except _EncryptedKey:
        raise ParameterError(f"--tls-key: {key_path} is encrypted; the bridge needs an "
                             "unencrypted key") from None
    except ssl.SSLError as exc:
        if "KEY_VALUES_MISMATCH" in str(exc):
            raise ParameterError(f"--tls-key: {key_path} does not match the certificate in "
                                 f"{cert_path}") from None
        why = re.sub(r"\s*\(_ssl\.c:\d+\)", "", str(exc))
        raise ParameterError(f"--tls-cert {cert_path}, --tls-key {key_path}: not a usable "
                             f"certificate and key (OpenSSL: {why})") from None
    return blobs[0], blobs[1]
