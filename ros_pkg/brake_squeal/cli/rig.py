"""The virtual rig command of ``brake-squeal``: ``rig``.

Owns: its arguments, their checks, the progress bar and the output (a line, or one JSON
object with ``--json``). The truth is read as ``matrix --params`` reads its file
(:func:`brake_squeal.batch.dyno.load_inputs`: a mode or a bank, its settings and its
temperature table), the schedule by :mod:`brake_squeal.schedule`, the rig is
:class:`brake_squeal.sim.rig.VirtualRig`; ``--record`` writes it with
:func:`brake_squeal.bag.rig.record_rig`, ``--live`` publishes it through the ros command
group (:func:`brake_squeal.cli.ros.live_rig`, the one place of the CLI that talks DDS).

May import: the core (errors, params, schedule, validation), ``batch.dyno`` (load_inputs),
``sim.rig``, ``sim.profiles`` (the default gap), ``bag.rig``, ``bag.writer``, :mod:`brake_squeal.cli.common` and
:mod:`brake_squeal.cli.ros` (inside the handler, for ``--live``); no ROS module.
"""

import argparse
import math
import sys
import time

from brake_squeal.cli.common import CommandGroup, emit_json, progress

__all__ = ["COMMANDS", "register"]

#: The commands of this group, in the order of ``brake-squeal --help``.
COMMANDS = CommandGroup()

#: ``register(subparsers)`` adds ``rig``.
register = COMMANDS.register


def _rig_arguments(p):
    p.add_argument("--truth", metavar="BANK.yaml",
                   help="the rig's brake: a parameter or bank file, read as matrix --params reads "
                        "it (default: the paper's parameters); may differ from the node's model")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override one parameter of the truth (repeatable), e.g. --set c1=50")
    p.add_argument("--schedule", default="j2521", metavar="j2521|FILE.yaml",
                   help="test schedule, the matrix's format (default j2521)")
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument("--record", metavar="OUT.mcap|BAGDIR",
                     help="write the rig's messages offline, far faster than real time")
    out.add_argument("--live", action="store_true",
                     help="publish them over DDS in real time (audio_common types), until the "
                          "schedule's end (or --loop)")
    p.add_argument("--audio-rate", type=int, default=48000, metavar="HZ",
                   help="microphone sample rate (default 48000)")
    p.add_argument("--noise-dba", type=float, default=45.0, metavar="DBA",
                   help="white background noise at the microphone, A-weighted (default 45 dB(A))")
    p.add_argument("--radiation-pa-per-mps", type=float, default=1.0, metavar="PA_S_PER_M",
                   help="sound pressure at the microphone per pad velocity (default 1 Pa/(m/s))")
    p.add_argument("--mic-pa-per-full-scale", type=float, default=20.0, metavar="PA",
                   help="sound pressure of a full-scale sample (default 20 Pa)")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    p.add_argument("--chunk-samples", type=int, default=1024, metavar="N",
                   help="samples per AudioDataStamped (default 1024)")
    p.add_argument("--input-rate", type=float, default=1000.0, metavar="HZ",
                   help="rate of pressure and wheel speed (default 1000)")
    p.add_argument("--temperature-rate", type=float, default=10.0, metavar="HZ",
                   help="rate of the temperature (default 10)")
    p.add_argument("--gap", type=float, default=None, metavar="S",
                   help="release gap after each application (default 1.0 s, at least 0.2 s)")
    p.add_argument("--start-time", type=float, default=None, metavar="UNIX_S",
                   help="--record: stamp of rig time 0 (default: now)")
    p.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd",
                   help="--record: chunk compression (default zstd)")
    p.add_argument("--force", action="store_true", help="--record: overwrite OUT")
    p.add_argument("--loop", action="store_true", help="--live: play the schedule again and again")
    p.add_argument("--wait", type=float, default=0.0, metavar="S",
                   help="--live: wait up to S s for subscribers first (default 0)")
    p.add_argument("--min-subscribers", type=int, default=1, metavar="N",
                   help="--live with --wait: subscribers per topic to wait for (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--ros-args", nargs=argparse.REMAINDER, dest="ros_args",
                   help="--live: ROS arguments (-r __ns:=/rig1, ...)")


#: The option of each RigSettings field (its errors name the option).
_OPTIONS = {"audio_rate_hz": "--audio-rate", "noise_dba": "--noise-dba",
            "radiation_pa_per_mps": "--radiation-pa-per-mps",
            "mic_pa_per_full_scale": "--mic-pa-per-full-scale", "seed": "--seed",
            "chunk_samples": "--chunk-samples", "input_rate_hz": "--input-rate",
            "temperature_rate_hz": "--temperature-rate", "gap_s": "--gap"}


def _settings(args):
    from brake_squeal.errors import ParameterError
    from brake_squeal.sim.profiles import DEFAULT_GAP_S
    from brake_squeal.sim.rig import RigSettings
    try:
        return RigSettings(audio_rate_hz=args.audio_rate, noise_dba=args.noise_dba,
                           radiation_pa_per_mps=args.radiation_pa_per_mps,
                           mic_pa_per_full_scale=args.mic_pa_per_full_scale, seed=args.seed,
                           chunk_samples=args.chunk_samples, input_rate_hz=args.input_rate,
                           temperature_rate_hz=args.temperature_rate,
                           gap_s=DEFAULT_GAP_S if args.gap is None else args.gap)
    except ParameterError as exc:
        field, _, rest = str(exc).partition(" ")
        raise ParameterError(f"{_OPTIONS.get(field, field)} {rest}") from None


