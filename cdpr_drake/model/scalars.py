"""The scalar-type plumbing between the blocks and :mod:`cdpr_drake.model.formulas`.

A formula is one plain Python function. :func:`formula_for` gives a block the version for its
scalar type: numba's compilation for ``float`` (built once per formula, cached on disk), the
function itself for ``AutoDiffXd`` and ``Expression``. :func:`dtype_of` is the dtype of the output
arrays a formula writes into (float64, or object for the other scalar types), and
:func:`vector_reader` reads a state vector. Every choice by scalar type lives here, so the blocks
have none.

numba keeps its compilations in a cache directory (``NUMBA_CACHE_DIR``, else the package's
``__pycache__``, else the user's cache folder). When none of them is writable (a read-only
install and HOME), numba refuses to define a cached function at all; this module makes it compile
in memory instead, for this process only, and says so once on stderr. numba also checks a cache
against its function's own source file only; the compiled functions of the files in
:data:`COMPILED_TOGETHER` call one another, so each one's cache is stamped with all of them. Both
are installed when this module is imported, which the package does first; so is the choice of a
fork-safe threading layer for numba's parallel kernels (:data:`FORK_SAFE_THREADING_LAYER`).
"""

import contextlib
import functools
import hashlib
import os
import sys
import threading

import numpy as np
import numba
from numba import njit
from numba.core import caching as _numba_caching
from numba.core import dispatcher as _numba_dispatcher
from numba.core import event as numba_event

__all__ = ["compiled", "formula_for", "Scratch", "SplitScratch", "vector_reader",
           "state_values_reader", "threads_for",
           "PARALLEL_MIN_ITEMS", "formula_inputs", "COMPILED_TOGETHER", "compiled_together_stamp",
           "formula_for_dtype", "dtype_of", "COMPILE_NOTICE",
           "all_finite", "value_of", "float_values"]

_COMPILED = {}

#: The one line on stderr before the first compilation of the formulas in a process.
COMPILE_NOTICE = "compiling the model formulas, once, ~15 s"
_notice = {"shown": False}


class _CompileNotice(numba_event.Listener):
    """Says :data:`COMPILE_NOTICE` once per process when numba starts compiling a function of
    the package for its disk cache: a real compilation, which the cache could not spare (the
    first run on a machine, or after a compiled file changed), not a load from it. Without a
    writable cache (every start compiles in memory) :data:`CACHE_FALLBACK_WARNING` says so
    instead."""

    def on_start(self, event):
        dispatcher = event.data.get("dispatcher")
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
        if _notice["shown"] or not (module == "cdpr_drake" or module.startswith("cdpr_drake.")):
            return
        if isinstance(getattr(dispatcher, "_cache", None), _numba_caching.NullCache):
            return
        _notice["shown"] = True
        print(COMPILE_NOTICE, file=sys.stderr, flush=True)

    def on_end(self, event):
        pass


numba_event.register("numba:compile", _CompileNotice())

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

_MODEL_DIR = os.path.dirname(os.path.abspath(__file__))

#: The files whose compiled functions call one another's (numerics.py calls formulas.py's
#: Cholesky): a change to any of them invalidates the disk cache of each.
COMPILED_TOGETHER = tuple(os.path.join(_MODEL_DIR, name) for name in ("formulas.py", "numerics.py"))


def compiled_together_stamp() -> tuple:
    """The disk-cache stamp of a function of a :data:`COMPILED_TOGETHER` file: the sha256 of
    each of those files (numba's stamp of one file is the sha256 of its own)."""
    stamp = []
    for path in COMPILED_TOGETHER:
        st = os.stat(path)
        stamp.append(_file_sha256(path, st.st_mtime_ns, st.st_size))
    return tuple(stamp)


@functools.lru_cache(maxsize=None)
def _file_sha256(path, mtime_ns, size) -> bytes:
    # mtime and size in the key: a file edited while the process runs is hashed again.
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).digest()


def _install_joint_source_stamp():
    mixin = _numba_caching._SourceFileBackedLocatorMixin
    own_stamp = mixin.get_source_stamp
    if getattr(own_stamp, "_cdpr_joint", False):
        return
    together = {os.path.normcase(path) for path in COMPILED_TOGETHER}

    def source_stamp(self):
        if os.path.normcase(os.path.abspath(self._py_file)) in together:
            return compiled_together_stamp()
        return own_stamp(self)

    source_stamp._cdpr_joint = True
    mixin.get_source_stamp = source_stamp


_install_joint_source_stamp()

#: numba's threading layer for the parallel kernels of the batch API, unless the user chose one
#: (``NUMBA_THREADING_LAYER``): "forksafe" takes TBB when installed, else an OpenMP other than
#: GNU's, else numba's own workqueue. GNU OpenMP's thread pool cannot survive ``fork()``: a
#: ``multiprocessing`` fork pool after any batch call (``load_rig`` makes one) would end its
#: children ("fork() called from a process already using GNU OpenMP"). The workqueue layer
#: runs one parallel kernel at a time per process, which :func:`threads_for` ensures.
FORK_SAFE_THREADING_LAYER = "forksafe"


def _choose_fork_safe_threading_layer():
    from numba import config

    if "NUMBA_THREADING_LAYER" not in os.environ and config.THREADING_LAYER == "default":
        config.THREADING_LAYER = FORK_SAFE_THREADING_LAYER


