"""ROS commands of ``brake-squeal``: ``record``, ``replay``, ``node``, ``bench``, ``monitor``,
``foxglove``.

Owns: their arguments, argument checks, rclpy start-up and shutdown (Ctrl-C,
SIGTERM) and terminal output; the work is done by :mod:`brake_squeal.ros`
(topic_recorder, replay, node, bench_publisher, output_monitor, foxglove_bridge). These are the commands that talk
DDS. Also the DDS side of ``rig --live`` (:func:`live_rig`: the rclpy start-up and shutdown
around :mod:`brake_squeal.ros.virtual_rig`), called by :mod:`brake_squeal.cli.rig`. ``python -m brake_squeal.cli.ros ...`` runs them standalone (:func:`main`).

May import: the core, :mod:`brake_squeal.sim`, :mod:`brake_squeal.bag` and
:mod:`brake_squeal.cli.common`; ROS (rclpy, message packages,
:mod:`brake_squeal.ros`) only inside the functions of this module (the handlers
and their rclpy helpers), so that registering these commands, and running any
other command, never loads rclpy. Besides :mod:`brake_squeal.ros`, this is the
one module allowed to import ROS (the layer rule, ``tests/test_layers.py``).
"""

import argparse
import contextlib
import sys
from pathlib import Path

from brake_squeal.cli.common import CommandGroup, damage_exit, dispatch, emit_json, make_parser
from brake_squeal.errors import ParameterError
from brake_squeal.sim.config import add_node_arguments
from brake_squeal.validation import check_positive, check_range

__all__ = ["COMMANDS", "register", "main"]

#: The commands of this group, in the order of ``brake-squeal --help``.
COMMANDS = CommandGroup()


#: ``register(subparsers)`` adds ``record``, ``replay``, ``node``, ``bench`` and ``monitor``.
register = COMMANDS.register


def _rclpy_init(name, ros_args=None):
    """Initialise rclpy (argv ``name [--ros-args ROS_ARGS]``); returns the rclpy module."""
    from brake_squeal.ros.util import ensure_ros_home
    ensure_ros_home()
    import rclpy
    rclpy.init(args=[name] + (["--ros-args"] + list(ros_args) if ros_args else []))
    return rclpy


@contextlib.contextmanager
def _ros_node(name, ros_args):
    """rclpy initialised and a node ``name`` for the body; Ctrl-C and SIGTERM end it quietly."""
    rclpy = _rclpy_init(name, ros_args)
    node = rclpy.create_node(name)
    try:
        yield node
    except KeyboardInterrupt:
        pass
    except Exception:
        if rclpy.ok():
            raise
        # Ctrl-C / SIGTERM: rclpy's handler shut the context down under a publish or take
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _stop_flag():
    """Install SIGINT/SIGTERM handlers; returns a callable telling whether one came."""
    import signal
    flag = {"stop": False}

    def handler(signum, frame):
        flag["stop"] = True
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return lambda: flag["stop"]


# ------------------------------------------------------------------ record
def _record_arguments(p):
    p.add_argument("file", metavar="FILE.mcap|BAGDIR", nargs="?")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="default: inputs and outputs of the node")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    p.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd")
    p.add_argument("--force", action="store_true", help="overwrite an existing recording")
    p.add_argument("--json", action="store_true")


@COMMANDS.command("record", _record_arguments, help="record topics to MCAP (rosbag2 layout)")
def _cmd_record(args):
    from brake_squeal.bag.writer import Compression
    from brake_squeal.ros import topic_recorder
    if args.file is None and args.topics and (args.topics[-1].endswith(".mcap")
                                              or not args.topics[-1].startswith("/")):
        args.file = args.topics.pop()          # `record --topics /a /b FILE`: FILE came last
    if args.file is None:
        raise ParameterError("FILE is required (a .mcap file or a bag directory)")
    topics = args.topics or list(topic_recorder.DEFAULT_TOPICS)
    duration = None if args.duration is None else check_positive("--duration", args.duration)
    if Path(args.file).exists() and not args.force:
        raise ParameterError(f"recording {args.file} exists; pass --force to overwrite")
    rclpy = _rclpy_init("brake_squeal_recorder")
    try:
        stats = topic_recorder.record(args.file, topics, duration, Compression(args.compression),
                                overwrite=args.force, should_stop=_stop_flag())
    finally:
        rclpy.try_shutdown()
    out = {"path": stats.path, "counts": stats.counts, "missing": stats.missing, "wall_s": stats.wall_s}
    if args.json:
        emit_json(out)
    else:
        print(f"recorded {sum(stats.counts.values())} messages in {stats.wall_s:.1f} s to {stats.path}: "
              + ", ".join(f"{k} {v}" for k, v in stats.counts.items()))
        if stats.missing:
            print("never seen: " + ", ".join(stats.missing))
    return 0


