"""Fuzzing the MCAP readers of info, analyze, resimulate and replay with mutated and
truncated recordings: every case ends in a result or a clean error, within a time bound.

Default: 300 cases on a small synthetic recording; ``scripts/test -m slow`` runs
2,000 on each shipped recording in recordings/."""

import json
import subprocess
from pathlib import Path

import pytest

from bagtools import synthetic_run
from rostools import PY, ros_env

HERE = Path(__file__).resolve().parent
SHIPPED = sorted((HERE.parent / "recordings").glob("*.mcap"))


def _source(tmp_path):
    """A small node-like recording (0.3 s, 4 KiB chunks: many records to hit)."""
    f = tmp_path / "fuzz_src.mcap"
    synthetic_run(f, duration_s=0.3, chunk_size=4096)
    return f


def _run(src, cases, seed, domain):
    r = subprocess.run([PY, str(HERE / "fuzz_readers.py"), str(src), str(cases), str(seed)],
                       env=ros_env(domain), capture_output=True, text=True, timeout=3600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.ros
def test_fuzz_readers(tmp_path):
    res = _run(_source(tmp_path), 300, 7, 177)
    assert res["failures"] == []
    assert res["ok"] + res["clean_errors"] == 300


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("src", [p.name for p in SHIPPED] or ["synthetic"])
def test_fuzz_readers_2000(tmp_path, src):
    """2,000 cases on each shipped recording (``scripts/test -m slow``)."""
    path = HERE.parent / "recordings" / src if SHIPPED else _source(tmp_path)
    res = _run(path, 2000, 11, 178)
    assert res["failures"] == []