_choose_fork_safe_threading_layer()


def compiled(formula):
    """The numba compilation of ``formula``, a function of :mod:`cdpr_drake.model.formulas`
    (``njit(cache=True, error_model="numpy")``: a division by zero gives inf or NaN as in
    numpy, never an exception).

    Compiled at its first call; when that compiles rather than loads from numba's disk cache
    (the first run on a machine, or after formulas.py changed), :data:`COMPILE_NOTICE` goes to
    stderr once per process, before the compilation starts (:class:`_CompileNotice`)."""
    try:
        return _COMPILED[formula]
    except KeyError:
        pass
    if getattr(formula, "__module__", None) != "cdpr_drake.model.formulas":
        # numba's disk cache sees edits to a compiled function's own file only: everything
        # compiled together must live in formulas.py (see its module docstring).
        raise TypeError(f"scalars.compiled compiles the functions of cdpr_drake.model.formulas; "
                        f"{formula!r} is from {getattr(formula, '__module__', None)!r}")
    return _compile(formula)


def _compile(function):
    _COMPILED[function] = dispatcher = njit(cache=True, error_model="numpy")(function)
    return dispatcher


def formula_for(T, formula):
    """``formula`` for the scalar type T: compiled for float, as written for the others."""
    return compiled(formula) if T is float else formula


class Scratch(threading.local):
    """Output arrays a block's formula writes into, one set per thread (``.arrays``): allocated
    once, not at every evaluation, and safe when one System is evaluated from several threads
    with different contexts. The caller copies a buffer out (SetFromVector) before it returns."""

    def __init__(self, T, *shapes):
        dtype = dtype_of(T)
        self.arrays = tuple(np.empty(shape, dtype) for shape in shapes)


class SplitScratch(threading.local):
    """One output buffer (``.whole``) and consecutive views of it (``.parts``, of ``sizes``),
    one set per thread: a formula with several outputs writes them into the views, and the
    caller copies the whole buffer out in one SetFromVector (no per-part copies)."""

    def __init__(self, T, sizes):
        self.whole = np.empty(sum(sizes), dtype_of(T))
        bounds = np.cumsum((0,) + tuple(sizes))
        self.parts = tuple(self.whole[a:b] for a, b in zip(bounds[:-1], bounds[1:]))


def vector_reader(T):
    """A function BasicVector_[T] -> its values as a numpy array: in place for float (no copy),
    copied for the other scalar types (pydrake cannot reference an object array)."""
    from pydrake.systems.framework import BasicVector_

    return BasicVector_[T].get_value if T is float else BasicVector_[T].CopyToVector


def state_values_reader(T):
    """A function (DiscreteValues_[T], group) -> that group's values as a float64 array: a
    read-only view of the context's for float (no copy), the values of the entries for the
    other scalar types (a block that optimises on float values reads its state with it)."""
    from pydrake.systems.framework import DiscreteValues_

    if T is float:
        return DiscreteValues_[float].value
    read = DiscreteValues_[T].value
    return lambda values, group: float_values(read(values, group))


def formula_inputs(*arrays):
    """``(dtype, arrays)`` for a formula called on arrays rather than by a block: float64 arrays
    when no entry is an AutoDiffXd or an Expression (lists, integers and float32 are promoted),
    else object arrays (their float entries are fine for the uncompiled formula)."""
    arrays = [np.asarray(a) for a in arrays]
    if any(a.dtype == object for a in arrays):
        return object, [a.astype(object, copy=False) for a in arrays]
    return np.float64, [np.asarray(a, dtype=np.float64) for a in arrays]


def formula_for_dtype(formula, dtype):
    """``formula`` compiled for float64 arrays, as written for object arrays."""
    return compiled(formula) if dtype is np.float64 else formula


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


#: The fewest items (poses, problems) a compiled parallel loop spreads over numba's threads:
#: below, the loop runs on the calling thread alone. A parallel loop's fork and join costs
#: ~20 us on an idle machine and up to tens of ms when the other cores are busy (each worker
#: thread waits for a time slice), while a pose costs well under 1 us.
PARALLEL_MIN_ITEMS = 4096


#: Held while a compiled parallel loop runs: numba's workqueue threading layer (the fork-safe
#: layer without TBB) aborts the whole process when two threads launch parallel loops at once,
#: so the package's loops take turns, whichever layer runs them. Reentrant: a batch function
#: may call another inside its own block.
_PARALLEL_LOOPS = threading.RLock()


def _new_parallel_loops_lock():
    """A fork's child has only the forking thread: a lock another thread held at the fork would
    stay held there for good, so the child starts with a new one."""
    global _PARALLEL_LOOPS
    _PARALLEL_LOOPS = threading.RLock()


os.register_at_fork(after_in_child=_new_parallel_loops_lock)


@contextlib.contextmanager
def threads_for(items: int):
    """The block every call of a compiled parallel loop runs in: one loop at a time in the
    process (:data:`_PARALLEL_LOOPS`), and on the calling thread alone when ``items`` <
    :data:`PARALLEL_MIN_ITEMS` (numba's thread count is per calling thread)."""
    with _PARALLEL_LOOPS:
        if items >= PARALLEL_MIN_ITEMS:
            yield
            return
        previous = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            yield
        finally:
            numba.set_num_threads(previous)
