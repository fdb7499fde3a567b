"""ROS subcommands of ``brake-squeal``: ``node``, ``bench``, ``monitor``.

:func:`register` adds them to the core CLI's subparsers without importing rclpy;
the handlers import it lazily, so the core commands keep working without ROS.
``python -m brake_squeal.cli.ros ...`` runs them standalone.
"""

import argparse
import json
import math
import os
import sys
import time

from brake_squeal.errors import ParameterError
from brake_squeal.validation import check_positive, check_range

__all__ = ["register", "main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def register(sub):
    """Add ``node``, ``bench`` and ``monitor`` to ``sub`` (argparse subparsers)."""
    p = sub.add_parser("node", help="run the ROS 2 node brake_squeal_node")
    p.add_argument("--params-file", metavar="YAML",
                   help="ROS parameter YAML, e.g. written by `brake-squeal fit --out`")
    p.add_argument("--record", metavar="FILE|DIR",
                   help="record inputs, outputs and parameters to MCAP (a directory: rosbag2 bag)")
    p.add_argument("--ros-args", nargs=argparse.REMAINDER, dest="ros_args",
                   help="ROS arguments: -r __ns:=/rig1, -p NAME:=VALUE, --params-file ...")
    p.set_defaults(func=_cmd_node)

    p = sub.add_parser("bench", help="publish a bench braking profile on the node's input topics")
    p.add_argument("--profile", default="decel", metavar="NAME|FILE",
                   help="decel (default), dwell, sweep, steps, or a .csv/.yaml file "
                        "(time [s], speed [m/s] or wheel_speed [rad/s], pressure [Pa])")
    p.add_argument("--rate", type=float, default=1000.0, metavar="HZ",
                   help="publication rate of each topic (default 1000)")
    p.add_argument("--loop", action="store_true", help="repeat the profile until Ctrl-C")
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop after S seconds (default: one pass of the profile)")
    p.add_argument("--pad-radius", type=float, default=0.1, metavar="M",
                   help="wheel speed = v / pad_radius; must match the node (default 0.1 m)")
    p.add_argument("--joint", default="wheel", help="JointState joint name (default wheel)")
    p.add_argument("--wait", type=float, default=5.0, metavar="S",
                   help="wait up to S s for the subscribers before starting (default 5)")
    p.add_argument("--min-subscribers", type=int, default=1, metavar="N",
                   help="subscribers each input topic must have before starting, e.g. 2 for "
                        "the node and a recorder (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--ros-args", nargs=argparse.REMAINDER, dest="ros_args")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("monitor", help="live terminal view of risk, vibration and diagnostics")
    p.add_argument("--once", action="store_true",
                   help="print one snapshot when risk, vibration and diagnostics have arrived")
    p.add_argument("--duration", type=float, metavar="S",
                   help="run S seconds from the first message received, then exit")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="with --duration or --once: give up (exit 2) if nothing (--once: not "
                        "everything) arrived within S s (default 10); the live view waits")
    p.add_argument("--refresh", type=float, default=0.25, metavar="S",
                   help="screen refresh period (default 0.25 s)")
    p.add_argument("--ros-args", nargs=argparse.REMAINDER, dest="ros_args")
    p.set_defaults(func=_cmd_monitor)


def _rclpy_init(name, ros_args):
    os.environ.setdefault("HOME", "/tmp")
    import rclpy
    rclpy.init(args=[name] + (["--ros-args"] + list(ros_args) if ros_args else []))
    return rclpy


# ---------------------------------------------------------------- node
def _cmd_node(args):
    from brake_squeal.ros.node import run
    return run(args.params_file, args.ros_args, args.record)