# ------------------------------------------------------------------ replay
def _replay_arguments(p):
    p.add_argument("file", metavar="FILE|BAGDIR")
    p.add_argument("--rate", type=float, default=1.0, help="time scale (default 1 = real time)")
    p.add_argument("--loop", action="store_true")
    p.add_argument("--clock", action="store_true", help="publish /clock from the recorded times")
    p.add_argument("--topics", nargs="+", metavar="TOPIC")
    p.add_argument("--wait", type=float, default=0.0, metavar="S",
                   help="wait up to S s for subscribers on every topic before starting")
    p.add_argument("--min-subscribers", type=int, default=1, metavar="N",
                   help="with --wait: subscribers to wait for per topic (default 1)")
    p.add_argument("--json", action="store_true")


@COMMANDS.command("replay", _replay_arguments, help="republish a recording with its timing")
def _cmd_replay(args):
    from brake_squeal.bag.reader import Bag
    from brake_squeal.ros import replay
    rate = check_positive("--rate", args.rate)
    wait = check_range("--wait", args.wait, 0.0, 3600.0)
    min_subs = int(check_range("--min-subscribers", args.min_subscribers, 1, None))
    Bag(args.file).info()           # bad files fail before any ROS set-up
    rclpy = _rclpy_init("brake_squeal_replay")
    try:
        stats = replay.replay(args.file, rate, args.loop, args.clock, args.topics,
                              should_stop=_stop_flag(), wait_s=wait, min_subscribers=min_subs,
                              progress=(lambda t, span: print(f"\rreplay {t:8.2f} / {span:.2f} s", end="",
                                                              file=sys.stderr, flush=True))
                              if sys.stderr.isatty() else None)
    finally:
        rclpy.try_shutdown()
    out = {"published": stats.published, "loops": stats.loops, "wall_s": stats.wall_s,
           "recording_s": stats.recording_s, "max_lateness_s": stats.max_lateness_s,
           "clock_messages": stats.clock_messages, "damage": stats.damage}
    if args.json:
        emit_json(out)
    else:
        print(f"replayed {sum(stats.published.values())} messages ({stats.loops} loop(s)) in "
              f"{stats.wall_s:.2f} s; max lateness {stats.max_lateness_s * 1e3:.2f} ms")
    return damage_exit(stats.damage)


# -------------------------------------------------------------------- node
def _node_arguments(p):
    add_node_arguments(p)            # one table with the console script brake_squeal_node


@COMMANDS.command("node", _node_arguments, help="run the ROS 2 node brake_squeal_node")
def _cmd_node(args):
    from brake_squeal.ros.node import run
    return run(args.params_file, args.ros_args, args.record, managed=args.managed,
               wake_on_input=args.wake_on_input, lock_parameters=args.lock_parameters)


# ------------------------------------------------------------------- bench
def _bench_arguments(p):
    p.add_argument("--profile", default="decel", metavar="NAME|FILE",
                   help="decel (default), dwell, sweep, steps, a .csv/.yaml file "
                        "(time [s], speed [m/s] or wheel_speed [rad/s], pressure [Pa]), or a "
                        "schedule (a YAML with sections:, or j2521), played as its applications "
                        "back to back")
    p.add_argument("--gap", type=float, metavar="S",
                   help="schedule profiles: release gap after each application, pressure 0 while "
                        "the speed moves to the next start speed (default 1.0 s, at least 0.2 s)")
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


@COMMANDS.command("bench", _bench_arguments,
                  help="publish a bench braking profile on the node's input topics")
