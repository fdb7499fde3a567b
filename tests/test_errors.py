"""The exception tree: every package error is a BrakeSquealError and the matching built-in."""

import pytest

from brake_squeal import errors
from brake_squeal.errors import (BrakeSquealError, ClusterError, ConvergenceError, DivergenceError,
                                 ParameterError, ParameterFileError)


@pytest.mark.parametrize("cls, builtin", [
    (ParameterError, ValueError),
    (ParameterFileError, OSError),
    (ClusterError, ConnectionError),
    (ConvergenceError, RuntimeError),
    (DivergenceError, FloatingPointError),
])
def test_each_error_is_caught_as_the_package_error_and_as_its_builtin(cls, builtin):
    for catch in (BrakeSquealError, builtin, cls):
        with pytest.raises(catch, match="what went wrong"):
            raise cls("what went wrong")


def test_the_tree_is_exactly_what_the_module_exports():
    exported = {getattr(errors, n) for n in errors.__all__}
    assert exported == {BrakeSquealError, ParameterError, ParameterFileError, ClusterError,
                        ConvergenceError, DivergenceError}
    assert all(issubclass(c, BrakeSquealError) for c in exported)


def test_divergence_error_carries_the_partial_result():
    partial = object()
    exc = DivergenceError("state became non-finite", result=partial)
    assert exc.result is partial and str(exc) == "state became non-finite"
    assert DivergenceError("no result").result is None
