"""The checks every config validator shares: is a value a finite real number, and the value
as a float or a float array, or an error that names the field, the value and what to give.

A bool is not a number here (``True`` is an int to Python, never a tension or a time).
"""

import math

import numpy as np

__all__ = ["is_finite_number", "finite_number", "finite_array"]


def is_finite_number(x) -> bool:
    """True when ``x`` is an int or a float, not a bool, and finite."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def finite_number(value, name: str, unit: str = "", *, positive: bool = False,
                  nonnegative: bool = False, error=ValueError) -> float:
    """``value`` as a finite float, else ``error`` naming ``name`` and ``value``; also
    refused: ``value <= 0`` with ``positive``, ``value < 0`` with ``nonnegative``.
    ``unit``, e.g. ``"[s]"``, ends the hint of what to give."""
    unit = f" {unit}" if unit else ""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} is {value!r}; give a number{unit}") from None
    if not math.isfinite(x):
        raise error(f"{name} is {value!r}; give a finite number{unit}")
    if positive and not x > 0.0:
        raise error(f"{name} is {x:g}; give a number > 0{unit}")
    if nonnegative and not x >= 0.0:
        raise error(f"{name} is {x:g}; give a number >= 0{unit}")
    return x


def finite_array(value, name: str, what: str, *, error=ValueError) -> np.ndarray:
    """``value`` as a float array with finite entries, else ``error`` naming ``name`` and
    ``value`` and asking for ``what`` (e.g. ``"3 coordinates [m]"``)."""
    try:
        arr = np.asarray(value, float)
    except (TypeError, ValueError):
        raise error(f"{name} is {value!r}; give {what}") from None
    if not np.all(np.isfinite(arr)):
        raise error(f"{name} has non-finite entries {arr.tolist()}; give {what}")
    return arr
