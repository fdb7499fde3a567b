"""Lifecycle client of tests/test_lifecycle.py: drives a managed node through its lifecycle
services with a plain rclpy client, feeds it inputs and records what it publishes.

Command line::

    python tests/drivers/lifecycle_client.py NODE_NAME OPS_JSON

OPS_JSON: a list of operations done in order:

* ``["transition", LABEL]``: ``NODE_NAME/change_state`` (lifecycle_msgs/srv/ChangeState)
  with the transition's label (``configure``, ``activate``, ``deactivate``, ``cleanup``,
  ``shutdown``);
* ``["get_state"]``: ``NODE_NAME/get_state``;
* ``["transitions"]``: ``NODE_NAME/get_available_transitions``;
* ``["set", NAME, VALUE]``: ``NODE_NAME/set_parameters`` (one parameter);
* ``["wait", S]``: listen S seconds.

Inputs (``brake/pressure`` 1 MPa, ``wheel/speed`` 25 rad/s: 2.5 m/s, squealing for the
paper's mode) are published at 1 kHz each from a thread for the whole run, from before the
first operation; every output is taken by a second thread every 2 ms. Prints ``{"ops":
[{"op", "arg", "t_send", "t_done", "wall_send_ns", "wall_done_ns", "ok", "state", "labels",
"reason"}], "risk": [{t, stamp, level}], "vib": [{t, stamp, y_dot}], "squeal": [[t, flag]],
"diag": [{t, stamp, status}], "events": [{t, start, goal, transition}]}`` (``t``:
``time.monotonic()`` at the receipt, ``t_send``/``t_done`` around each call; ``stamp`` [ns]).
"""

import json
import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool

from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
from brake_squeal_msgs.msg import SquealRisk, VibrationState

import common


class Listener(threading.Thread):
    """Takes the node's outputs and transition events every 2 ms, with receive times."""

    def __init__(self, node, name):
        super().__init__(daemon=True)
        self.inbox = common.Inbox(node, [
            ("risk", SquealRisk, "brake_squeal/risk", common.depth(500)),
            ("vib", VibrationState, "brake_squeal/vibration", common.depth(2000)),
            ("squeal", Bool, "brake_squeal/squeal", common.LATCHED),
            ("diag", DiagnosticArray, "/diagnostics", common.depth(50)),
            ("events", TransitionEvent, f"{name}/transition_event", common.depth(50))])
        self.out = dict(risk=[], vib=[], squeal=[], diag=[], events=[])
        self.lock = threading.Lock()
        self.running = True

    def run(self):
        while self.running:
            self.poll()
            time.sleep(0.002)

    def poll(self):
        with self.lock:
            for key, m in self.inbox.take():
                t = time.monotonic()
                o = self.out[key]
                if key == "risk":
                    o.append(dict(t=t, stamp=common.stamp_ns(m), level=m.level))
                elif key == "vib":
                    o.append(dict(t=t, stamp=common.stamp_ns(m), y_dot=m.y_dot))
                elif key == "squeal":
                    o.append([t, m.data])
                elif key == "diag":
                    o.append(dict(t=t, stamp=common.stamp_ns(m), status=common.diag_status(m)))
                else:
                    o.append(dict(t=t, start=m.start_state.label, goal=m.goal_state.label,
                                  transition=m.transition.label))


class Feeder(threading.Thread):
    """Both inputs at 1 kHz, wall-clock stamps."""

    def __init__(self, pubs):
        super().__init__(daemon=True)
        self.pubs = pubs
        self.running = True
        self.sent = 0

    def run(self):
        pp, pw = self.pubs
        t0 = time.monotonic()
        while self.running:
            d = t0 + self.sent * 1e-3 - time.monotonic()
            if d > 0:
                time.sleep(d)
            ns = time.time_ns()
            sec, nsec = divmod(ns, 1_000_000_000)
            pp.publish(pack_fluid_pressure(sec, nsec, 1.0e6))
            pw.publish(pack_joint_state(sec, nsec, "wheel", 25.0))
            self.sent += 1


def main():
    name, ops = sys.argv[1], json.loads(sys.argv[2])
    node = common.start("lifecycle_client")
    clients = {"transition": node.create_client(ChangeState, f"{name}/change_state"),
               "get_state": node.create_client(GetState, f"{name}/get_state"),
               "transitions": node.create_client(GetAvailableTransitions,
                                                 f"{name}/get_available_transitions"),
               "set": node.create_client(SetParameters, f"{name}/set_parameters")}
    for c in clients.values():
        assert c.wait_for_service(timeout_sec=20), c.srv_name
    pubs = (node.create_publisher(FluidPressure, "brake/pressure", qos_profile_sensor_data),
            node.create_publisher(JointState, "wheel/speed", qos_profile_sensor_data))
    listener = Listener(node, name)
    listener.start()
    feeder = Feeder(pubs)
    feeder.start()
    time.sleep(0.2)

    def call(kind, req):
        fut = clients[kind].call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=20)
        assert fut.done(), f"{kind}: no response"
        return fut.result()

    done = []
    for op in ops:
        kind, arg = op[0], op[1:]
        rec = dict(op=kind, arg=arg, t_send=time.monotonic(), wall_send_ns=time.time_ns())
        if kind == "wait":
            time.sleep(arg[0])
        elif kind == "transition":
            req = ChangeState.Request()
            req.transition.label = arg[0]
            rec["ok"] = bool(call(kind, req).success)
        elif kind == "get_state":
            rec["state"] = call(kind, GetState.Request()).current_state.label
        elif kind == "transitions":
            r = call(kind, GetAvailableTransitions.Request())
            rec["labels"] = sorted({d.transition.label for d in r.available_transitions})
        elif kind == "set":
            req = SetParameters.Request(parameters=[Parameter(arg[0], value=arg[1]).to_parameter_msg()])
            r = call(kind, req).results[0]
            rec["ok"], rec["reason"] = bool(r.successful), r.reason
        else:
            raise SystemExit(f"unknown operation {op!r}")
        rec["t_done"], rec["wall_done_ns"] = time.monotonic(), time.time_ns()
        done.append(rec)
    time.sleep(0.3)
    feeder.running = listener.running = False
    feeder.join(1.0)
    listener.join(1.0)
    listener.poll()
    out = dict(listener.out, ops=done, inputs_sent=feeder.sent)
    common.finish(node, out)


if __name__ == "__main__":
    main()
