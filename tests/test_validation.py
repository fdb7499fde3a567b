"""The shared validators and the one parameter-spec format (ParamSpec)."""

import math
from dataclasses import dataclass
from pathlib import Path

import pytest

from brake_squeal.errors import ParameterError, ParameterFileError
from brake_squeal.validation import (ParamSpec, Specified, check_finite, check_nonnegative,
                                     check_positive, check_range, file_number, parse_float,
                                     read_text_file, spec_field, specs_of)


def test_validators_return_floats_and_name_the_argument():
    assert parse_float("x", "2.5") == 2.5 and check_finite("x", 3) == 3.0
    assert check_positive("dt", 1e-6) == 1e-6 and check_nonnegative("t", 0) == 0.0
    assert check_range("mu", 0.5, 0.0, 1.0) == 0.5
    for call, message in [
        (lambda: parse_float("x", True), "x must be a number, got True"),
        (lambda: parse_float("x", "abc"), "x must be a number, got 'abc'"),
        (lambda: check_finite("x", math.nan), "x must be finite, got nan"),
        (lambda: check_positive("dt", 0.0), "dt must be > 0, got 0.0"),
        (lambda: check_nonnegative("t", -1), "t must be >= 0, got -1.0"),
        (lambda: check_range("mu", 0.0, 0.0, 1.0, low_open=True), "mu must be > 0, got 0.0"),
        (lambda: check_range("mu", 1.5, 0.0, 1.0), "mu must be <= 1, got 1.5"),
        (lambda: check_range("mu", 1.0, None, 1.0, high_open=True), "mu must be < 1, got 1.0"),
    ]:
        with pytest.raises(ParameterError) as exc:
            call()
        assert str(exc.value) == message


def test_file_number_names_where_the_value_stood():
    assert file_number("s.yaml: pressure", "1e6") == 1e6
    with pytest.raises(ParameterError, match=r"^s\.yaml: pressure: must be a number, got 'x'$"):
        file_number("s.yaml: pressure", "x")
    with pytest.raises(ParameterError, match=r"^s\.yaml: pressure: must be finite, got inf$"):
        file_number("s.yaml: pressure", math.inf)


def test_param_spec_validates_parses_and_formats_each_type():
    d = ParamSpec("k", 1.0, "N/m", low=0.0, low_open=True)
    assert d.validate(2) == 2.0 and d.parse("3.5") == 3.5 and d.constraint_text() == "> 0"
    with pytest.raises(ParameterError, match="k must be > 0"):
        d.validate(0.0)
    s = ParamSpec("law", "paper", choices=("paper", "signed"), type="string")
    assert s.parse("signed") == "signed" and s.constraint_text() == "one of: paper, signed"
    with pytest.raises(ParameterError, match="law must be one of paper, signed, got 'x'"):
        s.validate("x")
    b = ParamSpec("lock", False, type="bool")
    assert b.parse("TRUE") is True and b.parse("0") is False
    assert b.format(True) == "true" and b.parse(b.format(False)) is False
    with pytest.raises(ParameterError, match="lock must be true or false"):
        b.parse("yes")
    a = ParamSpec("modes", (), type="string_array")
    assert a.parse(" low, m7nd ,") == ("low", "m7nd") and a.parse("") == ()
    assert a.format(("low", "m7nd")) == "low,m7nd" and a.coerce(("x",)) == ["x"]
    with pytest.raises(ParameterError, match="modes must be a list of strings"):
        a.validate("low")
    assert d.coerce(3) == 3.0 and isinstance(d.coerce(3), float) and d.coerce(True) is True


@dataclass(frozen=True)
class _Settings(Specified):
    _KIND = "setting"
    rate: float = spec_field("rate", 50, "Hz", "how often", low=0.0, low_open=True)
    name: str = spec_field("name", "a", choices=("a", "b"))
    on: bool = spec_field("on", True)


def test_spec_field_dataclasses_validate_replace_and_list_their_specs():
    s = _Settings()
    assert s.to_dict() == {"rate": 50.0, "name": "a", "on": True}
    specs = specs_of(_Settings)
    assert [sp.type for sp in specs.values()] == ["double", "string", "bool"]
    assert specs["rate"].unit == "Hz" and specs["rate"].constraint_text() == "> 0"
    assert s.replace(rate=10).rate == 10.0
    with pytest.raises(ParameterError, match="unknown setting"):
        s.replace(speed=1.0)
    with pytest.raises(ParameterError, match="rate must be > 0"):
        _Settings(rate=0.0)


def test_read_text_file_names_what_is_missing(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("a: 1\n")
    assert read_text_file(p, "schedule") == "a: 1\n"
    with pytest.raises(ParameterFileError, match="schedule file not found: .*nope.yaml"):
        read_text_file(Path(tmp_path / "nope.yaml"), "schedule")
    with pytest.raises(ParameterFileError, match="cannot read schedule file"):
        read_text_file(tmp_path, "schedule")           # a directory
