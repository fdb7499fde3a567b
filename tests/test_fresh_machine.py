"""A fresh machine: clone the repository into a temporary directory and run the
README's two commands from nothing (pip's cache aside). Fails on any undeclared
dependency or manual step. Slow (~3-6 min) and needs the package registry, so it runs outside the test
network namespace: ``BRAKE_SQUEAL_TEST_HOST_NET=1 scripts/test -m slow -k fresh``.

CI itself (``.ci/run`` on a clean clone) is the same check for ``scripts/test``."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _registry_reachable():
    import socket
    try:
        socket.create_connection(("pypi.org", 443), timeout=3).close()
        return True
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("BRAKE_SQUEAL_FRESH_CHILD") == "1", reason="inside the fresh clone")
def test_readme_commands_on_a_fresh_clone(tmp_path):
    if not _registry_reachable():
        pytest.skip("needs the package registry: BRAKE_SQUEAL_TEST_HOST_NET=1 scripts/test -m slow -k fresh")
    clone = tmp_path / "fresh"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "PYTHONPATH"))}
    env["PATH"] = ":".join(p for p in env.get("PATH", "").split(":") if ".venv" not in p)
    env.pop("BRAKE_SQUEAL_TEST_HOST_NET", None)       # the clone's tests run in their own namespace
    env["BRAKE_SQUEAL_FRESH_CHILD"] = "1"
    env["ROS_DOMAIN_ID"] = "231"
    demo = subprocess.run(["scripts/demo"], cwd=clone, env=env, capture_output=True, text=True,
                          timeout=1800)
    assert demo.returncode == 0, demo.stdout[-3000:] + demo.stderr[-3000:]
    assert (clone / "out" / "fitted.yaml").exists()
    test = subprocess.run(["scripts/test", "-q", "-x", "-m", "not slow"], cwd=clone, env=env,
                          capture_output=True, text=True, timeout=1800)
    assert test.returncode == 0, test.stdout[-3000:] + test.stderr[-3000:]