# ---------------------------------------------------------------- bench
def _cmd_bench(args):
    from brake_squeal.sim.profiles import get_profile
    pad = check_positive("--pad-radius", args.pad_radius)
    rate = check_range("--rate", args.rate, 1.0, 20000.0)
    duration = None if args.duration is None else check_positive("--duration", args.duration)
    wait = check_range("--wait", args.wait, 0.0, 3600.0)
    min_subs = int(check_range("--min-subscribers", args.min_subscribers, 0, 1000))
    profile = get_profile(args.profile, pad)
    rclpy = _rclpy_init("brake_squeal_bench", args.ros_args)
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import FluidPressure, JointState
    from brake_squeal.sim.cdr import pack_fluid_pressure, pack_joint_state
    from brake_squeal.ros.util import wait_for_subscribers
    node = rclpy.create_node("brake_squeal_bench")
    pub_p = node.create_publisher(FluidPressure, "brake/pressure", qos_profile_sensor_data)
    pub_w = node.create_publisher(JointState, "wheel/speed", qos_profile_sensor_data)
    tty = sys.stderr.isatty() and not args.quiet
    say = (lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    try:
        wait_for_subscribers((pub_p, pub_w), min_subs, wait)
        say(f"bench: profile {profile.name} ({profile.description}), {rate:g} Hz, "
            f"pad_radius {pad:g} m, topics {pub_p.topic_name}, {pub_w.topic_name}")
        period = 1.0 / rate
        t0 = time.monotonic()
        k = sent = late = skipped = 0
        next_print = 0.0
        clock = node.get_clock()
        while True:
            t = k * period
            if duration is not None and t >= duration:
                break
            tp = t % profile.duration if args.loop else t
            if not args.loop and duration is None and t > profile.duration:
                break
            delay = t0 + t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -_BENCH_MAX_BEHIND_S:
                # far behind (machine busy): resynchronise and drop the missed samples, as a
                # sensor would, instead of a burst that overflows the subscribers' queues
                late += 1
                skip = int(-delay / period)
                if duration is not None:    # sent + skipped = the samples of the duration
                    skip = min(skip, max(0, math.ceil(duration / period - 1e-9) - k))
                if skip:
                    k += skip
                    skipped += skip
                    continue                # the loop head takes the new time (and the end)
            v, pa = profile.sample(tp)
            ns = clock.now().nanoseconds
            sec, nsec = ns // 1_000_000_000, ns % 1_000_000_000
            pub_p.publish(pack_fluid_pressure(sec, nsec, pa))
            pub_w.publish(pack_joint_state(sec, nsec, args.joint, v / pad))
            sent += 1
            k += 1
            if t >= next_print:
                next_print += 1.0
                line = (f"bench: t = {t:6.2f} s  v = {v:5.2f} m/s ({v / pad:6.1f} rad/s)  "
                        f"p = {pa / 1e6:5.3f} MPa")
                if tty:
                    print("\r" + line, end="", file=sys.stderr, flush=True)
                else:
                    say(line)
        if tty:
            print(file=sys.stderr)
        say(f"bench: done: {sent} samples per topic in {time.monotonic() - t0:.2f} s"
            + (f" ({late} resynchronisations, {skipped} samples skipped)" if late else ""))
    except KeyboardInterrupt:
        pass
    except Exception:
        if rclpy.ok():
            raise
        # Ctrl-C / SIGTERM: rclpy's handler shut the context down under a publish
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


#: The bench publisher skips samples rather than bursting when it is this far behind [s]
#: (up to this, the node's 200-sample input queues take the catch-up burst).
_BENCH_MAX_BEHIND_S = 0.1


# ---------------------------------------------------------------- monitor
_LEVELS = {0: "OK", 1: "WARN", 2: "SQUEAL", 3: "STALE"}
_DIAG_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def _risk_dict(m):
    return dict(stamp=m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, squeal=bool(m.squeal),
                level=int(m.level), level_name=_LEVELS.get(int(m.level), str(m.level)),
                max_real_part=m.max_real_part, min_damping_ratio=m.min_damping_ratio,
                squeal_freq_hz=m.squeal_freq_hz, hopf_margin=m.hopf_margin,
                speed_margin=m.speed_margin, sliding_speed=m.sliding_speed,
                brake_force=m.brake_force, reason=m.reason)


_VIB_FIELDS = ("x", "y", "x_dot", "y_dot", "friction_coefficient", "sliding_speed", "brake_force",
               "window_s", "y_dot_peak", "y_dot_rms", "dominant_freq_hz")


def _vib_dict(raw):
    from rclpy.serialization import deserialize_message
    from brake_squeal_msgs.msg import VibrationState
    m = deserialize_message(raw, VibrationState)
    d = {k: getattr(m, k) for k in _VIB_FIELDS}
    d["stamp"] = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    return d


def _diag_list(m):
    out = []
    for s in m.status:
        lvl = s.level[0] if isinstance(s.level, (bytes, bytearray)) else int(s.level)
        out.append(dict(name=s.name, level=lvl, level_name=_DIAG_LEVELS.get(lvl, str(lvl)),
                        message=s.message, hardware_id=s.hardware_id,
                        values={kv.key: kv.value for kv in s.values}))
    return out


def _render(state, elapsed):
    r, v, d = state["risk"], state["vibration"], state["diagnostics"]
    lines = [f"brake_squeal monitor  ({elapsed:5.1f} s)   vibration {state['rates']['vibration']:7.1f} Hz"
             f"   risk {state['rates']['risk']:5.1f} Hz"]
    if r:
        flag = "\x1b[1;31mSQUEAL\x1b[0m" if r["squeal"] else "no squeal"
        lines.append(f"risk     {r['level_name']:<7} {flag}   growth {r['max_real_part']:8.2f} 1/s"
                     f"   f {r['squeal_freq_hz']:7.1f} Hz   hopf margin {r['hopf_margin']:+.4f}"
                     f"   speed margin {r['speed_margin']:+.3f} m/s")
        lines.append(f"         v {r['sliding_speed']:.3f} m/s   F {r['brake_force']:.1f} N   {r['reason']}")
    else:
        lines.append("risk     (waiting for brake_squeal/risk)")
    if v:
        lines.append(f"vibration Ydot peak {v['y_dot_peak']:.4g} m/s  rms {v['y_dot_rms']:.4g} m/s  "
                     f"dominant {v['dominant_freq_hz']:.1f} Hz  mu {v['friction_coefficient']:.4f}  "
                     f"X {v['x']:.3e} m  Y {v['y']:.3e} m")
    else:
        lines.append("vibration (waiting for brake_squeal/vibration)")
    for s in d or []:
        lines.append(f"  [{s['level_name']:<5}] {s['name']}: {s['message']}")
    if not d:
        lines.append("  (waiting for /diagnostics)")
    return "\n".join(lines)


def _cmd_monitor(args):
    duration = None if args.duration is None else check_positive("--duration", args.duration)
    refresh = check_range("--refresh", args.refresh, 0.01, 10.0)
    timeout = check_positive("--timeout", args.timeout)
    rclpy = _rclpy_init("brake_squeal_monitor", args.ros_args)
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Bool
    from brake_squeal_msgs.msg import SquealRisk, VibrationState
    from brake_squeal.ros.util import raw_subscription, take_all

    node = rclpy.create_node("brake_squeal_monitor")
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    specs = [("vibration", VibrationState, "brake_squeal/vibration", QoSProfile(depth=2000)),
             ("risk", SquealRisk, "brake_squeal/risk", QoSProfile(depth=200)),
             ("squeal", Bool, "brake_squeal/squeal", latched),
             ("diagnostics", DiagnosticArray, "/diagnostics", QoSProfile(depth=20))]
    subs = {key: (typ, raw_subscription(node, typ, topic, qos)) for key, typ, topic, qos in specs}
    state = dict(risk=None, vibration=None, squeal=None, diagnostics=None,
                 counts={k: 0 for k in subs}, rates={"vibration": 0.0, "risk": 0.0},
                 levels_seen=[], squeal_changes=[])
    tty = sys.stdout.isatty() and not args.json
    t0 = time.monotonic()
    last_counts, last_t = dict(state["counts"]), t0
    t_first = None          # first message received: --duration counts from here
    try:
        while True:
            time.sleep(min(refresh, 0.1) if args.once else refresh)
            for key, (typ, h) in subs.items():
                last_raw = None
                for last_raw, _info in take_all(h, typ):
                    state["counts"][key] += 1
                    if key == "risk":
                        m = deserialize_message(last_raw, typ)
                        if not state["levels_seen"] or state["levels_seen"][-1] != m.level:
                            state["levels_seen"].append(int(m.level))
                        state["risk"] = _risk_dict(m)
                    elif key == "squeal":
                        b = bool(deserialize_message(last_raw, typ).data)
                        state["squeal"] = b
                        state["squeal_changes"].append([round(time.monotonic() - t0, 3), b])
                if last_raw is not None:
                    if key == "vibration":
                        state["vibration"] = _vib_dict(last_raw)
                    elif key == "diagnostics":
                        state["diagnostics"] = _diag_list(deserialize_message(last_raw, typ))
            now = time.monotonic()
            if now - last_t >= 1.0:
                for k in state["rates"]:
                    state["rates"][k] = (state["counts"][k] - last_counts[k]) / (now - last_t)
                last_counts, last_t = dict(state["counts"]), now
            elapsed = now - t0
            if t_first is None and any(state["counts"].values()):
                t_first = now
            if args.once:
                if state["risk"] and state["vibration"] and state["diagnostics"]:
                    break
                if elapsed > timeout:
                    raise ParameterError(f"monitor: nothing complete received within {timeout:g} s "
                                         f"(counts {state['counts']})")
                continue
            if not args.json:
                text = _render(state, elapsed)
                if tty:
                    print("\x1b[H\x1b[J" + text, flush=True)
                else:
                    print(text + "\n", flush=True)
            if t_first is None and duration is not None and elapsed > timeout:
                raise ParameterError(f"monitor: nothing received within {timeout:g} s")
            if duration is not None and t_first is not None and now - t_first >= duration:
                break
    except KeyboardInterrupt:
        pass
    except Exception:
        if rclpy.ok():
            raise
        # Ctrl-C / SIGTERM: rclpy's handler shut the context down under a take
    finally:
        for _t, h in subs.values():
            h.destroy_when_not_in_use()
        node.destroy_node()
        rclpy.try_shutdown()
    state["duration_s"] = time.monotonic() - t0
    state["first_message_s"] = None if t_first is None else t_first - t0
    if args.json:
        print(json.dumps(state, default=lambda o: None if isinstance(o, float) and not math.isfinite(o) else str(o)))
    elif args.once:
        print(_render(state, state["duration_s"]))
    return 0


# ---------------------------------------------------------------- standalone
def main(argv=None):
    """``python -m brake_squeal.cli.ros {node,bench,monitor} ...`` (same as brake-squeal)."""
    parser = _Parser(prog="brake-squeal")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    register(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ParameterError, ValueError, OSError) as exc:
        print(f"brake-squeal {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
