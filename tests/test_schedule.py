"""Schedules (brake_squeal.schedule), the YAML reader (params.yaml_load) and the temperature
table (brake_squeal.temperature): expansion, numbers as users write them, every bad input."""

import math

import pytest
import yaml

from brake_squeal import params as P
from brake_squeal.bank import Bank
from brake_squeal.errors import ParameterError, ParameterFileError
from brake_squeal.params import ModelParams, load_params, load_temperature_table, yaml_load
from brake_squeal.schedule import (MAX_APPLICATIONS, SCHEDULES_DIR, Application, load_schedule,
                                   parse_schedule)
from brake_squeal.temperature import TemperatureTable, table_from_values

DRAG = {"name": "d", "kind": "drag", "speed": [1.0, 2.0], "pressure": [1e6, 2e6], "duration": 1.0}


# --------------------------------------------------------------------------- yaml_load
@pytest.mark.parametrize("text, value", [
    ("1e6", 1e6), ("1.0e6", 1e6), ("2.30e9", 2.3e9), ("-1.5E-3", -1.5e-3), ("+2E+3", 2e3),
    (".5", 0.5), ("-.5e2", -50.0), ("2.3658e+09", 2.3658e9), ("1_000.5", 1000.5), ("0.0018", 0.0018),
])
def test_yaml_load_reads_numbers_as_users_write_them(text, value):
    v = yaml_load(f"x: {text}")["x"]
    assert isinstance(v, float) and v == value


def test_yaml_load_keeps_ints_strings_and_the_safe_loader():
    d = yaml_load("a: 10\nb: abc\nc: '1e6'\nd: [1, 2.5e3]\ne: .inf\nf: true\ng: 1e6x")
    assert d == {"a": 10, "b": "abc", "c": "1e6", "d": [1, 2500.0], "e": math.inf, "f": True,
                 "g": "1e6x"}
    assert isinstance(d["a"], int)
    assert yaml.safe_load("x: 1e6")["x"] == "1e6"      # PyYAML's own resolver is untouched


def test_yaml_load_malformed_names_the_line():
    with pytest.raises(ParameterFileError, match=r"malformed YAML in here at line 3"):
        yaml_load("a: 1\nb: [1, 2\nc: 3\n", "here")


