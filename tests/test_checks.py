"""The shared validators: what counts as a finite number, and the errors they raise."""

import math

import numpy as np
import pytest

from cdpr_drake.model.checks import finite_array, finite_number, is_finite_number


@pytest.mark.parametrize("value", [0, -3, 2.5, 1e300])
def test_finite_numbers_pass(value):
    assert is_finite_number(value)
    assert finite_number(value, "x") == float(value)


@pytest.mark.parametrize("value", [True, False, math.nan, math.inf, -math.inf, "1", None, [1.0]])
def test_bools_strings_and_non_finite_values_are_not_numbers(value):
    assert not is_finite_number(value)


@pytest.mark.parametrize("value, match", [
    ("abc", r"period is 'abc'; give a number \[s\]"),
    (math.nan, r"period is nan; give a finite number \[s\]"),
    (math.inf, r"period is inf; give a finite number \[s\]"),
])
def test_finite_number_names_the_field_the_value_and_the_unit(value, match):
    with pytest.raises(ValueError, match=match):
        finite_number(value, "period", "[s]")


def test_finite_number_signs_and_error_type():
    class ConfigError(ValueError):
        pass

    with pytest.raises(ConfigError, match="area is 0; give a number > 0"):
        finite_number(0.0, "area", positive=True, error=ConfigError)
    with pytest.raises(ConfigError, match="cd0 is -0.1; give a number >= 0"):
        finite_number(-0.1, "cd0", nonnegative=True, error=ConfigError)
    assert finite_number(0.0, "cd0", nonnegative=True) == 0.0


def test_finite_array():
    np.testing.assert_array_equal(finite_array([1, 2, 3], "p", "3 coordinates [m]"), [1., 2., 3.])
    with pytest.raises(ValueError, match=r"p has non-finite entries \[1.0, nan\]; give 2"):
        finite_array([1.0, math.nan], "p", "2 numbers")
    with pytest.raises(ValueError, match="p is 'x'; give 2 numbers"):
        finite_array("x", "p", "2 numbers")
