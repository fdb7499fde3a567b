"""Fuzzing the MCAP readers of info, analyze, resimulate and replay with mutated and
truncated recordings: every case ends in a result or a clean error, within a time bound.

Default: 300 cases; ``scripts/test -m slow`` runs 2,000 per source."""

import json
import subprocess
from pathlib import Path

import pytest

from bagtools import synthetic_run
from rostools import PY, ros_env

HERE = Path(__file__).resolve().parent
SHIPPED = sorted((HERE.parent / "recordings").glob("*.mcap"))


def _source(tmp_path):
    if SHIPPED:
        small = min(SHIPPED, key=lambda p: p.stat().st_size)
        if small.stat().st_size < 300_000:
            return small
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
@pytest.mark.parametrize("seed", [11, 12])
def test_fuzz_readers_2000(tmp_path, seed):
    res = _run(_source(tmp_path), 2000, seed, 178)
    assert res["failures"] == []