def test_param_files_read_yaml11_floats_as_numbers(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("brake_squeal_node:\n  ros__parameters:\n    k1: 2.30e9\n    k2: 2.0e9\n"
                 "    F_brake: 1e2\n    c1: 5E-1\n")
    p = load_params(f)
    assert (p.k1, p.k2, p.F_brake, p.c1) == (2.3e9, 2.0e9, 100.0, 0.5)
    assert P.read_ros_parameters(f)["k1"] == 2.3e9


def test_param_file_non_number_is_named(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("brake_squeal_node:\n  ros__parameters:\n    k1: 2.30e9x\n")
    with pytest.raises(ParameterError, match="k1"):
        load_params(f)


# --------------------------------------------------------------------------- schedules
def test_shipped_schedule_is_j2521_style_and_about_2000_applications():
    s = load_schedule("j2521")
    assert s.name == "j2521_style" and 1500 <= len(s) <= 2500
    assert (SCHEDULES_DIR / "j2521_style.yaml").is_file()
    text = (SCHEDULES_DIR / "j2521_style.yaml").read_text()
    assert "NOT the standard's licensed table" in text and "STRUCTURE of\n# SAE J2521" in text
    kinds = {a.kind for a in s}
    assert kinds == {"drag", "decel"}
    assert any(a.speed_from < 0 for a in s) and any(a.speed_from > 0 for a in s)
    assert len({a.temperature for a in s}) >= 6
    assert [a.index for a in s] == list(range(len(s)))
    assert 2.0 <= s.simulated_s / len(s) <= 4.0          # drags of a few s, stops of 4-6 s
    assert load_schedule(SCHEDULES_DIR / "j2521_style.yaml").applications == s.applications


def test_expansion_order_repeat_and_indices():
    s = parse_schedule({"sections": [
        {**DRAG, "temperature": [50, 100], "repeat": 2},
        {"name": "s", "kind": "decel", "speed_from": [5.0, 3.0], "speed_to": 0.0,
         "pressure": 1e6, "duration": 3.0},
    ]}, "t")
    assert len(s) == 2 * 2 * 2 * 2 + 2 and s.sections == ("d", "s")
    first = s.applications[:4]
    assert [(a.temperature, a.speed_from, a.pressure) for a in first] == [
        (50, 1.0, 1e6), (50, 1.0, 2e6), (50, 2.0, 1e6), (50, 2.0, 2e6)]
    assert s.applications[8].temperature == 50 and s.applications[8].speed_from == 1.0  # repeat 2
    d = s.applications[16]
    assert isinstance(d, Application)
    assert (d.section, d.index, d.kind, d.speed_from, d.speed_to, d.pressure, d.duration) == (
        "s", 16, "decel", 5.0, 0.0, 1e6, 3.0)
    assert math.isnan(d.temperature) and not d.has_temperature
    assert d.speed_at(1.5) == 2.5 and d.speed_at(10.0) == 0.0
    assert s.applications[0].speed_to == s.applications[0].speed_from


def test_schedule_file_with_yaml11_floats(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("name: mine\nsections:\n  - name: a\n    kind: drag\n    speed: [1e0, 2.5E0]\n"
                 "    pressure: [1.0e6, 2.30e6, 5e5]\n    temperature: 1.5e2\n    duration: 2e-1\n")
    s = load_schedule(f)
    assert s.name == "mine" and len(s) == 6
    assert {a.pressure for a in s} == {1e6, 2.3e6, 5e5} and s.applications[0].duration == 0.2
    assert s.applications[0].temperature == 150.0


def _bad(tmp_path, text):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    return f


def _sec(**kw):
    sec = dict(DRAG)
    sec.update(kw)
    return {k: v for k, v in sec.items() if v is not None}


@pytest.mark.parametrize("section, match", [
    (_sec(kind="ramp"), r"section 'd': kind: unknown section kind 'ramp'"),
    (_sec(speed=[]), r"section 'd': speed: is an empty list"),
    (_sec(pressure="abc"), r"section 'd': pressure: must be a number, got 'abc'"),
    (_sec(pressure=[1e6, "1e6x"]), r"section 'd': pressure: must be a number, got '1e6x'"),
    (_sec(speed=[1.0, float("inf")]), r"section 'd': speed: must be finite"),
    (_sec(speed=[float("nan")]), r"section 'd': speed: must be finite"),
    (_sec(speed=[1000.0]), r"section 'd': speed: 1000 is out of range"),
    (_sec(pressure=[-1.0]), r"section 'd': pressure: -1 is out of range"),
    (_sec(temperature=[-500]), r"section 'd': temperature: -500 is out of range"),
    (_sec(duration=0.0), r"section 'd': duration: 0 is out of range"),
    (_sec(duration=[1.0, 2.0]), r"section 'd': duration: must be one number"),
    (_sec(repeat=0), r"section 'd': repeat: must be a whole number"),
    (_sec(repeat=1.5), r"section 'd': repeat: must be a whole number"),
    (_sec(sped=[1.0]), r"section 'd': sped: unknown key for a drag section"),
    (_sec(speed=None), r"section 'd': speed: missing"),
    (_sec(name=""), r"section 1: name: must be a non-empty string"),
    ({"name": "r", "kind": "decel", "speed_from": 5.0, "speed_to": -1.0, "pressure": 1e6,
      "duration": 1.0}, r"section 'r': speed_to: -1 m/s has the other sign"),
    ({"name": "r", "kind": "decel", "speed": 5.0, "speed_to": 0.0, "pressure": 1e6,
      "duration": 1.0}, r"section 'r': speed: unknown key for a decel section"),
])
def test_bad_section_is_one_error_naming_section_and_key(section, match):
    with pytest.raises(ParameterError, match=match):
        parse_schedule({"sections": [section]}, "t")


def test_duplicate_names_and_too_many_applications():
    with pytest.raises(ParameterError, match=r"section 'd': name: is used by an earlier section"):
        parse_schedule({"sections": [DRAG, DRAG]}, "t")
    big = _sec(speed=list(range(1, 11)), pressure=[float(p) for p in range(1, 101)],
               repeat=MAX_APPLICATIONS // 1000 + 1)
    with pytest.raises(ParameterError, match=r"section 'd': repeat: the schedule reaches "
                                             r"1001000 applications here, more than 1000000"):
        parse_schedule({"sections": [big]}, "t")
    with pytest.raises(ParameterError, match=r"t: sections: must be a non-empty list"):
        parse_schedule({"sections": []}, "t")
    with pytest.raises(ParameterError, match=r"t: unknown top-level key 'section'"):
        parse_schedule({"section": [DRAG]}, "t")


@pytest.mark.parametrize("text, match", [
    ("sections:\n  - name: x\n    kind: sweep\n", r"bad.yaml: section 'x': kind: unknown section kind 'sweep'"),
    ("sections:\n  - name: x\n    kind: drag\n    speed: []\n    pressure: 1e6\n    duration: 1\n",
     r"section 'x': speed: is an empty list"),
    ("sections:\n  - name: x\n    kind: drag\n    speed: 1\n    pressure: fast\n    duration: 1\n",
     r"section 'x': pressure: must be a number, got 'fast'"),
    ("sections:\n  - name: x\n    kind: drag\n    speed: .nan\n    pressure: 1e6\n    duration: 1\n",
     r"section 'x': speed: must be finite"),
    ("sections:\n  - name: x\n    kind: drag\n    speed: 1\n    pressure: 1e6\n    duration: 1\n"
     "    repeat: 2000000\n", r"section 'x': repeat: must be a whole number in \[1, 1000000\]"),
    ("sections:\n  - name: x\n    kind: drag\n    speed: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n"
     "    pressure: 1e6\n    duration: 1\n    repeat: 100001\n",
     r"section 'x': repeat: the schedule reaches 1000010 applications"),
    ("", r"bad.yaml: the schedule is empty"),
    ("sections: [\n", r"malformed YAML in .*bad.yaml at line 2"),
])
def test_cli_bad_schedule_is_one_line_exit_2(cli, tmp_path, text, match):
    import re
    code, out, err = cli("matrix", "--schedule", str(_bad(tmp_path, text)), "--json")
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and re.search(match, err), err


def test_cli_missing_schedule_and_unknown_name(cli):
    code, _, err = cli("matrix", "--schedule", "/no/such/schedule.yaml")
    assert code == 2 and err.strip() == ("brake-squeal matrix: error: schedule file not found: "
                                         "/no/such/schedule.yaml")
    code, _, err = cli("matrix", "--schedule", "j2522")
    assert code == 2 and "unknown schedule 'j2522'" in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------- temperature table
def test_table_interpolates_linearly_and_holds_the_ends():
    t = TemperatureTable((50.0, 150.0, 300.0), (0.40, 0.50, 0.44))
    assert t.mu_s_at(50.0, 0.9) == 0.40 and t.mu_s_at(100.0, 0.9) == pytest.approx(0.45)
    assert t.mu_s_at(225.0, 0.9) == pytest.approx(0.47)
    assert t.mu_s_at(-20.0, 0.9) == 0.40 and t.mu_s_at(900.0, 0.9) == 0.44   # ends held
    assert t.mu_s_at(math.nan, 0.9) == 0.9                                   # no temperature
    flat = TemperatureTable()
    assert flat.flat and flat.mu_s_at(100.0, 0.4625) == 0.4625
    one = TemperatureTable((20.0,), (0.5,))
    assert one.mu_s_at(-5.0, 0.1) == 0.5 == one.mu_s_at(500.0, 0.1)


def test_table_bank_at_replaces_mu_s_only():
    bank = Bank.of(ModelParams())
    t = TemperatureTable((0.0, 100.0), (0.40, 0.50))
    b = t.bank_at(bank, 50.0)
    assert b.shared.mu_s == pytest.approx(0.45) and b.shared.k1 == bank.shared.k1
    assert t.bank_at(bank, math.nan) is bank and TemperatureTable().bank_at(bank, 80.0) is bank


@pytest.mark.parametrize("values, match", [
    ({"mu_s_temperature_c": [50, 100], "mu_s_table": [0.4]}, r"mu_s_table has 1 values for 2"),
    ({"mu_s_temperature_c": [100, 50], "mu_s_table": [0.4, 0.5]}, r"mu_s_temperature_c must increase strictly"),
    ({"mu_s_temperature_c": [50, 50], "mu_s_table": [0.4, 0.5]}, r"mu_s_temperature_c must increase strictly"),
    ({"mu_s_temperature_c": [50, 100], "mu_s_table": [0.4, -0.1]}, r"mu_s_table\[1\] must be >= 0"),
    ({"mu_s_temperature_c": [50, float("inf")], "mu_s_table": [0.4, 0.5]}, r"mu_s_temperature_c\[1\] .*must be finite"),
    ({"mu_s_temperature_c": [50, 100], "mu_s_table": [0.4, "hot"]}, r"mu_s_table\[1\] must be a number, got 'hot'"),
    ({"mu_s_temperature_c": [-400, 100], "mu_s_table": [0.4, 0.5]}, r"mu_s_temperature_c\[0\] must be in"),
    ({"mu_s_temperature_c": 50, "mu_s_table": [0.4]}, r"mu_s_temperature_c in F must be a list"),
    ({"mu_s_temperature_c": [50]}, r"mu_s_temperature_c in F needs mu_s_table"),
])
def test_table_errors_name_the_key(values, match):
    with pytest.raises(ParameterError, match=match):
        table_from_values(values, " in F")


def test_table_in_a_parameter_file(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text("brake_squeal_node:\n  ros__parameters:\n    mu_s: 0.4625\n"
                 "    mu_s_temperature_c: [50.0, 3.0e2]\n    mu_s_table: [0.4625, 4.0e-1]\n")
    assert load_params(f).mu_s == 0.4625                 # the scalar is unchanged
    t = load_temperature_table(f)
    assert t.temperatures_c == (50.0, 300.0) and t.mu_s == (0.4625, 0.4)
    assert table_from_values({"mu_s_temperature_c": [], "mu_s_table": []}).flat
    assert load_temperature_table().flat                 # the shipped files: flat
    f.write_text("brake_squeal_node:\n  ros__parameters:\n    mu_s_temperature_c: [50.0, 30.0]\n"
                 "    mu_s_table: [0.4, 0.5]\n")
    with pytest.raises(ParameterError, match=r"mu_s_temperature_c must increase strictly.* in "):
        load_params(f)
