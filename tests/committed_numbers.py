"""Compare a committed figure (a README or docs table, its prose) with today's computation by
its numbers, each within a tolerance stated per quantity, never by its text or last digit.

The fresh side is rendered from metrics wrapped by :func:`exact`: every float in them prints
at full precision whatever format the renderer asks for (``f"{x:.3g}"`` gives ``repr(x)``),
and keeps doing so through arithmetic (``1e3 * x``, ``a / b``). The committed side is rounded;
a committed number ``c`` agrees with today's ``f`` when

    |c - f| <= u(c) + u(f) + max(rel |f|, abs)

where ``u`` is half a unit of the last digit printed (the committed rounding; for a fresh
number that escaped the wrapping, its own rounding too) and ``rel``, ``abs`` the quantity's
tolerance. Numbers are paired by position; the words around them must be the same, since
they say which quantity a number is.

A committed PNG's plotted arrays (stored at full precision) are compared by name with
:func:`compare_arrays`, entry by entry within an :class:`ArrayTolerance`; NaN and inf must be
where they were.
"""

import dataclasses
import re
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

REGENERATE = "regenerate the committed figures with `make docs`"

#: A number standing alone: not the digit of a name such as w1 or B3, not a trailing period.
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
_CELL_SPLIT = re.compile(r"(?<!\\)\|")


@dataclass(frozen=True)
class Tolerance:
    """``rel`` relative to today's value, with ``abs`` as a floor in the quantity's unit."""
    rel: float = 1e-6
    abs: float = 0.0

    def __str__(self):
        return f"rel {self.rel:g}" + (f", abs {self.abs:g}" if self.abs else "")


#: Leave the quantity out of the comparison (e.g. post-fault chaotic motion).
LEFT_OUT = None

#: Physics computed by a deterministic simulation: what another machine's rounding moves.
PHYSICS = Tolerance(rel=1e-6)


# ---- the fresh side: metrics that print at full precision ---------------------------------

class Exact(float):
    """A float whose every format is its full ``repr``, through arithmetic too."""

    def __format__(self, spec):
        value = float(self) * (100.0 if spec.endswith("%") else 1.0)
        text = repr(value) + ("%" if spec.endswith("%") else "")
        return "+" + text if "+" in spec and value >= 0 else text

    def __round__(self, ndigits=None):
        return round(float(self)) if ndigits is None else self


def _lift(name):
    op = getattr(float, name)

    def method(self, *args):
        out = op(self, *args)
        return Exact(out) if isinstance(out, float) else out
    return method


for _name in ("__add__", "__radd__", "__sub__", "__rsub__", "__mul__", "__rmul__",
              "__truediv__", "__rtruediv__", "__pow__", "__rpow__", "__neg__", "__pos__",
              "__abs__", "__mod__", "__floordiv__"):
    setattr(Exact, _name, _lift(_name))


class ExactArray(np.ndarray):
    """A float array whose scalars (items, reductions) are :class:`Exact`."""

    def _scalar(self, out):
        if isinstance(out, np.ndarray) and out.ndim:
            return out
        out = np.asarray(out).item() if isinstance(out, np.generic | np.ndarray) else out
        return Exact(out) if isinstance(out, float) else out

    def __getitem__(self, key):
        return self._scalar(super().__getitem__(key))

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def item(self, *args):
        return self._scalar(super().item(*args))

    def tolist(self):
        return [exact(v) for v in super().tolist()]


for _name in ("min", "max", "mean", "sum", "std", "ptp"):
    def _reduction(self, *args, _name=_name, **kwargs):
        return self._scalar(getattr(np.ndarray, _name)(self, *args, **kwargs)
                            if _name != "ptp" else np.ptp(np.asarray(self), *args, **kwargs))
    setattr(ExactArray, _name, _reduction)


