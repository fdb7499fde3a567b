"""Helpers for ROS tests: processes on a private domain over loopback-only DDS."""

import os
import signal
import subprocess
import sys
import tempfile
import threading

PY = sys.executable


def ros_env(domain):
    env = dict(os.environ)
    env.setdefault("HOME", tempfile.gettempdir())
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               FASTDDS_BUILTIN_TRANSPORTS="UDPv4")
    return env


class NodeProc:
    """The node in a subprocess (python -m brake_squeal.node ARGS), started when it logs "running"."""

    def __init__(self, domain, args):
        self.env = ros_env(domain)
        self.proc = subprocess.Popen([PY, "-m", "brake_squeal.node", *args], env=self.env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.log = []
        ready = threading.Event()

        def pump():
            for line in self.proc.stderr:
                self.log.append(line)
                if "running" in line:
                    ready.set()
            ready.set()
        threading.Thread(target=pump, daemon=True).start()
        if not ready.wait(60) or self.proc.poll() is not None:
            self.stop()
            raise RuntimeError("node did not start:\n" + "".join(self.log))

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