def _cmd_bench(args):
    from brake_squeal.sim.profiles import MIN_GAP_S, get_profile
    pad = check_positive("--pad-radius", args.pad_radius)
    rate = check_range("--rate", args.rate, 1.0, 20000.0)
    duration = None if args.duration is None else check_positive("--duration", args.duration)
    wait = check_range("--wait", args.wait, 0.0, 3600.0)
    min_subs = int(check_range("--min-subscribers", args.min_subscribers, 0, 1000))
    gap = None if args.gap is None else check_range("--gap", args.gap, MIN_GAP_S, 3600.0)
    profile = get_profile(args.profile, pad, gap)
    tty = sys.stderr.isatty() and not args.quiet
    say = (lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    for note in profile.notes:              # what the bench cannot play: once, even with --quiet
        print(f"bench: warning: {note}", file=sys.stderr, flush=True)

    def show_second(t, v, pa):
        line = (f"bench: t = {t:6.2f} s  v = {v:5.2f} m/s ({v / pad:6.1f} rad/s)  "
                f"p = {pa / 1e6:5.3f} MPa")
        if tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        else:
            say(line)

    with _ros_node("brake_squeal_bench", args.ros_args) as node:
        from brake_squeal.ros.bench_publisher import BenchPublisher
        bench = BenchPublisher(node, profile, rate, pad, args.joint)
        bench.wait_for_subscribers(min_subs, wait)
        say(f"bench: profile {profile.name} ({profile.description}), {rate:g} Hz, "
            f"pad_radius {pad:g} m, topics {', '.join(bench.topics)}")
        if profile.applications:
            say(f"bench: {len(profile.applications)} applications over {profile.duration:.2f} s")
        stats = bench.run(args.loop, duration, on_second=None if args.quiet else show_second)
        if tty:
            print(file=sys.stderr)
        say(f"bench: done: {stats.sent} samples per topic in {stats.wall_s:.2f} s"
            + (f" ({stats.late} resynchronisations, {stats.skipped} samples skipped)" if stats.late else ""))
    return 0


# ----------------------------------------------------------------- monitor
def _monitor_arguments(p):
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


@COMMANDS.command("monitor", _monitor_arguments,
                  help="live terminal view of risk, vibration and diagnostics")
def _cmd_monitor(args):
    duration = None if args.duration is None else check_positive("--duration", args.duration)
    refresh = check_range("--refresh", args.refresh, 0.01, 10.0)
    timeout = check_positive("--timeout", args.timeout)
    tty = sys.stdout.isatty() and not args.json

    def show_frame(text):
        if tty:
            print("\x1b[H\x1b[J" + text, flush=True)
        else:
            print(text + "\n", flush=True)

    mon = None
    with _ros_node("brake_squeal_monitor", args.ros_args) as node:
        from brake_squeal.ros import output_monitor
        mon = output_monitor.Monitor(node)
        try:
            mon.run(args.once, duration, timeout, refresh, on_frame=None if args.json else show_frame)
        finally:
            mon.close()
    if mon is None:                 # stopped while subscribing
        return 0
    state = mon.summary()
    if args.json:
        print(output_monitor.summary_json(state))
    elif args.once:
        print(output_monitor.render(state, state["duration_s"]))
    return 0


# ---------------------------------------------------------------- foxglove
def _foxglove_arguments(p):
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8765, help="TCP port (default 8765; 0: any free port)")
    p.add_argument("--topics", nargs="+", metavar="REGEX",
                   help="serve only topics whose whole name matches one of these regular "
                        "expressions (default: every topic with a publisher)")
    p.add_argument("--params", nargs="+", metavar="REGEX",
                   help="serve only parameters /node.name matching one of these (default: all)")
    p.add_argument("--rate-limit", nargs="+", metavar="TOPIC=HZ", default=[],
                   help="at most HZ messages per second of TOPIC to the clients, e.g. "
                        "/brake_squeal/vibration=60")
    p.add_argument("--client-publish", action="store_true",
                   help="let clients publish /brake/pressure and /wheel/speed (cdr or json)")
    p.add_argument("--allow-parameter-set", action="store_true",
                   help="forward the clients' parameter sets to the nodes (default: parameters "
                        "are read-only for clients; a locked node refuses sets anyway)")
    p.add_argument("--tls-cert", metavar="FILE",
                   help="PEM certificate: with --tls-key serve wss:// only (TLS)")
    p.add_argument("--tls-key", metavar="FILE", help="unencrypted PEM private key of --tls-cert")
    p.add_argument("--queue-size", type=int, default=1024, metavar="N",
                   help="outbox of each client [messages]; a slow client loses its oldest "
                        "(default 1024)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    p.add_argument("--json", action="store_true", help="print what was relayed as JSON at the end")
    p.add_argument("--ros-args", nargs=argparse.REMAINDER, dest="ros_args")


@COMMANDS.command("foxglove", _foxglove_arguments,
                  help="serve the ROS topics and parameters to Foxglove (WebSocket)")
def _cmd_foxglove(args):
    from brake_squeal.ros.foxglove_protocol import NameFilter, parse_rate_limits, read_tls_files
    port = int(check_range("--port", args.port, 0, 65535))
    queue = int(check_range("--queue-size", args.queue_size, 1, 1_000_000))
    duration = None if args.duration is None else check_positive("--duration", args.duration)
    limits = parse_rate_limits(args.rate_limit)
    NameFilter(args.topics, "--topics")
    NameFilter(args.params, "--params")
    if not args.host.strip():
        raise ParameterError("--host must not be empty")
    tls = read_tls_files(args.tls_cert, args.tls_key)
    import importlib.util
    if importlib.util.find_spec("foxglove") is None:
        raise ParameterError("the foxglove command needs the foxglove-sdk package "
                             "(pip install foxglove-sdk)")
    from brake_squeal.ros import foxglove_bridge
    rclpy = _rclpy_init(foxglove_bridge.BRIDGE_NODE, args.ros_args)
    try:
        stats = foxglove_bridge.run(args.host, port, args.topics, limits, args.client_publish,
                                    queue, args.params, duration, should_stop=_stop_flag(),
                                    allow_parameter_set=args.allow_parameter_set, tls=tls)
    finally:
        rclpy.try_shutdown()
    if args.json:
        emit_json(stats.to_dict())
    else:
        print(f"foxglove: relayed {sum(stats.relayed.values())} messages on {len(stats.relayed)} "
              f"topics in {stats.wall_s:.1f} s" + (f"; outbox-full events {stats.outbox_full}"
                                                   if stats.outbox_full else ""))
    return 0


# ------------------------------------------------------------- rig --live
def live_rig(make_rig, ros_args=None, loop=False, wait_s=0.0, min_subscribers=1, on_pass=None,
             say=None):
    """The DDS side of ``brake-squeal rig --live`` (:mod:`brake_squeal.cli.rig` checks the
    arguments and prints): a node ``brake_squeal_rig`` whose
    :class:`~brake_squeal.ros.virtual_rig.RigPublisher` plays the rigs of ``make_rig`` on its
    clock; Ctrl-C and SIGTERM end it cleanly.

    Parameters
    ----------
    make_rig : callable
        ``make_rig(start_ns)`` -> VirtualRig.
    ros_args : list of str, optional
    loop : bool
    wait_s : float
        Wait up to this long for ``min_subscribers`` on the microphone and input topics [s].
    min_subscribers : int
    on_pass : callable, optional
        ``on_pass(rig)`` at the start of each pass.
    say : callable, optional
        ``say(line)`` for progress lines.

    Returns
    -------
    LiveRigStats or None
        None when stopped before the first pass.
    """
    stats = None
    with _ros_node("brake_squeal_rig", ros_args) as node:
        from brake_squeal.ros.virtual_rig import RigPublisher
        pub = RigPublisher(node)
        should_stop = _stop_flag()
        if wait_s > 0 and min_subscribers > 0:
            pub.wait_for_subscribers(min_subscribers, wait_s, should_stop)
        if say is not None:
            say("rig: live on " + ", ".join(pub.topics.values()))
        stats = pub.run(make_rig, loop, should_stop, on_pass)
    return stats


# -------------------------------------------------------------- standalone
def main(argv=None):
    """``python -m brake_squeal.cli.ros {record,replay,node,bench,monitor} ...``.

    As :func:`brake_squeal.cli.main` (same messages and exit codes) with this group only.
    """
    return dispatch(make_parser([register]), argv)


if __name__ == "__main__":
    sys.exit(main())