def exact(value):
    """``value`` with every float (in dicts, lists, tuples, arrays, dataclasses) made
    :class:`Exact`."""
    if isinstance(value, bool) or isinstance(value, (int, str)) and not isinstance(value, float):
        return value
    if isinstance(value, float):
        return Exact(value)
    if isinstance(value, np.ndarray):
        return value.view(ExactArray) if value.dtype.kind == "f" else value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.replace(value, **{f.name: exact(getattr(value, f.name))
                                             for f in dataclasses.fields(value) if f.init})
    if isinstance(value, dict):
        return type(value)((k, exact(v)) for k, v in value.items())
    if isinstance(value, (list, tuple)) and not hasattr(value, "_fields"):
        return type(value)(exact(v) for v in value)
    return value


# ---- the comparison ---------------------------------------------------------------------

def half_unit(text: str) -> float:
    """Half a unit of the last digit printed in ``text`` ("3.5e-10" -> 5e-12)."""
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 0.5 * 10.0 ** (int(exponent or 0) - decimals)


def _skeleton(line: str) -> str:
    return " ".join(NUMBER.sub("#", line).split())


def _quantities(line: str, header: Optional[Sequence[str]]) -> list:
    """The quantity each number of ``line`` belongs to: "row label / column" in a table, the
    words before it in prose."""
    spans = [m.span() for m in NUMBER.finditer(line)]
    if header is not None:
        bounds = [m.start() for m in _CELL_SPLIT.finditer(line)]
        cells = [c.strip() for c in _CELL_SPLIT.split(line)]
        out = []
        for start, _ in spans:
            col = sum(b < start for b in bounds)  # cells[col] holds the number
            column = header[col] if col < len(header) else ""
            out.append(f"{cells[1]} / {column}" if col != 1 else f"{cells[1]}")
        return out
    return [" ".join(line[:start].split()[-8:]) for start, _ in spans]


def _first_difference(a: str, b: str, context: int = 5) -> str:
    """Where the words of two lines first part: a few words of each around it."""
    x, y = a.split(), b.split()
    k = next((i for i, (u, v) in enumerate(zip(x, y)) if _skeleton(u) != _skeleton(v)),
             min(len(x), len(y)))
    lo = max(k - context, 0)
    return (f"committed '... {' '.join(x[lo:k + context])} ...', "
            f"today '... {' '.join(y[lo:k + context])} ...'")


def compare(committed: str, fresh: str, tolerances: Sequence[Tuple[str, Optional[Tolerance]]]
            = (), default: Optional[Tolerance] = PHYSICS, what: str = "the figure") -> list:
    """The differences between ``committed`` and ``fresh``, as sentences (empty: they agree).

    ``tolerances`` are (regular expression, Tolerance or LEFT_OUT) pairs; a number's tolerance
    is that of the first expression found in its quantity (see :func:`_quantities`), else
    ``default``."""
    ours, theirs = committed.strip("\n").split("\n"), fresh.strip("\n").split("\n")
    if len(ours) != len(theirs):
        return [f"{what}: {len(ours)} committed lines against {len(theirs)} computed today "
                f"(first committed: {ours[0]!r}, today: {theirs[0]!r}); {REGENERATE}"]
    problems, header, compared = [], None, 0
    for k, (a, b) in enumerate(zip(ours, theirs)):
        if _skeleton(a) != _skeleton(b):
            problems.append(f"{what}, line {k + 1}: the words differ: {_first_difference(a, b)}; "
                            f"{REGENERATE}")
            continue
        table = a.lstrip().startswith("|")
        if table and k + 1 < len(ours) and ours[k + 1].lstrip().startswith("|-"):
            header = [c.strip() for c in _CELL_SPLIT.split(a)]
            continue
        if not table:
            header = None
        for quantity, c, f in zip(_quantities(a, header), NUMBER.findall(a),
                                  NUMBER.findall(b)):
            tol = next((t for pattern, t in tolerances if re.search(pattern, quantity)),
                       default)
            if tol is LEFT_OUT:
                continue
            compared += 1
            allowed = half_unit(c) + half_unit(f) + max(tol.rel * abs(float(f)), tol.abs)
            if not abs(float(c) - float(f)) <= allowed:
                problems.append(f"{what}: {quantity}: committed {c}, computed today {float(f):.6g}"
                                f" (tolerance {tol} beyond the committed rounding); "
                                f"{REGENERATE}")
    return problems


