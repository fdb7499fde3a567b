"""CDR encoding and decoding for the tests, independent of the project's codecs: rosbags'
public typestore (ROS 2 Jazzy types plus ``brake_squeal_msgs`` and ``audio_common_msgs``
parsed from the message definitions the recorder writes). Messages are plain nested
dictionaries (field name -> value, a missing field zero or empty); sequences are lists."""

import numpy as np
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from brake_squeal.bag.writer import message_definition

__all__ = ["encode", "decode"]

_PROJECT_TYPES = ("brake_squeal_msgs/msg/VibrationState", "brake_squeal_msgs/msg/SquealRisk",
                  "brake_squeal_msgs/msg/MeasuredNoise", "audio_common_msgs/msg/AudioData",
                  "audio_common_msgs/msg/AudioDataStamped", "audio_common_msgs/msg/AudioInfo")
_STORE = []
_NUMPY = {"bool": np.bool_, "uint8": np.uint8, "int8": np.int8, "uint16": np.uint16,
          "int16": np.int16, "uint32": np.uint32, "int32": np.int32, "uint64": np.uint64,
          "int64": np.int64, "float32": np.float32, "float64": np.float64}


def _store():
    if not _STORE:
        ts = get_typestore(Stores.ROS2_JAZZY)
        for name in _PROJECT_TYPES:       # the type's own text: its dependencies are in the store
            ts.register(get_types_from_msg(message_definition(name).split("\n" + "=" * 80)[0], name))
        _STORE.append(ts)
    return _STORE[0]


def _default(node):
    """A missing field's value (as mcap_ros2 fills it): zero, empty, or a default message."""
    kind, desc = node
    if kind.name == "NAME":
        return {}
    if kind.name == "BASE":
        return "" if desc[0] == "string" else (False if desc[0] == "bool" else 0)
    (_inner, _desc), size = desc
    return [_default((_inner, _desc))] * size if kind.name == "ARRAY" else []


def _value(ts, node, value):
    kind, desc = node
    if kind.name == "NAME":
        return _build(ts, desc, value)
    if kind.name == "BASE":
        return value
    (inner_kind, inner_desc), _size = desc
    if inner_kind.name == "BASE" and inner_desc[0] in _NUMPY:
        return np.array(value, dtype=_NUMPY[inner_desc[0]])
    return [_value(ts, (inner_kind, inner_desc), v) for v in value]


def _build(ts, type_name, fields):
    cls = ts.types[type_name]
    return cls(**{name: _value(ts, node, fields[name] if name in fields else _default(node))
                  for name, node in ts.fielddefs[type_name][1]})


def encode(type_name, msg):
    """CDR bytes (little-endian, with the encapsulation header) of the message ``msg`` (dict)."""
    ts = _store()
    return bytes(ts.serialize_cdr(_build(ts, type_name, msg), type_name))


def decode(type_name, raw):
    """The message object of CDR bytes ``raw`` (attributes by field name)."""
    return _store().deserialize_cdr(raw, type_name)
