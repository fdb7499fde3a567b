"""Bench profiles (pure core)."""

import numpy as np
import pytest

from brake_squeal.errors import ParameterError, ParameterFileError
from brake_squeal.sim.profiles import BUILTIN_PROFILES, get_profile, load_profile_file, profile_names


def test_builtins():
    assert profile_names() == ["decel", "dwell", "steps", "sweep"]
    d = get_profile("decel")
    assert d.sample(0.0) == (5.0, 1e6)
    assert d.speed(5.0) == pytest.approx(2.5) and d.speed(10.0) == 0.0 and d.speed(10.5) == 0.0
    assert d.duration == 11.0
    assert np.allclose(d.speed(np.array([0.0, 2.0, 20.0])), [5.0, 4.0, 0.0])
    assert get_profile("dwell").sample(7.0) == (2.5, 1e6)
    s = get_profile("sweep")
    assert s.speed(3.0) == 3.5 and s.pressure(0.0) == 0.0 and s.pressure(10.0) == pytest.approx(2e6)
    st = get_profile("steps")
    assert [st.speed(t) for t in (0.1, 0.6, 1.1, 1.6)] == [2.5, 3.5, 2.5, 3.5]
    assert d.wheel_speed(0.0, 0.1) == pytest.approx(50.0)
    with pytest.raises(ParameterError, match="pad_radius"):
        d.wheel_speed(0.0, 0.0)


def test_unknown_name():
    with pytest.raises(ParameterError, match="unknown profile"):
        get_profile("fast")


def test_csv_file(tmp_path):
    f = tmp_path / "run.csv"
    f.write_text("# bench run\ntime,speed,pressure\n0,4,0\n1,2,1e6\n3,2,2e6\n")
    p = get_profile(str(f))
    assert p.name == "run" and p.duration == 3.0
    assert p.speed(0.5) == pytest.approx(3.0) and p.pressure(2.0) == pytest.approx(1.5e6)
    assert p.speed(10.0) == 2.0   # held after the end


def test_yaml_columns_and_rows_and_wheel_speed(tmp_path):
    f = tmp_path / "a.yaml"
    f.write_text("time: [0, 2]\nwheel_speed: [30, 10]\npressure: [1.0e6, 1.0e6]\n")
    p = load_profile_file(f, pad_radius=0.1)
    assert p.speed(0.0) == pytest.approx(3.0) and p.speed(1.0) == pytest.approx(2.0)
    g = tmp_path / "b.yml"
    g.write_text("profile:\n  - {time: 0, speed: 5, pressure: 1.0e6}\n  - {time: 1, speed: 0, pressure: 0}\n")
    q = get_profile(str(g))
    assert q.sample(0.5) == (pytest.approx(2.5), pytest.approx(5e5))


@pytest.mark.parametrize("name, text, word", [
    ("x.csv", "time,speed\n0,1\n", "pressure"),
    ("x.csv", "time,pressure\n0,1\n", "speed"),
    ("x.csv", "time,speed,pressure\n0,1,0\n0,2,0\n", "increase"),
    ("x.csv", "time,speed,pressure\n0,1,-5\n", "pressure must be"),
    ("x.csv", "time,speed,pressure\n0,abc,0\n", "non-numeric"),
    ("x.csv", "time,speed,pressure\n0,nan,0\n", "non-finite"),
    ("x.csv", "", "empty"),
    ("x.yaml", "time: [0, 1\n", "malformed"),
    ("x.yaml", "42\n", "expected"),
    ("x.txt", "time,speed,pressure\n", "must end in"),
])
def test_bad_files(tmp_path, name, text, word):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(ParameterFileError, match=word):
        load_profile_file(f)


def test_missing_file(tmp_path):
    with pytest.raises(ParameterFileError, match="not found"):
        get_profile(str(tmp_path / "nope.csv"))


def test_builtins_are_finite():
    t = np.linspace(0, 12, 1201)
    for p in BUILTIN_PROFILES.values():
        assert np.all(np.isfinite(p.speed(t))) and np.all(p.pressure(t) >= 0)