# ---- arrays: the numbers a committed figure plots ----------------------------------------

@dataclass(frozen=True)
class ArrayTolerance:
    """Entry by entry ``|committed - today| <= max(rel |today|, floor m, abs)``: ``m`` the
    largest finite |value| of today's array, ``abs`` a floor in the quantity's unit (for an
    array that may be all zeros)."""
    rel: float = 1e-6
    floor: float = 1e-6
    abs: float = 0.0

    def __str__(self):
        return (f"rel {self.rel:g}, floor {self.floor:g} x the array's largest |value|"
                + (f", abs {self.abs:g}" if self.abs else ""))

    def allowed(self, today: np.ndarray) -> np.ndarray:
        finite = today[np.isfinite(today)]
        magnitude = float(np.abs(finite).max()) if finite.size else 0.0
        return np.maximum(np.maximum(self.rel * np.abs(today), self.floor * magnitude), self.abs)


#: Plotted physics computed deterministically: what another machine's rounding moves.
PLOTTED = ArrayTolerance()


def _finiteness(a: np.ndarray) -> np.ndarray:
    """0 finite, 1 NaN, 2 inf, 3 -inf, entry by entry."""
    return np.select([np.isnan(a), a == np.inf, a == -np.inf], [1, 2, 3], 0)


def _first_finiteness_difference(committed: np.ndarray, today: np.ndarray) -> Optional[tuple]:
    """The first index where one array is finite and the other not (or NaN against inf)."""
    differ = np.argwhere(_finiteness(committed) != _finiteness(today))
    return tuple(int(i) for i in differ[0]) if differ.size else None


def compare_array(name: str, committed, today, tol: ArrayTolerance, what: str,
                  regenerate: str = REGENERATE) -> Optional[str]:
    """The difference between a committed and today's array, as a sentence naming the worst
    entry, both values and the tolerance (None: they agree)."""
    c, f = np.asarray(committed, float), np.asarray(today, float)
    where = f"{what}, array {name!r}"
    if c.shape != f.shape:
        return f"{where}: committed shape {c.shape}, today {f.shape}; {regenerate}"
    index = _first_finiteness_difference(c, f)
    if index is not None:
        return (f"{where}, entry {index}: committed {float(c[index])!r}, computed today "
                f"{float(f[index])!r} "
                f"(finite against NaN/inf); {regenerate}")
    excess = np.where(np.isfinite(f), np.abs(c - f) - tol.allowed(f), -np.inf)
    if not excess.size or excess.max() <= 0.0:
        return None
    index = np.unravel_index(int(np.argmax(excess)), f.shape)
    index = tuple(int(i) for i in index)
    return (f"{where}: worst entry {index}: committed {float(c[index])!r}, computed today "
            f"{float(f[index])!r}, differ by {abs(c[index] - f[index]):.3g} > "
            f"{float(tol.allowed(f)[index]):.3g} allowed ({tol}); {regenerate}")


def compare_arrays(committed: dict, today: dict,
                   tolerances: Sequence[Tuple[str, Optional[ArrayTolerance]]] = (),
                   default: Optional[ArrayTolerance] = PLOTTED, what: str = "the figure",
                   regenerate: str = REGENERATE) -> list:
    """The differences between two sets of named arrays, as sentences (empty: they agree).

    ``tolerances`` are (regular expression, ArrayTolerance or LEFT_OUT) pairs; an array's
    tolerance is that of the first expression found in its name, else ``default``."""
    if list(committed) != list(today):
        return [f"{what}: committed arrays {list(committed)}, today {list(today)}; "
                f"{regenerate}"]
    problems = []
    for name in committed:
        tol = next((t for pattern, t in tolerances if re.search(pattern, name)), default)
        if tol is LEFT_OUT:
            continue
        problem = compare_array(name, committed[name], today[name], tol, what, regenerate)
        if problem:
            problems.append(problem)
    return problems
