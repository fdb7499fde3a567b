"""Fuzz driver: mutated/truncated copies of a recording through info, analyze,
resimulate and replay. Run as a script (own process, own rclpy context):

    python tests/fuzz_readers.py SOURCE.mcap CASES SEED [--no-replay]

Prints one JSON line: {"cases", "ok", "clean_errors", "failures": [...], "max_case_s"}.
A failure is an exception that is not a BrakeSquealError, or a case over the time bound.
"""

import json
import random
import signal
import sys
import tempfile
import time
from pathlib import Path

from brake_squeal.bag import report
from brake_squeal.bag.reader import Bag
from brake_squeal.errors import BrakeSquealError
from brake_squeal.bag.resimulate import resimulate

TIME_BOUND_S = 10


def mutate(data, rng):
    b = bytearray(data)
    kind = rng.randrange(5)
    if kind == 0:                                   # truncate
        b = b[: rng.randrange(len(b))]
    elif kind == 1:                                 # flip bytes
        for _ in range(rng.randrange(1, 20)):
            b[rng.randrange(len(b))] = rng.randrange(256)
    elif kind == 2:                                 # insert garbage
        i = rng.randrange(len(b))
        b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
    elif kind == 3:                                 # delete a span
        i = rng.randrange(len(b))
        del b[i:i + rng.randrange(1, 256)]
    else:                                           # corrupt a length-like field
        i = rng.randrange(max(1, len(b) - 8))
        b[i:i + 8] = rng.randrange(2**63).to_bytes(8, "little")
    return bytes(b)


class Timeout(Exception):
    pass


def main():
    src, cases, seed = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    do_replay = "--no-replay" not in sys.argv
    data = src.read_bytes()
    rng = random.Random(seed)
    node = None
    if do_replay:
        import rclpy
        rclpy.init()
        node = rclpy.create_node("fuzz_replay")
        from brake_squeal.ros.replay import replay

    def alarm(*_):
        raise Timeout()
    signal.signal(signal.SIGALRM, alarm)
    ok = clean = 0
    failures, max_s = [], 0.0
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "case.mcap"
        for case in range(cases):
            f.write_bytes(mutate(data, rng))
            t0 = time.monotonic()
            step = "info"
            signal.alarm(TIME_BOUND_S)
            try:
                Bag(f).info()
                step = "analyze"
                try:
                    report.summarize(report.load_run(f))
                except BrakeSquealError:
                    pass
                step = "resimulate"
                try:
                    resimulate(f, out=Path(d) / "out.mcap", overwrite=True)
                except BrakeSquealError:
                    pass
                if node is not None:
                    step = "replay"
                    replay(f, rate=1e6, node=node)
                ok += 1
            except BrakeSquealError:
                clean += 1
            except Timeout:
                failures.append({"case": case, "step": step, "error": f"over {TIME_BOUND_S} s"})
            except Exception as exc:  # noqa: BLE001 - this is what the fuzzer looks for
                failures.append({"case": case, "step": step, "error": f"{type(exc).__name__}: {exc}"[:300]})
                (Path(d).parent / f"fuzz_fail_{seed}_{case}.mcap").write_bytes(f.read_bytes())
            finally:
                signal.alarm(0)
            max_s = max(max_s, time.monotonic() - t0)
    print(json.dumps({"cases": cases, "ok": ok, "clean_errors": clean, "failures": failures,
                      "max_case_s": max_s}))


if __name__ == "__main__":
    main()
