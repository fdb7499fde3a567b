"""The one topic table of brake_squeal: every topic the node takes or publishes.

Owns: :data:`TOPICS` (key -> relative name, message type, offered QoS, direction,
what it carries), :class:`QosSpec` (the QoS policies that matter for matching,
in the rosbag2 metadata form) and name resolution under a namespace. The node,
the recorder, ``resimulate``, the bench publisher, the monitor, the benchmarks
and the test drivers all read names and types from here.

May import: nothing of the package (pure data).
"""

from dataclasses import dataclass, replace

__all__ = ["QosSpec", "QOS_SENSOR_DATA", "QOS_RELIABLE", "QOS_LATCHED", "Topic", "TOPICS",
           "INPUT_DEPTH", "input_qos", "INPUTS", "MEASURED_INPUTS", "OUTPUTS", "resolve", "namespace_of", "key_of"]

_INFINITE = {"sec": 9223372036, "nsec": 854775807}


@dataclass(frozen=True)
class QosSpec:
    """QoS of a topic (the policies that matter for matching).

    Attributes
    ----------
    reliability : str
        ``reliable`` or ``best_effort``.
    durability : str
        ``volatile`` or ``transient_local``.
    history : str
        ``keep_last`` or ``keep_all``.
    depth : int
        History depth.
    """

    reliability: str = "reliable"
    durability: str = "volatile"
    history: str = "keep_last"
    depth: int = 10

    def to_dict(self):
        """Return the rosbag2 (metadata version 9) form of this profile."""
        return {"history": self.history, "depth": self.depth, "reliability": self.reliability,
                "durability": self.durability, "deadline": dict(_INFINITE),
                "lifespan": dict(_INFINITE), "liveliness": "automatic",
                "liveliness_lease_duration": dict(_INFINITE),
                "avoid_ros_namespace_conventions": False}

    @classmethod
    def from_dict(cls, d):
        """Build from a rosbag2 profile mapping (unknown or numeric values -> defaults)."""
        def pick(key, allowed, default):
            v = d.get(key, default)
            return v if v in allowed else default
        return cls(reliability=pick("reliability", ("reliable", "best_effort"), "reliable"),
                   durability=pick("durability", ("volatile", "transient_local"), "volatile"),
                   history=pick("history", ("keep_last", "keep_all"), "keep_last"),
                   depth=int(d.get("depth", 10) or 10))


#: Sensor-data QoS (inputs): best effort, volatile, depth 5.
QOS_SENSOR_DATA = QosSpec("best_effort", "volatile", "keep_last", 5)
#: Reliable volatile, depth 10 (outputs).
QOS_RELIABLE = QosSpec()
#: Latched state: reliable, transient local, depth 1.
QOS_LATCHED = QosSpec("reliable", "transient_local", "keep_last", 1)




@dataclass(frozen=True)
class Topic:
    """One row of the topic table.

    Attributes
    ----------
    key : str
        Short name used in code (``pressure``, ``vibration``, ...).
    name : str
        Relative topic name (moves with the node's namespace); absolute if it
        starts with ``/`` (``/diagnostics``).
    type_name : str
        ``pkg/msg/Type``.
    qos : QosSpec
        Offered QoS (as published and recorded).
    direction : {"in", "out"}
        Taken by the node or published by it.
    description : str
    """

    key: str
    name: str
    type_name: str
    qos: QosSpec
    direction: str
    description: str


#: Every topic of the node, in the order of the README's table.
TOPICS = {t.key: t for t in (
    Topic("pressure", "brake/pressure", "sensor_msgs/msg/FluidPressure", QOS_SENSOR_DATA, "in",
          "fluid_pressure [Pa]; brake force F = pressure * force_per_pascal"),
    Topic("wheel", "wheel/speed", "sensor_msgs/msg/JointState", QOS_SENSOR_DATA, "in",
          "velocity [rad/s] of wheel_joint; sliding speed v = omega * pad_radius"),
    Topic("temperature", "brake/temperature", "sensor_msgs/msg/Temperature", QOS_SENSOR_DATA, "in",
          "brake (rotor or pad) temperature [degC]; sets mu_s(T) from the temperature table"),
    Topic("microphone", "brake/microphone/audio_stamped", "audio_common_msgs/msg/AudioDataStamped",
          QOS_SENSOR_DATA, "in", "the rig microphone's PCM chunks (audio_common's audio_capture)"),
    Topic("audio_info", "brake/microphone/audio_info", "audio_common_msgs/msg/AudioInfo",
          QOS_LATCHED, "in", "the microphone's format: wave, S16LE/S24LE/S32LE/F32LE, rate, channels"),
    Topic("vibration", "brake_squeal/vibration", "brake_squeal_msgs/msg/VibrationState",
          QOS_RELIABLE, "out", "state, friction and Ydot window summary at state_rate_hz"),
    Topic("risk", "brake_squeal/risk", "brake_squeal_msgs/msg/SquealRisk", QOS_RELIABLE, "out",
          "squeal risk at risk_rate_hz and on every level change"),
    Topic("squeal", "brake_squeal/squeal", "std_msgs/msg/Bool", QOS_LATCHED, "out",
          "the squeal flag, on change (latched)"),
    Topic("measured", "brake_squeal/measured", "brake_squeal_msgs/msg/MeasuredNoise", QOS_RELIABLE,
          "out", "J2521 detection on the microphone per ~125 ms frame, beside the prediction"),
    Topic("diagnostics", "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", QOS_RELIABLE,
          "out", "health of inputs, real-time loop, integrator, recorder"),
)}
#: Input keys of the engine (taken by the real-time thread), in the order it takes them.
INPUTS = ("pressure", "wheel")
#: Input keys of the measured side (taken by its own thread, never the real-time thread).
MEASURED_INPUTS = tuple(k for k, t in TOPICS.items() if t.direction == "in" and k not in INPUTS)
#: Output keys.
OUTPUTS = tuple(k for k, t in TOPICS.items() if t.direction == "out")
#: Subscription queue depth of the node's inputs: 200 ms of 1 kHz kept while the
#: real-time thread is held up (a busy machine); 2 samples arrive per 2 ms tick.
INPUT_DEPTH = 200


def input_qos(key):
    """QosSpec of the node's subscription to input ``key``: the topic's, :data:`INPUT_DEPTH` deep."""
    return replace(TOPICS[key].qos, depth=INPUT_DEPTH)


def resolve(key, namespace=""):
    """Absolute name of topic ``key`` under ``namespace`` (``"/rig1"`` -> ``/rig1/brake/pressure``)."""
    name = TOPICS[key].name
    if name.startswith("/"):
        return name
    ns = namespace.rstrip("/")
    return f"{ns}/{name}"


def key_of(topic):
    """Key of an absolute topic name by its suffix (``/rig1/wheel/speed`` -> ``wheel``), or None."""
    for key, t in TOPICS.items():
        if topic == t.name or topic.endswith("/" + t.name.lstrip("/")):
            return key
    return None


def namespace_of(topic):
    """Namespace of an absolute topic name of the table (``/rig1/brake/pressure`` -> ``/rig1``)."""
    key = key_of(topic)
    if key is None or TOPICS[key].name.startswith("/"):
        return ""
    return topic[: -len(TOPICS[key].name) - 1]
