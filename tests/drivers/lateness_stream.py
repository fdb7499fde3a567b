"""Wake-up lateness stream for ``rostools.LatenessProbe`` (no ROS).

Command line::

    python tests/drivers/lateness_stream.py [INTERVAL]

Runs :func:`brake_squeal.ros.bench_programs.wakeup_probe.run` (sleeps INTERVAL s, default 0.002,
again and again) until stdout closes, writing one binary record per wake-up: two
little-endian doubles, ``time.monotonic()`` at the wake-up and its lateness [s]. Records are
flushed every 20 ms or so (the reader wants them soon, but not 500 writes a second). A
separate process, so that what it measures is the machine, not the test process's GIL;
``rostools`` pins one to each CPU.
"""

import importlib.util
import struct
import sys
from pathlib import Path

REC = struct.Struct("<dd")


def _probe_module():
    """brake_squeal/ros/bench_programs/wakeup_probe.py loaded by file: without the package, whose
    ``__init__`` imports numpy and the model (0.8 s and tens of MB per probe process)."""
    pkg = importlib.util.find_spec("brake_squeal")          # finds it, does not import it
    path = Path(pkg.origin).parent / "ros" / "bench_programs" / "wakeup_probe.py"
    spec = importlib.util.spec_from_file_location("wakeup_probe", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main():
    interval = float(sys.argv[1]) if len(sys.argv) > 1 else 0.002
    out = sys.stdout.buffer
    buf = bytearray()
    last_flush = [0.0]

    def record(t, late):
        buf.extend(REC.pack(t, late))
        if t - last_flush[0] >= 0.02:
            out.write(buf)
            out.flush()
            buf.clear()
            last_flush[0] = t
    try:
        _probe_module().run(None, interval, record)
    except (BrokenPipeError, KeyboardInterrupt):
        pass


if __name__ == "__main__":
    main()
