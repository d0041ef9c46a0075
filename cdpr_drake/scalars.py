"""The scalar-type plumbing between the blocks and :mod:`cdpr_drake.formulas`.

A formula is one plain Python function. :func:`formula_for` gives a block the version for its
scalar type: numba's compilation for ``float`` (built once per formula, cached on disk), the
function itself for ``AutoDiffXd`` and ``Expression``. :func:`dtype_of` is the dtype of the output
arrays a formula writes into (float64, or object for the other scalar types), and
:func:`vector_reader` reads a state vector. Every choice by scalar type lives here, so the blocks
have none.
"""

import os
import sys

import numpy as np
from numba import njit

__all__ = ["compiled", "formula_for", "vector_reader", "formula_for_arrays", "dtype_of",
           "empty_like_inputs", "cache_missing", "COMPILE_NOTICE",
           "all_finite", "value_of", "float_values"]

_COMPILED = {}

#: The one line on stderr before the first compilation of the formulas in a process.
COMPILE_NOTICE = "compiling the model formulas, once, ~10 s"
_notice = {"shown": False}


def cache_missing(dispatcher) -> bool:
    """True when numba's disk cache has no index for ``dispatcher``'s function, or an index
    older than the function's source file: its first call will compile (seconds) rather than
    load. One stat per file; False when the dispatcher keeps no disk cache."""
    try:
        index = dispatcher._cache._cache_file._index_path
        source = dispatcher.py_func.__code__.co_filename
    except AttributeError:  # no disk cache, or a numba that keeps it elsewhere: say nothing
        return False
    try:
        return os.path.getmtime(index) < os.path.getmtime(source)
    except OSError:
        return True


def compiled(formula):
    """The numba compilation of ``formula`` (``njit(cache=True, error_model="numpy")``: a
    division by zero gives inf or NaN as in numpy, never an exception).

    When the disk cache of a formula is missing (:func:`cache_missing`: the first run on a
    machine, or after formulas.py changed), :data:`COMPILE_NOTICE` goes to stderr once per
    process, before the compilation starts."""
    try:
        return _COMPILED[formula]
    except KeyError:
        _COMPILED[formula] = dispatcher = njit(cache=True, error_model="numpy")(formula)
        if not _notice["shown"] and cache_missing(dispatcher):
            _notice["shown"] = True
            print(COMPILE_NOTICE, file=sys.stderr, flush=True)
        return dispatcher


def formula_for(T, formula):
    """``formula`` for the scalar type T: compiled for float, as written for the others."""
    return compiled(formula) if T is float else formula


def vector_reader(T):
    """A function BasicVector_[T] -> its values as a numpy array: in place for float (no copy),
    copied for the other scalar types (pydrake cannot reference an object array)."""
    from pydrake.systems.framework import BasicVector_

    return BasicVector_[T].get_value if T is float else BasicVector_[T].CopyToVector


def formula_for_arrays(formula, *arrays):
    """``formula`` compiled when every array is float64, else as written (AutoDiffXd or
    Expression entries): for functions that take arrays rather than a block's scalar type."""
    exact = all(np.asarray(a).dtype == np.float64 for a in arrays)
    return compiled(formula) if exact else formula


def empty_like_inputs(shape, *arrays):
    """An output array for :func:`formula_for_arrays`: float64 when every input is."""
    exact = all(np.asarray(a).dtype == np.float64 for a in arrays)
    return np.empty(shape, dtype=np.float64 if exact else object)


def dtype_of(T):
    """The numpy dtype of a formula's output arrays for scalar type T (blocks allocate with
    ``np.empty(shape, dtype_of(T))``): float64, or object for AutoDiffXd and Expression."""
    return np.float64 if T is float else object


def all_finite(values) -> bool:
    """True when every entry of ``values`` (float or AutoDiffXd) is finite."""
    return all(bool(v - v == 0.0) for v in values)


def value_of(x) -> float:
    """The float value of a float or AutoDiffXd scalar."""
    return float(x.value()) if hasattr(x, "value") else float(x)


def float_values(values) -> np.ndarray:
    """``values`` as a float64 array: the values of AutoDiffXd entries (no copy for float64)."""
    a = np.asarray(values)
    if a.dtype == np.float64:
        return a
    return np.array([value_of(v) for v in a.ravel()], dtype=np.float64).reshape(a.shape)
