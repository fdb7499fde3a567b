"""ROS side of tests/test_foxglove.py: what a topic carries on DDS, and a topic that comes and goes.

Command line::

    python tests/drivers/fox_ros.py listen TOPIC TYPE DURATION
    python tests/drivers/fox_ros.py talk TOPIC

``listen``: subscribes raw to TOPIC (``pkg/msg/Type``; reliable, depth 1000), logs
"listening" on stderr, records DURATION s and prints ``{"messages": [[t, cdr_b64, fields]]}``
(``t`` = ``time.monotonic()`` at the take, ``fields`` the message as rclpy deserializes it:
nested messages as objects, arrays as lists). ``talk``: publishes ``std_msgs/msg/String`` "hello N"
on TOPIC at 20 Hz, logs "talking", until it is stopped (SIGINT/SIGTERM) or stdin closes.
"""

import base64
import signal
import sys
import threading
import time

from rclpy.serialization import deserialize_message

from brake_squeal.ros.util import message_class, raw_subscription, take_all

import common


def as_dict(msg):
    """A message as JSON-able values."""
    out = {}
    for name in msg.get_fields_and_field_types():
        v = getattr(msg, name)
        if hasattr(v, "get_fields_and_field_types"):
            v = as_dict(v)
        elif isinstance(v, (list, tuple)) or hasattr(v, "tolist"):
            v = [as_dict(x) if hasattr(x, "get_fields_and_field_types") else x
                 for x in (v.tolist() if hasattr(v, "tolist") else v)]
        out[name] = v
    return out


def listen(topic, type_name, duration):
    node = common.start("fox_test_listener")
    cls = message_class(type_name)
    sub = raw_subscription(node, cls, topic, common.depth(1000))
    print("listening", file=sys.stderr, flush=True)
    out = []
    t_end = time.monotonic() + duration
    while time.monotonic() < t_end:
        for data, _ in take_all(sub, cls):
            out.append([time.monotonic(), base64.b64encode(data).decode(),
                        as_dict(deserialize_message(data, cls))])
        time.sleep(0.002)
    common.finish(node, {"messages": out})


def talk(topic):
    from std_msgs.msg import String
    node = common.start("fox_test_talker")
    pub = node.create_publisher(String, topic, 10)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    signal.signal(signal.SIGINT, lambda *a: stop.set())
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    print("talking", file=sys.stderr, flush=True)
    k = 0
    while not stop.is_set():
        pub.publish(String(data=f"hello {k}"))
        k += 1
        stop.wait(0.05)
    node.destroy_node()


if __name__ == "__main__":
    if sys.argv[1] == "listen":
        listen(sys.argv[2], sys.argv[3], float(sys.argv[4]))
    else:
        talk(sys.argv[2])
