"""Client publish of the Foxglove bridge: a client may publish the node's inputs.

Owns: the mixin :class:`ClientPublish` of
:class:`~brake_squeal.ros.foxglove_bridge.FoxgloveBridge` (a client's channel allowed only
for the node's inputs, ``/brake/pressure`` and ``/wheel/speed`` under any namespace, in
``cdr`` or ``json``; one ROS publisher per topic shared by the clients, counted; refusals
and bad messages as error statuses), :data:`CLIENT_ENCODINGS` and :func:`fill_message`
(a JSON object into a ROS message).

May import: rclpy (through the bridge's node), foxglove (foxglove-sdk),
``ros.foxglove_protocol``, ``ros.util``, ``sim.topics``.
"""

import json
import threading

from brake_squeal.ros import foxglove_protocol
from brake_squeal.sim.topics import INPUTS, QOS_SENSOR_DATA, TOPICS, key_of, namespace_of, resolve

__all__ = ["ClientPublish", "CLIENT_ENCODINGS", "fill_message"]

#: Message encodings a client may publish in (with ``client_publish``).
CLIENT_ENCODINGS = ("cdr", "json")


def fill_message(msg, data, path=""):
    """Set the fields of ROS message ``msg`` from a JSON object ``data`` (nested messages as
    objects, arrays as lists; fields left out keep their defaults).

    Raises
    ------
    ValueError
        Unknown field or a value of the wrong type (naming the field).
    """
    if not isinstance(data, dict):
        raise ValueError(f"{path or 'message'}: expected a JSON object")
    fields = msg.get_fields_and_field_types()
    for name, value in data.items():
        where = f"{path}{name}"
        if name not in fields:
            raise ValueError(f"{where}: no such field in {type(msg).__name__}")
        current = getattr(msg, name)
        if hasattr(current, "get_fields_and_field_types"):
            fill_message(current, value, where + ".")
            continue
        ftype = fields[name]
        try:
            if ftype in ("double", "float") and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            elif ftype.startswith("sequence<double") or ftype.startswith("sequence<float"):
                value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
            setattr(msg, name, value)
        except (AssertionError, TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {value!r} does not fit {ftype} ({exc})".rstrip(" ()")) from None


class ClientPublish:
    """Mixin: client publish (see the module docstring). Uses the bridge's ``node``,
    ``server``, ``stats`` and the state :meth:`_init_client_publish` sets up."""

    def _init_client_publish(self):
        """The capability's state (before the server starts)."""
        self._pub_lock = threading.Lock()
        self._publishers = {}             # topic -> [publisher, refcount]
        self._client_channels = {}        # (client id, channel id) -> dict

    def _allowed(self, channel):
        """None if a client may publish on ``channel``, else the reason."""
        key = key_of(channel.topic)
        if key not in INPUTS or channel.topic != resolve(key, namespace_of(channel.topic)) \
                or not channel.topic.startswith("/"):
            return (f"clients may publish only the node's inputs "
                    f"({', '.join(resolve(k) for k in INPUTS)}, under any namespace)")
        if channel.encoding not in CLIENT_ENCODINGS:
            return f"encoding {channel.encoding!r} not supported (cdr or json)"
        want = TOPICS[key].type_name
        if channel.schema_name and channel.schema_name.replace("/msg/", "/") != want.replace("/msg/", "/"):
            return f"{channel.topic} is {want}, not {channel.schema_name}"
        return None

    def client_advertise(self, client, channel):
        from foxglove import StatusLevel
        from brake_squeal.ros.util import message_class, to_qos_profile
        reason = self._allowed(channel)
        key = (client.id, channel.id)
        if reason is not None:
            self.stats.client_publish_refused += 1
            self._client_channels[key] = {"refused": reason, "topic": channel.topic}
            self.server.publish_status(f"client publish on {channel.topic} refused: {reason}",
                                       StatusLevel.Error, id=f"client-publish/{client.id}/{channel.id}")
            foxglove_protocol.say(f"client {client.id}: publish on {channel.topic} refused: {reason}")
            return
        type_name = TOPICS[key_of(channel.topic)].type_name
        cls = message_class(type_name)
        with self._pub_lock:
            entry = self._publishers.get(channel.topic)
            if entry is None:
                entry = self._publishers[channel.topic] = [
                    self.node.create_publisher(cls, channel.topic, to_qos_profile(QOS_SENSOR_DATA)), 0]
            entry[1] += 1
        self._client_channels[key] = {"topic": channel.topic, "encoding": channel.encoding,
                                      "cls": cls, "errors": 0}
        foxglove_protocol.say(f"client {client.id} publishes {channel.topic} ({channel.encoding})")

    def client_unadvertise(self, client, channel_id):
        info = self._client_channels.pop((client.id, channel_id), None)
        if info is None or "refused" in info:
            self.server.remove_status([f"client-publish/{client.id}/{channel_id}"])
            return
        with self._pub_lock:
            entry = self._publishers.get(info["topic"])
            if entry is not None:
                entry[1] -= 1
                if entry[1] <= 0:
                    self.node.destroy_publisher(entry[0])
                    del self._publishers[info["topic"]]

    def client_message(self, client, channel_id, data):
        from foxglove import StatusLevel
        info = self._client_channels.get((client.id, channel_id))
        if info is None or "refused" in info:
            self.stats.client_publish_refused += 1
            return
        with self._pub_lock:
            entry = self._publishers.get(info["topic"])
        if entry is None:
            return
        try:
            if info["encoding"] == "cdr":
                payload = bytes(data)
            else:
                payload = info["cls"]()
                fill_message(payload, json.loads(bytes(data).decode("utf-8")))
            entry[0].publish(payload)
        except (ValueError, UnicodeDecodeError) as exc:
            self.stats.client_publish_errors += 1
            info["errors"] += 1
            if info["errors"] == 1 or info["errors"] % 1000 == 0:
                self.server.publish_status(
                    f"client message on {info['topic']} dropped ({info['errors']} so far): {exc}",
                    StatusLevel.Error, id=f"client-publish/{client.id}/{channel_id}")
            return
        self.stats.client_published[info["topic"]] = self.stats.client_published.get(info["topic"], 0) + 1
