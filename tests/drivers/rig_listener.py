"""Listener of tests/test_rig.py: what ``brake-squeal rig --live`` publishes, over DDS.

Command line::

    python tests/drivers/rig_listener.py CFG_JSON

CFG_JSON: ``{"duration": s, "chunks": n}``: subscribes to the rig's topics with the
table's QoS (the AudioInfo latched), logs "listening" on stderr once subscribed and "live"
when a chunk, a pressure and an AudioInfo have arrived; stops after ``duration`` s or once
``chunks`` chunks have come. Prints ``{"info": [{channels, sample_rate, sample_format,
bitrate, coding_format}], "chunks": [[stamp_ns, n_bytes]], "pressure": [[stamp_ns, Pa]],
"wheel": n, "temperature": n}``.
"""

import json
import sys
import time

from audio_common_msgs.msg import AudioDataStamped, AudioInfo
from sensor_msgs.msg import FluidPressure, JointState, Temperature

from brake_squeal.ros.util import to_qos_profile
from brake_squeal.sim.topics import TOPICS

import common


def main():
    cfg = json.loads(sys.argv[1])
    node = common.start("rig_listener")
    types = {"microphone": AudioDataStamped, "audio_info": AudioInfo, "pressure": FluidPressure,
             "wheel": JointState, "temperature": Temperature}
    specs = [(k, typ, TOPICS[k].name, to_qos_profile(TOPICS[k].qos)) for k, typ in types.items()]
    inbox = common.Inbox(node, specs)
    out = dict(info=[], chunks=[], pressure=[], wheel=0, temperature=0)
    print("listening", file=sys.stderr, flush=True)
    t_end = time.monotonic() + cfg["duration"]
    live = False
    while time.monotonic() < t_end and len(out["chunks"]) < cfg.get("chunks", 10**9):
        got = False
        for key, m in inbox.take():
            got = True
            if key == "microphone":
                out["chunks"].append([common.stamp_ns(m), len(m.audio.data)])
            elif key == "audio_info":
                out["info"].append(dict(channels=int(m.channels), sample_rate=int(m.sample_rate),
                                        sample_format=m.sample_format, bitrate=int(m.bitrate),
                                        coding_format=m.coding_format))
            elif key == "pressure":
                out["pressure"].append([common.stamp_ns(m), m.fluid_pressure])
            else:
                out[key] += 1
        if not live and out["chunks"] and out["pressure"] and out["info"]:
            live = True
            print("live", file=sys.stderr, flush=True)
        if not got:
            time.sleep(0.002)
    common.finish(node, out)


if __name__ == "__main__":
    main()
