"""mu_s by temperature: the table's interpolation, its validation and the bank at a temperature."""

import math

import pytest

from brake_squeal.bank import Bank
from brake_squeal.errors import ParameterError
from brake_squeal.params import ModelParams
from brake_squeal.temperature import TEMPERATURE_KEYS, TemperatureTable, table_from_values

TABLE = TemperatureTable((50.0, 150.0, 300.0), (0.42, 0.4625, 0.50))


def test_linear_between_points_and_end_values_held_outside():
    assert TABLE.mu_s_at(100.0, 9.9) == pytest.approx(0.44125, abs=1e-15)    # halfway 50..150
    assert TABLE.mu_s_at(225.0, 9.9) == pytest.approx(0.48125, abs=1e-15)
    assert TABLE.mu_s_at(150.0, 9.9) == 0.4625                               # a point exactly
    assert TABLE.mu_s_at(-20.0, 9.9) == 0.42 and TABLE.mu_s_at(900.0, 9.9) == 0.50


def test_flat_table_and_missing_temperature_give_the_scalar():
    flat = TemperatureTable()
    assert flat.flat and not TABLE.flat
    assert flat.mu_s_at(120.0, 0.6) == 0.6
    assert TABLE.mu_s_at(math.nan, 0.6) == 0.6 and TABLE.mu_s_at(None, 0.6) == 0.6


def test_bank_at_replaces_mu_s_only_when_it_changes():
    bank = Bank.of(ModelParams())
    warm = TABLE.bank_at(bank, 300.0)
    assert warm.shared.mu_s == 0.50
    assert warm.modes[0].k1 == bank.modes[0].k1 and warm.shared.mu_k == bank.shared.mu_k
    assert TABLE.bank_at(bank, math.nan) is bank
    same = TemperatureTable((0.0,), (bank.shared.mu_s,))
    assert same.bank_at(bank, 80.0) is bank


@pytest.mark.parametrize("temps, mus, message", [
    ((50.0, 40.0), (0.4, 0.4), "must increase strictly"),
    ((50.0,), (0.4, 0.5), "same length needed"),
    ((50.0,), (-0.1,), "mu_s_table[0] must be >= 0"),
    ((3000.0,), (0.4,), "mu_s_temperature_c[0] must be in"),
    ((math.inf,), (0.4,), "must be finite"),
    (("hot",), (0.4,), "must be a number"),
    ("50", (0.4,), "must be a list of numbers"),
])
def test_invalid_tables_name_the_key(temps, mus, message):
    with pytest.raises(ParameterError, match="mu_s_"):
        TemperatureTable(temps, mus)
    with pytest.raises(ParameterError) as exc:
        TemperatureTable(temps, mus)
    assert message in str(exc.value)


def test_table_from_values_round_trips_and_needs_both_names():
    values = TABLE.to_values()
    assert set(values) == set(TEMPERATURE_KEYS)
    assert table_from_values({**values, "k1": 2e9}) == TABLE
    assert table_from_values({"k1": 2e9}).flat
    assert table_from_values({"mu_s_table": []}).flat          # an empty half is no table
    with pytest.raises(ParameterError, match=r"mu_s_table in f\.yaml needs mu_s_temperature_c"):
        table_from_values({"mu_s_table": [0.4]}, " in f.yaml")
