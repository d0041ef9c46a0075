"""The checks every config validator shares: is a value a finite real number, and the value
as a float or a float array, or an error that names the field, the value and what to give.

A bool is not a number here (``True`` is an int to Python, never a tension or a time).
"""

import math

import numpy as np

__all__ = ["is_finite_number", "finite_number", "finite_array", "real_values"]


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


def real_values(value, name: str, what: str) -> np.ndarray:
    """``value`` as a float array, refusing what ``np.asarray(..., float)`` would take silently
    or reject obscurely: booleans, complex numbers, strings and ragged lists. The message names
    ``name`` and says to pass ``what``. AutoDiffXd (object) arrays are returned as they are."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        raise ValueError(f"{name} is {value!r}, not an array of numbers; pass {what}") from None
    if arr.dtype == object:
        items = arr.ravel()
        if any(hasattr(v, "derivatives") for v in items):  # AutoDiffXd: the caller's to check
            return arr
        bad = [v for v in items if isinstance(v, (bool, np.bool_)) or not isinstance(
            v, (int, float, np.integer, np.floating))]
        if bad:
            raise ValueError(f"{name} holds {bad[0]!r}, not a number; pass {what} as real "
                             f"numbers")
        arr = arr.astype(float)
    if arr.dtype.kind not in "iuf":
        kind = {"b": "booleans", "c": "complex numbers", "U": "text", "S": "bytes"}.get(
            arr.dtype.kind, f"{arr.dtype} values")
        raise ValueError(f"{name}: {kind} given ({np.asarray(value).ravel()[:6].tolist()}); "
                         f"pass {what} as real numbers")
    return arr.astype(float)
