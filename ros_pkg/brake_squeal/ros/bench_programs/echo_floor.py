"""The latency floor of the node benchmark: an rclpy echo that flips a squeal flag and does nothing else.

Owns the reference process of :func:`brake_squeal.ros.node_latency.bench_node` (``floor=True``):
it takes the node's place on the same topics, QoS and CPU and answers the load driver
(:mod:`brake_squeal.ros.bench_programs.node_load`) with the least a Python node on rclpy can do.
Its real-time thread waits in an rcl wait set on the two inputs, as the node with
``--wake-on-input`` does; it takes each sample, and when the wheel speed crosses
THRESHOLD [m/s] it publishes a SquealRisk (raw CDR, the flag ``speed < THRESHOLD``, zero
margins) and a ``std_msgs/Bool`` flag, then waits again. No model, no integration, no
assessment: its input-to-risk latency is what DDS over loopback, three wake-ups (its
receive thread, its waiting thread, the driver's receive thread) and rclpy's take and
publish cost on this machine, measured the same way as the node's. The node's latency
minus this floor is the node's own work.

May import: rclpy and the messages (it runs in its own interpreter), ``sim.cdr``,
``sim.topics``, ``ros.util``, ``ros.rcl_adapter``.

Command line::

    python -m brake_squeal.ros.bench_programs.echo_floor [THRESHOLD] [PAD_RADIUS]

THRESHOLD (default 3.0 m/s) and PAD_RADIUS (default 0.1 m, as the node's ``pad_radius``).
Writes ``running`` to stderr once its subscriptions and publishers exist (as the node logs
it); runs until SIGINT/SIGTERM.
"""

import signal
import sys
import threading

__all__ = ["main"]


def main(argv=None):
    """Run the echo floor until SIGINT/SIGTERM (see the module docstring); returns 0."""
    argv = sys.argv[1:] if argv is None else argv
    threshold = float(argv[0]) if argv else 3.0
    radius = float(argv[1]) if len(argv) > 1 else 0.1
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import FluidPressure, JointState
    from std_msgs.msg import Bool
    from brake_squeal_msgs.msg import SquealRisk
    from brake_squeal.ros import rcl_adapter
    from brake_squeal.ros.util import raw_subscription, to_qos_profile
    from brake_squeal.sim.topics import TOPICS, input_qos
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("brake_squeal_echo_floor")
    subs = [(typ, raw_subscription(node, typ, TOPICS[k].name, to_qos_profile(input_qos(k))))
            for k, typ in (("pressure", FluidPressure), ("wheel", JointState))]
    risk = node.create_publisher(SquealRisk, TOPICS["risk"].name, to_qos_profile(TOPICS["risk"].qos))
    flag = node.create_publisher(Bool, TOPICS["squeal"].name, to_qos_profile(TOPICS["squeal"].qos))
    stop = threading.Event()
    gc = rcl_adapter.guard_condition(node.context)

    def _stop(*_):
        stop.set()
        with gc:
            gc.trigger_guard_condition()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _stop)
    t = threading.Thread(target=_echo, name="echo_floor", daemon=True,
                         args=(node, subs, gc, stop, (risk, flag), threshold, radius))
    t.start()
    print("running (echo floor)", file=sys.stderr, flush=True)
    stop.wait()
    t.join(2.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _echo(node, subs, gc, stop, publishers, threshold, radius):
    """The waiting thread: take every sample; when the sliding speed (wheel speed [rad/s]
    times ``radius`` [m]) crosses ``threshold`` [m/s] publish a SquealRisk and the flag
    (``publishers``: risk, flag)."""
    from sensor_msgs.msg import JointState
    from brake_squeal.ros import rcl_adapter
    from brake_squeal.sim.cdr import pack_bool, pack_squeal_risk, parse_joint_state
    risk, flag = publishers
    ws = rcl_adapter.wait_set(2, 1, node.context)
    state = None
    handles = [h for _t, h in subs]
    with handles[0], handles[1], gc, node.context.handle:
        while not stop.is_set():
            ws.clear_entities()
            for h in handles:
                ws.add_subscription(h)
            ws.add_guard_condition(gc)
            ws.wait(100_000_000)
            for typ, h in subs:
                while True:
                    r = h.take_message(typ, True)
                    if r is None:
                        break
                    if typ is not JointState:
                        continue
                    stamp, _n, vel = parse_joint_state(r[0], False)
                    squeal = bool(vel) and vel[0] * radius < threshold
                    if squeal != state:
                        state = squeal
                        sec, nsec = divmod(stamp, 1_000_000_000)
                        risk.publish(pack_squeal_risk(sec, nsec, squeal, 2 if squeal else 0,
                                                      (0.0,) * 7, "echo floor"))
                        flag.publish(pack_bool(squeal))


if __name__ == "__main__":
    sys.exit(main())
