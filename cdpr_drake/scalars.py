"""The scalar-type plumbing between the blocks and :mod:`cdpr_drake.formulas`.

A formula is one plain Python function. :func:`formula_for` gives a block the version for its
scalar type: numba's compilation for ``float`` (built once per formula, cached on disk), the
function itself for ``AutoDiffXd`` and ``Expression``. :func:`dtype_of` is the dtype of the output
arrays a formula writes into (float64, or object for the other scalar types), and
:func:`vector_reader` reads a state vector. Every choice by scalar type lives here, so the blocks
have none.

numba keeps its compilations in a cache directory (``NUMBA_CACHE_DIR``, else the package's
``__pycache__``, else the user's cache folder). When none of them is writable (a read-only
install and HOME), numba refuses to define a cached function at all; this module makes it compile
in memory instead, for this process only, and says so once on stderr. The fallback is installed
when this module is imported, which the package does first.
"""

import sys

import numpy as np
from numba import njit
from numba.core import caching as _numba_caching
from numba.core import dispatcher as _numba_dispatcher

__all__ = ["compiled", "formula_for", "vector_reader", "formula_for_arrays", "dtype_of",
           "empty_like_inputs",
           "all_finite", "value_of", "float_values"]

_COMPILED = {}

#: The line printed (once) when numba has no writable cache directory.
CACHE_FALLBACK_WARNING = ("cdpr_drake: warning: numba has no writable cache directory "
                          "(NUMBA_CACHE_DIR, the package's __pycache__, the user's cache folder); "
                          "compiling in memory for this process (every start compiles again; set "
                          "NUMBA_CACHE_DIR to a writable folder to keep the compilations)")


def _install_cache_fallback():
    """Make ``njit(cache=True)`` compile in memory when numba finds no cache locator."""
    enable_caching = _numba_dispatcher.Dispatcher.enable_caching
    if getattr(enable_caching, "_cdpr_fallback", False):
        return
    warned = []

    def enable_caching_or_memory(self):
        try:
            enable_caching(self)
        except RuntimeError as e:
            if "no locator available" not in str(e):
                raise
            self._cache = _numba_caching.NullCache()
            if not warned:
                warned.append(True)
                print(CACHE_FALLBACK_WARNING, file=sys.stderr)

    enable_caching_or_memory._cdpr_fallback = True
    _numba_dispatcher.Dispatcher.enable_caching = enable_caching_or_memory


_install_cache_fallback()


def compiled(formula):
    """The numba compilation of ``formula`` (``njit(cache=True, error_model="numpy")``: a
    division by zero gives inf or NaN as in numpy, never an exception)."""
    try:
        return _COMPILED[formula]
    except KeyError:
        _COMPILED[formula] = dispatcher = njit(cache=True, error_model="numpy")(formula)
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