@COMMANDS.command("rig", _rig_arguments, help="virtual rig: a brake (the truth) played through a "
                  "schedule as pressure, wheel speed, temperature and a microphone (audio_common)")
def _cmd_rig(args):
    from brake_squeal.batch.dyno import load_inputs
    from brake_squeal.errors import ParameterError
    from brake_squeal.params import parse_assignments
    from brake_squeal.schedule import load_schedule
    from brake_squeal.sim.rig import VirtualRig
    from brake_squeal.validation import check_range
    settings = _settings(args)
    bank, config, table = load_inputs(args.truth, parse_assignments(args.set))
    schedule = load_schedule(args.schedule)

    def make_rig(start_ns):
        return VirtualRig(bank, schedule, settings, config, table, start_ns)

    if args.live:
        if args.start_time is not None or args.force:
            raise ParameterError("--start-time and --force go with --record (live stamps: the "
                                 "node clock)")
        wait = check_range("--wait", args.wait, 0.0, 3600.0)
        subs = int(check_range("--min-subscribers", args.min_subscribers, 0, 1000))
        return _live(args, make_rig, wait, subs)
    if args.loop or args.ros_args:
        raise ParameterError("--loop and --ros-args go with --live")
    start = time.time() if args.start_time is None else check_range("--start-time",
                                                                      args.start_time, 0.0, 4e9)
    rig = make_rig(int(round(start)) * 1_000_000_000 if args.start_time is None
                   else int(round(start * 1e9)))
    return _record(args, rig)


def _record(args, rig):
    from brake_squeal.bag.rig import record_rig, rig_metadata
    from brake_squeal.bag.writer import Compression
    from pathlib import Path
    from brake_squeal.errors import ParameterError
    if Path(args.record).exists() and not args.force:
        raise ParameterError(f"recording {args.record} exists; pass --force to overwrite")
    meta = rig_metadata(rig, args.truth, None)
    with progress(math.ceil(rig.duration_s), "rig", unit="s", enabled=not args.json) as update:
        stats = record_rig(rig, args.record, meta, Compression(args.compression), args.force,
                           on_progress=None if update is None else (lambda t: update(int(t))))
    doc = _summary(rig, args)
    doc.update({"path": stats.path, "topics": stats.counts,
                "messages": sum(stats.counts.values()), "rig_s": stats.rig_s,
                "wall_s": stats.wall_s, "rig_s_per_wall_s": stats.rig_s_per_wall_s,
                "bytes": stats.bytes, "bytes_per_rig_s": stats.bytes / stats.rig_s})
    if args.json:
        emit_json(doc)
        return 0
    print(f"rig: wrote {doc['messages']} messages, {stats.rig_s:.1f} s of rig "
          f"({doc['applications']} applications) to {stats.path} in {stats.wall_s:.1f} s "
          f"({stats.rig_s_per_wall_s:.0f} x real time), {stats.bytes / 1e6:.1f} MB"
          + (f"; {doc['clipped_samples']} samples clipped" if doc["clipped_samples"] else ""))
    return 0


def _summary(rig, args):
    """What every run reports: the truth, the schedule, the microphone, each application."""
    timed = rig.profile.applications
    return {"truth": args.truth, "modes": list(rig.truth.names), "schedule": rig.schedule.name,
            "seed": rig.settings.seed, "audio_rate_hz": rig.settings.audio_rate_hz,
            "oversampling": rig.pad.k, "noise_rms_pa": rig.mic.noise_rms_pa,
            "clipped_samples": rig.mic.clipped, "divergences": rig.pad.divergences,
            "applications": len(timed),
            "played": [{"index": t.application.index, "section": t.application.section,
                        "start_s": t.start_s, "end_s": t.end_s,
                        "peak_y_dot": float(rig.pad.peak_y_dot[i])} for i, t in enumerate(timed)]}


def _live(args, make_rig, wait, subs):
    from brake_squeal.cli.ros import live_rig
    def say(msg):                  # progress on stderr (stdout: the one JSON object)
        print(msg, file=sys.stderr, flush=True)
    box = {"passes": 0}

    def on_pass(rig):
        box["rig"] = rig
        box["passes"] += 1
        say(f"rig: pass {box['passes']}: {len(rig.profile.applications)} applications over "
            f"{rig.duration_s:.2f} s")

    stats = live_rig(make_rig, args.ros_args, args.loop, wait, subs, on_pass, say)
    if stats is None:
        return 0
    doc = {"published": stats.published, "passes": stats.passes, "wall_s": stats.wall_s,
           "max_lateness_s": stats.max_lateness_s, "stopped": stats.stopped}
    if "rig" in box:
        doc.update({k: v for k, v in _summary(box["rig"], args).items() if k != "played"})
    if args.json:
        emit_json(doc)
    else:
        say(f"rig: published {sum(stats.published.values())} messages in {stats.wall_s:.1f} s "
            f"({stats.passes} pass(es)); max lateness {stats.max_lateness_s * 1e3:.1f} ms")
    return 0
